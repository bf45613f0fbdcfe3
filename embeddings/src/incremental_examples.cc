// IncrementalExamples (cage/embeddings/incremental_examples.h): the training walk's rows kept
// per context block, re-read where the store's change journal says a change landed. This file
// is one update: which labels, contexts, objects and grasps the changes touch (or why everything
// is walked again), the stages (incremental_walk.cc, incremental_rows.cc) in order, and its
// summary; the state they share, and why it is laid out as it is, is in
// incremental_examples_internal.h.
#include <algorithm>
#include <chrono>
#include <cstdio>

#include "incremental_examples_internal.h"

namespace cage::embeddings {

std::string ExampleUpdate::ToString() const {
  char buf[320];
  std::snprintf(buf, sizeof buf,
                "%s%s%s: %zu changed triple(s); re-read %zu label(s), %zu context(s), %zu object(s), %zu grasp(s); "
                "%zu -> %zu rows (%zu changed) in %.1f ms",
                full ? "full walk (" : "incremental", full ? reason.c_str() : "", full ? ")" : "", changed_triples, labels,
                contexts, objects, grasps, rows_before, rows_after, changed_rows.size(), seconds * 1e3);
  return buf;
}

// ---- One update ---------------------------------------------------------------------------

void IncrementalExamples::State::CountLive(bool full) {
  if (full) {
    live_objects = live_grasps = 0;
    for (const auto& [o, item] : objects) live_objects += Live(item);
    for (const auto& [g, item] : grasps) live_grasps += Live(item);
  } else {
    for (const auto& [o, before] : was_live_objects) live_objects += Live(objects.at(o)) - static_cast<size_t>(before);
    for (const auto& [g, before] : was_live_grasps) live_grasps += Live(grasps.at(g)) - static_cast<size_t>(before);
  }
  was_live_objects = {};
  was_live_grasps = {};
}

void IncrementalExamples::State::LookupIds(const kg::TripleStore& store) {
  ids.label_value = store.Lookup(vocab::Node(vocab::kLabelValue));
  ids.context_p = store.Lookup(vocab::Node(vocab::kContextP));
  ids.grasp_p = store.Lookup(vocab::Node(vocab::kGraspP));
  ids.graspof = store.Lookup(vocab::Node(vocab::kGraspOf));
  ids.ontology.clear();
  for (std::string_view p : {vocab::kSubClassOf, vocab::kTypicalPart, std::string_view("affords"), std::string_view("subKindOf")})
    if (auto id = store.Lookup(vocab::Node(p))) ids.ontology.push_back(*id);
  ids.basic = store.Lookup(vocab::Node("BasicAffordance"));
}

void IncrementalExamples::State::Reset() {
  const FeatureOptions keep = options;
  kept = ExampleSet();
  set->options = keep;
  chunks.Clear();  // a snapshot keeps its chunks
  row_pair.clear();
  block_context.clear();
  labels.clear();
  bad_labels.clear();
  contexts.clear();
  bad_contexts.clear();
  objects.clear();
  grasps.clear();
  dependents.clear();
  was_live_objects.clear();
  was_live_grasps.clear();
}

bool IncrementalExamples::State::Classify(const kg::GraphChanges& changes) {
  auto touch = [&](const kg::EncodedTriple& t) {
    for (TermId p : ids.ontology)
      if (t.p == p) return false;
    if (ids.basic && t.o == *ids.basic) return false;
    if (t.p == ids.label_value || t.p == ids.context_p || t.p == ids.grasp_p || IsLabel(t.s) || bad_labels.count(t.s))
      dirty_labels.insert(t.s);
    if (contexts.count(t.s)) dirty_contexts.insert(t.s);
    if (auto it = dependents.find(t.s); it != dependents.end())
      for (uint64_t key : it->second) ((key >> 32) == kObjectItem ? dirty_objects : dirty_grasps).insert(static_cast<TermId>(key));
    return true;
  };
  for (const auto* list : {&changes.removed, &changes.added})
    for (const kg::EncodedTriple& t : *list)
      if (!touch(t)) {
        summary.reason = "the class or affordance ontology changed";
        return false;
      }
  return true;
}

Status IncrementalExamples::State::Apply(const kg::TripleStore& store, bool full) {
  if (full) {
    if (ids.label_value)
      store.Match(std::nullopt, *ids.label_value, std::nullopt, [&](const kg::EncodedTriple& t) {
        dirty_labels.insert(t.s);
        return true;
      });
  }
  for (TermId l : dirty_labels) ReadLabel(store, l);
  // Every context a changed label names (or named) read again: one no label names any more
  // is dropped. Rows count as changed only for a context whose own triples changed.
  std::unordered_set<TermId> reread(dirty_contexts.begin(), dirty_contexts.end());
  reread.insert(blocks.begin(), blocks.end());
  for (TermId c : reread) ReadContext(store, c);
  summary.labels = dirty_labels.size();
  summary.contexts = reread.size();
  if (!bad_labels.empty() || !bad_contexts.empty()) {
    broken = true;  // the maps ran ahead of set: start again next time
    auto walked = ExtractExamples(store, options);
    if (!walked.ok()) return walked.status();
    return InternalError("incremental extraction: a malformed label or context that ExtractExamples accepts");
  }
  for (TermId o : dirty_objects)
    if (objects.count(o)) CAGE_RETURN_IF_ERROR(WalkObjectInto(store, o));
  for (TermId g : dirty_grasps)
    if (grasps.count(g)) CAGE_RETURN_IF_ERROR(WalkGraspInto(store, g));
  std::unordered_map<TermId, std::vector<bool>> changed;
  if (!chunked && (full || blocks.size() > kSpliceLimit)) {
    LayOut(store, &changed);
  } else {  // chunked: a splice edits one chunk, in order a full walk appends them
    std::vector<TermId> touched(blocks.begin(), blocks.end());
    if (chunked) std::sort(touched.begin(), touched.end(), [&](TermId a, TermId b) { return Text(store, a) < Text(store, b); });
    for (TermId c : touched) Splice(store, c, &changed);
  }
  if (!full)
    for (const auto& [c, flags] : changed) {
      const size_t q = BlockPosition(store, c);  // there: its block has rows (changed holds no empty one)
      for (size_t k = 0; k < flags.size(); ++k)
        if (flags[k]) summary.changed_rows.push_back(chunked ? chunks.BlockStart(q) + k : set->contexts[q].rows[k]);
    }
  std::sort(summary.changed_rows.begin(), summary.changed_rows.end());
  CountLive(full);
  if (full) facts_at_full = set->facts.size();
  broken = false;
  return Status::Ok();
}

StatusOr<ExampleUpdate> IncrementalExamples::State::Run(const kg::TripleStore& store, bool first) {
  const auto start = std::chrono::steady_clock::now();
  summary = ExampleUpdate{};
  summary.rows_before = Rows();
  dirty_labels.clear();
  dirty_contexts.clear();
  dirty_objects.clear();
  dirty_grasps.clear();
  blocks.clear();
  const uint64_t now = store.graph_version();
  LookupIds(store);
  bool full = first || broken;
  summary.reason = first ? "first walk" : "the last update failed";
  if (!full) {
    std::optional<kg::GraphChanges> changes = store.ChangesSince(version);
    if (!changes) {
      full = true;
      summary.reason = "the store cannot say what changed (reloaded, or a change too big for its journal)";
    } else {
      summary.changed_triples = changes->size();
      full = !Classify(*changes);
    }
  }
  // Compaction: more than half of what is kept no longer used.
  const size_t objects_kept = chunked ? chunks.object_count() : set->objects.size();
  const size_t grasps_kept = chunked ? chunks.grasp_count() : set->grasps.size();
  if (!full && (objects_kept > 2 * live_objects + 64 || grasps_kept > 2 * live_grasps + 256 ||
                set->facts.size() > 2 * facts_at_full + 4096)) {
    full = true;
    summary.reason = "compaction";
  }
  summary.full = full;
  if (full) Reset();
  pooled = keep_facts ? &set->facts : &scratch;
  FactPool local(keep_facts ? &set->facts : &scratch);
  pool = &local;
  const Status applied = Apply(store, full);
  pool = nullptr;
  // What only this update needed (a full walk's sets hold every label), freed: not `= {}`,
  // which clears and keeps the storage.
  scratch = std::vector<kg::Statement>();
  for (auto* ids : {&dirty_labels, &dirty_contexts, &dirty_objects, &dirty_grasps, &blocks})
    *ids = std::unordered_set<TermId>();
  if (!applied.ok()) {
    broken = true;  // the maps may have run ahead of set: start again next time
    return applied;
  }
  version = now;
  summary.rows_after = Rows();
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

IncrementalExamples::IncrementalExamples(std::unique_ptr<State> state) : state_(std::move(state)) {}
IncrementalExamples::~IncrementalExamples() = default;

StatusOr<std::unique_ptr<IncrementalExamples>> IncrementalExamples::Extract(const kg::TripleStore& store,
                                                                            const FeatureOptions& options,
                                                                            ExampleUpdate* summary, KeptFacts facts,
                                                                            KeptLayout layout) {
  if (facts == KeptFacts::kAll && layout == KeptLayout::kChunked)
    return InvalidArgumentError("IncrementalExamples: a chunked kept set keeps no facts (its snapshots hold none)");
  auto state = std::make_unique<State>();
  state->options = options;
  state->keep_facts = facts == KeptFacts::kAll;
  state->chunked = layout == KeptLayout::kChunked;
  state->set->options = options;
  CAGE_ASSIGN_OR_RETURN(ExampleUpdate done, state->Run(store, /*first=*/true));
  if (summary) *summary = std::move(done);
  return std::unique_ptr<IncrementalExamples>(new IncrementalExamples(std::move(state)));
}

StatusOr<ExampleUpdate> IncrementalExamples::Update(const kg::TripleStore& store) { return state_->Run(store, false); }

const ExampleSet& IncrementalExamples::set() const { return *state_->set; }
std::shared_ptr<const ExampleRows> IncrementalExamples::Share() const {
  return state_->chunked ? state_->chunks.Share(state_->options) : nullptr;
}
std::vector<kg::TermId> IncrementalExamples::labels_of(size_t row) const {
  if (state_->chunked) return {};
  const auto [c, g] = state_->row_pair[row];
  auto [lo, hi] = state_->contexts.at(c).Pair(g);
  std::vector<Candidate> cands;
  for (; lo != hi; ++lo) cands.push_back(lo->second);
  std::sort(cands.begin(), cands.end(), Before);
  std::vector<kg::TermId> out;
  for (const Candidate& x : cands)
    if (std::find(out.begin(), out.end(), x.label) == out.end()) out.push_back(x.label);
  return out;
}
uint64_t IncrementalExamples::graph_version() const { return state_->version; }

}  // namespace cage::embeddings
