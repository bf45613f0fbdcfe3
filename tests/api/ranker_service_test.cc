// The real Ranker (trained on the starter knowledge base) behind the DDS service: the reply
// over DDS equals the in-process (`cage rank --offline`) result exactly.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "cage/api/client.h"
#include "cage/api/service.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/rdf_io.h"
#include "test_util.h"

namespace cage::api {
namespace {

using namespace std::chrono_literals;

struct Engine {
  std::unique_ptr<kg::TripleStore> store = kg::TripleStore::InMemory();
  std::unique_ptr<embeddings::Ranker> ranker;
};

Engine TrainStarter() {
  Engine e;
  auto imported = kg::ImportRdfFile(*e.store, std::string(CAGE_SOURCE_DIR) + "/datasets/starter/starter.ttl");
  EXPECT_TRUE(imported.ok()) << imported.status().ToString();
  auto set = embeddings::ExtractExamples(*e.store, {.grasp_descriptor = false, .object_descriptor = false});
  EXPECT_TRUE(set.ok()) << set.status().ToString();
  if (!set.ok()) return e;
  EXPECT_EQ(set->size(), 126u) << "labels in starter.ttl";
  embeddings::ModelOptions options;
  options.epochs = 40;
  auto model = embeddings::WideDeepModel::Train(*set, options);
  EXPECT_TRUE(model.ok()) << model.status().ToString();
  if (!model.ok()) return e;
  auto ranker = embeddings::Ranker::FromModel(*e.store, std::shared_ptr<const embeddings::WideDeepModel>(std::move(*model)));
  EXPECT_TRUE(ranker.ok()) << ranker.status().ToString();
  if (ranker.ok()) e.ranker = std::move(*ranker);
  return e;
}

// datasets/starter/requests/hot_mug_handover.json, the request `cage demo` starts with.
embeddings::RankRequest HotMugHandover() {
  std::ifstream in(std::string(CAGE_SOURCE_DIR) + "/datasets/starter/requests/hot_mug_handover.json");
  std::stringstream text;
  text << in.rdbuf();
  auto r = embeddings::ParseRankRequestJson(text.str());
  EXPECT_TRUE(r.ok()) << r.status().ToString();
  return r.ok() ? *r : embeddings::RankRequest{};
}

TEST(RankerService, DdsReplyEqualsInProcessRanking) {
  Engine e = TrainStarter();
  ASSERT_TRUE(e.ranker);
  auto backend = MakeRankerBackend(*e.store, *e.ranker);
  auto server = Server::Start(*backend, {.dds = testing::Loopback(111)});
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto client = Client::Connect({.dds = testing::Loopback(111)});
  ASSERT_TRUE(client.ok());
  ASSERT_TRUE((*client)->WaitForServer(5s).ok());

  embeddings::RankRequest stored;  // an object of the store, grasps by node name
  stored.task = "pour";
  stored.state = "lid_off";
  stored.object.id = "cage:starter_bottle_1";
  stored.explain = true;
  for (int i = 0; i < 4; ++i) {
    embeddings::GraspCandidate g;
    g.id = "cage:starter_bottle_1_grasp_" + std::to_string(i);
    stored.grasps.push_back(g);
  }
  // Issue 12: no grasps, the object's stored ones, each with its stored pose.
  embeddings::RankRequest all_stored = stored;
  all_stored.grasps.clear();
  for (const auto& request : {HotMugHandover(), stored, all_stored}) {
    auto local = e.ranker->Rank(request);
    ASSERT_TRUE(local.ok()) << local.status().ToString();
    auto remote = (*client)->Rank(request, 5s);
    ASSERT_TRUE(remote.ok()) << remote.status().ToString();
    EXPECT_EQ(embeddings::RankReplyToJson(*remote), embeddings::RankReplyToJson(*local));
    ASSERT_FALSE(remote->grasps.empty());
    EXPECT_FALSE(remote->grasps.front().trace.steps.empty()) << "explain = true gives traces";
    EXPECT_FALSE(remote->context_steps.empty()) << "the context's facts, once per reply";
    EXPECT_EQ(remote->context_steps.size(), local->context_steps.size());
    if (embeddings::RanksStoredGrasps(request)) {
      EXPECT_EQ(remote->grasps.size(), 4u) << "starter_bottle_1 has 4 stored grasps";
      for (const auto& g : remote->grasps) {
        EXPECT_TRUE(g.has_pose) << g.id;
        EXPECT_EQ(g.frame, "object") << g.id;
      }
    }

    const std::string explained_id = request.grasps.empty() ? remote->grasps[1].id : request.grasps[1].id;
    auto explained_local = e.ranker->Explain(request, explained_id);
    ASSERT_TRUE(explained_local.ok()) << explained_local.status().ToString();
    auto explained = (*client)->Explain(request, explained_id, 5s);
    ASSERT_TRUE(explained.ok()) << explained.status().ToString();
    embeddings::RankReply a, b;
    a.grasps = {explained->grasp};
    b.grasps = {*explained_local};
    EXPECT_EQ(explained->model_version, e.ranker->version());
    EXPECT_EQ(embeddings::RankReplyToJson(a), embeddings::RankReplyToJson(b));

    // Why one grasp and not another (ExplainRequest.versus_id): the same contrast over DDS.
    const std::string first = remote->grasps.front().id, last = remote->grasps.back().id;
    auto versus_local = e.ranker->Explain(request, first, last);
    ASSERT_TRUE(versus_local.ok()) << versus_local.status().ToString();
    auto versus = (*client)->Explain(request, first, last, 5s);
    ASSERT_TRUE(versus.ok()) << versus.status().ToString();
    a.grasps = {versus->grasp};
    b.grasps = {*versus_local};
    EXPECT_EQ(embeddings::RankReplyToJson(a), embeddings::RankReplyToJson(b));
    EXPECT_NE(embeddings::RankReplyToJson(a).find("\"contrast\""), std::string::npos) << "the contrast steps travel";
    EXPECT_EQ((*client)->Explain(request, first, "no_such_grasp", 5s).status().code(), StatusCode::kNotFound);
  }
  // Vocabulary the model and the graph do not know is a typed error reply from the real ranker.
  auto unknown = HotMugHandover();
  unknown.task = "juggle";
  auto reply = (*client)->Rank(unknown, 5s);
  ASSERT_FALSE(reply.ok());
  EXPECT_EQ(reply.status().code(), StatusCode::kNotFound) << reply.status().ToString();
  auto bad_object = HotMugHandover();
  bad_object.object = {};
  bad_object.object.id = "cage:no_such_object";
  reply = (*client)->Rank(bad_object, 5s);
  ASSERT_FALSE(reply.ok());
  EXPECT_EQ(reply.status().code(), StatusCode::kNotFound) << reply.status().ToString();
  EXPECT_TRUE((*client)->Rank(HotMugHandover(), 5s).ok()) << "still serving";
}

}  // namespace
}  // namespace cage::api
