// The class-agnostic head (embeddings/class_agnostic.h) and the model's use of it for a class it
// never saw (ModelOptions::class_agnostic_head).
#include "cage/embeddings/class_agnostic.h"

#include <gtest/gtest.h>

#include <cstring>
#include <numeric>

#include "cage/embeddings/model.h"

namespace cage::embeddings {
namespace {

// Four training classes of four objects and one "mug" object, each with 6 grasps. For pour a
// grasp high on the object (site height > 0) is suitable, for lift one low on it; the class says
// nothing (one label in five goes against the rule). `mug_label` adds one labelled pour context
// on the mug: grasp 0 (low) suitable.
ExampleSet Synthetic(bool mug_label = false) {
  ExampleSet set;
  const char* classes[] = {"bowl", "bottle", "pan", "spatula", "mug"};
  for (int c = 0; c < 5; ++c)
    for (int i = 0; i < (c < 4 ? 4 : 1); ++i) {
      ObjectFeatures o;
      o.object = "cage:obj_" + std::string(classes[c]) + std::to_string(i);
      o.object_class = classes[c];
      o.parts = {{.part = o.object + "_body", .affordance = "w_grasp", .kind = "w_grasp", .material = "plastic"},
                 {.part = o.object + "_top", .affordance = "contain", .kind = "contain", .material = "plastic"}};
      o.dense = {0.1f * c, 0.5f, 0.2f * i, 0.3f, 1.0f + c, 0.05f};
      const int object = static_cast<int>(set.objects.size());
      set.objects.push_back(o);
      for (int g = 0; g < 6; ++g) {
        GraspFeatures gf;
        gf.grasp = o.object + "_grasp_" + std::to_string(g);
        const float height = -0.5f + 0.2f * static_cast<float>(g) + 0.01f * static_cast<float>(c);  // -0.5 .. 0.5
        gf.part = g < 3 ? o.parts[0].part : o.parts[1].part;
        gf.affordance = g < 3 ? "w_grasp" : "contain";
        gf.material = "plastic";
        gf.dense = {0.1f, 0.2f, height, 0.3f, 0.04f + 0.001f * static_cast<float>(g)};
        gf.site = {height, 0.3f, 0.1f * static_cast<float>(g % 2), 0.05f, (i % 2 ? 0.1f : -0.1f)};
        set.grasps.push_back(gf);
      }
      for (const char* task : {"pour", "lift"}) {
        if (c == 4 && !(mug_label && std::string(task) == "pour")) continue;
        ContextGroup ctx;
        ctx.context = std::string("ctx_") + task + "_" + o.object;
        ctx.task = task, ctx.object = object;
        for (int g = 0; g < 6; ++g) {
          if (c == 4 && g != 0) continue;  // the mug's one taught label
          Example e;
          e.context = ctx.context, e.task = task, e.object = object, e.grasp = object * 6 + g;
          const bool high = g >= 3;
          // One label in five goes against the rule (a fixed pattern): the data are not
          // separable, as no real data are, and the fit stays finite.
          const bool against = (i + g + c) % 5 == 0;
          e.label = c == 4 ? 1 : (((std::string(task) == "pour") == high) != against ? 1 : -1);
          ctx.rows.push_back(set.examples.size());
          set.examples.push_back(e);
        }
        set.contexts.push_back(ctx);
      }
    }
  return set;
}

// Rows to score on the mug: one per grasp and task (label unused), appended to the set.
std::vector<size_t> AddMugRows(ExampleSet* set, const std::string& task) {
  std::vector<size_t> rows;
  const int mug = static_cast<int>(set->objects.size()) - 1;
  for (int g = 0; g < 6; ++g) {
    Example e;
    e.context = "ctx_probe_" + task, e.task = task, e.object = mug, e.grasp = mug * 6 + g;
    rows.push_back(set->examples.size());
    set->examples.push_back(e);
  }
  return rows;
}

std::vector<size_t> TrainingRows(const ExampleSet& set) {
  std::vector<size_t> rows(set.size());
  std::iota(rows.begin(), rows.end(), size_t{0});
  return rows;
}

TEST(ClassAgnosticHead, LearnsFromTheSiteAndRanksAClassItNeverSaw) {
  ExampleSet set = Synthetic();
  const std::vector<size_t> train = TrainingRows(set);
  const std::vector<size_t> pour = AddMugRows(&set, "pour"), lift = AddMugRows(&set, "lift");
  auto head = ClassAgnosticHead::Fit(set, train);
  ASSERT_TRUE(head.ok()) << head.status().ToString();
  EXPECT_FALSE(head->Fitted("mug"));
  EXPECT_TRUE(head->Fitted("bowl"));
  EXPECT_EQ(head->calibration_classes(), 4);
  EXPECT_GT(head->calibration_scale(), 0.0);
  // On the mug, for pour every high grasp above every low one, and the other way for lift.
  for (size_t hi = 3; hi < 6; ++hi)
    for (size_t lo = 0; lo < 3; ++lo) {
      EXPECT_GT(head->Suitable(set, pour[hi]), head->Suitable(set, pour[lo])) << hi << " " << lo;
      EXPECT_LT(head->Suitable(set, lift[hi]), head->Suitable(set, lift[lo])) << hi << " " << lo;
    }
  EXPECT_FALSE(ClassAgnosticHead::Fit(set, {}).ok());
  const size_t out_of_range[] = {set.size()};
  EXPECT_FALSE(ClassAgnosticHead::Fit(set, out_of_range).ok());
  EXPECT_FALSE(ClassAgnosticHead::Fit(set, train, {.l2 = -1}).ok());
}

TEST(ClassAgnosticHead, CalibrationIsATemperatureAndTheTermsSumToTheLogit) {
  ExampleSet set = Synthetic();
  const std::vector<size_t> train = TrainingRows(set);
  auto calibrated = ClassAgnosticHead::Fit(set, train);
  auto raw = ClassAgnosticHead::Fit(set, train, {.calibrate = false});
  ASSERT_TRUE(calibrated.ok() && raw.ok());
  EXPECT_EQ(raw->calibration_classes(), 0);
  std::vector<ClassAgnosticHead::Contribution> terms;
  for (size_t r = 0; r < set.size(); ++r) {
    // The same fit, then a positive scale and a bias: the order of the grasps cannot change.
    EXPECT_NEAR(calibrated->Logit(set, r),
                calibrated->calibration_scale() * raw->Logit(set, r) + calibrated->calibration_bias(), 1e-9);
    calibrated->Contributions(set, r, 0, &terms);
    double sum = 0;
    for (const auto& t : terms) sum += t.value;
    EXPECT_NEAR(sum, calibrated->Logit(set, r), 1e-9) << r;
    ASSERT_GE(terms.size(), 2u);
    EXPECT_EQ(terms[terms.size() - 2].feature, "intercept");
    EXPECT_EQ(terms.back().feature, "calibration bias");
  }
  calibrated->Contributions(set, 0, 4, &terms);
  EXPECT_EQ(terms.size(), 4u);
}

TEST(ClassAgnosticHead, RoundTripsAndRefusesDamagedBytes) {
  ExampleSet set = Synthetic(/*mug_label=*/true);
  auto head = ClassAgnosticHead::Fit(set, TrainingRows(set));
  ASSERT_TRUE(head.ok());
  ASSERT_EQ(head->memory_size(), 1u);
  std::string bytes;
  head->Serialize(&bytes);
  auto back = ClassAgnosticHead::Deserialize(bytes);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  for (size_t r = 0; r < set.size(); ++r) EXPECT_EQ(back->Logit(set, r), head->Logit(set, r)) << r;
  EXPECT_EQ(back->memory_size(), 1u);
  for (size_t cut = 0; cut < bytes.size(); cut += 7) {
    auto bad = ClassAgnosticHead::Deserialize(std::string_view(bytes).substr(0, cut));
    ASSERT_FALSE(bad.ok()) << cut;
    EXPECT_EQ(bad.status().code(), StatusCode::kDataLoss) << cut;
  }
  EXPECT_FALSE(ClassAgnosticHead::Deserialize(bytes + "x").ok());
}

TEST(ClassAgnosticHead, OneTaughtLabelMovesTheGraspsNearItNotTheOthers) {
  // The mug holds one label: grasp 0 (low, on the body) suitable for pour, against what the
  // other classes teach. It moves grasp 0 and its neighbour, not the grasps high on the mug.
  ExampleSet without = Synthetic(false), with = Synthetic(true);
  auto before = ClassAgnosticHead::Fit(without, TrainingRows(without));
  auto after = ClassAgnosticHead::Fit(with, TrainingRows(with));
  ASSERT_TRUE(before.ok() && after.ok());
  EXPECT_FALSE(after->Fitted("mug"));  // one context: still scored by the head, with its memory
  const std::vector<size_t> rows_before = AddMugRows(&without, "pour"), rows_after = AddMugRows(&with, "pour");
  // In logits (the head is sure that a low grasp does not suit pouring, p ~ 0.001, so a rise in
  // p says little): the taught grasp by about memory_gain, its neighbours less with distance,
  // the grasps high on the mug barely.
  std::vector<double> rise(6);
  for (size_t g = 0; g < 6; ++g) rise[g] = after->Logit(with, rows_after[g]) - before->Logit(without, rows_before[g]);
  EXPECT_GT(rise[0], 3.0);
  EXPECT_GT(rise[0], rise[1]);
  EXPECT_GT(rise[1], rise[2]);
  for (size_t g = 3; g < 6; ++g) EXPECT_LT(std::abs(rise[g]), 0.5) << g;
  // Another task on the mug is not moved by it.
  const std::vector<size_t> lift_before = AddMugRows(&without, "lift"), lift_after = AddMugRows(&with, "lift");
  for (size_t g = 0; g < 6; ++g)
    EXPECT_LT(std::abs(after->Logit(with, lift_after[g]) - before->Logit(without, lift_before[g])), 0.5) << g;
}

ModelOptions SmallModel(bool head) {
  ModelOptions o;
  o.epochs = 20;
  o.batch_size = 16;
  o.learning_rate = 3e-3;
  o.class_agnostic_head = head;
  return o;
}

TEST(ModelWithHead, ScoresOnlyTheUnfamiliarClassWithTheHeadAndKeepsItInTheFile) {
  ExampleSet set = Synthetic();
  const std::vector<size_t> train = TrainingRows(set);
  const std::vector<size_t> mug = AddMugRows(&set, "pour");
  auto plain = WideDeepModel::Train(set, train, SmallModel(false));
  auto with = WideDeepModel::Train(set, train, SmallModel(true));
  ASSERT_TRUE(plain.ok() && with.ok()) << with.status().ToString();
  ASSERT_NE((*with)->class_agnostic_head(), nullptr);
  EXPECT_EQ((*plain)->class_agnostic_head(), nullptr);
  auto p_plain = (*plain)->Predict(set);
  auto p_with = (*with)->Predict(set);
  ASSERT_TRUE(p_plain.ok() && p_with.ok());
  const ClassAgnosticHead& head = *(*with)->class_agnostic_head();
  for (size_t r = 0; r < set.size(); ++r) {
    const bool unfamiliar = set.object_of(r).object_class == "mug";
    for (int c = 0; c < 3; ++c) {
      if (unfamiliar) continue;
      EXPECT_EQ((*p_with)(r, c), (*p_plain)(r, c)) << r;  // the network alone, bit for bit
    }
    if (unfamiliar) EXPECT_NEAR((*p_with)(r, kColSuitable), head.Suitable(set, r), 1e-12) << r;
    EXPECT_NEAR(p_with->row(r).sum(), 1.0, 1e-6) << r;
  }
  // The file: version 3 without a head (as before), 4 with it; the head survives the trip.
  const std::string a = (*plain)->Serialize(), b = (*with)->Serialize();
  uint32_t va, vb;
  std::memcpy(&va, a.data() + 8, 4);
  std::memcpy(&vb, b.data() + 8, 4);
  EXPECT_EQ(va, 3u);
  EXPECT_EQ(vb, 4u);
  auto loaded = WideDeepModel::Deserialize(b);
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  ASSERT_NE((*loaded)->class_agnostic_head(), nullptr);
  EXPECT_TRUE((*loaded)->options().class_agnostic_head);
  auto p_loaded = (*loaded)->Predict(set);
  ASSERT_TRUE(p_loaded.ok());
  EXPECT_EQ(*p_loaded, *p_with);
  // Explained by the head: its terms, the network's p beside.
  auto scored = (*with)->Score(set);
  ASSERT_TRUE(scored.ok());
  auto explained = (*with)->Explain(set, *scored, std::span<const size_t>(mug).first(1));
  ASSERT_TRUE(explained.ok()) << explained.status().ToString();
  const ScoreBreakdown& e = explained->front();
  EXPECT_TRUE(e.class_agnostic);
  EXPECT_NEAR(e.probabilities(kColSuitable), head.Suitable(set, mug[0]), 1e-6);
  EXPECT_NEAR(e.network_suitable, (*p_plain)(mug[0], kColSuitable), 1e-6);
  ASSERT_FALSE(e.wide_terms.empty());
  EXPECT_EQ(e.wide_terms.back().feature, "calibration bias");
  EXPECT_TRUE(e.parts.empty());
  auto familiar = (*with)->Explain(set, *scored, std::span<const size_t>(train).first(1));
  ASSERT_TRUE(familiar.ok());
  EXPECT_FALSE(familiar->front().class_agnostic);
}

TEST(ModelWithHead, AModelThatDoesNotReadTheObjectDescriptorSaysSoAfterLoading) {
  ExampleSet set = Synthetic();
  ModelOptions o = SmallModel(true);
  o.ignore_object_descriptor = true;
  auto model = WideDeepModel::Train(set, o);
  ASSERT_TRUE(model.ok());
  auto loaded = WideDeepModel::Deserialize((*model)->Serialize());
  ASSERT_TRUE(loaded.ok());
  EXPECT_TRUE((*loaded)->options().ignore_object_descriptor);
  // Changing the object's descriptor changes nothing the network reads.
  ExampleSet other = set;
  for (ObjectFeatures& obj : other.objects)
    for (float& v : obj.dense) v += 10.0f;
  ModelOptions without_head = o;
  without_head.class_agnostic_head = false;
  auto network = WideDeepModel::Train(set, without_head);
  ASSERT_TRUE(network.ok());
  EXPECT_EQ(*(*network)->Predict(set), *(*network)->Predict(other));
}

}  // namespace
}  // namespace cage::embeddings
