#include "cage/datasets/metrics.h"

#include <cmath>

#include <gtest/gtest.h>

namespace cage::datasets {
namespace {

TEST(AveragePrecision, HandComputedRankings) {
  // Relevant at ranks 1 and 3: (1/1 + 2/3) / 2.
  EXPECT_NEAR(*AveragePrecision({0.9, 0.8, 0.7, 0.6}, {true, false, true, false}), (1.0 + 2.0 / 3) / 2, 1e-12);
  // Perfect and worst rankings.
  EXPECT_DOUBLE_EQ(*AveragePrecision({0.9, 0.1, 0.5}, {true, false, false}), 1.0);
  EXPECT_NEAR(*AveragePrecision({0.1, 0.9, 0.5}, {true, false, false}), 1.0 / 3, 1e-12);
  // Input order does not matter, only scores.
  EXPECT_NEAR(*AveragePrecision({0.6, 0.7, 0.8, 0.9}, {false, true, false, true}), (1.0 + 2.0 / 3) / 2, 1e-12);
}

TEST(AveragePrecision, TiesAreOneThreshold) {
  // Three grasps tied at 0.5 (one relevant), then a relevant one at 0.1:
  // threshold 0.5: recall 1/2, precision 1/3; threshold 0.1: recall 1, precision 2/4.
  EXPECT_NEAR(*AveragePrecision({0.5, 0.5, 0.5, 0.1}, {true, false, false, true}), 0.5 / 3 + 0.5 * 0.5, 1e-12);
  // The order of tied grasps does not change the result.
  EXPECT_NEAR(*AveragePrecision({0.5, 0.5, 0.5, 0.1}, {false, false, true, true}), 0.5 / 3 + 0.5 * 0.5, 1e-12);
  // A constant score gives the share of relevant grasps.
  EXPECT_NEAR(*AveragePrecision({0.3, 0.3, 0.3, 0.3, 0.3}, {true, false, true, false, false}), 0.4, 1e-12);
}

TEST(AveragePrecision, NoRelevantGraspHasNoValue) {
  EXPECT_FALSE(AveragePrecision({0.1, 0.2}, {false, false}).has_value());
  EXPECT_FALSE(AveragePrecision({}, {}).has_value());
}

TEST(HitAtOne, CountsTiesAtTheTopFractionally) {
  EXPECT_DOUBLE_EQ(*HitAtOne({0.2, 0.9, 0.5}, {false, true, false}), 1.0);
  EXPECT_DOUBLE_EQ(*HitAtOne({0.2, 0.9, 0.5}, {true, false, true}), 0.0);
  EXPECT_DOUBLE_EQ(*HitAtOne({0.9, 0.9, 0.9, 0.1}, {true, false, false, true}), 1.0 / 3);
  EXPECT_FALSE(HitAtOne({}, {}).has_value());
}

TEST(MeanStd, SampleStandardDeviation) {
  MeanStd m = ComputeMeanStd({2, 4, 4, 4, 5, 5, 7, 9});
  EXPECT_DOUBLE_EQ(m.mean, 5.0);
  EXPECT_NEAR(m.std, std::sqrt(32.0 / 7), 1e-12);
  EXPECT_EQ(ComputeMeanStd({3}).std, 0.0);
}

TEST(StudentT, MatchesClosedFormsAndTables) {
  // dof 1 is the Cauchy distribution: CDF(t) = 1/2 + atan(t) / pi.
  for (double t : {-3.0, -1.0, 0.0, 0.5, 2.0}) EXPECT_NEAR(StudentTCdf(t, 1), 0.5 + std::atan(t) / M_PI, 1e-12) << t;
  // dof 2: CDF(t) = 1/2 + t / (2 sqrt(2 + t^2)).
  for (double t : {-4.0, -0.3, 1.0, 3.0}) EXPECT_NEAR(StudentTCdf(t, 2), 0.5 + t / (2 * std::sqrt(2 + t * t)), 1e-12) << t;
  // Two-sided critical values from the standard tables (3 significant digits).
  struct Row { double t, dof, two_sided; };
  for (Row r : {Row{12.706, 1, 0.05}, Row{2.776, 4, 0.05}, Row{4.604, 4, 0.01}, Row{2.262, 9, 0.05},
                Row{3.250, 9, 0.01}, Row{4.781, 9, 0.001}, Row{2.228, 10, 0.05}, Row{1.960, 1e6, 0.05},
                Row{5.841, 3, 0.01}})
    EXPECT_NEAR(2 * StudentTCdf(-r.t, r.dof), r.two_sided, r.two_sided * 2e-3) << r.t << " dof " << r.dof;
  EXPECT_DOUBLE_EQ(StudentTCdf(0, 7), 0.5);
  EXPECT_NEAR(StudentTCdf(1.5, 7) + StudentTCdf(-1.5, 7), 1.0, 1e-12);
}

TEST(RegularizedIncompleteBeta, KnownValues) {
  EXPECT_NEAR(RegularizedIncompleteBeta(1, 1, 0.3), 0.3, 1e-12);             // uniform
  EXPECT_NEAR(RegularizedIncompleteBeta(2, 3, 0.4), 0.5248, 1e-12);          // 1 - sum binomial
  EXPECT_NEAR(RegularizedIncompleteBeta(0.5, 0.5, 0.5), 0.5, 1e-12);         // arcsine, symmetric
  EXPECT_NEAR(RegularizedIncompleteBeta(0.5, 0.5, 0.25), 2 / M_PI * std::asin(0.5), 1e-12);
  EXPECT_EQ(RegularizedIncompleteBeta(2, 2, 0), 0.0);
  EXPECT_EQ(RegularizedIncompleteBeta(2, 2, 1), 1.0);
}

TEST(PairedTTest, HandComputed) {
  // Differences 1, 2, 3: mean 2, sd 1, t = 2 sqrt(3), dof 2.
  auto r = PairedTTest({2, 4, 6}, {1, 2, 3});
  EXPECT_NEAR(r.t, 2 * std::sqrt(3.0), 1e-12);
  EXPECT_EQ(r.dof, 2);
  const double t = 2 * std::sqrt(3.0);
  EXPECT_NEAR(r.p_value, 2 * (0.5 - t / (2 * std::sqrt(2 + t * t))), 1e-12);
  EXPECT_NEAR(r.p_value, 0.07418, 1e-5);
  // Swapping the arguments flips t, keeps p.
  auto s = PairedTTest({1, 2, 3}, {2, 4, 6});
  EXPECT_NEAR(s.t, -r.t, 1e-12);
  EXPECT_NEAR(s.p_value, r.p_value, 1e-12);
  // Identical samples: no evidence. Constant non-zero difference: p = 0.
  EXPECT_EQ(PairedTTest({1, 2}, {1, 2}).p_value, 1.0);
  EXPECT_EQ(PairedTTest({2, 3, 4}, {1, 2, 3}).p_value, 0.0);
  EXPECT_EQ(PairedTTest({1}, {0}).p_value, 1.0);
}

}  // namespace
}  // namespace cage::datasets
