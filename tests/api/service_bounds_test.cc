// The service's bounds (issue 17): a graph query that would run for hours is stopped by its
// budget and answered with an error naming the bound, never stalls rank requests, and is
// cancelled when the server stops. Domains 140-149 (docs/service.md).
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>

#include "cage/api/client.h"
#include "cage/api/service.h"
#include "test_util.h"

namespace cage::api {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;
using testing::FakeBackend;
using testing::kExplosiveQuery;
using testing::Loopback;
using testing::MugRequest;

double SecondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

std::unique_ptr<Client> Connect(int domain) {
  auto client = Client::Connect({.dds = Loopback(domain)});
  EXPECT_TRUE(client.ok()) << client.status().ToString();
  if (!client.ok()) return nullptr;
  EXPECT_TRUE((*client)->WaitForServer(5s).ok());
  return std::move(*client);
}

TEST(ServiceBounds, ExplodingQueryGetsTheRowBoundErrorAndTheServerKeepsServing) {
  auto store = testing::CrowdedStore(2000);
  ASSERT_TRUE(store);
  FakeBackend backend(store.get());
  auto server = Server::Start(backend, {.dds = Loopback(140)});
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto client = Connect(140);
  ASSERT_TRUE(client);
  const auto t0 = Clock::now();
  auto r = client->Query(kExplosiveQuery, 0, 20s);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kOutOfRange) << r.status().ToString();
  EXPECT_NE(r.status().message().find("max_rows_scanned"), std::string::npos) << r.status().message();
  EXPECT_LT(SecondsSince(t0), 15.0) << "answered by the bound, not by the client's timeout";
  EXPECT_TRUE(client->Rank(MugRequest(3), 5s).ok());
  EXPECT_TRUE(client->Query("?o cage:instanceOf cage:mug LIMIT 3", 0, 5s).ok());
}

TEST(ServiceBounds, QueryStopsAtTheClientsDeadlineAndRankRequestsAreServedMeanwhile) {
  auto store = testing::CrowdedStore(2000);
  ASSERT_TRUE(store);
  FakeBackend backend(store.get());
  // No row bound: only the time budget stops this query.
  auto server = Server::Start(backend, {.dds = Loopback(141), .query_max_rows_scanned = 0});
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto querier = Connect(141);
  auto ranker = Connect(141);
  ASSERT_TRUE(querier && ranker);
  std::atomic<bool> query_done{false};
  Status query_status;
  double query_seconds = 0;
  std::thread query([&] {
    const auto t0 = Clock::now();
    auto r = querier->Query(kExplosiveQuery, 0, 3000ms);
    query_seconds = SecondsSince(t0);
    query_status = r.ok() ? Status::Ok() : r.status();
    query_done = true;
  });
  std::this_thread::sleep_for(200ms);  // the query is running on the server now
  int ranked_while_querying = 0;
  while (!query_done) {
    auto reply = ranker->Rank(MugRequest(5), 1000ms);
    ASSERT_TRUE(reply.ok()) << "a rank request waited behind the query: " << reply.status().ToString();
    if (!query_done) ++ranked_while_querying;
  }
  query.join();
  EXPECT_GT(ranked_while_querying, 5) << "rank requests are answered while a query runs";
  EXPECT_EQ(query_status.code(), StatusCode::kDeadlineExceeded) << query_status.ToString();
  EXPECT_NE(query_status.message().find("the request's deadline (2700 ms)"), std::string::npos)
      << "the server's error reply, naming the bound: " << query_status.message();
  EXPECT_LT(query_seconds, 3.0) << "the error reply arrives before the client's own timeout";
}

TEST(ServiceBounds, StopCancelsARunningQueryWithinASecond) {
  auto store = testing::CrowdedStore(2000);
  ASSERT_TRUE(store);
  FakeBackend backend(store.get());
  auto server = Server::Start(backend, {.dds = Loopback(142), .query_max_rows_scanned = 0, .query_max_time = 600s});
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto client = Connect(142);
  ASSERT_TRUE(client);
  Status query_status;
  std::thread query([&] {
    auto r = client->Query(kExplosiveQuery, 0, 60s);
    query_status = r.ok() ? Status::Ok() : r.status();
  });
  std::this_thread::sleep_for(500ms);
  const auto t0 = Clock::now();
  (*server)->Stop();
  const double stop_seconds = SecondsSince(t0);
  query.join();
  EXPECT_LT(stop_seconds, 1.0) << "Stop cancels the running query inside its join loop";
  // The cancelled query's reply (unavailable: cancelled), or the server seen leaving.
  EXPECT_EQ(query_status.code(), StatusCode::kUnavailable) << query_status.ToString();
}

// Issue 17, row 2: a NUL is refused before it travels, with the offline error; invalid UTF-8
// travels and the server refuses it with the same error as offline.
TEST(ServiceBounds, NulAndInvalidUtf8GetTheOfflineErrorOverDdsToo) {
  FakeBackend backend;
  auto server = Server::Start(backend, {.dds = Loopback(144)});
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  auto client = Client::Connect({.dds = Loopback(144), .validate_before_sending = false});
  ASSERT_TRUE(client.ok());
  ASSERT_TRUE((*client)->WaitForServer(5s).ok());
  embeddings::RankRequest nul = MugRequest(3);
  nul.task = std::string("handover\0junk", 13);
  auto r = (*client)->Rank(nul, 5s);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().ToString(), embeddings::ValidateRankRequest(nul).ToString());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  embeddings::RankRequest ids = MugRequest(2);
  ids.grasps[0].id = std::string("a\0x", 3);
  ids.grasps[1].id = std::string("a\0y", 3);
  auto d = (*client)->Rank(ids, 5s);
  ASSERT_FALSE(d.ok());
  EXPECT_NE(d.status().message().find("NUL byte"), std::string::npos) << d.status().ToString();
  embeddings::RankRequest utf = MugRequest(3);
  utf.grasps[2].id = "g\xc3";
  auto u = (*client)->Rank(utf, 5s);
  ASSERT_FALSE(u.ok());
  EXPECT_EQ(u.status().ToString(), embeddings::ValidateRankRequest(utf).ToString()) << "the server's error reply";
  EXPECT_EQ((*server)->stats().error_replies, 1u) << "the NUL requests never left the client";
  auto q = (*client)->Query(std::string("?o cage:hasPart\0 ?p", 20), 0, 5s);
  ASSERT_FALSE(q.ok());
  EXPECT_EQ(q.status().ToString(), kg::ParseQuery(std::string("?o cage:hasPart\0 ?p", 20)).status().ToString());
  EXPECT_TRUE((*client)->Rank(MugRequest(3), 5s).ok());
}

}  // namespace
}  // namespace cage::api
