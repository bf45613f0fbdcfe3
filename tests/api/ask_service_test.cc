// `cage ask` over DDS (Client::Ask → the server's ask handler → ServiceBackend::Ask): the reply
// equals the in-process AskForLabels exactly, and bad input is the same typed error reply.
#include <gtest/gtest.h>

#include <memory>

#include "../embeddings/toy_graph.h"
#include "cage/api/client.h"
#include "cage/api/service.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/label_query.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/ranker.h"
#include "test_util.h"

namespace cage::api {
namespace {

using namespace std::chrono_literals;

TEST(AskService, DdsReplyEqualsInProcessAskAndErrorsAreTyped) {
  auto store = kg::TripleStore::InMemory();
  embeddings::testing::BuildToyGraph(*store, 3);
  auto set = embeddings::ExtractExamples(*store);
  ASSERT_TRUE(set.ok());
  embeddings::ModelOptions o;
  o.epochs = 20;
  auto model = embeddings::WideDeepModel::Train(*set, o);
  ASSERT_TRUE(model.ok()) << model.status().ToString();
  auto ranker =
      embeddings::Ranker::FromModel(*store, std::shared_ptr<const embeddings::WideDeepModel>(std::move(*model)), "toy@1");
  ASSERT_TRUE(ranker.ok());
  LiveRankerBackend backend(*store, std::move(*ranker));
  auto server = Server::Start(backend, {.dds = testing::Loopback(224)});
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto client = Client::Connect({.dds = testing::Loopback(224)});
  ASSERT_TRUE(client.ok());
  ASSERT_TRUE((*client)->WaitForServer(5s).ok());

  embeddings::RankRequest r;
  r.object.id = "cage:knife_1";
  r.task = "handover";
  r.state = "hot";  // a context the toy graph lacks: every grasp may be asked for
  for (const auto criterion :
       {embeddings::LabelCriterion::kDiverse, embeddings::LabelCriterion::kSuitable, embeddings::LabelCriterion::kEntropy,
        embeddings::LabelCriterion::kSpread}) {
    const embeddings::LabelQueryOptions options{.count = 4, .criterion = criterion};
    auto local = embeddings::AskForLabels(*store, *backend.ranker(), r, options);
    ASSERT_TRUE(local.ok()) << local.status().ToString();
    auto remote = (*client)->Ask(r, options, 3s);
    ASSERT_TRUE(remote.ok()) << remote.status().ToString();
    ASSERT_EQ(remote->grasps.size(), 4u);
    ASSERT_EQ(remote->grasps.size(), local->grasps.size());
    EXPECT_EQ(remote->model_version, "toy@1");
    for (size_t i = 0; i < local->grasps.size(); ++i) {
      const auto& a = local->grasps[i];
      const auto& b = remote->grasps[i];
      EXPECT_EQ(a.id, b.id);
      EXPECT_EQ(a.rank, b.rank);
      EXPECT_EQ(a.p_suitable, b.p_suitable);
      ASSERT_EQ(b.trace.steps.size(), 1u);
      EXPECT_EQ(b.trace.steps[0].kind, "ask");
      EXPECT_EQ(b.trace.steps[0].object, embeddings::LabelCriterionName(criterion));
      EXPECT_EQ(a.trace.steps[0].weight, b.trace.steps[0].weight);
      EXPECT_EQ(a.trace.steps[0].text, b.trace.steps[0].text);
      EXPECT_EQ(a.trace.summary, b.trace.summary);
    }
    // A rank request to the same server still ranks (ask_count 0).
    auto ranked = (*client)->Rank(r, 3s);
    ASSERT_TRUE(ranked.ok()) << ranked.status().ToString();
    EXPECT_EQ(ranked->grasps.size(), 6u) << "two parts x three grasps";
    EXPECT_TRUE(ranked->grasps[0].trace.steps.empty());
  }

  // Bad input: the server's typed error reply, as offline.
  embeddings::RankRequest unknown = r;
  unknown.object.id = "cage:no_such_object";
  const auto local_error = embeddings::AskForLabels(*store, *backend.ranker(), unknown, {});
  const auto remote_error = (*client)->Ask(unknown, {}, 3s);
  EXPECT_EQ(remote_error.status().code(), StatusCode::kNotFound) << remote_error.status().ToString();
  EXPECT_EQ(remote_error.status().code(), local_error.status().code());
  EXPECT_EQ(remote_error.status().message(), local_error.status().message());
  embeddings::RankRequest task = r;
  task.task = "juggle";
  EXPECT_EQ((*client)->Ask(task, {}, 3s).status().code(), StatusCode::kNotFound);
  // Options the client refuses before sending, with the library's typed error.
  EXPECT_EQ((*client)->Ask(r, {.count = 0}, 3s).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ((*client)->Ask(r, {.count = 600}, 3s).status().code(), StatusCode::kOutOfRange);
}

}  // namespace
}  // namespace cage::api
