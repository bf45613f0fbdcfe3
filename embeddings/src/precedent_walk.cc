// PrecedentWalk (cage/embeddings/precedent_walk.h).
#include "cage/embeddings/precedent_walk.h"

namespace cage::embeddings {

StatusOr<std::shared_ptr<const ExampleRows>> PrecedentWalk::Snapshot(const FeatureOptions& features, ExampleUpdate* update) {
  std::lock_guard<std::mutex> lock(mu_);
  const bool same = examples_ && features == features_;
  if (same && snapshot_ && snapshot_version_ == store_.graph_version()) {
    if (update) *update = ExampleUpdate{.reason = "unchanged"};
    return snapshot_;
  }
  ExampleUpdate done;
  if (!same) {
    CAGE_ASSIGN_OR_RETURN(examples_, IncrementalExamples::Extract(store_, features, &done, KeptFacts::kNone, KeptLayout::kChunked));
    features_ = features;
  } else {
    auto updated = examples_->Update(store_);
    if (!updated.ok()) {
      examples_.reset();  // walked again next time
      return updated.status();
    }
    done = std::move(updated).value();
  }
  // The kept set's chunks, shared (no facts: precedents are quoted by their rows, never by the
  // facts their walk read); the next update copies the chunks it changes, as snapshot_ (and
  // maybe a ranker) still holds these.
  snapshot_ = examples_->Share();
  snapshot_version_ = examples_->graph_version();
  if (update) *update = std::move(done);
  return snapshot_;
}

}  // namespace cage::embeddings
