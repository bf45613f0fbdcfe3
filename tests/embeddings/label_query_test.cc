// Label queries (cage/embeddings/label_query.h): the order each criterion asks in, the spread of
// the diverse pick, the expected-change pick, the typed errors, and `cage ask`'s path over the toy graph.
#include "cage/embeddings/label_query.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/ranker.h"
#include "toy_graph.h"

namespace cage::embeddings {
namespace {

// A set of one context whose grasps sit at the given 1-D sites.
ExampleSet Sites(const std::vector<float>& sites) {
  ExampleSet set;
  set.objects.push_back({});
  for (size_t i = 0; i < sites.size(); ++i) {
    GraspFeatures g;
    g.grasp = "g" + std::to_string(i);
    g.site = {sites[i], 0.0f};
    set.grasps.push_back(g);
    Example e;
    e.object = 0;
    e.grasp = static_cast<int>(i);
    set.examples.push_back(e);
  }
  return set;
}

// Rows of (p not suitable, p neutral, p suitable).
Eigen::MatrixXd P(const std::vector<std::array<double, 3>>& rows) {
  Eigen::MatrixXd p(static_cast<Eigen::Index>(rows.size()), 3);
  for (size_t i = 0; i < rows.size(); ++i) p.row(static_cast<Eigen::Index>(i)) << rows[i][0], rows[i][1], rows[i][2];
  return p;
}

std::vector<size_t> Order(const std::vector<LabelPick>& picks) {
  std::vector<size_t> out;
  for (const LabelPick& p : picks) out.push_back(p.candidate);
  return out;
}

TEST(LabelQuery, EachCriterionAsksInItsOrder) {
  const ExampleSet set = Sites({0, 1, 2, 3});
  const std::vector<size_t> rows = {0, 1, 2, 3};
  // 0: certain; 1: split between neutral and not suitable (3-way entropy high, p(suitable) 0);
  // 2: p(suitable) 0.5; 3: uniform.
  const Eigen::MatrixXd p = P({{0.98, 0.01, 0.01}, {0.5, 0.5, 0.0}, {0.25, 0.25, 0.5}, {1 / 3.0, 1 / 3.0, 1 / 3.0}});
  const auto entropy = PickLabels(set, rows, p, {}, {}, {.count = 4, .criterion = LabelCriterion::kEntropy});
  EXPECT_EQ(Order(entropy), (std::vector<size_t>{3, 2, 1, 0}));
  EXPECT_NEAR(entropy[0].score, std::log(3.0), 1e-12);
  const auto suitable = PickLabels(set, rows, p, {}, {}, {.count = 4, .criterion = LabelCriterion::kSuitable});
  EXPECT_EQ(Order(suitable), (std::vector<size_t>{2, 3, 0, 1})) << "p(suitable) 0.5 first, 0 last";
  EXPECT_NEAR(suitable[0].score, std::log(2.0), 1e-12);
  EXPECT_EQ(suitable[3].score, 0.0);
  // count bounds the list.
  EXPECT_EQ(PickLabels(set, rows, p, {}, {}, {.count = 2}).size(), 2u);
}

TEST(LabelQuery, DiverseSkipsNearDuplicatesAndGraspsLabelledAlready) {
  // Grasps 0 and 1 side by side and as uncertain; 2 far away and less uncertain; 3 near 4.
  const ExampleSet set = Sites({0.0f, 0.01f, 5.0f, 10.0f, 10.01f});
  const std::vector<size_t> rows = {0, 1, 2, 3};
  const Eigen::MatrixXd p = P({{0.25, 0.25, 0.5}, {0.25, 0.25, 0.5}, {0.5, 0.2, 0.3}, {0.3, 0.2, 0.5}});
  EXPECT_EQ(Order(PickLabels(set, rows, p, {}, {}, {.count = 2, .criterion = LabelCriterion::kSuitable})),
            (std::vector<size_t>{0, 1})) << "uncertainty alone asks for the twin";
  const auto diverse = PickLabels(set, rows, p, {}, {}, {.count = 3, .criterion = LabelCriterion::kDiverse});
  EXPECT_EQ(Order(diverse), (std::vector<size_t>{0, 3, 2})) << "the twin of the first pick comes last";
  EXPECT_LT(diverse[0].nearest, 0) << "nothing known before the first pick";
  EXPECT_GT(diverse[1].nearest, 0);
  // Row 4 (beside candidate 3) labelled in this context, or in another context of the object:
  // candidate 3 drops behind the far ones either way.
  const std::vector<size_t> four = {4};
  EXPECT_EQ(Order(PickLabels(set, rows, p, four, {}, {.count = 2})), (std::vector<size_t>{0, 2}));
  EXPECT_EQ(Order(PickLabels(set, rows, p, {}, four, {.count = 2})), (std::vector<size_t>{0, 2}));
}

TEST(LabelQuery, ExpectedChangeAsksWhereALabelMovesMostAndThenElsewhere) {
  // A cluster of three uncertain grasps (0, 1, 2), one uncertain grasp far away (3), one nearly
  // certain (4) farther still.
  const ExampleSet set = Sites({0.0f, 0.1f, 0.2f, 10.0f, 20.0f, 0.05f});
  const std::vector<size_t> rows = {0, 1, 2, 3, 4};
  const Eigen::MatrixXd p = P({{0.25, 0.25, 0.5}, {0.25, 0.25, 0.5}, {0.25, 0.25, 0.5}, {0.25, 0.25, 0.5}, {0.9, 0.05, 0.05}});
  EXPECT_EQ(Order(PickLabels(set, rows, p, {}, {}, {.count = 2, .criterion = LabelCriterion::kSuitable})),
            (std::vector<size_t>{0, 1})) << "uncertainty alone asks for two of the cluster";
  const auto change = PickLabels(set, rows, p, {}, {}, {.count = 2, .criterion = LabelCriterion::kChange});
  ASSERT_EQ(change.size(), 2u);
  EXPECT_LE(change[0].candidate, 2u) << "one of the cluster (its label moves all three)";
  EXPECT_EQ(change[1].candidate, 3u) << "then the far uncertain one, not another of the cluster";
  EXPECT_GT(change[0].score, change[1].score);
  EXPECT_LT(change[0].nearest, 0);
  EXPECT_GT(change[1].nearest, 1.0) << "the second pick is away from the first (sd)";
  // Row 5 (inside the cluster) labelled in the context already: the far grasp first.
  const std::vector<size_t> five = {5};
  EXPECT_EQ(PickLabels(set, rows, p, five, {}, {.count = 1, .criterion = LabelCriterion::kChange})[0].candidate, 3u);
  // Without sites only a grasp's own label counts: the order of p(suitable)'s uncertainty.
  ExampleSet bare = set;
  for (GraspFeatures& g : bare.grasps) g.site.clear();
  const Eigen::MatrixXd q = P({{0.9, 0.05, 0.05}, {0.25, 0.25, 0.5}, {0.6, 0.1, 0.3}, {0.8, 0.1, 0.1}, {0.9, 0.05, 0.05}});
  const auto alone = PickLabels(bare, rows, q, {}, {}, {.count = 3, .criterion = LabelCriterion::kChange});
  EXPECT_EQ(Order(alone), (std::vector<size_t>{1, 2, 3}));
  EXPECT_NEAR(alone[0].score, 2 * 0.5 * 0.5, 1e-12);
}

TEST(LabelQuery, FactsAsksForSiteFactsNotTaughtYet) {
  // Grasps 0-2 on the handle's top, equally uncertain; 3 on the body's bottom, a little less.
  ExampleSet set = Sites({0, 1, 2, 3, 4});
  for (size_t i = 0; i < set.grasps.size(); ++i) {
    GraspFeatures& g = set.grasps[i];
    g.kind = i == 3 ? "body" : "handle";
    g.region = i == 3 ? "bottom" : "top";
    g.approach = "side";
  }
  const std::vector<size_t> rows = {0, 1, 2, 3};
  const Eigen::MatrixXd p = P({{0.25, 0.25, 0.5}, {0.25, 0.25, 0.5}, {0.25, 0.25, 0.5}, {0.4, 0.2, 0.4}});
  const auto facts = PickLabels(set, rows, p, {}, {}, {.count = 2, .criterion = LabelCriterion::kFacts});
  EXPECT_EQ(Order(facts), (std::vector<size_t>{0, 3})) << "the second pick on the facts the first did not teach";
  EXPECT_NEAR(facts[0].score, std::log(2.0), 1e-12);
  EXPECT_NEAR(facts[1].score, SuitableEntropy(0.4) * (1 + 1 + 0.5) / 3, 1e-12) << "approach 'side' taught once";
  // Row 4 (handle, top, side) labelled in the context: the body grasp first.
  const std::vector<size_t> four = {4};
  EXPECT_EQ(PickLabels(set, rows, p, four, {}, {.count = 1, .criterion = LabelCriterion::kFacts})[0].candidate, 3u);
}

TEST(LabelQuery, SpreadAsksTheTypicalGraspThenTheFarthestWhateverTheModelSays) {
  // Three grasps on one site (1, 2, 3: the typical one), one at 0 (0), one at 11 (4), one far
  // away at 30 (5); row 6 beside it.
  const ExampleSet set = Sites({0.0f, 5.0f, 5.0f, 5.0f, 11.0f, 30.0f, 29.9f});
  const std::vector<size_t> rows = {0, 1, 2, 3, 4, 5};
  const Eigen::MatrixXd p = P({{0.9, 0.05, 0.05}, {0.25, 0.25, 0.5}, {0.9, 0.05, 0.05}, {0.25, 0.25, 0.5},
                               {0.1, 0.1, 0.8}, {0.9, 0.05, 0.05}});
  const auto spread = PickLabels(set, rows, p, {}, {}, {.count = 3, .criterion = LabelCriterion::kSpread});
  EXPECT_EQ(Order(spread), (std::vector<size_t>{1, 5, 4})) << "the typical site, the farthest from it, then the farthest from both";
  EXPECT_EQ(spread[0].score, 0.0) << "nothing known before the first pick";
  EXPECT_LT(spread[0].nearest, 0);
  EXPECT_GT(spread[1].score, spread[2].score) << "each pick's distance to the nearest known grasp (sd)";
  EXPECT_EQ(spread[1].score, spread[1].nearest);
  // The model's probabilities play no part.
  const Eigen::MatrixXd q = P({{0.1, 0.1, 0.8}, {0.9, 0.05, 0.05}, {0.1, 0.1, 0.8}, {0.9, 0.05, 0.05},
                               {0.9, 0.05, 0.05}, {0.25, 0.25, 0.5}});
  EXPECT_EQ(Order(PickLabels(set, rows, q, {}, {}, {.count = 3, .criterion = LabelCriterion::kSpread})),
            Order(spread));
  // Row 6 (beside 5) labelled in another context of the same task: the farthest from it first.
  const std::vector<size_t> six = {6};
  EXPECT_EQ(Order(PickLabels(set, rows, p, {}, six, {.count = 2, .criterion = LabelCriterion::kSpread})),
            (std::vector<size_t>{0, 4}));
  EXPECT_EQ(Order(PickLabels(set, rows, p, six, {}, {.count = 1, .criterion = LabelCriterion::kSpread})),
            (std::vector<size_t>{0})) << "the same when it is labelled in this context";
}

TEST(LabelQuery, CoverAsksTheTypicalGraspThenWhatCoversMostOfTheRestNotTheOutlier) {
  // The sites of the spread test: three grasps on one site (1, 2, 3), 0 and 4 near it, 5 far.
  const ExampleSet set = Sites({0.0f, 5.0f, 5.0f, 5.0f, 11.0f, 30.0f, 29.9f});
  const std::vector<size_t> rows = {0, 1, 2, 3, 4, 5};
  const Eigen::MatrixXd p = P({{0.9, 0.05, 0.05}, {0.25, 0.25, 0.5}, {0.9, 0.05, 0.05}, {0.25, 0.25, 0.5},
                               {0.1, 0.1, 0.8}, {0.9, 0.05, 0.05}});
  const auto cover = PickLabels(set, rows, p, {}, {}, {.count = 3, .criterion = LabelCriterion::kCover});
  // 4 covers the far grasp 5 a little better than 1 does; 0 covers nothing 1 has not. With
  // nothing left to cover, the farthest grasp, as spread.
  EXPECT_EQ(Order(cover), (std::vector<size_t>{1, 4, 5}));
  EXPECT_EQ(Order(PickLabels(set, rows, p, {}, {}, {.count = 1, .criterion = LabelCriterion::kSpread})),
            (std::vector<size_t>{1})) << "the first pick is spread's: the most typical grasp";
  EXPECT_GT(cover[0].score, cover[1].score) << "each pick's value: the coverage it adds to the other grasps";
  EXPECT_GT(cover[1].score, 0.0);
  EXPECT_EQ(cover[2].score, 0.0);
  // The model's probabilities play no part; a grasp labelled for the task elsewhere covers too.
  const Eigen::MatrixXd q = P({{0.1, 0.1, 0.8}, {0.9, 0.05, 0.05}, {0.1, 0.1, 0.8}, {0.9, 0.05, 0.05},
                               {0.9, 0.05, 0.05}, {0.25, 0.25, 0.5}});
  EXPECT_EQ(Order(PickLabels(set, rows, q, {}, {}, {.count = 3, .criterion = LabelCriterion::kCover})), Order(cover));
  const std::vector<size_t> two = {2};
  const auto after = PickLabels(set, rows, p, {}, two, {.count = 1, .criterion = LabelCriterion::kCover});
  EXPECT_NE(after[0].candidate, 1u) << "its twin is known already";
  EXPECT_NE(after[0].candidate, 3u);
  EXPECT_TRUE(CountsSameTaskOnly(LabelCriterion::kCover));
  EXPECT_EQ(*ParseLabelCriterion("cover"), LabelCriterion::kCover);
  EXPECT_STREQ(LabelCriterionName(LabelCriterion::kCover), "cover");
}

TEST(LabelQuery, LikelyAsksTheMostLikelySuitableSpreadOverTheSites) {
  // 0 and 1 side by side, both likely suitable; 2 far away, less likely; 3 unlikely.
  const ExampleSet set = Sites({0.0f, 0.01f, 5.0f, 10.0f});
  const std::vector<size_t> rows = {0, 1, 2, 3};
  const Eigen::MatrixXd p = P({{0.05, 0.05, 0.9}, {0.05, 0.06, 0.89}, {0.5, 0.2, 0.3}, {0.9, 0.05, 0.05}});
  const auto likely = PickLabels(set, rows, p, {}, {}, {.count = 3, .criterion = LabelCriterion::kLikely});
  EXPECT_EQ(Order(likely), (std::vector<size_t>{0, 2, 3})) << "the twin of the first pick comes last";
  EXPECT_NEAR(likely[0].score, 0.9, 1e-12);
  EXPECT_EQ(Order(PickLabels(set, rows, p, {}, {}, {.count = 1, .criterion = LabelCriterion::kSuitable})),
            (std::vector<size_t>{2})) << "uncertainty asks for p(suitable) 0.3 instead";
}

TEST(LabelQuery, BatchSpreadsTheClassPicksAcrossContextsAndIsSeeded) {
  // Two contexts (groups) of the same grasps: rows 0-2 and 3-5 at sites 0, 5, 10. One label each.
  const ExampleSet set = Sites({0, 5, 10, 0, 5, 10});
  const std::vector<AskGroup> groups = {{{0, 1, 2}, {}, 1}, {{3, 4, 5}, {}, 1}};
  int same_site = 0, first_site_zero = 0;
  std::vector<std::vector<size_t>> seen;
  const int draws = 400;
  for (int seed = 0; seed < draws; ++seed) {
    const auto picks = PickLabelsJointly(set, groups, {}, {.criterion = LabelCriterion::kBatch, .seed = uint64_t(seed)});
    ASSERT_EQ(picks.size(), 2u);
    ASSERT_EQ(picks[0].size(), 1u);
    ASSERT_EQ(picks[1].size(), 1u);
    same_site += picks[0][0].candidate == picks[1][0].candidate;
    // The same seed, the same picks.
    const auto again = PickLabelsJointly(set, groups, {}, {.criterion = LabelCriterion::kBatch, .seed = uint64_t(seed)});
    EXPECT_EQ(again[0][0].candidate, picks[0][0].candidate);
    EXPECT_EQ(again[1][0].candidate, picks[1][0].candidate);
    const std::vector<size_t> pair = {picks[0][0].candidate, picks[1][0].candidate};
    if (std::find(seen.begin(), seen.end(), pair) == seen.end()) seen.push_back(pair);
    // The first draw (nothing known) is uniform; the second by D^2 from it.
    first_site_zero += (picks[0][0].candidate == 0 && picks[0][0].nearest < 0) ||
                       (picks[1][0].candidate == 0 && picks[1][0].nearest < 0);
  }
  // One rule in each context alone (spread, cover) asks both for the same, most typical site; by
  // D^2 (sites 1.22 sd apart, another context's label at r = 1 more) the second context's label
  // sits at the first one's site with probability 1 / (1 + 2.5 + 7) or 1 / (1 + 2.5 + 2.5), about
  // 0.12 on average: well below the 1/3 of independent draws.
  EXPECT_LT(same_site, draws / 5) << same_site;
  EXPECT_GT(seen.size(), 3u) << "seeded draws, not one fixed answer";
  EXPECT_GT(first_site_zero, draws / 6) << "the first pick uniform over the three sites";
  EXPECT_LT(first_site_zero, draws / 2);
  // A context asking for none still counts what it has: group 0's label at site 0 keeps group 1
  // away from it.
  const std::vector<AskGroup> known = {{{1, 2}, {0}, 0}, {{3, 5}, {}, 1}};
  int at_zero = 0;
  for (int seed = 0; seed < 200; ++seed) {
    const auto picks = PickLabelsJointly(set, known, {}, {.criterion = LabelCriterion::kBatch, .seed = uint64_t(seed)});
    EXPECT_TRUE(picks[0].empty());
    ASSERT_EQ(picks[1].size(), 1u);
    at_zero += picks[1][0].candidate == 0;
  }
  EXPECT_LT(at_zero, 50) << "site 0 is known in the other context: D^2 1 against 6, p 1/7 (uniform: 1/2)";
  // One context (cage ask): PickLabels gives as many distinct picks as asked, none labelled.
  const std::vector<size_t> rows = {0, 1, 2};
  const Eigen::MatrixXd p = P({{0.3, 0.3, 0.4}, {0.3, 0.3, 0.4}, {0.3, 0.3, 0.4}});
  const auto one = PickLabels(set, rows, p, {}, {}, {.count = 3, .criterion = LabelCriterion::kBatch, .seed = 7});
  EXPECT_EQ(one.size(), 3u);
  std::vector<size_t> order = Order(one);
  std::sort(order.begin(), order.end());
  EXPECT_EQ(order, (std::vector<size_t>{0, 1, 2}));
}

TEST(LabelQuery, ImportanceDrawsByDensityAndWeightsByTheInverseProbability) {
  // Twins at 0 and 0.01 (dense), one grasp far away at 10: the far one is drawn less often than
  // uniformly and weighted more, so that the weighted draw is a uniform one in expectation.
  const ExampleSet set = Sites({0.0f, 0.01f, 10.0f});
  const std::vector<size_t> rows = {0, 1, 2};
  const Eigen::MatrixXd p = P({{0.3, 0.3, 0.4}, {0.3, 0.3, 0.4}, {0.3, 0.3, 0.4}});
  const int draws = 6000;
  double far = 0, far_weighted = 0, weight_sum = 0, q_far = 0;
  for (int seed = 0; seed < draws; ++seed) {
    const auto picks = PickLabels(set, rows, p, {}, {}, {.count = 1, .criterion = LabelCriterion::kImportance, .seed = uint64_t(seed)});
    ASSERT_EQ(picks.size(), 1u);
    const LabelPick& pick = picks[0];
    // weight = (1/m) / q, q the pick's probability (its score).
    EXPECT_NEAR(pick.weight * pick.score, 1.0 / 3.0, 1e-12);
    weight_sum += pick.weight;
    if (pick.candidate == 2) far += 1, far_weighted += pick.weight, q_far = pick.score;
    else EXPECT_GT(pick.score, 1.0 / 3.0);
  }
  // Its probability by hand: sites standardised (sd of 0, 0.01, 10), densities sum of e(d).
  const double mean = 10.01 / 3, sd = std::sqrt((mean * mean + std::pow(0.01 - mean, 2) + std::pow(10 - mean, 2)) / 3);
  auto e = [&](double a, double b) { return std::exp(-std::pow((a - b) / sd, 2) / 2); };
  const double d0 = e(0, 0.01) + e(0, 10), d1 = e(0.01, 0) + e(0.01, 10), d2 = e(10, 0) + e(10, 0.01);
  EXPECT_NEAR(q_far, 0.5 / 3 + 0.5 * d2 / (d0 + d1 + d2), 1e-6);
  EXPECT_LT(q_far, 1.0 / 3.0);
  EXPECT_NEAR(far / draws, q_far, 0.02) << "drawn with its probability";
  EXPECT_NEAR(far_weighted / draws, 1.0 / 3.0, 0.03) << "weighted, a uniform draw's share";
  EXPECT_NEAR(weight_sum / draws, 1.0, 0.03) << "the weights' expectation is 1";
  // Deterministic under its seed; several picks are distinct; without a site (no density) uniform, weight 1.
  const auto a = PickLabels(set, rows, p, {}, {}, {.count = 3, .criterion = LabelCriterion::kImportance, .seed = 11});
  const auto b = PickLabels(set, rows, p, {}, {}, {.count = 3, .criterion = LabelCriterion::kImportance, .seed = 11});
  ASSERT_EQ(a.size(), 3u);
  EXPECT_EQ(Order(a), Order(b));
  std::vector<size_t> order = Order(a);
  std::sort(order.begin(), order.end());
  EXPECT_EQ(order, (std::vector<size_t>{0, 1, 2}));
  EXPECT_DOUBLE_EQ(a[2].weight, 1.0) << "the last of three: its only draw";
  ExampleSet bare = Sites({0, 0, 0});
  for (GraspFeatures& g : bare.grasps) g.site.clear();
  const auto plain = PickLabels(bare, rows, p, {}, {}, {.count = 1, .criterion = LabelCriterion::kImportance, .seed = 3});
  ASSERT_EQ(plain.size(), 1u);
  EXPECT_DOUBLE_EQ(plain[0].weight, 1.0);
}

TEST(LabelQuery, DistinctAsksTheGraspsNoLabelOfTheTaskHasThenNoneOfTheObjectAcrossContexts) {
  // One object, grasps g0, g1 side by side (typical) and g2 apart; four contexts of its three
  // grasps each: rows 0-2 pour, 3-5 cut, 6-8 pour (another state), 9-11 cut (another state).
  ExampleSet set;
  set.objects.push_back({});
  for (float x : {0.0f, 0.1f, 5.0f}) {
    GraspFeatures g;
    g.grasp = "g" + std::to_string(set.grasps.size());
    g.site = {x, 0.0f};
    set.grasps.push_back(g);
  }
  for (const char* task : {"pour", "cut", "pour", "cut"})
    for (int g = 0; g < 3; ++g) {
      Example e;
      e.object = 0, e.grasp = g, e.task = task;
      set.examples.push_back(e);
    }
  const LabelQueryOptions distinct{.criterion = LabelCriterion::kDistinct};
  auto rows_of = [](const std::vector<std::vector<LabelPick>>& picks, const std::vector<AskGroup>& groups) {
    std::vector<std::vector<size_t>> out(picks.size());
    for (size_t g = 0; g < picks.size(); ++g)
      for (const LabelPick& p : picks[g]) out[g].push_back(groups[g].candidates[p.candidate]);
    return out;
  };
  // One label each in pour and cut: the most typical g1 (0.1 is nearer 5 than 0 is) for pour, then
  // cut's label on another grasp, g0 (spread or cover would ask both for g1: on SG14000-R they
  // teach 10% of an object's grasps at k = 1).
  const std::vector<AskGroup> two = {{{0, 1, 2}, {}, 1}, {{3, 4, 5}, {}, 1}};
  EXPECT_EQ(rows_of(PickLabelsJointly(set, two, {}, distinct), two), (std::vector<std::vector<size_t>>{{1}, {3}}));
  // Two each, in rounds: pour g1, cut g0; then pour g2 (no label anywhere), cut g1 (untaught under
  // cut, the denser of the two taught once).
  const std::vector<AskGroup> twice = {{{0, 1, 2}, {}, 2}, {{3, 4, 5}, {}, 2}};
  EXPECT_EQ(rows_of(PickLabelsJointly(set, twice, {}, distinct), twice),
            (std::vector<std::vector<size_t>>{{1, 2}, {3, 4}}));
  // The task first: g0 is labelled under pour (row 0), g1 and g2 under cut twice each (rows 4, 5,
  // 10, 11); pour's other state asks for g1 (untaught under pour, though taught more often
  // overall than g0), not g0, which fewest-labels-overall would ask for.
  const std::vector<AskGroup> task = {{{1, 2}, {0}, 0}, {{3}, {4, 5}, 0}, {{6, 7, 8}, {}, 1}, {{9}, {10, 11}, 0}};
  const auto picks = PickLabelsJointly(set, task, {}, distinct);
  EXPECT_TRUE(picks[0].empty() && picks[1].empty() && picks[3].empty());
  EXPECT_EQ(rows_of(picks, task)[2], (std::vector<size_t>{7}));
  EXPECT_EQ(picks[2][0].score, 2.0) << "its grasp's labels under any task";
  // Deterministic; one context (cage ask): `elsewhere` rows count under their own task, g0
  // labelled under cut leaves pour's untaught g1 and g2 first.
  EXPECT_EQ(rows_of(PickLabelsJointly(set, task, {}, distinct), task), rows_of(picks, task));
  const std::vector<size_t> rows = {0, 1, 2}, elsewhere = {3};
  const Eigen::MatrixXd p = P({{0.3, 0.3, 0.4}, {0.3, 0.3, 0.4}, {0.3, 0.3, 0.4}});
  EXPECT_EQ(Order(PickLabels(set, rows, p, {}, elsewhere, {.count = 2, .criterion = LabelCriterion::kDistinct})),
            (std::vector<size_t>{1, 2}));
}

TEST(LabelQuery, OptionsAndCriteriaAreTypedErrors) {
  EXPECT_TRUE(LabelQueryOptions{}.Validate().ok());
  EXPECT_EQ(LabelQueryOptions{.count = 0}.Validate().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(LabelQueryOptions{.count = 513}.Validate().code(), StatusCode::kOutOfRange);
  EXPECT_EQ(LabelQueryOptions{.radius = 0}.Validate().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(LabelQueryOptions{.radius = NAN}.Validate().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(*ParseLabelCriterion(""), LabelCriterion::kDiverse);
  EXPECT_EQ(*ParseLabelCriterion("entropy"), LabelCriterion::kEntropy);
  EXPECT_EQ(*ParseLabelCriterion("suitable"), LabelCriterion::kSuitable);
  EXPECT_EQ(*ParseLabelCriterion("change"), LabelCriterion::kChange);
  EXPECT_STREQ(LabelCriterionName(LabelCriterion::kChange), "change");
  EXPECT_EQ(*ParseLabelCriterion("facts"), LabelCriterion::kFacts);
  EXPECT_EQ(*ParseLabelCriterion("diverse-task"), LabelCriterion::kDiverseTask);
  EXPECT_EQ(*ParseLabelCriterion("likely"), LabelCriterion::kLikely);
  EXPECT_EQ(*ParseLabelCriterion("spread"), LabelCriterion::kSpread);
  EXPECT_STREQ(LabelCriterionName(LabelCriterion::kSpread), "spread");
  EXPECT_EQ(*ParseLabelCriterion("batch"), LabelCriterion::kBatch);
  EXPECT_STREQ(LabelCriterionName(LabelCriterion::kBatch), "batch");
  EXPECT_EQ(*ParseLabelCriterion("importance"), LabelCriterion::kImportance);
  EXPECT_STREQ(LabelCriterionName(LabelCriterion::kImportance), "importance");
  EXPECT_FALSE(CountsSameTaskOnly(LabelCriterion::kBatch));
  EXPECT_EQ(*ParseLabelCriterion("distinct"), LabelCriterion::kDistinct);
  EXPECT_STREQ(LabelCriterionName(LabelCriterion::kDistinct), "distinct");
  EXPECT_TRUE(CountsSameTaskOnly(LabelCriterion::kSpread));
  EXPECT_TRUE(CountsSameTaskOnly(LabelCriterion::kLikely));
  EXPECT_TRUE(CountsSameTaskOnly(LabelCriterion::kDiverseTask));
  EXPECT_FALSE(CountsSameTaskOnly(LabelCriterion::kDiverse));
  const auto bad = ParseLabelCriterion("margin");
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("diverse"), std::string::npos) << bad.status().message();
}

struct Toy {
  std::unique_ptr<kg::TripleStore> store = kg::TripleStore::InMemory();
  std::unique_ptr<Ranker> ranker;
  Toy() {
    testing::BuildToyGraph(*store, 2);
    auto set = ExtractExamples(*store);
    EXPECT_TRUE(set.ok());
    ModelOptions o;
    o.epochs = 20;
    auto model = WideDeepModel::Train(*set, o);
    EXPECT_TRUE(model.ok()) << model.status().ToString();
    auto r = Ranker::FromModel(*store, std::shared_ptr<const WideDeepModel>(std::move(*model)), "toy@1");
    EXPECT_TRUE(r.ok());
    ranker = std::move(*r);
  }
};

TEST(AskForLabels, NamesUnlabelledGraspsOfTheContextWithTheirScores) {
  Toy toy;
  RankRequest r;
  r.object.id = "cage:mug_1";
  r.task = "handover";
  r.state = "hot";  // the toy graph has no such context for mug_1: nothing labelled here
  auto reply = AskForLabels(*toy.store, *toy.ranker, r, {.count = 3});
  ASSERT_TRUE(reply.ok()) << reply.status().ToString();
  ASSERT_EQ(reply->grasps.size(), 3u);
  EXPECT_EQ(reply->model_version, "toy@1");
  for (size_t i = 0; i < reply->grasps.size(); ++i) {
    const RankedGrasp& g = reply->grasps[i];
    EXPECT_EQ(g.rank, static_cast<int>(i) + 1);
    EXPECT_EQ(g.id.rfind("cage:mug_1_grasp_", 0), 0u) << g.id;
    ASSERT_EQ(g.trace.steps.size(), 1u);
    EXPECT_EQ(g.trace.steps[0].kind, "ask");
    EXPECT_EQ(g.trace.steps[0].object, "diverse");
    EXPECT_NE(std::string(g.trace.steps[0].text).find("p(suitable)"), std::string::npos);
    if (i > 0) EXPECT_GE(reply->grasps[i - 1].trace.steps[0].weight, g.trace.steps[0].weight) << "best first";
  }
  // The same probabilities as the ranking.
  RankRequest all = r;
  auto ranked = toy.ranker->Rank(all);
  ASSERT_TRUE(ranked.ok());
  for (const RankedGrasp& g : reply->grasps)
    for (const RankedGrasp& h : ranked->grasps)
      if (h.id == g.id) EXPECT_EQ(h.p_suitable, g.p_suitable);

  // A context whose every grasp is labelled: nothing to ask.
  r.state = "empty";
  auto none = AskForLabels(*toy.store, *toy.ranker, r, {.count = 3});
  ASSERT_TRUE(none.ok()) << none.status().ToString();
  EXPECT_TRUE(none->grasps.empty());
  const ContextLabels labels = LabelledGraspsOf(*toy.store, r);
  EXPECT_EQ(labels.here.size(), 4u) << "two parts x two grasps";
  // For handover/hot, handover/empty's labels are the same task's; diverse-task reads only those.
  r.state = "hot";
  const ContextLabels hot = LabelledGraspsOf(*toy.store, r);
  EXPECT_TRUE(hot.here.empty());
  EXPECT_EQ(hot.same_task, labels.here);
  EXPECT_TRUE(std::includes(hot.elsewhere.begin(), hot.elsewhere.end(), hot.same_task.begin(), hot.same_task.end()));
  EXPECT_TRUE(labels.same_task.empty()) << "no other handover context of mug_1 is labelled";
  auto task_only = AskForLabels(*toy.store, *toy.ranker, r, {.count = 3, .criterion = LabelCriterion::kDiverseTask});
  ASSERT_TRUE(task_only.ok()) << task_only.status().ToString();
  EXPECT_EQ(task_only->grasps.size(), 3u);
  EXPECT_EQ(task_only->grasps[0].trace.steps[0].object, "diverse-task");
  // spread reads the same task's labels too: every candidate sits on a grasp labelled for
  // handover/empty, so each pick is at distance 0 from a known one.
  auto spread = AskForLabels(*toy.store, *toy.ranker, r, {.count = 3, .criterion = LabelCriterion::kSpread});
  ASSERT_TRUE(spread.ok()) << spread.status().ToString();
  ASSERT_EQ(spread->grasps.size(), 3u);
  EXPECT_EQ(spread->grasps[0].trace.steps[0].object, "spread");
  for (const RankedGrasp& g : spread->grasps) EXPECT_EQ(g.trace.steps[0].weight, 0.0) << g.id;
}

TEST(AskForLabels, BadInputIsATypedErrorNamingIt) {
  Toy toy;
  RankRequest r;
  r.object.id = "cage:no_such_object";
  r.task = "pour";
  auto missing = AskForLabels(*toy.store, *toy.ranker, r, {});
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound) << missing.status().ToString();
  r.object.id = "cage:mug_1";
  r.task = "juggle";
  auto task = AskForLabels(*toy.store, *toy.ranker, r, {});
  EXPECT_EQ(task.status().code(), StatusCode::kNotFound) << task.status().ToString();
  EXPECT_NE(task.status().message().find("juggle"), std::string::npos) << task.status().message();
  r.task = "pour";
  EXPECT_EQ(AskForLabels(*toy.store, *toy.ranker, r, {.count = 0}).status().code(), StatusCode::kInvalidArgument);
  r.task = "";
  EXPECT_EQ(AskForLabels(*toy.store, *toy.ranker, r, {}).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace cage::embeddings
