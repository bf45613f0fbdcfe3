// Ranking metrics and significance tests for grasp evaluation.
//
// AveragePrecision scores one context's ranking: grasps sorted by score, relevant ones (e.g.
// label == suitable) should come first. Ties are handled as one threshold, exactly like
// scikit-learn's average_precision_score (which the SG14000 release's evaluation uses): all
// grasps sharing a score enter the ranking together, so AP = sum over distinct scores s (high to
// low) of (recall(s) - recall(previous)) * precision(s), where precision(s) and recall(s) count
// every grasp with score >= s. A constant score gives AP = fraction of relevant grasps. A
// context with no relevant grasp has no AP (std::nullopt); callers decide what to do with it
// (see ContextRule in evaluation.h).
//
// HitAtOne: 1 if the top-scored grasp is relevant; with ties at the top, the fraction of the
// tied top grasps that are relevant (the expected hit under random tie-breaking).
//
// StudentTCdf is exact (regularised incomplete beta function, Lentz continued fraction) and
// PairedTTest is two-sided.
//
//   double ap = *AveragePrecision({0.9, 0.1, 0.5}, {true, false, false});   // 1.0
//   auto t = PairedTTest(method_maps, baseline_maps);                         // t.p_value
#pragma once

#include <optional>
#include <vector>

namespace cage::datasets {

// @pre scores.size() == relevant.size(). std::nullopt when no grasp is relevant or input empty.
std::optional<double> AveragePrecision(const std::vector<double>& scores, const std::vector<bool>& relevant);

// @pre scores.size() == relevant.size(). std::nullopt for empty input.
std::optional<double> HitAtOne(const std::vector<double>& scores, const std::vector<bool>& relevant);

// Mean and sample standard deviation (n - 1; 0 for fewer than two values).
struct MeanStd {
  double mean = 0, std = 0;
  size_t n = 0;
};
MeanStd ComputeMeanStd(const std::vector<double>& values);

// Regularised incomplete beta I_x(a, b), a, b > 0, x in [0, 1].
double RegularizedIncompleteBeta(double a, double b, double x);
// P(T <= t) for Student's t with `dof` > 0 degrees of freedom.
double StudentTCdf(double t, double dof);

struct TTestResult {
  double t = 0;         // mean difference / (sd / sqrt(n)); +-inf when sd == 0 and mean != 0
  double dof = 0;       // n - 1
  double p_value = 1;   // two-sided; 1 when n < 2 or all differences are 0
  double mean_difference = 0;
  size_t n = 0;
};
// Paired two-sided t-test of a - b. @pre a.size() == b.size().
TTestResult PairedTTest(const std::vector<double>& a, const std::vector<double>& b);

}  // namespace cage::datasets
