// The retrainer as a library (cage/api/retrainer.h), without DDS or a `cage serve` process: one
// retraining on the toy graph (train, check, record, activate), its options, a graph without
// labels, and the background thread's trigger and swap. teach_test.cc runs the same code inside
// `cage serve` over SG14000-R.
#include "cage/api/retrainer.h"

#include <gtest/gtest.h>

#include <chrono>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "../embeddings/toy_graph.h"
#include "cage/api/service.h"
#include "cage/api/teach.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/triple_store.h"

namespace cage::api {
namespace {

using namespace std::chrono_literals;

// A toy store and a ranker serving a model trained on it.
struct Served {
  std::unique_ptr<kg::TripleStore> store = kg::TripleStore::InMemory();
  std::shared_ptr<const embeddings::Ranker> ranker;
  explicit Served(int epochs = 40) {
    embeddings::testing::BuildToyGraph(*store, 2);
    auto set = embeddings::ExtractExamples(*store);
    EXPECT_TRUE(set.ok()) << set.status().ToString();
    embeddings::ModelOptions o;
    o.epochs = epochs;
    auto model = embeddings::WideDeepModel::Train(*set, o);
    EXPECT_TRUE(model.ok()) << model.status().ToString();
    auto r = embeddings::Ranker::FromModel(*store, std::shared_ptr<const embeddings::WideDeepModel>(std::move(*model)),
                                           "toy@serving");
    EXPECT_TRUE(r.ok()) << r.status().ToString();
    ranker = std::move(*r);
  }
};

TEST(RetrainOptions, ValidateNamesTheBadOption) {
  EXPECT_TRUE(RetrainOptions{}.Validate().ok());
  const std::vector<std::pair<RetrainOptions, std::string>> bad = {
      {{.after_labels = -1}, "--retrain-after"},      {{.epochs = 0}, "--retrain-epochs"},
      {{.learning_rate = 0}, "--retrain-learning-rate"}, {{.taught_weight = 0}, "--retrain-taught-weight"},
      {{.nice = 20}, "--retrain-nice"},              {{.holdout = 1}, "--retrain-holdout"},
      {{.tolerance = -0.1}, "--retrain-tolerance"},     {{.bounded_steps = 0}, "--retrain-bounded-steps"},
      {{.full_every = -1}, "--retrain-full-every"},    {{.check_contexts = 0}, "--retrain-check-contexts"}};
  for (const auto& [options, name] : bad) {
    const Status s = options.Validate();
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << name;
    EXPECT_NE(s.message().find(name), std::string::npos) << s.message();
  }
}

TEST(RetrainOnce, AnAcceptedModelIsStoredActivatedAndNamed) {
  Served served;
  kg::StoredModel stored;
  auto summary = RetrainOnce(*served.store, *served.ranker, {.epochs = 2, .holdout = 0.5, .tolerance = 1.0}, &stored);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  EXPECT_TRUE(summary->accepted) << summary->ToString();
  EXPECT_EQ(summary->serving, "toy@serving");
  EXPECT_GT(summary->examples, 0u);
  EXPECT_GT(summary->holdout_contexts, 0u) << "half the contexts are held out";
  EXPECT_EQ(summary->taught, 0u) << "the toy graph holds no taught label";
  EXPECT_EQ(summary->version.substr(0, stored.id.size()), stored.id) << summary->version;
  auto active = served.store->ActiveModel();
  ASSERT_TRUE(active.ok() && active->has_value());
  EXPECT_EQ((*active)->id, stored.id);
  EXPECT_NE((*active)->description.find("retrained by cage serve --retrain"), std::string::npos) << (*active)->description;
  // The stored bytes are a model file the ranker reads.
  auto bytes = served.store->ReadModel(stored.id);
  ASSERT_TRUE(bytes.ok());
  EXPECT_TRUE(embeddings::WideDeepModel::Deserialize(*bytes).ok());
}

// The verdict is the check slice's: accepted exactly when the new MAP is within the tolerance of
// the serving one; a refused model is recorded, not activated, and says so in its description.
// Corrections taught for handing over (handle suitable, blade or body unsuitable: the wrong rule),
// weighed heavily and trained with a learning rate of 1, wreck the model; the check slice (never a
// taught context) holds the other handovers, where the body (or a knife's blade) is still the
// suitable grasp, so the new model ranks worse there (seeded: the same verdict every run).
TEST(RetrainOnce, AModelTaughtTheWrongRuleIsRecordedButNotActivated) {
  Served served(150);
  // The retrainer finds taught labels among the rdf:type cage:Label nodes; the toy graph's labels
  // have that class by the schema only, so say it of them.
  kg::Batch typed;
  const auto value_p = served.store->Lookup(kg::vocab::Node(kg::vocab::kLabelValue));
  ASSERT_TRUE(value_p);
  served.store->Match(std::nullopt, *value_p, std::nullopt, [&](const kg::EncodedTriple& t) {
    typed.Add(served.store->term(t.s), kg::vocab::Type(), kg::vocab::Node(kg::vocab::kLabel),
              {kg::Origin::kAsserted, "retrainer_test"});
    return true;
  });
  ASSERT_TRUE(served.store->Apply(typed).ok());
  int taught = 0;
  for (const auto& [object, state] : std::vector<std::pair<std::string, std::string>>{
           {"mug_1", "empty"}, {"mug_2", "empty"}, {"pan_1", "empty"}, {"knife_1", ""}})
    for (int g = 0; g < 4; ++g) {
      const std::string grasp = object + "_grasp_" + std::to_string(g);
      const bool on_handle = g >= 2;  // two grasps per part: body or blade (0, 1), then handle (2, 3)
      auto ack = ApplyTeach(*served.store,
                            {.teach_id = "wrong-" + grasp, .object = object, .task = "handover", .state = state,
                             .grasp = grasp, .label = on_handle ? 1 : -1, .by = "retrainer_test"},
                            "test");
      ASSERT_TRUE(ack.ok()) << grasp << ": " << ack.status().ToString();
      ++taught;
    }
  kg::StoredModel stored;
  auto summary = RetrainOnce(*served.store, *served.ranker,
                             {.epochs = 50, .learning_rate = 1.0, .taught_weight = 1000, .holdout = 0.5, .tolerance = 0.0}, &stored);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  EXPECT_EQ(summary->taught, static_cast<size_t>(taught));
  EXPECT_EQ(summary->accepted, summary->map_new >= summary->map_serving) << summary->ToString();
  EXPECT_FALSE(summary->accepted) << "the wrong rule must lower the check slice's MAP: " << summary->ToString();
  EXPECT_FALSE(stored.active);
  auto active = served.store->ActiveModel();
  ASSERT_TRUE(active.ok());
  EXPECT_FALSE(active->has_value()) << "nothing was active before, and the refused model is not";
  auto models = served.store->ListModels();
  ASSERT_TRUE(models.ok());
  ASSERT_EQ(models->size(), 1u);
  EXPECT_EQ(models->front().description.rfind("REFUSED by cage serve --retrain", 0), 0u) << models->front().description;
}

TEST(RetrainOnce, AGraphWithoutLabelsIsFailedPreconditionAndStoresNothing) {
  Served served;
  auto empty = kg::TripleStore::InMemory();
  kg::StoredModel stored;
  auto summary = RetrainOnce(*empty, *served.ranker, {}, &stored);
  ASSERT_FALSE(summary.ok());
  EXPECT_EQ(summary.status().code(), StatusCode::kFailedPrecondition) << summary.status().ToString();
  auto models = empty->ListModels();
  ASSERT_TRUE(models.ok());
  EXPECT_TRUE(models->empty());
}

// A state carried from run to run (the examples updated, not walked again) changes nothing when
// not bounded: the same bytes, so the same version id.
TEST(RetrainOnce, WithAStateAndNotBoundedItIsTheSameModel) {
  Served served;
  const RetrainOptions options{.epochs = 2, .holdout = 0.5, .tolerance = 1.0};
  kg::StoredModel plain, kept;
  ASSERT_TRUE(RetrainOnce(*served.store, *served.ranker, options, &plain).ok());
  RetrainState state;
  ASSERT_TRUE(state.Prime(*served.store, served.ranker->model().features()).ok());
  auto summary = RetrainOnce(*served.store, *served.ranker, options, &kept, &state);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  EXPECT_FALSE(summary->bounded);
  EXPECT_EQ(kept.id, plain.id);
}

// Bounded: after a teach, the retraining trains on the taught row (weighed) and a replayed sample,
// a fixed number of steps; the taught grasp moves towards its new label; the schedule makes every
// `full_every`-th one a full warm start.
TEST(RetrainOnce, BoundedTrainsOnTheTaughtRowAndASampleForAFixedNumberOfSteps) {
  Served served(60);
  kg::Batch typed;  // taught labels are found among the rdf:type cage:Label nodes (as in the test above)
  served.store->Match(std::nullopt, served.store->Lookup(kg::vocab::Node(kg::vocab::kLabelValue)), std::nullopt,
                      [&](const kg::EncodedTriple& t) {
                        typed.Add(served.store->term(t.s), kg::vocab::Type(), kg::vocab::Node(kg::vocab::kLabel),
                                  {kg::Origin::kAsserted, "retrainer_test"});
                        return true;
                      });
  ASSERT_TRUE(served.store->Apply(typed).ok());
  RetrainState state;
  ASSERT_TRUE(state.Prime(*served.store, served.ranker->model().features()).ok());
  embeddings::RankRequest request;
  request.task = "pour";
  request.state = "hot";
  request.object.id = "mug_1";
  auto p_of = [&](const embeddings::Ranker& r, const std::string& grasp) {
    auto reply = r.Rank(request);
    EXPECT_TRUE(reply.ok()) << reply.status().ToString();
    for (const auto& g : reply->grasps)
      if (g.id == grasp) return g.p_suitable;
    ADD_FAILURE() << "no " << grasp;
    return 0.0;
  };
  // mug_1's body grasp (0) is unsuitable for pouring when hot; teach it suitable.
  const double before = p_of(*served.ranker, "cage:mug_1_grasp_0");
  auto ack = ApplyTeach(*served.store,
                        {.teach_id = "bounded-1", .object = "mug_1", .task = "pour", .state = "hot", .grasp = "mug_1_grasp_0",
                         .label = 1, .by = "retrainer_test"},
                        "test");
  ASSERT_TRUE(ack.ok()) << ack.status().ToString();
  const RetrainOptions options{.taught_weight = 20, .holdout = 0.3, .tolerance = 1.0, .bounded = true, .bounded_steps = 30,
                               .full_every = 2};
  kg::StoredModel stored;
  auto summary = RetrainOnce(*served.store, *served.ranker, options, &stored, &state);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  EXPECT_TRUE(summary->bounded) << summary->ToString();
  EXPECT_FALSE(summary->fell_back);
  EXPECT_EQ(summary->changed_rows, 1u) << summary->extraction;
  EXPECT_EQ(summary->taught, 1u);
  EXPECT_EQ(summary->trained_rows, 30u * 64u) << "3 x 20 copies of the taught row and a sample filling 30 batches";
  EXPECT_NE(summary->ToString().find("bounded: 1920 rows (1 changed)"), std::string::npos) << summary->ToString();
  auto bytes = served.store->ReadModel(stored.id);
  ASSERT_TRUE(bytes.ok());
  auto model = embeddings::WideDeepModel::Deserialize(*bytes);
  ASSERT_TRUE(model.ok());
  auto retrained = embeddings::Ranker::FromModel(*served.store, std::shared_ptr<const embeddings::WideDeepModel>(std::move(*model)), "new");
  ASSERT_TRUE(retrained.ok());
  EXPECT_GT(p_of(**retrained, "cage:mug_1_grasp_0"), before) << "the taught label pulls its grasp up";
  // The next one is the schedule's full warm start (full_every = 2).
  auto ack2 = ApplyTeach(*served.store,
                         {.teach_id = "bounded-2", .object = "mug_1", .task = "pour", .state = "hot", .grasp = "mug_1_grasp_1",
                          .label = 1, .by = "retrainer_test"},
                         "test");
  ASSERT_TRUE(ack2.ok());
  summary = RetrainOnce(*served.store, **retrained, options, &stored, &state);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  EXPECT_FALSE(summary->bounded) << summary->ToString();
  EXPECT_EQ(summary->taught, 2u) << "a full pass trains on every taught row";
}

// The thread: no run before `after_labels` labels, one run after, the accepted version swapped in.
TEST(Retrainer, RetrainsAfterTheTaughtCountAndSwapsTheAcceptedVersion) {
  Served served;
  LiveRankerBackend live(*served.store, served.ranker);
  std::mutex mu;
  std::vector<std::string> swapped;
  Retrainer retrainer(*served.store, live, {.after_labels = 2, .epochs = 1, .nice = 0, .tolerance = 1.0},
                      [&](const kg::StoredModel& v) {
                        std::lock_guard<std::mutex> lock(mu);
                        swapped.push_back(v.id);
                        return Status::Ok();
                      });
  retrainer.OnTaught();
  std::this_thread::sleep_for(300ms);
  EXPECT_EQ(retrainer.runs(), 0u) << "one label of two: no retraining yet";
  retrainer.OnTaught();
  const auto deadline = std::chrono::steady_clock::now() + 60s;
  while (retrainer.runs() == 0 && std::chrono::steady_clock::now() < deadline) std::this_thread::sleep_for(20ms);
  retrainer.Stop();
  ASSERT_EQ(retrainer.runs(), 1u);
  auto active = served.store->ActiveModel();
  ASSERT_TRUE(active.ok() && active->has_value());
  std::lock_guard<std::mutex> lock(mu);
  ASSERT_EQ(swapped.size(), 1u);
  EXPECT_EQ(swapped.front(), (*active)->id);
}

}  // namespace
}  // namespace cage::api
