// LR, a class-agnostic linear peer for the evaluation: logistic regression over task × the
// grasp's invariant geometry (and the object's shape).
//
// What carries grasp knowledge to an object class never seen is where a grasp sits on the
// object, not which class it is (docs/results.md). This peer reads only that, in a form that
// an arbitrary choice of frame cannot change: per task, an intercept and weights on
//   - the grasp's site in the object's own frame (cage:siteGeometry: height along the up axis,
//     opening angle, |along the long axis|, |across it|, along towards the wide end) and its
//     opening distance (SG14000 descriptor entry 4), each also squared (so "mid-height" is
//     linear in the weights);
//   - with `object_shape`, the object's shape scalars (its cage:descriptor: spherical and
//     cylindrical resemblance, elongatedness ×2, log volume, opening).
// Never the class, the grasp's raw relative position (whose horizontal sign only says where
// the robot stood) or the image histograms. Features are standardised on the training rows.
//
// Binary target: suitable (label 1) vs not; p(suitable) = sigmoid(w·x); the returned matrix is
// in embeddings::LabelColumn order with p(neutral) = 0 and p(not suitable) = 1 - p(suitable).
// Fitted by minimising the mean negative log-likelihood + l2/2 |w|² (intercepts included) with
// Ceres's L-BFGS (ceres::GradientProblemSolver) from w = 0: deterministic, convex.
#pragma once

#include <Eigen/Core>
#include <span>

#include "cage/embeddings/features.h"
#include "cage/kg/status.h"

namespace cage::datasets {

struct LinearProbeOptions {
  bool object_shape = true;  // add the object's shape scalars (× task)
  double l2 = 1e-2;          // ridge penalty on every weight
  int max_iterations = 200;  // L-BFGS iterations
};

// The invariant features of a row before the task cross and standardisation (exposed for tests:
// they do not change when a test mirrors an object's horizontal axes).
std::vector<double> InvariantGraspFeatures(const embeddings::ExampleSet& set, size_t row, bool object_shape);

StatusOr<Eigen::MatrixXd> LinearProbeBaseline(const embeddings::ExampleSet& set, std::span<const size_t> train,
                                              std::span<const size_t> test, const LinearProbeOptions& options = {});

}  // namespace cage::datasets
