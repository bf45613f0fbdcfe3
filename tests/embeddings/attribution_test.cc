// Exact attributions (embeddings/attribution.h): the rescale rule on a hand-built network,
// completeness to 1e-6 on the toy graph for every network shape the options make (and which
// method explains it), on random SG14000-R rows (skipped with a message without the
// data), and for the class-agnostic head's rows; contrast sums; the erasure evaluation's ends.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <set>

#include "cage/datasets/sg14000.h"
#include "attribution_internal.h"
#include "cage/embeddings/attribution.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/vocabulary.h"
#include "test_data.h"
#include "toy_graph.h"

namespace cage::embeddings {
namespace {

double LogOdds(double p) { return std::log(p) - std::log1p(-p); }

// Checks every row of `set`: the groups sum to logit - baseline_logit within 1e-6, the logit is
// the model's own log-odds (float rounding apart), keeping every group gives the row's
// probabilities and keeping none the baseline's.
void ExpectComplete(const WideDeepModel& model, const ExampleSet& set, std::span<const size_t> rows, const std::string& what) {
  auto scored = model.Score(set);
  ASSERT_TRUE(scored.ok()) << scored.status().ToString();
  std::vector<Attribution> out;
  ASSERT_TRUE(model.Attribute(set, *scored, rows, &out).ok());
  ASSERT_EQ(out.size(), rows.size());
  double worst = 0;
  for (size_t i = 0; i < rows.size(); ++i) {
    const Attribution& a = out[i];
    double sum = 0;
    for (const InputAttribution& g : a.groups) sum += g.value_attribution;
    worst = std::max(worst, std::abs(sum - (a.logit - a.baseline_logit)));
    ASSERT_NEAR(sum, a.logit - a.baseline_logit, 1e-6) << what << " row " << rows[i];
    const double p = scored->probabilities()(static_cast<Eigen::Index>(rows[i]), kColSuitable);
    if (p > 1e-5 && p < 1 - 1e-5) EXPECT_NEAR(a.logit, LogOdds(p), 2e-3 * (1 + std::abs(a.logit))) << what << " row " << rows[i];
    std::vector<double> keep(a.groups.size(), 1.0);
    auto all = model.ProbabilitiesKeeping(set, *scored, rows[i], a, keep);
    ASSERT_TRUE(all.ok());
    EXPECT_NEAR(LogOdds((*all)(kColSuitable)), a.logit, 1e-9 * (1 + std::abs(a.logit)));
    std::fill(keep.begin(), keep.end(), 0.0);
    auto none = model.ProbabilitiesKeeping(set, *scored, rows[i], a, keep);
    ASSERT_TRUE(none.ok());
    EXPECT_NEAR(LogOdds((*none)(kColSuitable)), a.baseline_logit, 1e-9 * (1 + std::abs(a.baseline_logit)));
  }
  std::printf("%s: %zu rows, largest |sum - (F - F0)| %.2e\n", what.c_str(), rows.size(), worst);
}

std::vector<size_t> AllRows(const ExampleSet& set) {
  std::vector<size_t> rows(set.size());
  for (size_t i = 0; i < rows.size(); ++i) rows[i] = i;
  return rows;
}

// The toy graph's examples, a model trained on them for `epochs` (default options otherwise)
// and its scored batch: what the toy tests below attribute.
struct TrainedToy {
  std::unique_ptr<kg::TripleStore> store = kg::TripleStore::InMemory();
  ExampleSet set;
  std::unique_ptr<WideDeepModel> model;
  ScoredBatch scored;
};
void TrainToy(int epochs, TrainedToy* toy) {
  testing::BuildToyGraph(*toy->store);
  auto set = ExtractExamples(*toy->store);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  toy->set = std::move(*set);
  ModelOptions options;
  options.epochs = epochs;
  auto model = WideDeepModel::Train(toy->set, options);
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  toy->model = std::move(*model);
  auto scored = toy->model->Score(toy->set);
  ASSERT_TRUE(scored.ok()) << scored.status().ToString();
  toy->scored = std::move(*scored);
}

TEST(Attribution, SumsToTheLogitDifferenceForEveryNetworkShape) {
  auto store = kg::TripleStore::InMemory();
  testing::BuildToyGraph(*store);
  auto set = ExtractExamples(*store);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  struct Variant {
    std::string name;
    std::function<void(ModelOptions*)> set;
  };
  const std::vector<Variant> variants = {
      {"default", [](ModelOptions*) {}},
      {"max pooling", [](ModelOptions* o) { o->pooling = Pooling::kMax; }},
      {"no hidden layers", [](ModelOptions* o) { o->hidden.clear(); }},
      {"three hidden layers", [](ModelOptions* o) { o->hidden = {16, 8, 8}; }},
      {"wide only", [](ModelOptions* o) { ASSERT_TRUE(ApplyAblation("wide_only", o).ok()); }},
      {"deep only", [](ModelOptions* o) { ASSERT_TRUE(ApplyAblation("deep_only", o).ok()); }},
      {"no part pooling", [](ModelOptions* o) { ASSERT_TRUE(ApplyAblation("no_part_pooling", o).ok()); }},
      {"no state", [](ModelOptions* o) { ASSERT_TRUE(ApplyAblation("no_state", o).ok()); }},
  };
  for (const Variant& v : variants) {
    ModelOptions options;
    options.epochs = 30;
    v.set(&options);
    auto model = WideDeepModel::Train(*set, options);
    ASSERT_TRUE(model.ok()) << v.name << ": " << model.status().ToString();
    const std::vector<size_t> rows = AllRows(*set);
    ExpectComplete(**model, *set, rows, "toy, " + v.name);
    // The method: integrated gradients (their linear pieces counted) for max pooling only, the
    // rescale rule (no pieces) otherwise.
    auto scored = (*model)->Score(*set);
    ASSERT_TRUE(scored.ok());
    std::vector<Attribution> out;
    ASSERT_TRUE((*model)->Attribute(*set, *scored, rows, &out).ok());
    for (const Attribution& a : out)
      if (!a.class_agnostic) EXPECT_EQ(a.segments > 0, v.name == "max pooling") << v.name;
  }
}

// DeepLIFT's rescale rule on a network small enough to do by hand: two first-layer units, one
// crossing zero between the ends (its multiplier 1/2), one positive at both (1); the logits
// (0, 0, 3 relu(z0) - 2 relu(z1)) make F = l2 - log 2, so F's change is l2's.
TEST(Attribution, RescaleRuleOnAHandBuiltNetwork) {
  using namespace attribution_internal;
  NetD net;
  net.deep = true;
  net.h1 = 2;
  net.w.push_back(MatD(2, 3));
  net.w[0] << 0, 0, 3, 0, 0, -2;
  net.wt.push_back(net.w[0].transpose());
  net.b.push_back(RowD::Zero(3));
  RowPath path;
  path.A = RowD(2);
  path.A << -1, 0.5;  // relu (0, 0.5): l2 = -1
  path.U = MatD(2, 2);
  path.U << 2, 1, 0, 1;  // at the input (1, 2.5): l2 = 3 - 5 = -2
  path.DW = MatD::Zero(2, 3);
  std::vector<double> shares;
  double from = 0, to = 0;
  Rescale(net, path, &shares, &from, &to);
  EXPECT_NEAR(from, -1 - std::log(2.0), 1e-12);
  EXPECT_NEAR(to, -2 - std::log(2.0), 1e-12);
  ASSERT_EQ(shares.size(), 2u);
  // Multipliers of the first layer: 3 x 1/2 and -2 x 1; group 0 moves both units (2, 1), group 1 the second.
  EXPECT_NEAR(shares[0], 2 * 1.5 + 1 * -2.0, 1e-12);
  EXPECT_NEAR(shares[1], -2.0, 1e-12);
  // Integrated gradients on the same path (two pieces: the first unit switches on halfway): here
  // the same shares, the network being linear in each unit's output.
  std::vector<double> ig;
  EXPECT_EQ(Integrate(net, path, &ig), 2);
  EXPECT_NEAR(ig[0], shares[0], 1e-12);
  EXPECT_NEAR(ig[1], shares[1], 1e-12);
}

TEST(Attribution, ContrastSumsToTheDifferenceOfLogits) {
  TrainedToy toy;
  ASSERT_NO_FATAL_FAILURE(TrainToy(30, &toy));
  std::vector<Attribution> out;
  const std::vector<size_t> rows = AllRows(toy.set);
  ASSERT_TRUE(toy.model->Attribute(toy.set, toy.scored, rows, &out).ok());
  int pairs = 0;
  for (size_t i = 0; i + 1 < rows.size(); ++i) {
    // Rows of one context: same object, same baseline.
    if (toy.set.examples[i].context != toy.set.examples[i + 1].context) continue;
    const std::vector<ContrastTerm> terms = Contrast(out[i], out[i + 1]);
    double sum = 0;
    for (const ContrastTerm& t : terms) sum += t.difference();
    EXPECT_NEAR(out[i].baseline_logit, out[i + 1].baseline_logit, 1e-9);
    EXPECT_NEAR(sum, out[i].logit - out[i + 1].logit, 1e-6);
    for (size_t k = 1; k < terms.size(); ++k) EXPECT_GE(std::abs(terms[k - 1].difference()), std::abs(terms[k].difference()));
    // The path from one grasp's inputs to the other's: sums to the difference, and only groups
    // whose input differs carry a share.
    Attribution path;
    ASSERT_TRUE(toy.model->AttributeVersus(toy.set, toy.scored, i, i + 1, &path).ok());
    double along = 0;
    for (const InputAttribution& g : path.groups) along += g.value_attribution;
    EXPECT_NEAR(path.logit, out[i].logit, 1e-9);
    EXPECT_NEAR(path.baseline_logit, out[i + 1].logit, 1e-9);
    EXPECT_NEAR(along, out[i].logit - out[i + 1].logit, 1e-6);
    EXPECT_EQ(path.versus_values.size(), path.groups.size());
    for (const InputAttribution& g : path.groups)
      EXPECT_NE(g.kind == InputGroupKind::kField && g.name == "task", true) << "the task is the same in both rows";
    ++pairs;
  }
  EXPECT_GT(pairs, 10);
}

TEST(Attribution, NamesTheGroupsByWhatTheyMean) {
  TrainedToy toy;
  ASSERT_NO_FATAL_FAILURE(TrainToy(5, &toy));
  std::vector<Attribution> out;
  const size_t row[1] = {0};
  ASSERT_TRUE(toy.model->Attribute(toy.set, toy.scored, row, &out).ok());
  bool task = false, part = false, cross = false;
  for (const InputAttribution& g : out[0].groups) {
    EXPECT_FALSE(g.name.empty());
    EXPECT_EQ(g.name.find('['), std::string_view::npos) << g.name;  // never a vector index
    if (g.kind == InputGroupKind::kField && g.name == "task") task = g.value == toy.set.examples[0].task;
    if (g.kind == InputGroupKind::kPartAffordance) part = !g.value.empty();
    if (g.kind == InputGroupKind::kCross) cross = g.name.find("×") != std::string_view::npos;
  }
  EXPECT_TRUE(task && part && cross);
}

// SG14000-R: the evaluation's transfer options (site geometry, grasp semantics, the head), and
// random rows of every kind, the head's included.
TEST(Attribution, SumsToTheLogitDifferenceOnSg14000Rows) {
  CAGE_REQUIRE_DATA(::cage::testing::Sg14000Dir() + "/labels.csv", "SG14000-R");
  auto store = kg::TripleStore::InMemory();
  auto imported = datasets::ImportSg14000(*store, {.dir = ::cage::testing::Sg14000Dir()});
  ASSERT_TRUE(imported.ok()) << imported.status().ToString();
  FeatureOptions features;
  features.grasp_semantics = true;
  auto set = ExtractExamples(*store, features);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  ModelOptions options;
  ApplyTransfer(&options, /*without_class=*/false);
  options.invariant_geometry = true;
  options.class_agnostic_head = true;
  options.epochs = 10;
  // Train on the contexts of all but a few classes: their rows are the head's.
  std::vector<size_t> train;
  std::set<std::string> classes;
  for (size_t r = 0; r < set->size(); ++r) classes.insert(set->object_of(r).object_class);
  const std::set<std::string> held(classes.begin(), std::next(classes.begin(), 2));
  for (size_t r = 0; r < set->size(); ++r)
    if (!held.count(set->object_of(r).object_class)) train.push_back(r);
  auto model = WideDeepModel::Train(*set, train, options);
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  std::mt19937_64 rng(25);
  std::vector<size_t> rows;
  std::uniform_int_distribution<size_t> pick(0, set->size() - 1);
  for (int i = 0; i < 300; ++i) rows.push_back(pick(rng));
  for (size_t r = 0; r < set->size() && rows.size() < 320; ++r)
    if (held.count(set->object_of(r).object_class)) rows.push_back(r);
  ExpectComplete(**model, *set, rows, "SG14000-R");
}

// `cage demo --sg14000`'s first scenario: the first handover context of the store with a
// suitable grasp (a glass bowl, empty), the demo's model (default options, 30 epochs, grasps
// assigned to parts by geometry). Why grasp 13 and not grasp 10: a grasp-site fact — one of the
// grasp's site inputs, in the words of its cage:approach / cage:heightRegion facts — is among
// the first two reasons.
TEST(Attribution, TheDemosBowlContrastNamesAGraspSiteFact) {
  CAGE_REQUIRE_DATA(::cage::testing::Sg14000Dir() + "/labels.csv", "SG14000-R");
  auto store = kg::TripleStore::InMemory();
  ASSERT_TRUE(datasets::ImportSg14000(*store, {.dir = ::cage::testing::Sg14000Dir(), .assign_grasp_parts = true}).ok());
  auto set = ExtractExamples(*store);
  ASSERT_TRUE(set.ok());
  ModelOptions options;
  options.epochs = 30;
  auto model = WideDeepModel::Train(*set, options);
  ASSERT_TRUE(model.ok());
  auto ranker = Ranker::FromModel(*store, std::shared_ptr<const WideDeepModel>(std::move(*model)));
  ASSERT_TRUE(ranker.ok());
  namespace vocab = kg::vocab;
  const kg::Term ctx = [&] {
    for (const kg::Term& c : store->Subjects(vocab::Node(vocab::kTaskP), vocab::Node("handover")))
      for (const kg::Term& label : store->Subjects(vocab::Node(vocab::kContextP), c)) {
        auto v = store->Object(label, vocab::Node(vocab::kLabelValue));
        if (v && v->integer() == vocab::kSuitable) return c;
      }
    return kg::Term();
  }();
  auto object = store->Object(ctx, vocab::Node(vocab::kObjectP));
  ASSERT_TRUE(object.has_value());
  auto name = store->Object(*object, vocab::Node(vocab::kDescription));
  ASSERT_TRUE(name && name->text().find("bowl") != std::string::npos) << "the demo's first scenario is a bowl";
  RankRequest r;
  r.task = "handover";
  auto state = store->Object(ctx, vocab::Node(vocab::kStateP));
  r.state = state ? state->LocalName() : "";
  r.object.id = object->ToCompact();
  std::string g13, g10;
  for (const kg::Term& g : store->Subjects(vocab::Node(vocab::kGraspOf), *object)) {
    r.grasps.push_back({.id = g.ToCompact()});
    const std::string local = g.LocalName();
    if (local.size() > 3 && local.substr(local.size() - 3) == "_13") g13 = g.ToCompact();
    if (local.size() > 3 && local.substr(local.size() - 3) == "_10") g10 = g.ToCompact();
  }
  ASSERT_FALSE(g13.empty() || g10.empty());
  auto why = (*ranker)->Explain(r, g13, g10);
  ASSERT_TRUE(why.ok()) << why.status().ToString();
  std::vector<const TraceStep*> reasons;
  for (const TraceStep& s : why->trace.steps)
    if (s.kind == "contrast" && s.predicate != "log-odds difference") reasons.push_back(&s);
  ASSERT_GE(reasons.size(), 2u);
  bool site = false;
  for (size_t i = 0; i < 2; ++i) {
    std::printf("contrast %zu: %s | %s | %s\n", i + 1, std::string(reasons[i]->predicate).c_str(),
                std::string(reasons[i]->object).c_str(), std::string(reasons[i]->text).c_str());
    const std::string_view p = reasons[i]->predicate;
    const bool site_input = p == "cage:approach" || p == "cage:heightRegion" || p == "cage:protrusion" ||
                            p == "cage:alongAxis" || p == "cage:siteGeometry" || p == "cage:descriptor";
    const std::string_view text = reasons[i]->text;
    const bool in_words = text.find("grasp from") != std::string_view::npos || text.find("side grasp") != std::string_view::npos;
    site |= site_input && in_words;
  }
  EXPECT_TRUE(site) << "no grasp-site fact among the first two reasons of " << g13 << " vs " << g10;
}

}  // namespace
}  // namespace cage::embeddings
