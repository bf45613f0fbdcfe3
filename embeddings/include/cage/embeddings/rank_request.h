// The rank request/reply model shared by the offline ranker (`cage rank --offline`) and the DDS
// service (api/idl/cage.idl mirrors these structs field for field). Plain data, no pointers:
// a trace travels over the wire as it is.
//
// JSON form of a request (the file `cage rank --request REQ.json` reads):
//   {
//     "task": "pour", "state": "hot",              // state optional ("" = none)
//     "object": {"id": "cage:sg14000_obj_12"}       // an object in the store, or inline:
//     "object": {"class": "mug", "material": "ceramic",
//                "parts": [{"id": "body", "affordance": "contain", "material": "ceramic"},
//                          {"id": "handle", "affordance": "handle"}],
//                "descriptor": [...]},              // optional dense object features
//     "grasps": [{"id": "g0", "position": [x, y, z], "orientation": [qw, qx, qy, qz],
//                 "part": "handle",                 // optional
//                 "descriptor": [...]}],            // optional dense grasp features
//     "top_k": 5,                                   // 0 = all
//     "explain": true,
//     "reject_threshold": 0.01
//   }
// Vocabulary terms may be written as "pour" or "cage:pour".
#pragma once

#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "cage/kg/status.h"

namespace cage::embeddings {

// Hard bounds on a request, shared with the DDS IDL (api/idl/cage.idl) and checked by
// ValidateRankRequest. Exceeding one is an error reply, never a dropped sample.
struct RequestLimits {
  static constexpr size_t kMaxGrasps = 512;
  static constexpr size_t kMaxParts = 32;
  static constexpr size_t kMaxDescriptor = 1024;  // floats per descriptor
  static constexpr float kMaxDescriptorMagnitude = 1e9f;  // |finite value|; NaN/inf in a grasp descriptor = missing
  static constexpr size_t kMaxString = 256;       // bytes per id / vocabulary term
  static constexpr size_t kMaxTraceSteps = 64;    // per ranked grasp
};

struct PartSpec {
  std::string id;          // unique within the object
  std::string affordance;  // e.g. "handle"
  std::string material;    // optional ("" = unknown; the object's material is used)
};

struct ObjectSpec {
  std::string id;  // an object node in the store ("cage:..." or local name); empty = inline
  // Inline description (ignored when `id` is set):
  std::string object_class;
  std::string material;  // optional object-level material
  std::vector<PartSpec> parts;
  std::vector<float> descriptor;  // optional dense object features
};

struct GraspCandidate {
  std::string id;
  std::array<double, 3> position{0, 0, 0};
  std::array<double, 4> orientation{1, 0, 0, 0};  // unit quaternion w, x, y, z
  std::string part_id;              // optional: the part the grasp lies on
  std::vector<float> descriptor;    // optional dense grasp features
};

struct RankRequest {
  std::string task;
  std::string state;  // "" = no state
  ObjectSpec object;
  std::vector<GraspCandidate> grasps;
  int top_k = 0;  // 0 = all
  bool explain = false;
  double reject_threshold = 0.01;  // reject the context when every p(suitable) is below
};

// One step of an explanation trace.
struct TraceStep {
  // "fact" (a graph triple used), "wide" (a wide term), "deep" (deep contribution), "part"
  // (leave-one-part-out effect), "precedent" (a labelled grasp), "oov" (unknown vocabulary),
  // "reject" (threshold applied), "site" (where the grasp sits in class-agnostic terms, from the
  // grasp-site and shape facts: "side grasp below the rim of a tall container").
  std::string kind;
  std::string subject, predicate, object;
  double weight = 0.0;
  std::string text;
};

struct ExplanationTrace {
  std::vector<TraceStep> steps;
  std::string summary;  // one readable line
};

struct RankedGrasp {
  std::string id;
  int rank = 0;  // 1 = best
  double p_suitable = 0, p_neutral = 0, p_not_suitable = 0;
  ExplanationTrace trace;  // empty unless explain
};

struct RankReply {
  bool rejected = false;
  // With explain: the steps that hold for every grasp of the request, sent once instead of in
  // each grasp's trace — the graph facts about the task, state and object (class, parts,
  // affordances, materials) and the reject rule when it applied. Each grasp's trace then holds
  // only its own steps (its part fact, wide terms, deep share, part effects, precedents).
  // Ranker::Explain returns one grasp's full trace (context steps included) instead.
  std::vector<TraceStep> context_steps;
  std::vector<RankedGrasp> grasps;  // best first, at most top_k
};

// Checks bounds, finite numbers and unit quaternions (|q| within 1e-3 of 1).
// Returns kOutOfRange / kInvalidArgument naming the field ("grasps[3].orientation: ...").
Status ValidateRankRequest(const RankRequest& request);

// JSON <-> structs. Parse errors are kParseError / kInvalidArgument with the field path.
StatusOr<RankRequest> ParseRankRequestJson(std::string_view json);
std::string RankRequestToJson(const RankRequest& request);
std::string RankReplyToJson(const RankReply& reply);
StatusOr<RankReply> ParseRankReplyJson(std::string_view json);

}  // namespace cage::embeddings
