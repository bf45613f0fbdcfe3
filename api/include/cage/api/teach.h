// Teaching CAGE at run time: a label for one (context, grasp) pair, written into the knowledge
// graph as a cage:Label with provenance (docs/service.md, "Teach").
//
//   cage::api::TeachRequest r{.teach_id = "op-42-0007", .object = "cage:perceived_mug_1",
//                             .task = "pour", .state = "hot", .grasp = "cage:perceived_mug_1_grasp_3",
//                             .label = cage::kg::vocab::kNotSuitable, .by = "alice"};
//   auto ack = cage::api::ApplyTeach(*store, r, "cli");            // in this process, or
//   auto ack = client->Teach(r, std::chrono::seconds(2));          // over DDS (client.h)
//
// What a teach writes (one kg::Batch, so all or nothing, and durable once Apply returns),
// every triple with the provenance "<through> by <by> at <UTC time> (teach <teach_id>)":
//  - a pair without a label: the label node `cage:taught_label_<hash of teach_id>` (rdf:type
//    cage:Label, cage:context, cage:grasp, cage:label -1/0/1, a cage:description naming who,
//    when and through what, and cage:source "teach:<teach_id>");
//  - a pair labelled already (an SG14000 label, an earlier teach): that label takes the new
//    value — one label per pair, the newest wins, as training would otherwise see both — and
//    gets the description and the cage:source; the old value and its provenance are logged;
//  - the context (task, object, state) when the graph has none yet: `cage:taught_ctx_...`
//    (rdf:type cage:Context, cage:task, cage:state if any, cage:object).
// Validation before anything is written: the text fields (UTF-8, no NUL, at most
// RequestLimits::kMaxString bytes; kInvalidArgument / kOutOfRange), the label value
// (kInvalidArgument), then against the graph: the object, the grasp, the task and the state
// must be known (kNotFound naming the term), and the grasp must be one of the object's
// (kInvalidArgument). A teach_id already applied to the same label answers the same ack with
// `repeated` set and writes nothing (even if a later teach changed that label since: the ack's
// `label` is the value stored now); one applied to another (context, grasp), or to the same
// pair with another label value, is kAlreadyExists (a conflict: `cage teach` exits 9) and writes
// nothing — a correction is a new teaching with a new teach id, which supersedes the old value.
// Thread safety: as kg::TripleStore::Apply (ApplyTeach reads under LockForReading, then Applies).
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "cage/kg/status.h"

namespace cage::kg {
class TripleStore;
class Term;
}

namespace cage::api {

struct TeachRequest {
  // The caller's name for this teaching: a retry with the same id never writes twice. Client::Teach
  // makes one ("<client id>-<n>") when it is empty; ApplyTeach requires it.
  std::string teach_id;
  std::string object;  // a stored object: "cage:perceived_mug_1" or a cage: local name
  std::string task;    // a task of the graph's vocabulary ("pour")
  std::string state;   // a state of the vocabulary ("hot"); "" = none
  std::string grasp;   // a stored grasp of `object`
  int label = 0;       // kg::vocab::kNotSuitable (-1), kNeutral (0), kSuitable (1)
  std::string by;      // who teaches; "" = "unknown"
};

struct TeachAck {
  std::string teach_id;
  std::string label_node, context_node;  // compact IRIs (cage:...)
  bool created_context = false;          // the context was made by this teach
  bool repeated = false;                 // the teach id was applied before: nothing written now
  int label = 0;                         // the pair's label as stored now (-1, 0, 1): what training sees
  std::string taught_at;                 // UTC time the label was committed (UtcTimestamp)
  uint64_t labels_taught = 0;            // labels the answering server has written since it started
};

// "suitable" / "neutral" / "unsuitable" (also "not_suitable", "not-suitable", "1", "0", "-1").
// kInvalidArgument naming the accepted words otherwise.
StatusOr<int> ParseTeachLabel(std::string_view text);
// "suitable", "neutral", "unsuitable"; "?" for other values.
const char* TeachLabelName(int label);

// The checks that need no graph: text fields, teach_id present, label in {-1, 0, 1}.
Status ValidateTeachRequest(const TeachRequest& request);

// Validates `request` against `store` and writes it (see the header comment). `through` names
// the path it came by ("dds teach", "cli"). Errors as above, plus Apply's (kFailedPrecondition
// for a read-only store, kIoError / kUnavailable: nothing written).
StatusOr<TeachAck> ApplyTeach(kg::TripleStore& store, const TeachRequest& request, std::string_view through);

// The cage:source a taught label carries: "teach:<teach_id>".
inline constexpr std::string_view kTeachSourcePrefix = "teach:";
// True when `label` (a cage:Label node) was taught (it carries such a cage:source). The caller
// holds store.LockForReading() if another thread may write.
bool IsTaughtLabel(const kg::TripleStore& store, const kg::Term& label);

}  // namespace cage::api
