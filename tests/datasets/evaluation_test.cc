#include "cage/datasets/evaluation.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include <gtest/gtest.h>

#include "cage/datasets/baselines.h"
#include "cage/datasets/linear_probe.h"

namespace cage::datasets {
namespace {

using embeddings::ExampleSet;

// 4 classes x 4 objects, tasks pour/lift, states filled/empty, 4 grasps per object. Grasp g
// of every object lies on part "handle" (g < 2) or "body"; for pour the handle grasps are
// suitable, for lift the body grasps; every other label is -1, except that contexts of
// object 0 in state empty have no suitable grasp (neutral instead).
ExampleSet Synthetic() {
  ExampleSet set;
  const char* classes[] = {"bowl", "bottle", "pan", "spatula"};
  for (int c = 0; c < 4; ++c)
    for (int i = 0; i < 4; ++i) {
      embeddings::ObjectFeatures o;
      o.object = "cage:obj_" + std::to_string(c * 4 + i);
      o.object_class = classes[c];
      o.dense = {static_cast<float>(c), static_cast<float>(i)};
      set.objects.push_back(o);
      for (int g = 0; g < 4; ++g) {
        embeddings::GraspFeatures gf;
        gf.grasp = o.object + "_grasp_" + std::to_string(g);
        gf.affordance = g < 2 ? "handle" : "body";
        gf.dense = {static_cast<float>(g < 2 ? 0 : 5), static_cast<float>(g)};
        set.grasps.push_back(gf);
      }
    }
  for (const char* task : {"lift", "pour"})
    for (int o = 0; o < 16; ++o)
      for (const char* state : {"empty", "filled"}) {
        embeddings::ContextGroup ctx;
        ctx.context = std::string("ctx_") + task + "_" + std::to_string(o) + "_" + state;
        ctx.task = task, ctx.state = state, ctx.object = o;
        for (int g = 0; g < 4; ++g) {
          embeddings::Example e;
          e.context = ctx.context, e.task = task, e.state = state, e.object = o, e.grasp = o * 4 + g;
          bool handle = g < 2;
          bool good = std::string(task) == "pour" ? handle : !handle;
          e.label = good ? 1 : -1;
          if (o == 0 && std::string(state) == "empty") e.label = good ? 0 : -1;
          ctx.rows.push_back(set.examples.size());
          set.examples.push_back(e);
        }
        set.contexts.push_back(ctx);
      }
  return set;
}

std::set<std::pair<std::string, int>> Units(const ExampleSet& set, const std::vector<size_t>& rows) {
  std::set<std::pair<std::string, int>> out;
  for (size_t r : rows) out.insert({set.examples[r].task, set.examples[r].object});
  return out;
}

TEST(Splits, ContextProtocolKeepsTaskObjectInstancesApart) {
  ExampleSet set = Synthetic();
  auto splits = MakeSplits(set, Protocol::kContext, {.splits = 10, .seed = 5});
  ASSERT_TRUE(splits.ok());
  ASSERT_EQ(splits->size(), 10u);
  std::set<std::vector<size_t>> distinct;
  for (const Split& s : *splits) {
    EXPECT_EQ(s.train_rows.size() + s.test_rows.size(), set.size());
    auto train = Units(set, s.train_rows), test = Units(set, s.test_rows);
    for (const auto& u : test) EXPECT_FALSE(train.count(u)) << "leak " << u.first << " " << u.second;
    EXPECT_EQ(test.size(), 10u);  // round(0.3 * 32)
    distinct.insert(s.test_contexts);
  }
  EXPECT_GT(distinct.size(), 5u);  // different seeds, different splits
  // Same options, same splits.
  auto again = MakeSplits(set, Protocol::kContext, {.splits = 10, .seed = 5});
  for (size_t k = 0; k < splits->size(); ++k) EXPECT_EQ((*splits)[k].test_rows, (*again)[k].test_rows);
}

TEST(Splits, InstanceProtocolHoldsOutObjectsPerTaskAndClass) {
  ExampleSet set = Synthetic();
  auto splits = MakeSplits(set, Protocol::kInstance, {.splits = 3, .seed = 1});
  ASSERT_TRUE(splits.ok());
  for (const Split& s : *splits) {
    auto train = Units(set, s.train_rows), test = Units(set, s.test_rows);
    for (const auto& u : test) EXPECT_FALSE(train.count(u));
    // Per (task, class): round(0.3 * 4) = 1 test object.
    std::map<std::pair<std::string, std::string>, int> per_cell;
    for (const auto& [task, o] : test) ++per_cell[{task, set.objects[o].object_class}];
    EXPECT_EQ(per_cell.size(), 8u);
    for (const auto& [cell, n] : per_cell) EXPECT_EQ(n, 1) << cell.first << " " << cell.second;
  }
}

TEST(Splits, ClassProtocolHoldsOutEachClassPerTaskAndTrainsOnThatTask) {
  ExampleSet set = Synthetic();
  auto splits = MakeSplits(set, Protocol::kClass, {.splits = 10, .seed = 1});  // default: same task
  ASSERT_TRUE(splits.ok());
  ASSERT_EQ(splits->size(), 8u);  // 2 tasks x 4 classes, fixed by the protocol
  std::set<std::string> names;
  for (const Split& s : *splits) {
    std::set<std::string> train_classes, test_classes, tasks;
    for (size_t r : s.train_rows) train_classes.insert(set.object_of(r).object_class), tasks.insert(set.examples[r].task);
    for (size_t r : s.test_rows) test_classes.insert(set.object_of(r).object_class), tasks.insert(set.examples[r].task);
    ASSERT_EQ(test_classes.size(), 1u);
    ASSERT_EQ(tasks.size(), 1u) << "train and test rows come from one task";
    EXPECT_FALSE(train_classes.count(*test_classes.begin()));
    EXPECT_EQ(train_classes.size(), 3u);
    EXPECT_EQ(s.name, *tasks.begin() + ":" + *test_classes.begin());
    // Every context of this task is on one side: 4 objects x 2 states tested, 12 x 2 trained on.
    EXPECT_EQ(s.test_contexts.size(), 8u);
    EXPECT_EQ(s.test_rows.size() + s.train_rows.size(), 32u * 4u);
    names.insert(s.name);
  }
  EXPECT_EQ(names.size(), 8u);
  EXPECT_EQ((*splits)[0].name, "lift:bottle");  // tasks, then classes, in name order
}

TEST(Splits, ClassProtocolAllTasksHoldsOutEachClassInTurn) {
  ExampleSet set = Synthetic();
  auto splits = MakeSplits(set, Protocol::kClass, {.splits = 10, .seed = 1, .class_training = ClassTraining::kAllTasks});
  ASSERT_TRUE(splits.ok());
  ASSERT_EQ(splits->size(), 4u);  // one per class
  std::set<std::string> held_out;
  for (const Split& s : *splits) {
    std::set<std::string> train_classes, test_classes;
    for (size_t r : s.train_rows) train_classes.insert(set.object_of(r).object_class);
    for (size_t r : s.test_rows) test_classes.insert(set.object_of(r).object_class);
    ASSERT_EQ(test_classes.size(), 1u);
    EXPECT_FALSE(train_classes.count(*test_classes.begin()));
    EXPECT_EQ(s.train_rows.size() + s.test_rows.size(), set.size());
    EXPECT_EQ(s.name, *test_classes.begin());
    held_out.insert(*test_classes.begin());
  }
  EXPECT_EQ(held_out.size(), 4u);
}

TEST(Splits, ClassProtocolSkipsTasksWithOneClass) {
  ExampleSet set = Synthetic();
  // Keep task "lift" only for bowls: no other class to train on for lift.
  ExampleSet reduced = set;
  reduced.contexts.clear();
  for (const auto& c : set.contexts)
    if (c.task == "pour" || set.objects[c.object].object_class == "bowl") reduced.contexts.push_back(c);
  auto splits = MakeSplits(reduced, Protocol::kClass, {});
  ASSERT_TRUE(splits.ok());
  ASSERT_EQ(splits->size(), 4u);
  for (const Split& s : *splits) EXPECT_EQ(s.name.rfind("pour:", 0), 0u) << s.name;
  EXPECT_FALSE(ParseClassTraining("per-class").ok());
  EXPECT_EQ(*ParseClassTraining("all-tasks"), ClassTraining::kAllTasks);
}

TEST(ScoreSplit, ContextRulesAndAggregation) {
  ExampleSet set = Synthetic();
  Split split;
  // Test: object 0 (both states, pour), an "empty" context without suitable grasps.
  for (size_t c = 0; c < set.contexts.size(); ++c)
    if (set.contexts[c].object == 0 && set.contexts[c].task == "pour") {
      split.test_contexts.push_back(c);
      for (size_t r : set.contexts[c].rows) split.test_rows.push_back(r);
    }
  ASSERT_EQ(split.test_rows.size(), 8u);
  // Scores: p(suitable) ranks grasps 3, 2, 1, 0 (the suitable/neutral handle grasps last).
  Eigen::MatrixXd p(8, 3);
  for (int i = 0; i < 8; ++i) {
    int g = i % 4;
    p(i, embeddings::kColSuitable) = 0.1 * g;
    p(i, embeddings::kColNotSuitable) = 1 - 0.1 * g;
    p(i, embeddings::kColNeutral) = 0;
  }
  SplitScore s = ScoreSplit(set, split, Protocol::kContext, p);
  // Filled context: suitable grasps 0, 1 ranked 4th and 3rd: AP = (1/3 + 2/4) / 2.
  const double ap = (1.0 / 3 + 2.0 / 4) / 2;
  EXPECT_EQ(s.contexts, 1u);
  EXPECT_NEAR(s.map, ap, 1e-12);                  // the empty context is left out
  EXPECT_NEAR(s.map_neutral, (ap + ap) / 2, 1e-12);  // neutral grasps 0, 1 are the relevant ones there
  EXPECT_NEAR(s.hit_at_1, 0.0, 1e-12);
  // Unsuitable grasps 2, 3 have the highest p(not suitable)? No: grasp 0 has; so AP = ap too.
  EXPECT_NEAR(s.negative_map, ap, 1e-12);
}

TEST(Baselines, RandomIsSeededAndUniform) {
  auto a = RandomBaseline(100, 7), b = RandomBaseline(100, 7), c = RandomBaseline(100, 8);
  EXPECT_TRUE(a.isApprox(b));
  EXPECT_FALSE(a.isApprox(c));
  EXPECT_GE(a.minCoeff(), 0.0);
  EXPECT_LE(a.maxCoeff(), 1.0);
}

TEST(Baselines, FrequencyTableLearnsAffordancePerTask) {
  ExampleSet set = Synthetic();
  std::vector<size_t> train, test;
  for (size_t r = 0; r < set.size(); ++r) (set.examples[r].object < 12 ? train : test).push_back(r);
  auto p = FrequencyTableBaseline(set, train, test);
  ASSERT_TRUE(p.ok());
  for (size_t i = 0; i < test.size(); ++i) {
    const auto& e = set.examples[test[i]];
    // 22 of 24 training rows per (task, state, affordance) agree (object 0 "empty" is neutral).
    if (e.label == 1) EXPECT_GT((*p)(i, embeddings::kColSuitable), 0.8);
    if (e.label == -1) EXPECT_LT((*p)(i, embeddings::kColSuitable), 0.1);
    EXPECT_NEAR(p->row(i).sum(), 1.0, 1e-12);
  }
  // An unseen (task, state, affordance) falls back: no error, valid probabilities.
  set.grasps[test.size() > 0 ? set.examples[test[0]].grasp : 0].affordance = "lid";
  auto q = FrequencyTableBaseline(set, train, test);
  ASSERT_TRUE(q.ok());
  EXPECT_NEAR(q->row(0).sum(), 1.0, 1e-12);
  EXPECT_FALSE(FrequencyTableBaseline(set, {}, test).ok());
}

TEST(Baselines, VisualKnnVotesOverNearestNeighbours) {
  ExampleSet set = Synthetic();
  for (auto& o : set.objects) o.dense = {1, 1};  // objects look alike: grasps and task decide
  std::vector<size_t> train, test;
  for (size_t r = 0; r < set.size(); ++r) (set.examples[r].object < 12 ? train : test).push_back(r);
  auto p = VisualKnnBaseline(set, train, test, {.k = 5});
  ASSERT_TRUE(p.ok());
  // Grasp features separate handle from body, task one-hot separates pour from lift, so the 5
  // nearest neighbours of a test row (the same grasp index on other objects, same task and
  // state) carry its label; object 0's neutral "empty" rows are among them for empty contexts.
  size_t correct = 0;
  for (size_t i = 0; i < test.size(); ++i) {
    const auto& e = set.examples[test[i]];
    int col = e.label + 1, best = 0;
    p->row(i).maxCoeff(&best);
    if (best == col) ++correct;
    EXPECT_GE((*p)(i, col), 0.8);
    EXPECT_NEAR(p->row(i).sum(), 1.0, 1e-12);
  }
  EXPECT_EQ(correct, test.size());
  EXPECT_FALSE(VisualKnnBaseline(set, train, test, {.k = 0}).ok());
}

TEST(Baselines, LinearProbeLearnsPerTaskFromTheSiteAndIsMirrorInvariant) {
  ExampleSet set = Synthetic();
  // Site geometry: handle grasps high on the object (height +0.4), body grasps low (-0.3); the
  // signed "along" entry (index 4) flips between objects, as a mirror would.
  for (size_t g = 0; g < set.grasps.size(); ++g) {
    const bool handle = set.grasps[g].affordance == "handle";
    const float along = (g / 4) % 2 ? 0.2f : -0.2f;
    set.grasps[g].site = {handle ? 0.4f : -0.3f, 0.0f, 0.1f, 0.1f, along};
  }
  std::vector<size_t> train, test;
  for (size_t r = 0; r < set.size(); ++r) (set.examples[r].object < 12 ? train : test).push_back(r);
  auto p = LinearProbeBaseline(set, train, test);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  for (size_t i = 0; i < test.size(); ++i) {
    const auto& e = set.examples[test[i]];
    if (e.label == 1) EXPECT_GT((*p)(i, embeddings::kColSuitable), 0.7) << i;   // per task: pour up, lift down
    if (e.label == -1) EXPECT_LT((*p)(i, embeddings::kColSuitable), 0.3) << i;
    EXPECT_NEAR((*p)(i, embeddings::kColSuitable) + (*p)(i, embeddings::kColNotSuitable), 1.0, 1e-12);
  }
  // The features it reads do not change when a horizontal axis is mirrored (|along|, |across|
  // and the along-towards-the-wide-end entry are the site's own; the raw relative position is
  // not read).
  ExampleSet mirrored = set;
  for (auto& g : mirrored.grasps) g.dense[1] = -g.dense[1];
  auto head = embeddings::ClassAgnosticHead::Fit(set, train, LinearProbeHeadOptions());
  ASSERT_TRUE(head.ok()) << head.status().ToString();
  std::vector<double> numeric, numeric_mirrored;
  std::vector<int> onehots, onehots_mirrored;
  for (size_t r : test) {
    head->Inputs(set, r, &numeric, &onehots);
    head->Inputs(mirrored, r, &numeric_mirrored, &onehots_mirrored);
    ASSERT_EQ(numeric.size(), 12u + 6u) << r;  // site x5, opening, their squares; the shape scalars
    EXPECT_EQ(numeric, numeric_mirrored) << r;
    EXPECT_EQ(onehots, onehots_mirrored) << r;
  }
  EXPECT_FALSE(LinearProbeBaseline(set, {}, test).ok());
  EXPECT_FALSE(LinearProbeBaseline(set, train, test, {.l2 = -1}).ok());
}

TEST(ScoreSplit, CalibrationErrorAndFalseRejections) {
  ExampleSet set = Synthetic();
  Split split;
  for (size_t c = 0; c < set.contexts.size(); ++c)
    if (set.contexts[c].task == "pour" && set.contexts[c].object == 5) {
      split.test_contexts.push_back(c);
      for (size_t r : set.contexts[c].rows) split.test_rows.push_back(r);
    }
  ASSERT_EQ(split.test_rows.size(), 8u);  // two contexts, each with 2 suitable grasps of 4
  Eigen::MatrixXd p = Eigen::MatrixXd::Zero(8, 3);
  // Perfectly sure and right: ECE 0, nothing rejected.
  for (int i = 0; i < 8; ++i) p(i, embeddings::kColSuitable) = set.examples[split.test_rows[i]].label == 1 ? 1.0 : 0.0;
  SplitScore s = ScoreSplit(set, split, Protocol::kContext, p);
  EXPECT_NEAR(s.ece, 0.0, 1e-12);
  EXPECT_NEAR(s.false_rejection, 0.0, 1e-12);
  // p = 0.5 everywhere, half the rows suitable: one bin, |0.5 - 0.5| = 0.
  p.col(embeddings::kColSuitable).setConstant(0.5);
  EXPECT_NEAR(ScoreSplit(set, split, Protocol::kContext, p).ece, 0.0, 1e-12);
  // p = 0.9 everywhere: |0.9 - 0.5| = 0.4.
  p.col(embeddings::kColSuitable).setConstant(0.9);
  EXPECT_NEAR(ScoreSplit(set, split, Protocol::kContext, p).ece, 0.4, 1e-9);
  // Every grasp of the first context below the reject threshold: half the contexts rejected.
  for (int i = 0; i < 4; ++i) p(i, embeddings::kColSuitable) = 0.001;
  EXPECT_NEAR(ScoreSplit(set, split, Protocol::kContext, p).false_rejection, 0.5, 1e-12);
}

TEST(Evaluation, RunsBaselinesDeterministicallyAcrossJobCounts) {
  ExampleSet set = Synthetic();
  EvalOptions options;
  options.methods = {"ft", "vf", "ca"};
  options.split.splits = 3;
  options.jobs = 1;
  auto one = RunEvaluation(set, set, options);
  ASSERT_TRUE(one.ok()) << one.status().ToString();
  options.jobs = 3;
  auto three = RunEvaluation(set, set, options);
  ASSERT_TRUE(three.ok());
  ASSERT_EQ(one->results.size(), 9u);
  for (size_t i = 0; i < one->results.size(); ++i) {
    EXPECT_EQ(one->results[i].map.mean, three->results[i].map.mean);
    EXPECT_EQ(one->results[i].negative_map.mean, three->results[i].negative_map.mean);
  }
  // FT and VF are perfect on this data; CA is not.
  EXPECT_NEAR(one->Find(Protocol::kContext, "ft")->map.mean, 1.0, 1e-12);
  EXPECT_LT(one->Find(Protocol::kContext, "ca")->map.mean, 0.95);
  EXPECT_FALSE(FormatReportTable(*one).empty());
  EXPECT_NE(ReportToJson(*one).find("\"split_seeds\""), std::string::npos);
  EXPECT_NE(ReportToSvg(*one).find("<svg"), std::string::npos);
  options.methods = {"nope"};
  EXPECT_FALSE(RunEvaluation(set, set, options).ok());
}

TEST(Evaluation, SplitsWithoutASuitableGraspLeaveTheMeanAndTheTest) {
  ExampleSet set = Synthetic();
  for (auto& e : set.examples)  // lift:pan has no suitable grasp: its class split has no headline MAP
    if (e.task == "lift" && set.objects[e.object].object_class == "pan") e.label = -1;
  EvalOptions options;
  options.protocols = {Protocol::kClass};
  options.methods = {"ft", "ca"};
  auto report = RunEvaluation(set, set, options);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  const MethodResult* ca = report->Find(Protocol::kClass, "ca");
  const MethodResult* ft = report->Find(Protocol::kClass, "ft");
  ASSERT_TRUE(ca && ft);
  ASSERT_EQ(ca->splits.size(), 8u);
  size_t empty = 0;
  double sum = 0;
  for (size_t k = 0; k < ca->splits.size(); ++k) {
    if (ca->splits[k].contexts == 0) {
      ++empty;
      EXPECT_EQ(report->split_names[0].second[k], "lift:pan");
      EXPECT_GT(ca->splits[k].negative_contexts, 0u);  // still has unsuitable grasps to rank
    } else {
      sum += ca->splits[k].map;
    }
  }
  EXPECT_EQ(empty, 1u);
  EXPECT_EQ(ca->map.n, 7u);
  EXPECT_NEAR(ca->map.mean, sum / 7, 1e-12);  // a 0 for the empty split would pull it down
  EXPECT_EQ(ca->negative_map.n, 8u);
  EXPECT_EQ(report->best_baseline[0].second, "ft");
  EXPECT_EQ(ca->vs_best_baseline.n, 7u);
  EXPECT_NE(FormatReportTable(*report).find("class 8 (same-task, 7 with a suitable grasp)"), std::string::npos);
}

TEST(Splits, ClassAllTasksIsTheAllTasksVariantWithItsOwnSeeds) {
  ExampleSet set = Synthetic();
  auto protocol = MakeSplits(set, Protocol::kClassAllTasks, {});
  auto variant = MakeSplits(set, Protocol::kClass, {.class_training = ClassTraining::kAllTasks});
  ASSERT_TRUE(protocol.ok() && variant.ok());
  ASSERT_EQ(protocol->size(), 4u);
  ASSERT_EQ(protocol->size(), variant->size());
  for (size_t k = 0; k < protocol->size(); ++k) {
    EXPECT_EQ((*protocol)[k].train_rows, (*variant)[k].train_rows);
    EXPECT_EQ((*protocol)[k].test_rows, (*variant)[k].test_rows);
    EXPECT_EQ((*protocol)[k].held_out_class, (*protocol)[k].name);
    EXPECT_EQ((*protocol)[k].seed, SplitSeed(2020, Protocol::kClassAllTasks, static_cast<int>(k)));
    EXPECT_NE((*protocol)[k].seed, (*variant)[k].seed);
  }
  auto same_task = MakeSplits(set, Protocol::kClass, {});
  ASSERT_TRUE(same_task.ok());
  for (const Split& s : *same_task) EXPECT_EQ(s.name, s.name.substr(0, s.name.find(':')) + ":" + s.held_out_class);
  auto parsed = ParseProtocols("all");
  ASSERT_TRUE(parsed.ok());
  EXPECT_EQ(parsed->size(), 4u);
  EXPECT_FALSE(ParseProtocols("class,bogus").ok());
}

TEST(Splits, TrainTestKeepsItsSidesAndVariesOnlyTheSeed) {
  ExampleSet set = Synthetic();
  auto splits = MakeSplits(set, Protocol::kTrainTest, {.splits = 3, .first_test_context = 10});
  ASSERT_TRUE(splits.ok()) << splits.status().ToString();
  ASSERT_EQ(splits->size(), 3u);
  for (const Split& s : *splits) {
    EXPECT_EQ(s.train_rows, (*splits)[0].train_rows);
    EXPECT_EQ(s.test_contexts.front(), 10u);
    EXPECT_EQ(s.test_contexts.size(), set.contexts.size() - 10);
  }
  EXPECT_NE((*splits)[0].seed, (*splits)[1].seed);
  EXPECT_FALSE(MakeSplits(set, Protocol::kTrainTest, {.first_test_context = 0}).ok());
  EXPECT_FALSE(MakeSplits(set, Protocol::kTrainTest, {.first_test_context = set.contexts.size()}).ok());
}

TEST(Evaluation, PerContextTestPairsEveryTestContextAndPerClassMaps) {
  ExampleSet set = Synthetic();
  EvalOptions options;
  options.protocols = {Protocol::kContext, Protocol::kClass};
  options.methods = {"ft", "ca"};
  options.split.splits = 3;
  auto report = RunEvaluation(set, set, options);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  for (Protocol p : options.protocols) {
    const MethodResult* ca = report->Find(p, "ca");
    ASSERT_TRUE(ca);
    size_t pairs = 0;
    for (const auto& split : ca->splits) {
      pairs += split.context_ap.size();
      EXPECT_EQ(split.context_ap.size(), split.contexts);
    }
    EXPECT_EQ(ca->vs_best_baseline_contexts.n, pairs) << ProtocolName(p);
    EXPECT_GT(pairs, ca->vs_best_baseline.n) << "far more pairs than splits";
    EXPECT_EQ(ca->class_map.size(), 4u);
  }
  // FT is perfect here, so random loses on the contexts, with a small p.
  const MethodResult* ca = report->Find(Protocol::kContext, "ca");
  EXPECT_LT(ca->vs_best_baseline_contexts.mean_difference, 0);
  EXPECT_LT(ca->vs_best_baseline_contexts.p_value, 0.01);
  const std::string table = FormatReportTable(*report);
  EXPECT_NE(table.find("Paired two-sided t-test over test contexts"), std::string::npos);
  EXPECT_NE(table.find("object class: headline MAP per held-out class"), std::string::npos);
}

TEST(Evaluation, NestedSelectionDependsOnlyOnTheTrainingClasses) {
  ExampleSet set = Synthetic();
  EvalOptions options;
  options.protocols = {Protocol::kClassAllTasks};
  options.methods = {"wd", "ca"};
  options.model.epochs = 3;
  options.model.hidden = {4};
  embeddings::ModelOptions wide = options.model;
  wide.wide_only = true;
  embeddings::ModelOptions deep = options.model;
  deep.deep_only = true;
  options.candidates = {{"wide", wide}, {"deep", deep}};
  auto report = RunEvaluation(set, set, options);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  const MethodResult* wd = report->Find(Protocol::kClassAllTasks, "wd");
  ASSERT_TRUE(wd);
  ASSERT_EQ(wd->selected.size(), 4u);
  for (const auto& name : wd->selected) EXPECT_TRUE(name == "wide" || name == "deep") << name;
  // Scramble the labels of the pan contexts: the choice for the split that holds pans out
  // (trained and selected on the other classes only) stays; the others see pans and may change.
  ExampleSet scrambled = set;
  for (auto& e : scrambled.examples)
    if (scrambled.objects[e.object].object_class == "pan") e.label = e.label == 1 ? -1 : 1;
  auto again = RunEvaluation(scrambled, scrambled, options);
  ASSERT_TRUE(again.ok());
  const auto& names = report->split_names[0].second;
  for (size_t k = 0; k < names.size(); ++k)
    if (names[k] == "pan") EXPECT_EQ(again->Find(Protocol::kClassAllTasks, "wd")->selected[k], wd->selected[k]);
  EXPECT_NE(FormatReportTable(*report).find("Nested selection, class-all:"), std::string::npos);
  // Candidates are checked like the preset.
  options.candidates[0].options.embedding_dim = 0;
  EXPECT_FALSE(RunEvaluation(set, set, options).ok());
}

// The synthetic set restricted to some classes (object and grasp tables are kept whole).
ExampleSet OnlyClasses(const ExampleSet& set, const std::set<std::string>& classes) {
  ExampleSet out = set;
  out.examples.clear();
  out.contexts.clear();
  for (const auto& c : set.contexts) {
    if (!classes.count(set.objects[c.object].object_class)) continue;
    embeddings::ContextGroup g = c;
    g.rows.clear();
    for (size_t r : c.rows) {
      g.rows.push_back(out.examples.size());
      out.examples.push_back(set.examples[r]);
    }
    out.contexts.push_back(std::move(g));
  }
  return out;
}

TEST(Evaluation, TrainTestOnANewClassCountsWhatTrainingNeverSaw) {
  ExampleSet all = Synthetic();
  ExampleSet train = OnlyClasses(all, {"bowl", "bottle", "pan"});
  ExampleSet test = OnlyClasses(all, {"spatula"});
  for (auto& e : test.examples)
    if (e.state == "filled") e.state = "has_stuff";  // a state training never saw
  for (auto& c : test.contexts)
    if (c.state == "filled") c.state = "has_stuff";
  auto merged = MergeTrainTest(train, test);
  ASSERT_TRUE(merged.ok()) << merged.status().ToString();
  EXPECT_EQ(merged->first_test_context, train.contexts.size());
  EXPECT_EQ(merged->set.contexts.size(), train.contexts.size() + test.contexts.size());
  EXPECT_EQ(merged->set.contexts.back().context.rfind("test/", 0), 0u);
  std::map<std::string, VocabularyGap> gaps;
  for (const auto& g : merged->gaps) gaps[g.field] = g;
  ASSERT_TRUE(gaps.count("object class"));
  EXPECT_EQ(gaps["object class"].values, std::vector<std::string>{"spatula"});
  EXPECT_EQ(gaps["object class"].contexts, test.contexts.size());
  ASSERT_TRUE(gaps.count("state"));
  EXPECT_EQ(gaps["state"].values, std::vector<std::string>{"has_stuff"});
  EXPECT_EQ(gaps["state"].contexts, test.contexts.size() / 2);
  EXPECT_FALSE(gaps.count("task"));

  EvalOptions options;
  options.protocols = {Protocol::kTrainTest};
  options.methods = {"wd", "ft", "vf", "ca"};
  options.model.epochs = 5;
  options.split.splits = 2;
  options.split.first_test_context = merged->first_test_context;
  auto report = RunEvaluation(merged->set, merged->set, options);
  ASSERT_TRUE(report.ok()) << report.status().ToString();
  for (const auto& m : options.methods) {
    const MethodResult* r = report->Find(Protocol::kTrainTest, m);
    ASSERT_TRUE(r) << m;
    ASSERT_EQ(r->splits.size(), 2u);
    EXPECT_TRUE(std::isfinite(r->map.mean)) << m;
    EXPECT_GT(r->splits[0].contexts, 0u) << m;
    ASSERT_EQ(r->class_map.size(), 1u);
    EXPECT_EQ(r->class_map[0].first, "spatula");
  }
  report->vocabulary_gaps = merged->gaps;
  const std::string table = FormatReportTable(*report);
  EXPECT_NE(table.find("Test vocabulary unseen in training: object class spatula"), std::string::npos) << table;
  EXPECT_NE(table.find("train -> test: headline MAP per test class"), std::string::npos);
  // Sides walked with different feature options cannot be merged; nor can an empty side.
  test.options.grasp_descriptor_dims = 3;
  EXPECT_FALSE(MergeTrainTest(train, test).ok());
  EXPECT_FALSE(MergeTrainTest(train, ExampleSet{}).ok());
}

}  // namespace
}  // namespace cage::datasets
