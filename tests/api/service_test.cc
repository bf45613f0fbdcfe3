// End-to-end tests of the CAGE service on loopback DDS with a deterministic fake backend.
// Each TEST has its own domain id (100-199 are tests/api's, see docs/service.md).
#include <gtest/gtest.h>

#include <atomic>
#include <set>
#include <thread>

#include "cage/api/client.h"
#include "cage/api/service.h"
#include "cage/kg/rdf_io.h"
#include "test_util.h"

namespace cage::api {
namespace {

using namespace std::chrono_literals;
using testing::FakeBackend;
using testing::Loopback;
using testing::MugRequest;

struct Pair {
  std::unique_ptr<Server> server;
  std::unique_ptr<Client> client;
};

Pair Start(const ServiceBackend& backend, int domain, bool validate_before_sending = true) {
  Pair p;
  auto server = Server::Start(backend, {.dds = Loopback(domain)});
  EXPECT_TRUE(server.ok()) << server.status().ToString();
  if (server.ok()) p.server = std::move(*server);
  auto client = Client::Connect({.dds = Loopback(domain), .validate_before_sending = validate_before_sending});
  EXPECT_TRUE(client.ok()) << client.status().ToString();
  if (client.ok()) p.client = std::move(*client);
  if (p.client) EXPECT_TRUE(p.client->WaitForServer(5s).ok());
  return p;
}

TEST(Service, RankReplyMatchesInProcessResult) {
  FakeBackend backend;
  Pair p = Start(backend, 101);
  ASSERT_TRUE(p.client);
  for (size_t n : {1u, 20u, 200u}) {
    for (bool explain : {false, true}) {
      const auto request = MugRequest(n, explain);
      auto remote = p.client->Rank(request, 5s);
      ASSERT_TRUE(remote.ok()) << remote.status().ToString();
      auto local = backend.Rank(*embeddings::ValidRankRequest::Check(request));
      ASSERT_TRUE(local.ok());
      EXPECT_EQ(embeddings::RankReplyToJson(*remote), embeddings::RankReplyToJson(*local)) << n;
      EXPECT_EQ(remote->grasps.size(), n);
    }
  }
  auto topk = MugRequest(10);
  topk.top_k = 3;
  auto reply = p.client->Rank(topk, 5s);
  ASSERT_TRUE(reply.ok());
  EXPECT_EQ(reply->grasps.size(), 3u);
  EXPECT_EQ(p.server->stats().rank_requests, 7u);
}

TEST(Service, RejectedContextComesBackAsRejected) {
  FakeBackend backend;
  Pair p = Start(backend, 102);
  ASSERT_TRUE(p.client);
  auto request = MugRequest(4);
  request.reject_threshold = 0.999;
  auto reply = p.client->Rank(request, 5s);
  ASSERT_TRUE(reply.ok()) << reply.status().ToString();
  EXPECT_TRUE(reply->rejected);
  EXPECT_EQ(p.server->stats().rejected, 1u);
}

TEST(Service, ExplainReturnsTheFullTrace) {
  FakeBackend backend;
  Pair p = Start(backend, 103);
  ASSERT_TRUE(p.client);
  const auto request = MugRequest(5);
  auto remote = p.client->Explain(request, "g3", 5s);
  ASSERT_TRUE(remote.ok()) << remote.status().ToString();
  auto local = backend.Explain(*embeddings::ValidRankRequest::Check(request), "g3");
  ASSERT_TRUE(local.ok());
  embeddings::RankReply a, b;
  a.grasps = {remote->grasp};
  b.grasps = {local->grasp};
  EXPECT_EQ(embeddings::RankReplyToJson(a), embeddings::RankReplyToJson(b));
  EXPECT_EQ(remote->grasp.trace.steps.size(), 2u);
  auto missing = p.client->Explain(request, "nope", 5s);
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
}

TEST(Service, GraphQueryReturnsTheSameRowsAsLocally) {
  auto store = kg::TripleStore::InMemory();
  auto imported = kg::ImportRdfFile(*store, std::string(CAGE_SOURCE_DIR) + "/datasets/starter/starter.ttl");
  ASSERT_TRUE(imported.ok()) << imported.status().ToString();
  FakeBackend backend(store.get());
  Pair p = Start(backend, 104);
  ASSERT_TRUE(p.client);
  const std::string pattern = "?o cage:hasPart ?p . ?p cage:affordance cage:handle . ?p cage:material ?m";
  auto remote = p.client->Query(pattern, 0, 5s);
  ASSERT_TRUE(remote.ok()) << remote.status().ToString();
  auto local = kg::RunQuery(*store, pattern, 0);
  ASSERT_TRUE(local.ok());
  EXPECT_EQ(remote->ToJson(), local->ToJson());
  EXPECT_GT(remote->rows.size(), 5u);
  auto limited = p.client->Query(pattern, 2, 5s);
  ASSERT_TRUE(limited.ok());
  EXPECT_EQ(limited->rows.size(), 2u);
  EXPECT_TRUE(limited->truncated);
  // Literals (integers, strings) survive the wire with their types.
  auto literals = p.client->Query("?g cage:graspIndex ?i . ?g cage:graspOf cage:starter_mug_1", 0, 5s);
  ASSERT_TRUE(literals.ok()) << literals.status().ToString();
  auto literals_local = kg::RunQuery(*store, "?g cage:graspIndex ?i . ?g cage:graspOf cage:starter_mug_1", 0);
  ASSERT_TRUE(literals_local.ok());
  EXPECT_EQ(literals->ToJson(), literals_local->ToJson());
  auto bad = p.client->Query("?o cage:hasPart", 0, 5s);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(bad.status().code(), StatusCode::kDeadlineExceeded);
  EXPECT_TRUE(p.client->Query(pattern, 1, 5s).ok()) << "server still serving";
}

TEST(Service, EveryBadRequestGetsItsTypedErrorAndTheServerKeepsServing) {
  FakeBackend backend;
  // Without local validation every bad request travels to the server, which must answer it.
  Pair p = Start(backend, 105, /*validate_before_sending=*/false);
  ASSERT_TRUE(p.client);
  struct Case {
    const char* what;
    std::function<void(embeddings::RankRequest&)> mutate;
    StatusCode code;
  };
  const Case cases[] = {
      {"unknown task", [](auto& r) { r.task = "juggle"; }, StatusCode::kNotFound},
      {"unknown state", [](auto& r) { r.state = "frozen"; }, StatusCode::kNotFound},
      {"unknown affordance", [](auto& r) { r.object.parts[0].affordance = "nonsense"; }, StatusCode::kNotFound},
      {"unknown material", [](auto& r) { r.object.parts[1].material = "unobtainium"; }, StatusCode::kNotFound},
      {"unknown object", [](auto& r) { r.object.id = "cage:no_such_object"; }, StatusCode::kNotFound},
      {"unknown part (store object)",
       [](auto& r) {
         r.object.id = "cage:known_mug";
         r.grasps[0].part_id = "spout";
       },
       StatusCode::kNotFound},
      {"unknown part (inline object)", [](auto& r) { r.grasps[0].part_id = "spout"; }, StatusCode::kNotFound},
      {"empty grasp list", [](auto& r) { r.grasps.clear(); }, StatusCode::kInvalidArgument},
      {"oversized grasp list",
       [](auto& r) { r = MugRequest(embeddings::RequestLimits::kMaxGrasps + 1); }, StatusCode::kOutOfRange},
      {"NaN quaternion", [](auto& r) { r.grasps[1].orientation[2] = std::nan(""); }, StatusCode::kInvalidArgument},
      {"non-unit quaternion", [](auto& r) { r.grasps[1].orientation = {1, 1, 1, 1}; }, StatusCode::kInvalidArgument},
      {"NaN position", [](auto& r) { r.grasps[0].position[0] = std::nan(""); }, StatusCode::kInvalidArgument},
  };
  for (const Case& c : cases) {
    auto request = MugRequest(3);
    c.mutate(request);
    auto reply = p.client->Rank(request, 5s);
    ASSERT_FALSE(reply.ok()) << c.what;
    EXPECT_EQ(reply.status().code(), c.code) << c.what << ": " << reply.status().ToString();
    auto explain = p.client->Explain(request, "g0", 5s);
    ASSERT_FALSE(explain.ok()) << c.what;
    EXPECT_EQ(explain.status().code(), c.code) << c.what;
  }
  auto fine = p.client->Rank(MugRequest(3), 5s);
  EXPECT_TRUE(fine.ok()) << fine.status().ToString();
  // Every bad request reached the server and was answered with an error reply, rank and
  // explain alike — the oversized list too (the wire carries up to twice the limit).
  EXPECT_EQ(p.server->stats().error_replies, 2u * std::size(cases));
  // Beyond what the wire can carry the client refuses with the same typed status itself.
  auto huge = p.client->Rank(MugRequest(2 * embeddings::RequestLimits::kMaxGrasps + 1), 5s);
  ASSERT_FALSE(huge.ok());
  EXPECT_EQ(huge.status().code(), StatusCode::kOutOfRange) << huge.status().ToString();
  EXPECT_EQ(p.server->stats().error_replies, 2u * std::size(cases)) << "refused before sending";
  // With local validation (the default) the same checks give the same codes before sending.
  auto checked = Client::Connect({.dds = Loopback(105)});
  ASSERT_TRUE(checked.ok());
  for (const Case& c : cases) {
    auto request = MugRequest(3);
    c.mutate(request);
    auto reply = (*checked)->Rank(request, 5s);
    ASSERT_FALSE(reply.ok()) << c.what;
    EXPECT_EQ(reply.status().code(), c.code) << c.what;
  }
}

// The ServiceBackend contract (service.h): the server checks nothing in a rank or explain
// request and hands it to the backend as it arrived; the backend's validation is the one check.
TEST(Service, TheServerValidatesEachRequestOnceAndTheBackendGetsOnlyValidOnes) {
  struct Recording : FakeBackend {
    mutable std::atomic<int> rank_calls{0}, explain_calls{0};
    StatusOr<embeddings::RankReply> Rank(const embeddings::ValidRankRequest& r) const override {
      ++rank_calls;
      return FakeBackend::Rank(r);
    }
    StatusOr<embeddings::ExplainReply> Explain(const embeddings::ValidRankRequest& r, std::string_view id) const override {
      ++explain_calls;
      return FakeBackend::Explain(r, id);
    }
  } backend;
  Pair p = Start(backend, 120, /*validate_before_sending=*/false);
  ASSERT_TRUE(p.client);
  auto request = MugRequest(3);
  request.grasps[1].orientation = {1, 1, 1, 1};  // not a unit quaternion
  auto reply = p.client->Rank(request, 5s);
  ASSERT_FALSE(reply.ok());
  EXPECT_EQ(reply.status().code(), StatusCode::kInvalidArgument) << reply.status().ToString();
  EXPECT_NE(reply.status().message().find("grasps[1].orientation"), std::string::npos) << reply.status().message();
  auto explain = p.client->Explain(request, "g0", 5s);
  EXPECT_EQ(explain.status().code(), StatusCode::kInvalidArgument);
  // The same wording as the offline check's: one validation, worded once.
  EXPECT_EQ(reply.status().ToString(), embeddings::ValidateRankRequest(request).ToString());
  EXPECT_EQ(explain.status().ToString(), embeddings::ValidateRankRequest(request).ToString());
  auto bad_id = p.client->Explain(MugRequest(3), std::string("g\0", 2), 5s);
  EXPECT_EQ(bad_id.status().code(), StatusCode::kInvalidArgument) << bad_id.status().ToString();
  EXPECT_EQ(backend.rank_calls.load(), 0) << "an invalid request never reaches the backend";
  EXPECT_EQ(backend.explain_calls.load(), 0);
  ASSERT_TRUE(p.client->Rank(MugRequest(3), 5s).ok());
  ASSERT_TRUE(p.client->Explain(MugRequest(3), "g1", 5s).ok());
  EXPECT_EQ(backend.rank_calls.load(), 2) << "rank, and explain's own rank: both reached the backend";
  EXPECT_EQ(backend.explain_calls.load(), 1);
}

TEST(Service, NoServerIsReportedWithinTheTimeout) {
  auto client = Client::Connect({.dds = Loopback(106)});
  ASSERT_TRUE(client.ok()) << client.status().ToString();
  EXPECT_FALSE((*client)->ServerAvailable());
  auto reply = (*client)->Rank(MugRequest(2), 300ms);
  ASSERT_FALSE(reply.ok());
  EXPECT_EQ(reply.status().code(), StatusCode::kUnavailable) << reply.status().ToString();
  EXPECT_EQ((*client)->WaitForServer(100ms).code(), StatusCode::kUnavailable);
}

TEST(Service, TimeoutThenStaleReplyIsDropped) {
  FakeBackend backend;
  backend.delay = 400ms;
  Pair p = Start(backend, 107);
  ASSERT_TRUE(p.client);
  auto slow = p.client->Rank(MugRequest(2), 50ms);
  ASSERT_FALSE(slow.ok());
  EXPECT_EQ(slow.status().code(), StatusCode::kDeadlineExceeded);
  // The next call gets its own reply, not the late one of the timed-out request.
  auto request = MugRequest(5);
  auto reply = p.client->Rank(request, 5s);
  ASSERT_TRUE(reply.ok()) << reply.status().ToString();
  EXPECT_EQ(reply->grasps.size(), 5u);
  EXPECT_EQ(p.client->stats().stale_replies_dropped, 1u);
}

TEST(Service, ConcurrentClientsEachGetExactlyTheirOwnReplies) {
  FakeBackend backend;
  auto server = Server::Start(backend, {.dds = Loopback(108)});
  ASSERT_TRUE(server.ok());
  constexpr int kClients = 4, kCalls = 60;
  std::atomic<int> ok{0}, wrong{0};
  std::vector<std::thread> threads;
  std::vector<size_t> stale(kClients, 0), foreign(kClients, 0), resends(kClients, 0);
  for (int c = 0; c < kClients; ++c) {
    threads.emplace_back([&, c] {
      auto client = Client::Connect({.dds = Loopback(108)});
      if (!client.ok() || !(*client)->WaitForServer(5s).ok()) {
        wrong += kCalls;
        return;
      }
      for (int i = 0; i < kCalls; ++i) {
        // Each call is distinguishable: its grasp ids carry the client and the call number.
        const std::string prefix = "c" + std::to_string(c) + "_" + std::to_string(i) + "_";
        auto request = MugRequest(1 + (i % 7), false, prefix);
        auto reply = (*client)->Rank(request, 5s);
        if (!reply.ok() || reply->grasps.size() != request.grasps.size()) {
          ++wrong;
          continue;
        }
        std::set<std::string> ids;
        for (const auto& g : reply->grasps) ids.insert(g.id);
        bool mine = ids.size() == request.grasps.size();
        for (const auto& g : request.grasps) mine = mine && ids.count(g.id);
        (mine ? ok : wrong)++;
      }
      stale[c] = (*client)->stats().stale_replies_dropped;
      foreign[c] = (*client)->stats().foreign_replies_seen;
      resends[c] = (*client)->stats().resends;
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_EQ(ok.load(), kClients * kCalls);
  EXPECT_EQ(wrong.load(), 0);
  size_t resent = 0;
  for (int c = 0; c < kClients; ++c) {
    // A first call re-sent during discovery is answered twice; its duplicate is dropped.
    EXPECT_LE(stale[c], resends[c]) << "a reply arrived twice or late";
    resent += resends[c];
  }
  for (size_t f : foreign) EXPECT_EQ(f, 0u) << "the topic filter let another client's reply through";
  EXPECT_EQ((*server)->stats().rank_requests + (*server)->stats().duplicates_ignored,
            static_cast<size_t>(kClients * kCalls) + resent);
  EXPECT_EQ((*server)->stats().clients_seen, static_cast<size_t>(kClients));
}

// Until a first reply confirms that the server matched this client, an unanswered request
// is written again (a request or reply lost to one-sided discovery is recovered); the server
// does not work on a copy written while it was answering, and once confirmed a slow call is
// not re-sent.
TEST(Service, UnansweredFirstRequestIsResentUntilAReplyConfirmsThePairing) {
  FakeBackend backend;
  backend.delay = 300ms;
  auto server = Server::Start(backend, {.dds = Loopback(121)});
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto client = Client::Connect({.dds = Loopback(121), .first_resend_after = 40ms});
  ASSERT_TRUE(client.ok()) << client.status().ToString();
  ASSERT_TRUE((*client)->WaitForServer(5s).ok());
  auto first = (*client)->Rank(MugRequest(3), 10s);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  EXPECT_EQ(first->grasps.size(), 3u);
  const size_t resends = (*client)->stats().resends;
  EXPECT_GE(resends, 2u) << "re-sent after 40 and 80 more ms while the 300 ms reply was pending";
  auto second = (*client)->Rank(MugRequest(4), 10s);
  ASSERT_TRUE(second.ok()) << second.status().ToString();
  EXPECT_EQ(second->grasps.size(), 4u) << "the reply of this request, not a duplicate of the first";
  EXPECT_EQ((*client)->stats().resends, resends) << "confirmed: a slow reply is waited for, not re-requested";
  // The copies (discovery re-sends; with the server's status seen, also a hedge of the slow call
  // and a copy in the replica's partition, which may go unmatched and be dropped by DDS) were
  // written while their request was being worked on: none worked on again (rank_requests below).
  const ClientStats st = (*client)->stats();
  EXPECT_GE((*server)->stats().duplicates_ignored, 1u);
  EXPECT_LE((*server)->stats().duplicates_ignored, st.resends + st.hedges + st.failovers);
  EXPECT_EQ((*server)->stats().rank_requests, 2u);
  EXPECT_EQ((*client)->stats().stale_replies_dropped, 0u);
  EXPECT_EQ((*client)->stats().calls, 2u);
}

TEST(Service, CallAfterCleanStopReportsNoServer) {
  FakeBackend backend;
  Pair p = Start(backend, 109);
  ASSERT_TRUE(p.client);
  ASSERT_TRUE(p.client->Rank(MugRequest(2), 5s).ok());
  p.server->Stop();
  auto reply = p.client->Rank(MugRequest(2), 3s);
  ASSERT_FALSE(reply.ok());
  EXPECT_EQ(reply.status().code(), StatusCode::kUnavailable) << reply.status().ToString();
}

TEST(Service, RejectsBadDomainIds) {
  auto client = Client::Connect({.dds = Loopback(233)});
  ASSERT_FALSE(client.ok());
  EXPECT_EQ(client.status().code(), StatusCode::kInvalidArgument);
  FakeBackend backend;
  EXPECT_FALSE(Server::Start(backend, {.dds = Loopback(-1)}).ok());
}

}  // namespace
}  // namespace cage::api
