// The few-shot protocol (cage/datasets/few_shot.h) on the toy graph: k = 0 is the class-all
// protocol's number, taught grasps leave the scored ones, the report is deterministic and
// independent of the jobs, and bad options are typed errors naming the field.
#include "cage/datasets/few_shot.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>

#include "../embeddings/toy_graph.h"
#include "cage/datasets/evaluation.h"

namespace cage::datasets {
namespace {

embeddings::ExampleSet ToySet() {
  auto store = kg::TripleStore::InMemory();
  embeddings::testing::BuildToyGraph(*store, 3);
  auto set = embeddings::ExtractExamples(*store);
  EXPECT_TRUE(set.ok()) << set.status().ToString();
  return set.ok() ? std::move(*set) : embeddings::ExampleSet{};
}

FewShotOptions Small() {
  FewShotOptions o;
  o.model = EvalPresetModelOptions();
  o.model.epochs = 10;
  o.shots = {0, 1, 2};
  return o;
}

TEST(FewShot, ZeroShotsIsTheClassAllNumberAndTaughtGraspsAreNotScored) {
  const embeddings::ExampleSet set = ToySet();
  FewShotOptions options = Small();
  auto report = RunFewShot(set, options);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  ASSERT_EQ(report->classes.size(), 3u) << "knife, mug, pan";
  EvalOptions eval;
  eval.protocols = {Protocol::kClassAllTasks};
  eval.methods = {"wd"};
  eval.model = options.model;
  eval.split.seed = options.seed;
  auto reference = RunEvaluation(set, set, eval);
  ASSERT_TRUE(reference.ok()) << reference.status().ToString();
  const MethodResult* wd = reference->Find(Protocol::kClassAllTasks, "wd");
  ASSERT_NE(wd, nullptr);
  for (size_t c = 0; c < report->classes.size(); ++c) {
    const FewShotClass& cls = report->classes[c];
    SCOPED_TRACE(cls.held_out_class);
    ASSERT_EQ(cls.ask_map.size(), 3u);
    EXPECT_EQ(cls.ask_map[0], cls.random_map[0]);
    if (wd->splits[c].contexts > 0) EXPECT_DOUBLE_EQ(cls.ask_map[0], wd->splits[c].map);
    for (double m : cls.ask_map) EXPECT_TRUE(m >= 0 && m <= 1) << m;
    // Scored contexts can only drop out as their suitable grasps are taught.
    EXPECT_LE(cls.ask_contexts[2], cls.ask_contexts[0]);
    EXPECT_LE(cls.random_contexts[2], cls.random_contexts[0]);
    // Paired: both strategies on the same grasps (neither taught), so on the same contexts,
    // no more than either scores alone; k = 0 taught nothing.
    ASSERT_EQ(cls.paired.size(), 3u);
    EXPECT_EQ(cls.paired[0].ask_map, cls.ask_map[0]);
    EXPECT_EQ(cls.paired[0].random_map, cls.ask_map[0]);
    EXPECT_EQ(cls.paired[0].test.mean_difference, 0.0);
    for (const FewShotPaired& p : cls.paired) {
      ASSERT_EQ(p.ask_ap.size(), p.contexts);
      ASSERT_EQ(p.random_ap.size(), p.contexts);
      EXPECT_EQ(p.test.n, p.contexts);
      double diff = 0;
      for (size_t i = 0; i < p.contexts; ++i) diff += p.ask_ap[i] - p.random_ap[i];
      if (p.contexts > 0) EXPECT_NEAR(p.test.mean_difference, diff / static_cast<double>(p.contexts), 1e-12);
    }
    for (size_t k = 0; k < 3; ++k) {
      EXPECT_LE(cls.paired[k].contexts, std::min(cls.ask_contexts[k], cls.random_contexts[k]));
    }
  }
  // The pooled test runs over every class's contexts.
  size_t pooled = 0;
  for (const FewShotClass& cls : report->classes) pooled += cls.paired[2].contexts;
  EXPECT_EQ(report->paired_mean[2].test.n, pooled);
  // Deterministic, and the same with one job.
  options.jobs = 1;
  auto again = RunFewShot(set, options);
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(FewShotToJson(*again).substr(0, FewShotToJson(*again).find("\"seconds\"")),
            FewShotToJson(*report).substr(0, FewShotToJson(*report).find("\"seconds\"")));
  EXPECT_NE(FormatFewShotTable(*report).find("k=2 ask"), std::string::npos);
  EXPECT_NE(FormatFewShotTable(*report).find("NEITHER taught"), std::string::npos);
  EXPECT_NE(FewShotToJson(*report).find("\"paired_mean\""), std::string::npos);
}

TEST(FewShot, TheCriterionIsChosenOnTheTrainingClassesAlone) {
  const embeddings::ExampleSet set = ToySet();
  FewShotOptions options = Small();
  options.choose_from = {embeddings::LabelCriterion::kSuitable, embeddings::LabelCriterion::kChange};
  auto report = RunFewShot(set, options);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  ASSERT_EQ(report->classes.size(), 3u);
  // Each class's asked numbers are those of its chosen criterion run on its own.
  for (size_t c = 0; c < report->classes.size(); ++c) {
    const FewShotClass& cls = report->classes[c];
    SCOPED_TRACE(cls.held_out_class);
    ASSERT_EQ(cls.choice_scores.size(), 2u);
    const size_t best = cls.choice_scores[1] > cls.choice_scores[0] ? 1 : 0;
    EXPECT_EQ(cls.criterion, embeddings::LabelCriterionName(options.choose_from[best]));
    FewShotOptions fixed = Small();
    fixed.ask.criterion = options.choose_from[best];
    auto alone = RunFewShot(set, fixed);
    ASSERT_TRUE(alone.ok());
    EXPECT_EQ(alone->classes[c].ask_map, cls.ask_map);
    EXPECT_EQ(alone->classes[c].random_map, cls.random_map);
  }
  // The held-out class's labels play no part in its own choice, and a part in the others'.
  embeddings::ExampleSet changed = set;
  const std::string first = report->classes[0].held_out_class;
  for (embeddings::Example& e : changed.examples)
    if (changed.objects[static_cast<size_t>(e.object)].object_class == first) e.label = -e.label;
  auto again = RunFewShot(changed, options);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  EXPECT_EQ(again->classes[0].choice_scores, report->classes[0].choice_scores);
  EXPECT_NE(again->classes[1].choice_scores, report->classes[1].choice_scores);
  EXPECT_NE(FormatFewShotTable(*report).find("chosen on the training classes"), std::string::npos);
}

TEST(FewShot, LabelValuesTeachEachGraspPositionAndScoreTheOtherGrasps) {
  const embeddings::ExampleSet set = ToySet();
  FewShotOptions options = Small();
  const std::vector<embeddings::LabelCriterion> criteria = {embeddings::LabelCriterion::kSpread,
                                                            embeddings::LabelCriterion::kSuitable};
  auto values = RunLabelValues(set, options, criteria);
  ASSERT_TRUE(values.ok()) << values.status().ToString();
  auto splits = MakeSplits(set, Protocol::kClassAllTasks, {.seed = options.seed});
  ASSERT_TRUE(splits.ok());
  // One value per grasp of every held-out context: each grasp taught once.
  size_t held_out_rows = 0;
  for (const Split& s : *splits) held_out_rows += s.test_rows.size();
  ASSERT_EQ(values->size(), held_out_rows);
  std::map<size_t, std::vector<const LabelValue*>> by_context;
  for (const LabelValue& v : *values) by_context[v.context].push_back(&v);
  for (const auto& [context, list] : by_context) {
    const std::vector<size_t>& rows = set.contexts[context].rows;
    ASSERT_EQ(list.size(), rows.size());
    std::vector<int> picks(criteria.size(), 0);
    for (const LabelValue* v : list) {
      EXPECT_NE(std::find(rows.begin(), rows.end(), v->row), rows.end());
      EXPECT_EQ(v->label, set.examples[v->row].label);
      EXPECT_TRUE(v->p_suitable >= 0 && v->p_suitable <= 1);
      // The AP before and after are over the same grasps: both defined or neither.
      EXPECT_EQ(std::isnan(v->ap_before), std::isnan(v->ap_after));
      ASSERT_EQ(v->rank_by.size(), criteria.size());
      for (size_t k = 0; k < criteria.size(); ++k) picks[k] += v->rank_by[k] == 0;
    }
    // Each criterion's first pick is exactly one grasp of the context.
    for (int n : picks) EXPECT_EQ(n, 1) << set.contexts[context].context;
  }
  // The untaught model scores the class it never saw with its head; one label in every context
  // makes it familiar (the network scores it).
  for (const LabelValue& v : *values) EXPECT_TRUE(v.head && !v.head_after) << v.held_out_class;
  const std::string lines = LabelValuesToJsonLines(set, *values);
  EXPECT_EQ(static_cast<size_t>(std::count(lines.begin(), lines.end(), '\n')), values->size());
  EXPECT_NE(lines.find("\"ap_after\""), std::string::npos);
  auto report = RunFewShot(set, options);
  ASSERT_TRUE(report.ok());
  for (const FewShotClass& c : report->classes) {
    ASSERT_EQ(c.scored_by_head.size(), options.shots.size());
    EXPECT_TRUE(c.scored_by_head[0]);
    EXPECT_FALSE(c.scored_by_head[1]);
  }
}

TEST(FewShot, WarmRepeatsAverageSeveralRetrainingsAndLeaveTheUntaughtModelAlone) {
  const embeddings::ExampleSet set = ToySet();
  FewShotOptions options = Small();
  options.model.epochs = 2;  // a model far from saturated, so that a retraining's seed shows
  options.warm.epochs = 1;
  auto one = RunFewShot(set, options);
  options.warm_repeats = 3;
  auto three = RunFewShot(set, options);
  ASSERT_TRUE(one.ok() && three.ok());
  bool moved = false;
  for (size_t c = 0; c < one->classes.size(); ++c) {
    // k = 0 retrains nothing: the same model, the same number.
    EXPECT_EQ(three->classes[c].paired[0].ask_map, one->classes[c].paired[0].ask_map);
    for (size_t k = 1; k < options.shots.size(); ++k) {
      const FewShotPaired& p = three->classes[c].paired[k];
      EXPECT_TRUE(p.ask_map >= 0 && p.ask_map <= 1);
      ASSERT_EQ(p.ask_ap.size(), p.contexts);
      moved |= p.random_ap != one->classes[c].paired[k].random_ap || p.ask_ap != one->classes[c].paired[k].ask_ap;
    }
  }
  EXPECT_TRUE(moved) << "the mean over three retrainings is not the first one's ";
  EXPECT_NE(FormatFewShotTable(*three).find("3 repeat(s) per arm"), std::string::npos);
  options.warm_repeats = 0;
  EXPECT_NE(RunFewShot(set, options).status().message().find("warm repeats"), std::string::npos);
}

TEST(FewShot, BatchImportanceAndDistinctAskTheSameWayTwice) {
  const embeddings::ExampleSet set = ToySet();
  FewShotOptions options = Small();
  auto diverse = RunFewShot(set, options);
  ASSERT_TRUE(diverse.ok()) << diverse.status().ToString();
  for (embeddings::LabelCriterion c : {embeddings::LabelCriterion::kBatch, embeddings::LabelCriterion::kImportance,
                                      embeddings::LabelCriterion::kDistinct}) {
    SCOPED_TRACE(embeddings::LabelCriterionName(c));
    options.ask.criterion = c;
    auto a = RunFewShot(set, options);
    options.jobs = 1;
    auto b = RunFewShot(set, options);
    options.jobs = 2;
    ASSERT_TRUE(a.ok() && b.ok()) << a.status().ToString();
    for (size_t i = 0; i < a->classes.size(); ++i) {
      EXPECT_EQ(a->classes[i].ask_map, b->classes[i].ask_map) << "seeded draws: the same labels, jobs or not";
      for (size_t k = 0; k < options.shots.size(); ++k) EXPECT_EQ(a->classes[i].paired[k].ask_ap, b->classes[i].paired[k].ask_ap);
      // The random strategy is the same whatever the criterion; k = 0 teaches nothing.
      EXPECT_EQ(a->classes[i].random_map, diverse->classes[i].random_map);
      EXPECT_EQ(a->classes[i].ask_map[0], diverse->classes[i].ask_map[0]);
    }
    EXPECT_EQ(a->classes[0].criterion, embeddings::LabelCriterionName(c));
  }
}

TEST(FewShot, BadOptionsAreTypedErrorsNamingTheField) {
  const embeddings::ExampleSet set = ToySet();
  FewShotOptions o = Small();
  o.shots = {3, 1};
  auto r = RunFewShot(set, o);
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("shots"), std::string::npos) << r.status().message();
  o = Small();
  o.taught_weight = 0;
  EXPECT_NE(RunFewShot(set, o).status().message().find("taught weight"), std::string::npos);
  o = Small();
  o.ask.radius = -1;
  EXPECT_EQ(RunFewShot(set, o).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(RunFewShot(embeddings::ExampleSet{}, Small()).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace cage::datasets
