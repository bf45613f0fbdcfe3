#include "cage/embeddings/model.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numeric>

#include "model_file_util.h"
#include "toy_graph.h"

namespace cage::embeddings {
namespace {

using testing::BuildToyGraph;

ExampleSet ToySet(int grasps_per_part = 3) {
  auto store = kg::TripleStore::InMemory();
  BuildToyGraph(*store, grasps_per_part);
  auto set = ExtractExamples(*store);
  EXPECT_TRUE(set.ok()) << set.status().ToString();
  return std::move(set).value();
}

ModelOptions ToyOptions(int epochs = 150) {
  ModelOptions o;
  o.epochs = epochs;
  o.batch_size = 16;
  o.learning_rate = 3e-3;
  return o;
}

double Accuracy(const Eigen::MatrixXd& p, const ExampleSet& set, std::span<const size_t> rows) {
  size_t right = 0;
  for (size_t i = 0; i < rows.size(); ++i) {
    Eigen::Index best;
    p.row(static_cast<Eigen::Index>(i)).maxCoeff(&best);
    right += best == set.examples[rows[i]].label + 1;
  }
  return double(right) / rows.size();
}

std::vector<size_t> AllRows(const ExampleSet& set) {
  std::vector<size_t> rows(set.size());
  std::iota(rows.begin(), rows.end(), size_t{0});
  return rows;
}

TEST(WideDeepModel, TrainingConvergesOnToyGraph) {
  const ExampleSet set = ToySet();
  TrainSummary summary;
  int callbacks = 0;
  auto model = WideDeepModel::Train(set, ToyOptions(), &summary, [&](int epoch, double loss) {
    ++callbacks;
    EXPECT_TRUE(std::isfinite(loss));
  });
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  EXPECT_EQ(callbacks, 150);
  ASSERT_EQ(summary.epoch_loss.size(), 150u);
  EXPECT_LT(summary.epoch_loss.back(), 0.5 * summary.epoch_loss.front());
  auto p = (*model)->Predict(set);
  ASSERT_TRUE(p.ok());
  const auto rows = AllRows(set);
  EXPECT_GE(Accuracy(*p, set, rows), 0.9);
  for (Eigen::Index i = 0; i < p->rows(); ++i) EXPECT_NEAR(p->row(i).sum(), 1.0, 1e-5);
}

TEST(WideDeepModel, GeneralisesToAHeldOutObject) {
  const ExampleSet set = ToySet();
  std::vector<size_t> train, test;
  for (size_t r = 0; r < set.size(); ++r) (set.object_of(r).object == "cage:mug_2" ? test : train).push_back(r);
  auto model = WideDeepModel::Train(set, train, ToyOptions());
  ASSERT_TRUE(model.ok());
  auto p = (*model)->Predict(set, test);
  ASSERT_TRUE(p.ok());
  EXPECT_GE(Accuracy(*p, set, test), 0.8);
}

TEST(WideDeepModel, SameSeedGivesBitwiseIdenticalScores) {
  const ExampleSet set = ToySet(2);
  ModelOptions o = ToyOptions(30);
  auto a = WideDeepModel::Train(set, o), b = WideDeepModel::Train(set, o);
  ASSERT_TRUE(a.ok() && b.ok());
  auto pa = (*a)->Predict(set), pb = (*b)->Predict(set);
  ASSERT_TRUE(pa.ok() && pb.ok());
  EXPECT_TRUE((pa->array() == pb->array()).all());
  EXPECT_EQ((*a)->Serialize(), (*b)->Serialize());
  o.seed = 2;
  auto c = WideDeepModel::Train(set, o);
  ASSERT_TRUE(c.ok());
  auto pc = (*c)->Predict(set);
  EXPECT_FALSE((pa->array() == pc->array()).all());
}

TEST(WideDeepModel, SaveLoadRoundTripGivesIdenticalScores) {
  const ExampleSet set = ToySet(2);
  ModelOptions o = ToyOptions(20);
  o.pooling = Pooling::kMax;
  o.crosses = {Cross::kTaskXGraspAffordance, Cross::kClassXGraspAffordance};
  auto model = WideDeepModel::Train(set, o);
  ASSERT_TRUE(model.ok());
  const std::string path = std::string(CAGE_BINARY_DIR) + "/tests/roundtrip_model.cage";
  ASSERT_TRUE((*model)->Save(path).ok());
  auto loaded = WideDeepModel::Load(path);
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  auto p1 = (*model)->Predict(set), p2 = (*loaded)->Predict(set);
  ASSERT_TRUE(p1.ok() && p2.ok());
  EXPECT_TRUE((p1->array() == p2->array()).all());
  EXPECT_EQ((*loaded)->options().pooling, Pooling::kMax);
  EXPECT_EQ((*loaded)->options().crosses.size(), 2u);
  EXPECT_EQ((*loaded)->parameter_count(), (*model)->parameter_count());
  EXPECT_TRUE((*loaded)->InVocabulary("task", "pour"));
  EXPECT_FALSE((*loaded)->InVocabulary("task", "juggle"));
  std::filesystem::remove(path);
}

TEST(WideDeepModel, BadModelFilesFailWithClearMessages) {
  const ExampleSet set = ToySet(1);
  auto model = WideDeepModel::Train(set, ToyOptions(2));
  ASSERT_TRUE(model.ok());
  const std::string bytes = (*model)->Serialize();

  auto truncated = WideDeepModel::Deserialize(std::string_view(bytes).substr(0, bytes.size() - 9));
  EXPECT_EQ(truncated.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(truncated.status().message().find("truncated"), std::string::npos) << truncated.status().message();

  std::string corrupt = bytes;
  corrupt[corrupt.size() / 2] ^= 0x5a;
  auto c = WideDeepModel::Deserialize(corrupt);
  EXPECT_EQ(c.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(c.status().message().find("checksum"), std::string::npos) << c.status().message();

  std::string other_version = bytes;
  other_version[8] = 99;  // the version follows the 8-byte magic
  EXPECT_EQ(WideDeepModel::Deserialize(other_version).status().code(), StatusCode::kFailedPrecondition);

  EXPECT_EQ(WideDeepModel::Deserialize("hello world, not a model").status().code(), StatusCode::kParseError);
  EXPECT_EQ(WideDeepModel::Deserialize("").status().code(), StatusCode::kParseError);

  const std::string path = std::string(CAGE_BINARY_DIR) + "/tests/truncated_model.cage";
  {
    std::ofstream out(path, std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size() / 3));
  }
  auto from_file = WideDeepModel::Load(path);
  EXPECT_EQ(from_file.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(from_file.status().message().find(path), std::string::npos) << "the message must name the file";
  std::filesystem::remove(path);
  EXPECT_EQ(WideDeepModel::Load(path).status().code(), StatusCode::kNotFound);
}

TEST(WideDeepModel, SerializeFramesItsPayloadWithTheOneModelFileWriter) {
  auto model = WideDeepModel::Train(ToySet(1), ToyOptions(2));
  ASSERT_TRUE(model.ok());
  const std::string bytes = (*model)->Serialize();
  auto frame = OpenModelFile(bytes);
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  EXPECT_EQ(frame->version, 3u) << "a model without a class-agnostic head is written as version 3";
  EXPECT_EQ(SealModelFile(frame->version, frame->payload), bytes);
  EXPECT_EQ(OpenModelFile(std::string_view(bytes).substr(1)).status().code(), StatusCode::kParseError);
  std::string flipped = bytes;
  flipped.back() ^= 1;
  EXPECT_EQ(OpenModelFile(flipped).status().message(), "model file corrupt: checksum mismatch");
}

TEST(WideDeepModel, NonFiniteWeightsInAModelFileAreDataLoss) {
  const ExampleSet set = ToySet(1);
  auto model = WideDeepModel::Train(set, ToyOptions(2));
  ASSERT_TRUE(model.ok());
  const std::string file = (*model)->Serialize();
  // The last 4 payload bytes are the last weight (a float); make it NaN and seal it again.
  std::string payload(testing::ModelFilePayload(file));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(payload.data() + payload.size() - 4, &nan, 4);
  const std::string bytes = testing::SealModelPayload(file, payload);
  auto loaded = WideDeepModel::Deserialize(bytes);
  ASSERT_FALSE(loaded.ok());
  EXPECT_EQ(loaded.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(loaded.status().message().find("non-finite"), std::string::npos) << loaded.status().message();
}

// A fuzzed model file (tests/fuzz/corpus/fuzz_model/non_finite_prediction): every weight is
// finite, so it loads, but they overflow the forward pass. Predict, Score and Explain say so
// (data_loss) instead of returning NaN probabilities.
TEST(WideDeepModel, WeightsThatOverflowThePassAreDataLossNotNanScores) {
  const ExampleSet set = ToySet(2);
  std::ifstream in(std::string(CAGE_SOURCE_DIR) + "/tests/fuzz/corpus/fuzz_model/non_finite_prediction", std::ios::binary);
  const std::string input((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  ASSERT_GT(input.size(), 1u);
  ASSERT_TRUE(input[0] & 1) << "fuzz_model seals a payload when the first byte is odd";
  auto trained = WideDeepModel::Train(set, ToyOptions(1));
  ASSERT_TRUE(trained.ok());
  const std::string bytes = testing::SealModelPayload((*trained)->Serialize(), std::string_view(input).substr(1));
  auto model = WideDeepModel::Deserialize(bytes);
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  auto p = (*model)->Predict(set);
  ASSERT_FALSE(p.ok()) << "a prediction came back: finite " << p->allFinite();
  EXPECT_EQ(p.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(p.status().message().find("the model's weights overflow"), std::string::npos) << p.status().message();
  auto scored = (*model)->Score(set);
  ASSERT_FALSE(scored.ok());
  EXPECT_EQ(scored.status().code(), StatusCode::kDataLoss);
  auto why = (*model)->Explain(set, 0);
  ASSERT_FALSE(why.ok());
  EXPECT_EQ(why.status().code(), StatusCode::kDataLoss);
}

TEST(WideDeepModel, TrainingThatDivergesIsAnErrorNotANanModel) {
  const ExampleSet set = ToySet(1);
  ModelOptions o = ToyOptions(20);
  o.learning_rate = 1e30;  // valid (finite, > 0) but absurd: the loss overflows
  auto model = WideDeepModel::Train(set, o);
  ASSERT_FALSE(model.ok());
  EXPECT_EQ(model.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(model.status().message().find("diverged"), std::string::npos) << model.status().message();
}

TEST(WideDeepModel, OutOfVocabularyIsFlaggedNotFatal) {
  const ExampleSet set = ToySet(2);
  std::vector<size_t> train, test;
  for (size_t r = 0; r < set.size(); ++r) (set.examples[r].task == "handover" ? test : train).push_back(r);
  auto model = WideDeepModel::Train(set, train, ToyOptions(20));
  ASSERT_TRUE(model.ok());
  EXPECT_FALSE((*model)->InVocabulary("task", "handover"));
  auto p = (*model)->Predict(set, test);
  ASSERT_TRUE(p.ok());
  EXPECT_TRUE(p->allFinite());
  for (Eigen::Index i = 0; i < p->rows(); ++i) EXPECT_NEAR(p->row(i).sum(), 1.0, 1e-5);
  auto why = (*model)->Explain(set, test.front());
  ASSERT_TRUE(why.ok());
  EXPECT_NE(std::find(why->oov.begin(), why->oov.end(), "task=handover"), why->oov.end());
  bool oov_term = false;
  for (const WideTerm& t : why->wide_terms) oov_term |= t.oov && t.feature == "task=<oov>";
  // The OOV weight is trained (oov_rate > 0), so it is not an all-zero row either.
  auto all = (*model)->Explain(set, test.front(), 100);
  ASSERT_TRUE(all.ok());
  for (const WideTerm& t : all->wide_terms) oov_term |= t.oov && t.feature == "task=<oov>";
  EXPECT_TRUE(oov_term);
}

TEST(WideDeepModel, PartEffectsEqualLeavingThePartOut) {
  ExampleSet set = ToySet(2);
  auto model = WideDeepModel::Train(set, ToyOptions(60));
  ASSERT_TRUE(model.ok());
  const size_t row = 0;
  auto why = (*model)->Explain(set, row);
  ASSERT_TRUE(why.ok());
  ASSERT_FALSE(why->parts.empty());
  auto p = (*model)->Predict(set);
  ASSERT_TRUE(p.ok());
  EXPECT_NEAR(why->probabilities(kColSuitable), (*p)(row, kColSuitable), 1e-6);
  EXPECT_NEAR((why->wide_logits + why->deep_logits - (why->wide_logits + why->deep_logits).maxCoeff() * Eigen::Vector3d::Ones())
                  .array().exp().matrix().normalized().norm(), 1.0, 1e-9);
  // Remove the top-contributing part from the object for real and score again.
  const PartEffect top = why->parts.front();
  const std::string top_part(top.part);  // top.part views the set's string, which the erase moves
  ObjectFeatures& object = set.objects[set.examples[row].object];
  const size_t before = object.parts.size();
  object.parts.erase(std::remove_if(object.parts.begin(), object.parts.end(),
                                    [&](const PartFeature& pf) { return pf.part == top_part; }),
                     object.parts.end());
  ASSERT_EQ(object.parts.size(), before - 1);
  const size_t one[] = {row};
  auto without = (*model)->Predict(set, one);
  ASSERT_TRUE(without.ok());
  EXPECT_NEAR((*without)(0, kColSuitable), top.p_suitable_without, 1e-6);
  EXPECT_NEAR(why->probabilities(kColSuitable) - (*without)(0, kColSuitable), top.delta, 1e-6);
  for (size_t i = 1; i < why->parts.size(); ++i) EXPECT_GE(why->parts[i - 1].delta, why->parts[i].delta);
}

// Explaining rows from Score's batch (the ranker's path: one forward pass, all the
// leave-one-part-out rows in one batch) gives each row's one-row explanation.
TEST(WideDeepModel, ExplainFromTheScoredBatchEqualsExplainingEachRow) {
  const ExampleSet set = ToySet(2);
  std::vector<size_t> train, rows;
  for (size_t r = 0; r < set.size(); ++r) (r % 3 ? train : rows).push_back(r);
  auto model = WideDeepModel::Train(set, train, ToyOptions(40));
  ASSERT_TRUE(model.ok());
  auto scored = (*model)->Score(set);
  ASSERT_TRUE(scored.ok());
  auto p = (*model)->Predict(set);
  ASSERT_TRUE(p.ok());
  EXPECT_TRUE(scored->probabilities().isApprox(*p, 1e-6));
  std::reverse(rows.begin(), rows.end());  // any order, breakdowns in that order
  auto batch = (*model)->Explain(set, *scored, rows, 4);
  ASSERT_TRUE(batch.ok()) << batch.status().ToString();
  ASSERT_EQ(batch->size(), rows.size());
  size_t parts = 0;
  for (size_t i = 0; i < rows.size(); ++i) {
    auto one = (*model)->Explain(set, rows[i], 4);
    ASSERT_TRUE(one.ok());
    const ScoreBreakdown& b = (*batch)[i];
    EXPECT_TRUE(b.probabilities.isApprox(one->probabilities, 1e-5)) << rows[i];
    EXPECT_TRUE(b.wide_logits.isApprox(one->wide_logits, 1e-5)) << rows[i];
    EXPECT_TRUE(b.deep_logits.isApprox(one->deep_logits, 1e-5)) << rows[i];
    EXPECT_EQ(b.oov, one->oov);
    EXPECT_EQ(b.missing, one->missing);
    ASSERT_EQ(b.wide_terms.size(), one->wide_terms.size());
    for (size_t k = 0; k < b.wide_terms.size(); ++k) {
      EXPECT_EQ(b.wide_terms[k].feature, one->wide_terms[k].feature);
      EXPECT_EQ(b.wide_terms[k].weight, one->wide_terms[k].weight);
    }
    ASSERT_EQ(b.parts.size(), one->parts.size());
    for (size_t k = 0; k < b.parts.size(); ++k) {
      EXPECT_NEAR(b.parts[k].p_suitable_without, one->parts[k].p_suitable_without, 1e-5);
      EXPECT_NEAR(b.parts[k].delta, one->parts[k].delta, 1e-5);
    }
    parts += b.parts.size();
  }
  EXPECT_GT(parts, 0u) << "the toy objects have parts: leave-one-part-out rows were computed";
  const size_t outside[] = {set.size()};
  EXPECT_EQ((*model)->Explain(set, *scored, outside).status().code(), StatusCode::kInvalidArgument);
  ExampleSet fewer = set;
  fewer.examples.pop_back();
  EXPECT_EQ((*model)->Explain(fewer, *scored, rows).status().code(), StatusCode::kInvalidArgument);
}

// Rows with the same network inputs (here: a copy of a row, as alike grasps on one part of a
// model that reads no descriptor are) share their leave-one-part-out rows: their part effects
// are the same to the bit and are those of explaining the row alone; rows in between that differ
// keep their own.
TEST(WideDeepModel, RowsWithTheSameInputsShareTheirPartEffects) {
  ExampleSet set = ToySet(2);
  std::vector<size_t> train;
  for (size_t r = 0; r < set.size(); ++r)
    if (r % 3) train.push_back(r);
  auto model = WideDeepModel::Train(set, train, ToyOptions(40));
  ASSERT_TRUE(model.ok());
  const size_t original = 0, other = 1, copy = set.size();
  set.examples.push_back(set.examples[original]);
  auto scored = (*model)->Score(set);
  ASSERT_TRUE(scored.ok());
  const size_t rows[] = {original, other, copy};
  auto batch = (*model)->Explain(set, *scored, rows, 4);
  ASSERT_TRUE(batch.ok()) << batch.status().ToString();
  ASSERT_EQ(batch->size(), 3u);
  const ScoreBreakdown &a = (*batch)[0], &between = (*batch)[1], &b = (*batch)[2];
  ASSERT_FALSE(a.parts.empty());
  ASSERT_EQ(a.parts.size(), b.parts.size());
  auto alone = (*model)->Explain(set, original, 4);
  auto other_alone = (*model)->Explain(set, other, 4);
  ASSERT_TRUE(alone.ok() && other_alone.ok());
  for (size_t k = 0; k < a.parts.size(); ++k) {
    EXPECT_EQ(a.parts[k].part, b.parts[k].part);
    EXPECT_EQ(a.parts[k].p_suitable_without, b.parts[k].p_suitable_without);
    EXPECT_NEAR(a.parts[k].p_suitable_without, alone->parts[k].p_suitable_without, 1e-5);
  }
  ASSERT_EQ(between.parts.size(), other_alone->parts.size());
  for (size_t k = 0; k < between.parts.size(); ++k)
    EXPECT_NEAR(between.parts[k].p_suitable_without, other_alone->parts[k].p_suitable_without, 1e-5);
}

// Explain into a vector that held other breakdowns (a ranker keeps one per thread) gives what
// a fresh Explain gives, to the bit.
TEST(WideDeepModel, ExplainIntoReusedBreakdownsEqualsAFreshExplain) {
  const ExampleSet set = ToySet(2);
  std::vector<size_t> train, all, some;
  for (size_t r = 0; r < set.size(); ++r) {
    (r % 3 ? train : some).push_back(r);
    all.push_back(r);
  }
  auto model = WideDeepModel::Train(set, train, ToyOptions(40));
  ASSERT_TRUE(model.ok());
  auto scored = (*model)->Score(set);
  ASSERT_TRUE(scored.ok());
  std::vector<ScoreBreakdown> reused;
  ASSERT_TRUE((*model)->Explain(set, *scored, all, 8, &reused).ok());
  ASSERT_EQ(reused.size(), all.size());
  std::reverse(some.begin(), some.end());
  ASSERT_TRUE((*model)->Explain(set, *scored, some, 3, &reused).ok());
  auto fresh = (*model)->Explain(set, *scored, some, 3);
  ASSERT_TRUE(fresh.ok());
  ASSERT_EQ(reused.size(), fresh->size());
  size_t parts = 0;
  for (size_t i = 0; i < some.size(); ++i) {
    const ScoreBreakdown &a = reused[i], &b = (*fresh)[i];
    EXPECT_EQ(a.probabilities, b.probabilities) << some[i];
    EXPECT_EQ(a.wide_logits, b.wide_logits);
    EXPECT_EQ(a.deep_logits, b.deep_logits);
    EXPECT_EQ(a.oov, b.oov);
    EXPECT_EQ(a.missing, b.missing);
    ASSERT_EQ(a.wide_terms.size(), b.wide_terms.size());
    EXPECT_LE(a.wide_terms.size(), 3u);
    for (size_t k = 0; k < a.wide_terms.size(); ++k) {
      EXPECT_EQ(a.wide_terms[k].feature, b.wide_terms[k].feature);
      EXPECT_EQ(a.wide_terms[k].weight, b.wide_terms[k].weight);
      EXPECT_EQ(a.wide_terms[k].oov, b.wide_terms[k].oov);
    }
    ASSERT_EQ(a.parts.size(), b.parts.size());
    for (size_t k = 0; k < a.parts.size(); ++k) {
      EXPECT_EQ(a.parts[k].part, b.parts[k].part);
      EXPECT_EQ(a.parts[k].p_suitable_without, b.parts[k].p_suitable_without);
      EXPECT_EQ(a.parts[k].delta, b.parts[k].delta);
    }
    parts += a.parts.size();
  }
  EXPECT_GT(parts, 0u);
}

TEST(WideDeepModel, WideTermsExplainTheWideLogits) {
  const ExampleSet set = ToySet(2);
  ModelOptions o = ToyOptions(40);
  o.wide_only = true;
  auto model = WideDeepModel::Train(set, o);
  ASSERT_TRUE(model.ok());
  auto why = (*model)->Explain(set, 3, 100);
  ASSERT_TRUE(why.ok());
  EXPECT_TRUE(why->deep_logits.isZero());
  EXPECT_TRUE(why->parts.empty());
  // Without a wide bias the terms sum to logit(suitable) - mean(other logits).
  double sum = 0;
  for (const WideTerm& t : why->wide_terms) sum += t.weight;
  const Eigen::Vector3d& w = why->wide_logits;
  const double margin = w(2) - 0.5 * (w(0) + w(1));
  // The bias is the remainder; it is shared by all rows, so compare two rows' differences.
  auto why2 = (*model)->Explain(set, 40, 100);
  ASSERT_TRUE(why2.ok());
  double sum2 = 0;
  for (const WideTerm& t : why2->wide_terms) sum2 += t.weight;
  const Eigen::Vector3d& w2 = why2->wide_logits;
  EXPECT_NEAR(sum - sum2, margin - (w2(2) - 0.5 * (w2(0) + w2(1))), 1e-4);
  for (size_t i = 1; i < why->wide_terms.size(); ++i)
    EXPECT_GE(std::abs(why->wide_terms[i - 1].weight), std::abs(why->wide_terms[i].weight));
}

TEST(WideDeepModel, EveryAblationTrainsAndDiffers) {
  const ExampleSet set = ToySet(1);
  std::set<size_t> counts;
  for (const char* ab : {"none", "wide_only", "deep_only", "no_state", "no_task", "no_part_pooling", "no_dense"}) {
    ModelOptions o = ToyOptions(3);
    ASSERT_TRUE(ApplyAblation(ab, &o).ok()) << ab;
    auto model = WideDeepModel::Train(set, o);
    ASSERT_TRUE(model.ok()) << ab << ": " << model.status().ToString();
    auto p = (*model)->Predict(set);
    ASSERT_TRUE(p.ok()) << ab;
    EXPECT_TRUE(p->allFinite()) << ab;
    counts.insert((*model)->parameter_count());
    auto why = (*model)->Explain(set, 0);
    ASSERT_TRUE(why.ok()) << ab;
  }
  EXPECT_EQ(counts.size(), 7u) << "every ablation changes the parameter count";
  ModelOptions o;
  EXPECT_EQ(ApplyAblation("no_brain", &o).code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(ApplyAblation("no-state", &o).ok());
  EXPECT_TRUE(o.no_state);
  // The evaluation's method names are the same ablations (one table, no translation).
  for (auto [method, ablation] : {std::pair{"wd", "none"}, {"wide", "wide_only"}, {"deep", "deep_only"},
                                  {"no_pooling", "no_part_pooling"}, {"no_dense", "no_dense"}}) {
    ModelOptions by_method, by_name;
    ASSERT_TRUE(ApplyAblation(method, &by_method).ok()) << method;
    ASSERT_TRUE(ApplyAblation(ablation, &by_name).ok()) << ablation;
    EXPECT_EQ(by_method.Summary(), by_name.Summary()) << method;
  }
}

TEST(WideDeepModel, InvalidOptionsAndRowsAreErrors) {
  const ExampleSet set = ToySet(1);
  ModelOptions o;
  o.dropout = 1.5;
  EXPECT_EQ(WideDeepModel::Train(set, o).status().code(), StatusCode::kInvalidArgument);
  o = ModelOptions{};
  o.wide_only = o.deep_only = true;
  EXPECT_EQ(o.Validate().code(), StatusCode::kInvalidArgument);
  const size_t bad[] = {set.size() + 3};
  EXPECT_EQ(WideDeepModel::Train(set, bad, ModelOptions{}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(WideDeepModel::Train(set, std::span<const size_t>(), ModelOptions{}).status().code(),
            StatusCode::kInvalidArgument);
}

TEST(WideDeepModel, GraspDescriptorDimsAreRecordedInTheModelFile) {
  auto store = kg::TripleStore::InMemory();
  BuildToyGraph(*store, 1);
  auto set = ExtractExamples(*store, {.grasp_descriptor_dims = 2});
  ASSERT_TRUE(set.ok());
  auto model = WideDeepModel::Train(*set, ToyOptions(2));
  ASSERT_TRUE(model.ok());
  EXPECT_EQ((*model)->features().grasp_descriptor_dims, 2);
  auto loaded = WideDeepModel::Deserialize((*model)->Serialize());
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  EXPECT_EQ((*loaded)->features().grasp_descriptor_dims, 2);
  // The model reads 2 values per grasp: a walk with all 3 no longer fits.
  auto full = ExtractExamples(*store, {.grasp_descriptor_dims = 0});
  ASSERT_TRUE(full.ok());
  EXPECT_EQ((*loaded)->Predict(*full).status().code(), StatusCode::kInvalidArgument);
  auto same = ExtractExamples(*store, (*loaded)->features());
  ASSERT_TRUE(same.ok());
  auto p1 = (*model)->Predict(*set), p2 = (*loaded)->Predict(*same);
  ASSERT_TRUE(p1.ok() && p2.ok());
  EXPECT_TRUE((p1->array() == p2->array()).all());
  ModelOptions bad = ToyOptions(1);
  bad.features.grasp_descriptor_dims = -1;
  EXPECT_EQ(bad.Validate().code(), StatusCode::kInvalidArgument);
}

TEST(WideDeepModel, DescriptorSizeMismatchIsAnErrorAndMissingIsFlagged) {
  ExampleSet set = ToySet(1);
  auto model = WideDeepModel::Train(set, ToyOptions(2));
  ASSERT_TRUE(model.ok());
  set.grasps[set.examples[0].grasp].dense = {1, 2, 3, 4, 5};
  const size_t one[] = {0};
  EXPECT_EQ((*model)->Predict(set, one).status().code(), StatusCode::kInvalidArgument);
  set.grasps[set.examples[0].grasp].dense.clear();
  auto p = (*model)->Predict(set, one);
  ASSERT_TRUE(p.ok());
  EXPECT_TRUE(p->allFinite());
  auto why = (*model)->Explain(set, 0);
  ASSERT_TRUE(why.ok());
  EXPECT_NE(std::find(why->missing.begin(), why->missing.end(), "grasp descriptor"), why->missing.end());
  set.grasps[set.examples[0].grasp].dense = {std::nanf(""), 0, 0};
  p = (*model)->Predict(set, one);
  ASSERT_TRUE(p.ok());
  EXPECT_TRUE(p->allFinite());
}

}  // namespace
}  // namespace cage::embeddings
