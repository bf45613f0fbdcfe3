// cage::embeddings::IncrementalExamples — the training walk's example set (ExtractExamples)
// kept current with the store by re-reading only what a change touched.
//
// A fleet's graph grows with every label and every perceived object; walking all of it again
// for each taught label costs time proportional to the graph. This keeps the ExampleSet of the
// last walk and, on Update, asks the store what changed since (TripleStore::ChangesSince) and
// re-reads only the labels, contexts, objects and grasps those triples touch:
//
//   auto examples = IncrementalExamples::Extract(store, model.features());   // one full walk
//   ...                                                  // labels taught, objects perceived
//   auto update = examples->Update(store);               // O(what changed)
//   WideDeepModel::ContinueTraining(model, examples->set(), update->changed_rows, ...);
//
// What a changed triple (s, p, o) makes it re-read (docs/model.md, "Incremental extraction"):
//  - p is cage:label, cage:context or cage:grasp, or s is a label node: that label;
//  - s is a context some label names: that context;
//  - s is a node a walked object's or grasp's facts mention (the object or grasp itself, its
//    parts, its class, their affordances and materials; a grasp also depends on its
//    cage:graspOf object, whose material its part may inherit): that object or grasp;
//  - p is cage:subClassOf, cage:typicalPart, cage:affords or cage:subKindOf, or o is
//    cage:BasicAffordance (the class and affordance ontologies, read through nodes no fact
//    names): everything, by a full walk;
//  - anything else: nothing (a node no label reaches: it is read when a label first does).
// A full walk is also made when the store cannot say what changed (ChangesSince is nullopt:
// reloaded, or more than its journal holds changed), and when more than half of the objects
// and grasps kept are no longer used (compaction).
//
// Guarantee: after any Update, set() equals ExtractExamples(store, options) row for row — the
// same examples in the same order, each with equal context, label, task, state, object and
// grasp features and, when the facts are kept (KeptFacts::kAll), the same facts (as statements)
// — and ContextGroups equal. By default the facts are not kept: every row's `facts` and
// set().facts are empty. Training, the retrainer's check slice and a ranker's precedents read
// rows only, and the facts (a kg::Statement per fact the walk read, descriptor vectors
// included), with node-based maps, made a kept set 938 MB at SG14000-R x100 (274 MB without).
// In the chunked layout (KeptLayout::kChunked) the same holds for Share()'s rows.
// What differs is bookkeeping no caller reads by position: the order of set().objects, set().grasps and
// set().facts (indices into them are consistent), which may also hold entries no row uses.
// Training reads rows only, so a model trained on set() equals one trained on ExtractExamples'.
// When the graph holds a malformed label or context, Update returns ExtractExamples' error; after
// any failed Update the next one walks everything again.
//
// Thread safety: none of its own. Extract and Update read the store: the caller holds
// store.LockForReading() if another thread may Apply or Refresh. A snapshot (Share) may be read
// and released on any thread while the kept set is updated.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "cage/embeddings/example_rows.h"
#include "cage/embeddings/features.h"
#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"

namespace cage::embeddings {

// What one Extract or Update did.
struct ExampleUpdate {
  bool full = false;          // the whole graph was walked (why: `reason`)
  std::string reason{};       // "first walk", "the store was reloaded", "ontology: cage:subClassOf", ...
  size_t changed_triples = 0; // triples the store reported changed
  size_t labels = 0, contexts = 0, objects = 0, grasps = 0;  // re-read
  size_t rows_before = 0, rows_after = 0;
  // Rows (of set() after the update) that are new, whose features changed or one of whose pair's
  // labels was re-read (its value, or another triple of the label node, changed), sorted.
  // After a full walk: empty (every row may have changed; see `full`).
  std::vector<size_t> changed_rows{};
  double seconds = 0;
  std::string ToString() const;  // one line for a log
};

// Whether a kept set holds the facts its walk read (see the guarantee above).
enum class KeptFacts { kNone, kAll };

// How a kept set holds its rows. kFlat: as one ExampleSet, set(), which training reads (the
// retrainer's). kChunked: in chunks that snapshots share (Share, cage/embeddings/example_rows.h;
// a PrecedentWalk's): set() then holds no rows, objects or grasps, labels_of nothing, and the
// facts are never kept. The same rows either way, and changed_rows the same.
enum class KeptLayout { kFlat, kChunked };

class IncrementalExamples {
 public:
  // A full walk (ExtractExamples' result and errors).
  static StatusOr<std::unique_ptr<IncrementalExamples>> Extract(const kg::TripleStore& store,
                                                                const FeatureOptions& options = {},
                                                                ExampleUpdate* summary = nullptr,
                                                                KeptFacts facts = KeptFacts::kNone,
                                                                KeptLayout layout = KeptLayout::kFlat);
  ~IncrementalExamples();
  IncrementalExamples(const IncrementalExamples&) = delete;
  IncrementalExamples& operator=(const IncrementalExamples&) = delete;

  // Brings set() up to date with `store` (the store it was extracted from). On an error set()
  // is left as it was and the next Update walks the whole graph.
  StatusOr<ExampleUpdate> Update(const kg::TripleStore& store);

  // The kept rows (KeptLayout::kFlat; chunked: the options only).
  const ExampleSet& set() const;
  // The rows as they are now, immutable (KeptLayout::kChunked; flat: null): the chunks of the
  // kept set, shared. An Update copies a chunk it changes while a snapshot holds it, so a
  // snapshot never changes, and neither it nor the update after it copies the whole set: an
  // update after one label copies one chunk of rows at most (PrecedentWalk's snapshots).
  std::shared_ptr<const ExampleRows> Share() const;
  // The label nodes of `row`'s (context, grasp) pair, the one that gave the row its label first
  // (@pre row < set().size(); chunked: none).
  std::vector<kg::TermId> labels_of(size_t row) const;
  // The store's graph_version() set() reflects.
  uint64_t graph_version() const;

 private:
  struct State;
  explicit IncrementalExamples(std::unique_ptr<State> state);
  std::unique_ptr<State> state_;
};

}  // namespace cage::embeddings
