// The Wide&Deep model on the real SG14000-R data (../shared/datasets/sg14000). Skips with a
// message when the data is absent. Prints (never asserts) timings.
#include <gtest/gtest.h>

#include "test_data.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <map>
#include <numeric>
#include <random>
#include <set>
#include <ctime>

#include "cage/datasets/metrics.h"
#include "cage/datasets/sg14000.h"
#include "cage/embeddings/model.h"

namespace cage::embeddings {
namespace {

std::string DataDir() { return ::cage::testing::Sg14000Dir(); }

// The store and the walk, shared by the tests of this binary.
const ExampleSet* Sg14000Set(bool assign_grasp_parts) {
  static std::map<bool, std::unique_ptr<ExampleSet>> cache;
  auto& slot = cache[assign_grasp_parts];
  if (slot) return slot.get();
  if (!std::filesystem::exists(DataDir() + "/labels.csv")) return nullptr;
  auto store = kg::TripleStore::InMemory();
  auto imported = datasets::ImportSg14000(*store, {.dir = DataDir(), .assign_grasp_parts = assign_grasp_parts});
  EXPECT_TRUE(imported.ok()) << imported.status().ToString();
  if (!imported.ok()) return nullptr;
  auto set = ExtractExamples(*store);
  EXPECT_TRUE(set.ok()) << set.status().ToString();
  if (!set.ok()) return nullptr;
  slot = std::make_unique<ExampleSet>(std::move(set).value());
  return slot.get();
}

// 70/30 split of (task, object) instances, seeded.
std::pair<std::vector<size_t>, std::vector<size_t>> ContextAwareSplit(const ExampleSet& set, uint64_t seed) {
  std::set<std::pair<std::string, int>> instances;
  for (const ContextGroup& g : set.contexts) instances.insert({g.task, g.object});
  std::vector<std::pair<std::string, int>> list(instances.begin(), instances.end());
  std::mt19937_64 rng(seed);
  std::shuffle(list.begin(), list.end(), rng);
  const std::set<std::pair<std::string, int>> train_set(list.begin(), list.begin() + list.size() * 7 / 10);
  std::vector<size_t> train, test;
  for (const ContextGroup& g : set.contexts)
    for (size_t r : g.rows) (train_set.count({g.task, g.object}) ? train : test).push_back(r);
  return {train, test};
}

// Mean average precision of p(suitable) over test contexts that have a suitable grasp, each
// context's AP by datasets::AveragePrecision (the evaluation's own rule, ties included).
double SuitableMap(const ExampleSet& set, const std::vector<size_t>& test, const Eigen::MatrixXd& p) {
  std::map<std::string, std::pair<std::vector<double>, std::vector<bool>>> by_context;
  for (size_t i = 0; i < test.size(); ++i) {
    auto& [scores, relevant] = by_context[set.examples[test[i]].context];
    scores.push_back(p(static_cast<Eigen::Index>(i), kColSuitable));
    relevant.push_back(set.examples[test[i]].label == 1);
  }
  double sum = 0;
  int n = 0;
  for (const auto& [ctx, v] : by_context)
    if (const std::optional<double> ap = datasets::AveragePrecision(v.first, v.second)) {
      sum += *ap;
      ++n;
    }
  return n ? sum / n : 0.0;
}

TEST(Sg14000Model, TrainingConvergesAndIsDeterministic) {
  const ExampleSet* set = Sg14000Set(false);
  CAGE_REQUIRE_DATA(DataDir() + "/labels.csv", "SG14000-R");
  ASSERT_NE(set, nullptr) << "SG14000-R present but not loaded";
  EXPECT_EQ(set->size(), 8960u);
  EXPECT_EQ(set->contexts.size(), 448u);
  auto [train, test] = ContextAwareSplit(*set, 1);
  ModelOptions o;
  TrainSummary summary;
  const auto t0 = std::chrono::steady_clock::now();
  const std::clock_t c0 = std::clock();
  auto model = WideDeepModel::Train(*set, train, o, &summary);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double cpu = double(std::clock() - c0) / CLOCKS_PER_SEC;
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  EXPECT_LT(summary.epoch_loss.back(), 0.7 * summary.epoch_loss.front());
  auto p = (*model)->Predict(*set, test);
  ASSERT_TRUE(p.ok());
  const double map = SuitableMap(*set, test, *p);
  std::printf("SG14000-R context-aware split: %zu train rows, %d epochs in %.3f s (%.3f s CPU); loss %.4f -> %.4f; MAP(suitable) %.4f\n",
              train.size(), o.epochs, secs, cpu, summary.epoch_loss.front(), summary.epoch_loss.back(), map);
  EXPECT_GT(map, 0.5);
  // Same seed, bitwise-identical scores.
  auto again = WideDeepModel::Train(*set, train, o);
  ASSERT_TRUE(again.ok());
  auto p2 = (*again)->Predict(*set, test);
  ASSERT_TRUE(p2.ok());
  EXPECT_TRUE((p->array() == p2->array()).all());
}

TEST(Sg14000Model, HeldOutClassIsOutOfVocabulary) {
  const ExampleSet* set = Sg14000Set(false);
  CAGE_REQUIRE_DATA(DataDir() + "/labels.csv", "SG14000-R");
  ASSERT_NE(set, nullptr) << "SG14000-R present but not loaded";
  std::vector<size_t> train, test;
  for (size_t r = 0; r < set->size(); ++r) (set->object_of(r).object_class == "pan" ? test : train).push_back(r);
  ModelOptions o;
  o.epochs = 5;
  auto model = WideDeepModel::Train(*set, train, o);
  ASSERT_TRUE(model.ok());
  EXPECT_FALSE((*model)->InVocabulary("class", "pan"));
  auto p = (*model)->Predict(*set, test);
  ASSERT_TRUE(p.ok());
  EXPECT_TRUE(p->allFinite());
  auto why = (*model)->Explain(*set, test.front());
  ASSERT_TRUE(why.ok());
  EXPECT_NE(std::find(why->oov.begin(), why->oov.end(), "class=pan"), why->oov.end());
}

}  // namespace
}  // namespace cage::embeddings
