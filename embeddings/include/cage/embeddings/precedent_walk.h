// cage::embeddings::PrecedentWalk — the labelled examples of a store that rankers quote as
// precedents in explanations, kept current with the store instead of walked again by every
// ranker. `cage serve` builds a ranker per model swap and per change other processes commit;
// each used to walk the whole graph (ExtractExamples) before it served. With one PrecedentWalk
// shared by them, a new ranker takes a snapshot: the kept set (IncrementalExamples, chunked,
// without facts: precedents are quoted by their rows, never by the facts their walk read)
// brought up to date with what changed since the last one, and shared as it is
// (IncrementalExamples::Share, ExampleRows: the next update copies only the chunks it changes,
// since the walk keeps its last snapshot; so the server keeps one copy of the rows, and a teach
// costs a chunk of rows, not all of them: 274 MB and 150-260 ms at SG14000-R x100 before).
//
//   auto walk = std::make_shared<PrecedentWalk>(store);
//   auto ranker = Ranker::FromModel(store, model, version, walk);   // Warm() takes a snapshot
//
// Thread safety: Snapshot may be called from any thread (it serialises on its own mutex); the
// caller holds store.LockForReading() if another thread may Apply or Refresh, as for any read.
// A snapshot is immutable and shared: rankers keep theirs while the walk moves on.
#pragma once

#include <memory>
#include <mutex>

#include "cage/embeddings/features.h"
#include "cage/embeddings/incremental_examples.h"
#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"

namespace cage::embeddings {

class PrecedentWalk {
 public:
  // `store` must outlive the walk.
  explicit PrecedentWalk(const kg::TripleStore& store) : store_(store) {}

  // The store's labelled examples for `features` as of now: the previous snapshot when the
  // graph has not changed since (and the features are the same), otherwise a new one. Errors:
  // ExtractExamples'. `update`, when given, says how the kept set was brought up to date.
  StatusOr<std::shared_ptr<const ExampleRows>> Snapshot(const FeatureOptions& features, ExampleUpdate* update = nullptr);

 private:
  const kg::TripleStore& store_;
  std::mutex mu_;
  FeatureOptions features_;
  std::unique_ptr<IncrementalExamples> examples_;
  std::shared_ptr<const ExampleRows> snapshot_;
  uint64_t snapshot_version_ = 0;
};

}  // namespace cage::embeddings
