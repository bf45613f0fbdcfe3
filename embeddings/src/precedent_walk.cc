// PrecedentWalk (cage/embeddings/precedent_walk.h).
#include "cage/embeddings/precedent_walk.h"

namespace cage::embeddings {

namespace {
// The set without its facts: precedents are quoted by their rows' context, grasp, label and
// features, never by the facts their walk read (those of the ranked request are), and the fact
// pool — every descriptor vector among them — is most of what a copy would cost.
ExampleSet Lean(const ExampleSet& set) {
  ExampleSet out;
  out.options = set.options;
  out.objects = set.objects;
  out.grasps = set.grasps;
  out.contexts = set.contexts;
  out.examples.reserve(set.examples.size());
  for (const Example& e : set.examples) {
    Example copy;
    copy.context = e.context;
    copy.label = e.label;
    copy.task = e.task;
    copy.state = e.state;
    copy.object = e.object;
    copy.grasp = e.grasp;
    out.examples.push_back(std::move(copy));
  }
  return out;
}

}  // namespace

StatusOr<std::shared_ptr<const ExampleSet>> PrecedentWalk::Snapshot(const FeatureOptions& features, ExampleUpdate* update) {
  std::lock_guard<std::mutex> lock(mu_);
  const bool same = examples_ && features == features_;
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
  snapshot_ = std::make_shared<const ExampleSet>(Lean(examples_->set()));
  snapshot_version_ = examples_->graph_version();
  if (update) *update = std::move(done);
  return snapshot_;
}

}  // namespace cage::embeddings
