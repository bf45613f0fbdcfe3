#include "cage/datasets/linear_probe.h"

#include <string>

#include "cage/embeddings/model.h"

namespace cage::datasets {

embeddings::ClassAgnosticOptions LinearProbeHeadOptions(const LinearProbeOptions& options) {
  embeddings::ClassAgnosticOptions o;
  o.object_shape = options.object_shape;
  o.shape_facts = o.part_affordance = o.state = o.state_x_affordance = o.calibrate = false;
  o.l2 = options.l2;
  o.max_iterations = options.max_iterations;
  return o;
}

StatusOr<Eigen::MatrixXd> LinearProbeBaseline(const embeddings::ExampleSet& set, std::span<const size_t> train,
                                              std::span<const size_t> test, const LinearProbeOptions& options) {
  for (size_t r : test)
    if (r >= set.size()) return InvalidArgumentError("linear probe: test row " + std::to_string(r) + " out of range");
  if (train.empty()) return InvalidArgumentError("linear probe: no training rows");
  const embeddings::ClassAgnosticOptions head_options = LinearProbeHeadOptions(options);
  auto head = embeddings::ClassAgnosticHead::Fit(set, train, head_options);
  if (!head.ok()) return Status(head.status().code(), "linear probe: " + head.status().message());
  Eigen::MatrixXd p(static_cast<Eigen::Index>(test.size()), 3);
  for (size_t i = 0; i < test.size(); ++i) {
    const double ps = head->Suitable(set, test[i]);
    const auto ri = static_cast<Eigen::Index>(i);
    p(ri, embeddings::kColSuitable) = ps;
    p(ri, embeddings::kColNeutral) = 0.0;
    p(ri, embeddings::kColNotSuitable) = 1.0 - ps;
  }
  return p;
}

}  // namespace cage::datasets
