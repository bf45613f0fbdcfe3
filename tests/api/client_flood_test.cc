// Issue 17, row 6: the server's per-client state is bounded. A raw DDS writer (what a hostile
// tool built from api/idl/cage.idl can do) sends rank requests each with a new client id; the
// server runs in a forked child (forked before this process touches DDS) so that its memory
// can be read from /proc. Requests have no key and replies are keyed on one of REPLY_SLOTS
// slots, so DDS keeps nothing per id; the server's client table stays at its cap
// (ServerOptions::max_clients); every request is answered; and the server's resident memory
// stops growing once every reply slot has been used. Domain 147.
//
// CAGE_FLOOD_CLIENTS=200000 build/tests/client_flood_test prints the figures of a larger flood
// (docs/service.md, "Per-client state").
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <thread>

#include "cage.h"
#include "cage/api/service.h"
#include "dds_util.h"
#include "test_util.h"

namespace cage::api {
namespace {

using namespace std::chrono_literals;
constexpr int kDomain = 147;

using testing::RssKb;

size_t FloodClients() {
  const char* env = std::getenv("CAGE_FLOOD_CLIENTS");
  return env && std::atol(env) > 0 ? static_cast<size_t>(std::atol(env)) : 80000;
}

TEST(ClientFlood, EveryRequestWithANewClientIdIsAnsweredAndServerMemoryStaysFlat) {
  constexpr size_t kMaxClients = 512;
  int to_child[2], from_child[2];
  ASSERT_EQ(pipe(to_child), 0);
  ASSERT_EQ(pipe(from_child), 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    close(to_child[1]);
    close(from_child[0]);
    testing::FakeBackend backend;
    auto server = Server::Start(backend, {.dds = testing::Loopback(kDomain), .max_clients = kMaxClients});
    if (!server.ok()) _exit(2);
    char cmd = 0;
    while (read(to_child[0], &cmd, 1) == 1) {  // 's': send the stats; EOF: quit
      const ServerStats s = (*server)->stats();
      const size_t fields[3] = {s.rank_requests, s.clients_seen, s.clients_active};
      if (write(from_child[1], fields, sizeof fields) != sizeof fields) _exit(3);
    }
    _exit(0);
  }
  close(to_child[0]);
  close(from_child[1]);
  auto stats = [&](size_t* requests, size_t* seen, size_t* active) {
    const char cmd = 's';
    ASSERT_EQ(write(to_child[1], &cmd, 1), 1);
    size_t fields[3];
    ASSERT_EQ(read(from_child[0], fields, sizeof fields), static_cast<ssize_t>(sizeof fields));
    *requests = fields[0];
    *seen = fields[1];
    *active = fields[2];
  };

  // The flooding tool: one participant, one request writer and one reply reader.
  auto participant = internal::Participant::Create(testing::Loopback(kDomain));
  ASSERT_TRUE(participant.ok()) << participant.status().ToString();
  const dds_entity_t p = participant->get();
  const dds_entity_t rq_topic = dds_create_topic(p, &cage_idl_RankRequest_desc, internal::kRankRequestTopic, nullptr, nullptr);
  const dds_entity_t rr_topic = dds_create_topic(p, &cage_idl_RankReply_desc, internal::kRankReplyTopic, nullptr, nullptr);
  ASSERT_GT(rq_topic, 0);
  ASSERT_GT(rr_topic, 0);
  auto rq_qos = internal::ServiceQos(internal::kRequestDepth);
  auto rr_qos = internal::ServiceQos(internal::kReplyDepth);
  const dds_entity_t writer = dds_create_writer(p, rq_topic, rq_qos.get(), nullptr);
  const dds_entity_t reader = dds_create_reader(p, rr_topic, rr_qos.get(), nullptr);
  ASSERT_GT(writer, 0);
  ASSERT_GT(reader, 0);
  for (int i = 0; i < 200; ++i) {  // until the server's reader and writer are matched
    dds_publication_matched_status_t pm{};
    dds_subscription_matched_status_t sm{};
    dds_get_publication_matched_status(writer, &pm);
    dds_get_subscription_matched_status(reader, &sm);
    if (pm.current_count > 0 && sm.current_count > 0) break;
    std::this_thread::sleep_for(50ms);
  }

  const size_t n = FloodClients();
  size_t replies = 0;
  auto take_replies = [&] {
    void* samples[64] = {nullptr};
    dds_sample_info_t infos[64];
    dds_return_t got;
    while ((got = dds_take(reader, samples, infos, 64, 64)) > 0) {
      for (int i = 0; i < got; ++i) replies += infos[i].valid_data;
      dds_return_loan(reader, samples, got);
    }
  };
  // The first half of the flood uses every reply slot many times over (measured: the server's
  // memory stops growing after about 40,000 ids); the second half must add nothing.
  const size_t warm = n / 2;
  ASSERT_GE(warm, 8 * static_cast<size_t>(cage_idl_REPLY_SLOTS));
  const long rss_start = RssKb(child);
  long rss_warm = 0, rss_end = 0;
  const auto start = std::chrono::steady_clock::now();
  for (size_t i = 0; i < n; ++i) {
    cage_idl_RankRequest rq{};  // an empty task: an invalid_argument reply, cheap to compute
    rq.client = 0x5eed000000000000ull + i;
    rq.request_id = 1;
    ASSERT_EQ(dds_write(writer, &rq), DDS_RETCODE_OK) << "request " << i;
    // At most 128 requests ahead of the replies: a flood at the server's pace, within its
    // request queue (beyond it the oldest requests are dropped, docs/service.md).
    while (i + 1 - replies > 128) {
      take_replies();
      if (i + 1 - replies > 128) std::this_thread::sleep_for(1ms);
      ASSERT_LT(std::chrono::steady_clock::now() - start, 300s) << "the server stopped answering at " << replies;
    }
    if (i + 1 == warm) rss_warm = RssKb(child);
  }
  while (replies < n && std::chrono::steady_clock::now() - start < 300s) {
    take_replies();
    std::this_thread::sleep_for(1ms);
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  rss_end = RssKb(child);
  size_t requests = 0, seen = 0, active = 0;
  stats(&requests, &seen, &active);
  std::printf("%zu client ids in %.1f s: %zu replies; server RSS %ld kB before, %ld kB after %zu ids, %ld kB at the "
              "end (%+ld kB in the second half); %zu ids admitted, %zu in the table (cap %zu)\n",
              n, seconds, replies, rss_start, rss_warm, warm, rss_end, rss_end - rss_warm, seen, active, kMaxClients);
  EXPECT_EQ(replies, n) << "every request is answered";
  EXPECT_EQ(requests, n);
  EXPECT_EQ(seen, n) << "each id was new when seen";
  EXPECT_LE(active, kMaxClients) << "the client table stays at its cap";
  // Flat: the flood's second half costs nothing that stays (allocator slack only). Before, with
  // requests and replies keyed on the client id, 20,000 ids took the server from 8.6 to 30.3 MB
  // and kept growing (153 MB after 100,000).
  EXPECT_LT(rss_end - rss_warm, 2 * 1024) << "server memory grew with the client ids";

  close(to_child[1]);  // the child quits
  int status = 0;
  waitpid(child, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
}

}  // namespace
}  // namespace cage::api
