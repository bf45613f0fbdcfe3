// LR, a class-agnostic linear peer for the evaluation: logistic regression over task × the
// grasp's invariant geometry (and the object's shape).
//
// What carries grasp knowledge to an object class never seen is where a grasp sits on the
// object, not which class it is (docs/results.md). This peer reads only that, in a form that
// an arbitrary choice of frame cannot change: the embeddings::ClassAgnosticHead
// (embeddings/class_agnostic.h) restricted to the grasp's site in the object's own frame, its
// opening distance and, with `object_shape`, the object's shape scalars — no part affordance,
// no state, no shape facts, no calibration. Never the class, the grasp's raw relative position
// or the image histograms.
//
// Binary target: suitable (label 1) vs not; the returned matrix is in embeddings::LabelColumn
// order with p(neutral) = 0 and p(not suitable) = 1 - p(suitable). Deterministic, convex.
#pragma once

#include <Eigen/Core>
#include <span>

#include "cage/embeddings/class_agnostic.h"
#include "cage/embeddings/features.h"
#include "cage/kg/status.h"

namespace cage::datasets {

struct LinearProbeOptions {
  bool object_shape = true;  // add the object's shape scalars (× task)
  double l2 = 1e-2;          // ridge penalty on every weight
  int max_iterations = 200;  // L-BFGS iterations
};

// The head options LR stands for.
embeddings::ClassAgnosticOptions LinearProbeHeadOptions(const LinearProbeOptions& options = {});

StatusOr<Eigen::MatrixXd> LinearProbeBaseline(const embeddings::ExampleSet& set, std::span<const size_t> train,
                                              std::span<const size_t> test, const LinearProbeOptions& options = {});

}  // namespace cage::datasets
