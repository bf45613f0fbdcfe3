// Teach: a label written into the graph (ApplyTeach), the backend that serves it over DDS
// (TeachingBackend) and the teach service's wire conversions. Validation reads the graph under
// LockForReading and builds one batch; Apply then commits it (and validates it against the
// schema again, against whatever another process committed meanwhile).
#include <spdlog/spdlog.h>

#include <algorithm>
#include <mutex>
#include <optional>
#include <vector>

#include "cage/api/service.h"
#include "cage/api/teach.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model_registry.h"
#include "cage/embeddings/rank_request.h"
#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"
#include "teach_internal.h"
#include "wire.h"

namespace cage::api {

namespace vocab = kg::vocab;
using kg::Term;

StatusOr<int> ParseTeachLabel(std::string_view text) {
  if (text == "suitable" || text == "1" || text == "+1") return vocab::kSuitable;
  if (text == "neutral" || text == "0") return vocab::kNeutral;
  if (text == "unsuitable" || text == "not_suitable" || text == "not-suitable" || text == "-1") return vocab::kNotSuitable;
  return InvalidArgumentError("label '" + std::string(text) + "': use suitable, neutral or unsuitable");
}

const char* TeachLabelName(int label) {
  switch (label) {
    case vocab::kSuitable: return "suitable";
    case vocab::kNeutral: return "neutral";
    case vocab::kNotSuitable: return "unsuitable";
    default: return "?";
  }
}

namespace {

bool HasClass(const kg::TripleStore& store, const Term& node, std::string_view cls) {
  const std::vector<std::string> classes = store.ClassesOf(node);
  return std::find(classes.begin(), classes.end(), vocab::Iri(cls)) != classes.end();
}

// kNotFound for a task / state that is not in the vocabulary, naming a few that are.
Status CheckVocabulary(const kg::TripleStore& store, const Term& node, std::string_view cls, const std::string& given,
                       const char* what) {
  if (store.Lookup(node) && HasClass(store, node, cls)) return Status::Ok();
  std::vector<std::string> known;
  for (const Term& t : store.Subjects(vocab::Type(), vocab::Node(cls))) known.push_back(t.LocalName());
  std::sort(known.begin(), known.end());
  std::string list;
  for (size_t i = 0; i < known.size() && i < 12; ++i) list += (i ? ", " : "") + known[i];
  if (known.size() > 12) list += ", ...";
  return NotFoundError(std::string(what) + " '" + given + "' is not in the graph's vocabulary" +
                       (list.empty() ? "" : " (known: " + list + ")"));
}

// A node name piece: letters, digits and '_' only.
std::string Slug(std::string_view s) {
  std::string out;
  for (char c : s) out += (std::isalnum(static_cast<unsigned char>(c)) ? c : '_');
  return out.empty() ? "none" : out;
}

std::string ProvenanceOf(std::string_view through, const std::string& by, const std::string& at,
                         const std::string& teach_id) {
  return std::string(through) + " by " + by + " at " + at + " (teach " + teach_id + ")";
}

// The UTC time a provenance written by ProvenanceOf names ("" if it is not one).
std::string TimeOf(const std::string& provenance) {
  const size_t teach = provenance.rfind(" (teach ");
  if (teach == std::string::npos) return "";
  const size_t at = provenance.rfind(" at ", teach);
  if (at == std::string::npos) return "";
  return provenance.substr(at + 4, teach - at - 4);
}

// The provenance source of (s, p, o), "" when absent.
std::string ProvenanceSource(const kg::TripleStore& store, const Term& s, const Term& p, const Term& o) {
  const auto si = store.Lookup(s), pi = store.Lookup(p), oi = store.Lookup(o);
  if (!si || !pi || !oi) return "";
  std::string out;
  store.Match(*si, *pi, *oi, [&](const kg::EncodedTriple& t) {
    out = store.provenance(t).source;
    return false;
  });
  return out;
}

// The label value of a label node (its first cage:label), if any.
std::optional<int> StoredLabel(const kg::TripleStore& store, const Term& label) {
  for (const Term& v : store.Objects(label, vocab::Node(vocab::kLabelValue)))
    if (v.kind() == kg::TermKind::kInteger) return static_cast<int>(v.integer());
  return std::nullopt;
}

// The label value teach `teach_id` wrote on `label`: the value it committed, or, when a later
// teach replaced that value, the one its cage:description names ("<label>, taught by ... (teach
// id <id>)").
std::optional<int> LabelTaughtBy(const kg::TripleStore& store, const Term& label, const std::string& teach_id) {
  const Term value_p = vocab::Node(vocab::kLabelValue);
  const std::string by_it = " (teach " + teach_id + ")";
  for (const Term& v : store.Objects(label, value_p)) {
    const std::string prov = ProvenanceSource(store, label, value_p, v);
    if (v.kind() == kg::TermKind::kInteger && prov.size() >= by_it.size() &&
        prov.compare(prov.size() - by_it.size(), by_it.size(), by_it) == 0)
      return static_cast<int>(v.integer());
  }
  const std::string named = " (teach id " + teach_id + ")";
  for (const Term& d : store.Objects(label, vocab::Node(vocab::kDescription))) {
    const std::string& text = d.text();
    if (text.size() < named.size() || text.compare(text.size() - named.size(), named.size(), named) != 0) continue;
    auto value = ParseTeachLabel(text.substr(0, text.find(',')));
    if (value.ok()) return *value;
  }
  return std::nullopt;
}

struct Resolved {
  Term object, grasp, task, state;  // state: empty IRI when none
  bool has_state = false;
  std::optional<Term> context;  // the existing context, if any
};

// A context (task, object, state) of the graph, if there is one.
std::optional<Term> FindContext(const kg::TripleStore& store, const Resolved& r) {
  for (const Term& c : store.Subjects(vocab::Node(vocab::kObjectP), r.object)) {
    if (!HasClass(store, c, vocab::kContext)) continue;
    const std::optional<Term> task = store.Object(c, vocab::Node(vocab::kTaskP));
    const std::optional<Term> state = store.Object(c, vocab::Node(vocab::kStateP));
    if (!task || *task != r.task) continue;
    if (r.has_state ? (state && *state == r.state) : !state) return c;
  }
  return std::nullopt;
}

}  // namespace

Status ValidateTeachRequest(const TeachRequest& r) {
  CAGE_RETURN_IF_ERROR(embeddings::CheckRequestString(r.teach_id, "teach_id", true));
  CAGE_RETURN_IF_ERROR(embeddings::CheckRequestString(r.object, "object", true));
  CAGE_RETURN_IF_ERROR(embeddings::CheckRequestString(r.task, "task", true));
  CAGE_RETURN_IF_ERROR(embeddings::CheckRequestString(r.state, "state", false));
  CAGE_RETURN_IF_ERROR(embeddings::CheckRequestString(r.grasp, "grasp", true));
  CAGE_RETURN_IF_ERROR(embeddings::CheckRequestString(r.by, "by", false));
  if (r.label != vocab::kSuitable && r.label != vocab::kNeutral && r.label != vocab::kNotSuitable)
    return InvalidArgumentError("label " + std::to_string(r.label) + ": must be -1 (unsuitable), 0 (neutral) or 1 (suitable)");
  return Status::Ok();
}

StatusOr<TeachAck> ApplyTeach(kg::TripleStore& store, const TeachRequest& request, std::string_view through) {
  CAGE_RETURN_IF_ERROR(ValidateTeachRequest(request));
  const std::string by = request.by.empty() ? "unknown" : request.by;
  const Term type = vocab::Type(), context_p = vocab::Node(vocab::kContextP), grasp_p = vocab::Node(vocab::kGraspP),
             value_p = vocab::Node(vocab::kLabelValue), source_p = vocab::Node(vocab::kSource);
  const Term marker = Term::String(std::string(kTeachSourcePrefix) + request.teach_id);
  Resolved r;
  TeachAck ack;
  ack.teach_id = request.teach_id;
  kg::Batch batch;
  std::vector<std::string> replaced;  // "<node> (<old value>)", for the log
  {
    const auto reading = store.LockForReading();
    r.object = vocab::NodeFromText(request.object);
    if (!store.Lookup(r.object) || !HasClass(store, r.object, vocab::kObject))
      return NotFoundError("object " + request.object + " is not in the graph");
    r.grasp = vocab::NodeFromText(request.grasp);
    if (!store.Lookup(r.grasp) || !HasClass(store, r.grasp, vocab::kGrasp))
      return NotFoundError("grasp " + request.grasp + " is not in the graph");
    const std::optional<Term> of = store.Object(r.grasp, vocab::Node(vocab::kGraspOf));
    if (!of || *of != r.object)
      return InvalidArgumentError("grasp " + request.grasp + " is not a grasp of " + request.object +
                                  (of ? " (it is one of " + of->ToCompact() + ")" : " (it names no object)"));
    r.task = vocab::NodeFromText(request.task);
    CAGE_RETURN_IF_ERROR(CheckVocabulary(store, r.task, vocab::kTask, request.task, "task"));
    r.has_state = !request.state.empty();
    if (r.has_state) {
      r.state = vocab::NodeFromText(request.state);
      CAGE_RETURN_IF_ERROR(CheckVocabulary(store, r.state, vocab::kState, request.state, "state"));
    }
    r.context = FindContext(store, r);

    // Applied before? The label it wrote carries cage:source "teach:<teach id>".
    for (const Term& l : store.Subjects(source_p, marker)) {
      const std::optional<Term> ctx = store.Object(l, context_p);
      const std::optional<Term> grasp = store.Object(l, grasp_p);
      if (!(ctx && r.context && *ctx == *r.context && grasp && *grasp == r.grasp))
        return AlreadyExistsError("teach id " + request.teach_id + " was already used for another label (" +
                                  l.ToCompact() + "); a new label needs a new teach id");
      // The same teach id with another label is a conflict, not a correction: a retry must not
      // change what was taught, and a correction is a teaching of its own (a new id).
      const std::optional<int> taught = LabelTaughtBy(store, l, request.teach_id);
      const std::optional<int> stored = StoredLabel(store, l);
      if (taught && *taught != request.label)
        return AlreadyExistsError("teach id " + request.teach_id + " already taught " + TeachLabelName(*taught) + " for " +
                                  request.grasp + " in " + (ctx ? ctx->ToCompact() : std::string("its context")) +
                                  " (stored now: " + (stored ? TeachLabelName(*stored) : "none") + "); to change it to " +
                                  TeachLabelName(request.label) + ", teach again with a new teach id");
      // The same teaching (its value may have been changed by a later teach since): nothing to write.
      const std::string prov = ProvenanceSource(store, l, source_p, marker);
      ack.repeated = true;
      ack.label = stored.value_or(request.label);
      ack.label_node = l.ToCompact();
      ack.context_node = ctx->ToCompact();
      ack.taught_at = TimeOf(prov);
      ack.created_context = !prov.empty() && ProvenanceSource(store, *ctx, type, vocab::Node(vocab::kContext)) == prov;
      return ack;
    }

    ack.taught_at = embeddings::UtcNow();
    ack.label = request.label;
    const kg::Provenance prov{kg::Origin::kAsserted, ProvenanceOf(through, by, ack.taught_at, request.teach_id)};
    const Term description =
        Term::String(std::string(TeachLabelName(request.label)) + ", taught by " + by + " through " +
                     std::string(through) + " at " + ack.taught_at + " (teach id " + request.teach_id + ")");
    Term context;
    std::vector<Term> earlier;  // labels of this (context, grasp) already in the graph
    if (r.context) {
      context = *r.context;
      for (const Term& l : store.Subjects(grasp_p, r.grasp)) {
        const std::optional<Term> c = store.Object(l, context_p);
        if (c && *c == context) earlier.push_back(l);
      }
    } else {
      context = vocab::Node("taught_ctx_" + Slug(r.task.LocalName()) + "_" +
                            (r.has_state ? Slug(r.state.LocalName()) : std::string("nostate")) + "_" +
                            embeddings::ContentHash(r.object.text()));
      batch.Add(context, type, vocab::Node(vocab::kContext), prov);
      batch.Add(context, vocab::Node(vocab::kTaskP), r.task, prov);
      if (r.has_state) batch.Add(context, vocab::Node(vocab::kStateP), r.state, prov);
      batch.Add(context, vocab::Node(vocab::kObjectP), r.object, prov);
      ack.created_context = true;
    }
    ack.context_node = context.ToCompact();
    if (earlier.empty()) {  // a new label node, named by the teach id
      const Term label_node = vocab::Node("taught_label_" + embeddings::ContentHash(request.teach_id));
      ack.label_node = label_node.ToCompact();
      batch.Add(label_node, type, vocab::Node(vocab::kLabel), prov);
      batch.Add(label_node, context_p, context, prov);
      batch.Add(label_node, grasp_p, r.grasp, prov);
      batch.Add(label_node, value_p, Term::Integer(request.label), prov);
      batch.Add(label_node, vocab::Node(vocab::kDescription), description, prov);
      batch.Add(label_node, source_p, marker, prov);
    } else {
      // The pair is labelled already: its label takes the new value (one label per pair, the
      // newest wins; training would otherwise see both). The old value is in the log.
      ack.label_node = earlier.front().ToCompact();
      for (const Term& l : earlier) {
        for (const Term& v : store.Objects(l, value_p)) {
          batch.Remove(l, value_p, v);
          replaced.push_back(l.ToCompact() + " (was " + TeachLabelName(static_cast<int>(v.integer())) + ", " +
                             ProvenanceSource(store, l, value_p, v) + ")");
        }
        batch.Add(l, value_p, Term::Integer(request.label), prov);
        batch.Add(l, vocab::Node(vocab::kDescription), description, prov);
        batch.Add(l, source_p, marker, prov);
      }
    }
  }
  CAGE_RETURN_IF_ERROR(store.Apply(batch));
  for (const std::string& old : replaced)
    spdlog::info("teach {}: {} of {} in {} now {}", request.teach_id, old, r.grasp.ToCompact(), ack.context_node,
                 TeachLabelName(request.label));
  return ack;
}

bool IsTaughtLabel(const kg::TripleStore& store, const kg::Term& label) {
  for (const Term& s : store.Objects(label, vocab::Node(vocab::kSource)))
    if (s.kind() == kg::TermKind::kString && s.text().rfind(kTeachSourcePrefix, 0) == 0) return true;
  return false;
}

// ---- The backend ------------------------------------------------------------------------------

TeachingBackend::TeachingBackend(const ServiceBackend& inner, kg::TripleStore& store,
                                 std::function<void(const TeachAck&)> on_taught)
    : inner_(inner), store_(store), on_taught_(std::move(on_taught)) {}

StatusOr<TeachAck> TeachingBackend::Teach(const TeachRequest& request) const {
  CAGE_ASSIGN_OR_RETURN(TeachAck ack, ApplyTeach(store_, request, "dds teach"));
  if (!ack.repeated) ++labels_taught_;
  ack.labels_taught = labels_taught_;
  if (on_taught_ && !ack.repeated) on_taught_(ack);
  return ack;
}

// ---- Wire ---------------------------------------------------------------------------------------

namespace internal {

void ToWire(uint64_t client, uint64_t request_id, const TeachRequest& r, cage_idl_TeachRequest* out) {
  *out = cage_idl_TeachRequest{};
  out->client = client;
  out->request_id = request_id;
  CopyBounded(r.teach_id, out->teach_id);
  CopyBounded(r.object, out->object);
  CopyBounded(r.task, out->task);
  CopyBounded(r.state, out->state);
  CopyBounded(r.grasp, out->grasp);
  out->label = r.label;
  CopyBounded(r.by, out->by);
}

TeachRequest FromWire(const cage_idl_TeachRequest& r) {
  return TeachRequest{.teach_id = r.teach_id, .object = r.object, .task = r.task, .state = r.state,
                      .grasp = r.grasp, .label = r.label, .by = r.by};
}

void ToWire(uint64_t client, uint64_t request_id, const Status& status, const TeachAck& ack, std::string* message,
            cage_idl_TeachReply* out) {
  *out = cage_idl_TeachReply{};
  out->slot = ReplySlot(client);
  out->client = client;
  out->request_id = request_id;
  *message = status.message();
  ToWire(status, *message, &out->status);
  if (!status.ok()) return;
  CopyBounded(ack.teach_id, out->teach_id);
  CopyBounded(ack.label_node, out->label_node);
  CopyBounded(ack.context_node, out->context_node);
  out->created_context = ack.created_context;
  out->repeated = ack.repeated;
  out->label = ack.label;
  CopyBounded(ack.taught_at, out->taught_at);
  out->labels_taught = ack.labels_taught;
}

TeachAck FromWire(const cage_idl_TeachReply& r) {
  return TeachAck{.teach_id = r.teach_id, .label_node = r.label_node, .context_node = r.context_node,
                  .created_context = r.created_context, .repeated = r.repeated, .label = r.label, .taught_at = r.taught_at,
                  .labels_taught = r.labels_taught};
}

}  // namespace internal
}  // namespace cage::api
