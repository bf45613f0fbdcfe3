// PrecedentWalk (cage/embeddings/precedent_walk.h).
#include "cage/embeddings/precedent_walk.h"

namespace cage::embeddings {

namespace {
bool SameFeatures(const FeatureOptions& a, const FeatureOptions& b) {
  return a.grasp_descriptor == b.grasp_descriptor && a.object_descriptor == b.object_descriptor &&
         a.object_esf == b.object_esf && a.grasp_descriptor_dims == b.grasp_descriptor_dims &&
         a.grasp_semantics == b.grasp_semantics;
}
}  // namespace

StatusOr<std::shared_ptr<const ExampleSet>> PrecedentWalk::Snapshot(const FeatureOptions& features, ExampleUpdate* update) {
  std::lock_guard<std::mutex> lock(mu_);
  const bool same = examples_ && SameFeatures(features, features_);
  if (same && snapshot_ && snapshot_version_ == store_.graph_version()) {
    if (update) *update = ExampleUpdate{.reason = "unchanged"};
    return snapshot_;
  }
  ExampleUpdate done;
  if (!same) {
    CAGE_ASSIGN_OR_RETURN(examples_, IncrementalExamples::Extract(store_, features, &done));
    features_ = features;
  } else {
    auto updated = examples_->Update(store_);
    if (!updated.ok()) {
      examples_.reset();  // walked again next time
      return updated.status();
    }
    done = std::move(updated).value();
  }
  snapshot_ = std::make_shared<const ExampleSet>(examples_->set());
  snapshot_version_ = examples_->graph_version();
  if (update) *update = std::move(done);
  return snapshot_;
}

}  // namespace cage::embeddings
