// The paper's baselines for context-aware grasp ranking, over an embeddings::ExampleSet.
//
// Each "trains" on rows of the set and returns, for the test rows, an n x 3 probability matrix
// in embeddings::LabelColumn order (not suitable, neutral, suitable), like WideDeepModel::Predict:
//
//  - CA, random: p(suitable) and p(not suitable) independent uniform draws (seeded); the ranking
//    of a context is a random permutation. The paper calls it "context-agnostic".
//  - FT, frequency table: p(label | task, state, grasp part affordance) counted on the training
//    rows with add-alpha smoothing. A combination never seen in training falls back to
//    (task, affordance), then (task), then all training rows. Needs each grasp's part
//    (cage:onPart, e.g. from the geometric rule in grasp_parts.h); without it every grasp of a
//    context scores the same.
//  - VF, visual features: k-nearest neighbours (k = 5, Euclidean) over the grasp's and the
//    object's dense descriptors, standardised with training statistics, plus one-hot task and
//    state (not standardised); p(label) = share of the k neighbours with that label. Distance
//    ties are broken by training-row order, so it is deterministic.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <span>
#include <vector>

#include "cage/embeddings/features.h"
#include "cage/kg/status.h"

namespace cage::datasets {

Eigen::MatrixXd RandomBaseline(size_t rows, uint64_t seed);

struct FrequencyTableOptions {
  double alpha = 1.0;  // add-alpha smoothing per label
};
StatusOr<Eigen::MatrixXd> FrequencyTableBaseline(const embeddings::ExampleSet& set, std::span<const size_t> train,
                                                 std::span<const size_t> test,
                                                 const FrequencyTableOptions& options = {});

struct VisualKnnOptions {
  int k = 5;
  // Standardise the one-hot task and state columns like the visual ones (StandardScaler over
  // the whole feature vector) instead of leaving them 0/1.
  bool standardize_one_hot = false;
};
// The dense features of a row as VF sees them (grasp dense, then object dense), unstandardised.
std::vector<float> VisualFeatures(const embeddings::ExampleSet& set, size_t row);
StatusOr<Eigen::MatrixXd> VisualKnnBaseline(const embeddings::ExampleSet& set, std::span<const size_t> train,
                                            std::span<const size_t> test, const VisualKnnOptions& options = {});

}  // namespace cage::datasets
