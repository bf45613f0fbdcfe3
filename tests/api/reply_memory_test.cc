// Issue 23, item 8: what the server keeps for the replies it wrote is bounded in bytes, not only
// in reply slots. The server is the real one: `cage serve` of this build over the starter store
// and a model trained on it (no fake backend), in a child process whose VmRSS is read from
// /proc. A raw DDS tool built from api/idl/cage.idl (what a hostile program can do) sends rank
// requests (50 grasps with traces: the largest rank replies) and graph queries (a few hundred
// rows), each with a new client id, so that its replies cycle through every one of the
// REPLY_SLOTS reply slots several times; it reads its replies from the default partition (the
// shared reply writer, docs/service.md "Reply routing"). Then it makes reply readers in
// partitions of their own, as many clients would, and sends one request per reader: the server
// writes into each partition until its reply-writer budget and no further. Domain 190.
//
//   CAGE_REPLY_MEMORY_ROUNDS=4 build/tests/reply_memory_test
//   CAGE_REPLY_MEMORY_ROUTES=1100 build/tests/reply_memory_test   (more clients than routes)
//
// prints the figures of docs/service.md ("Reply memory"); the default (2 rounds over the slots
// per kind) is what ctest runs.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "cage.h"
#include "cli/starter_request.h"
#include "dds_util.h"
#include "shell.h"
#include "test_util.h"
#include "reply_routes.h"
#include "wire.h"

namespace cage::api {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;
constexpr int kDomain = 190;
const std::string kCage = std::string(CAGE_BINARY_DIR) + "/bin/cage";
const std::string kStarter = std::string(CAGE_SOURCE_DIR) + "/datasets/starter";

using testing::RssKb;

size_t SlotsUsed() {
  const char* env = std::getenv("CAGE_REPLY_MEMORY_SLOTS");
  return env && std::atoi(env) > 0 ? static_cast<size_t>(std::atoi(env)) : cage_idl_REPLY_SLOTS;
}

size_t RouteReaders() {
  const char* env = std::getenv("CAGE_REPLY_MEMORY_ROUTES");
  return env && std::atoi(env) > 0 ? static_cast<size_t>(std::atoi(env)) : 200;
}

int Rounds() {
  const char* env = std::getenv("CAGE_REPLY_MEMORY_ROUNDS");
  return env && std::atoi(env) > 0 ? std::atoi(env) : 2;
}

// 50 grasps on the starter's mug, traced: a rank reply of about 70 KB.
embeddings::RankRequest TracedRequest() {
  return cli::StarterMugRequest(
      {.grasps = 50, .task = "handover", .state = "hot", .part_material = "", .x_spacing = 0.002, .explain = true});
}

// One raw request writer and reply reader of a service, in the default partition.
struct RawService {
  dds_entity_t writer = 0, reader = 0;
};

template <typename Request, typename Reply>
class Flood {
 public:
  Flood(dds_entity_t participant, const dds_topic_descriptor_t* rq, const char* rq_name,
        const dds_topic_descriptor_t* rr, const char* rr_name) {
    const dds_entity_t rq_topic = dds_create_topic(participant, rq, rq_name, nullptr, nullptr);
    const dds_entity_t rr_topic = dds_create_topic(participant, rr, rr_name, nullptr, nullptr);
    auto rq_qos = internal::ServiceQos(internal::kRequestDepth);
    auto rr_qos = internal::ServiceQos(internal::kReplyDepth);
    svc_.writer = dds_create_writer(participant, rq_topic, rq_qos.get(), nullptr);
    svc_.reader = dds_create_reader(participant, rr_topic, rr_qos.get(), nullptr);
  }
  bool ok() const { return svc_.writer > 0 && svc_.reader > 0; }
  dds_entity_t writer() const { return svc_.writer; }
  bool Matched() const {
    dds_publication_matched_status_t pm{};
    dds_subscription_matched_status_t sm{};
    dds_get_publication_matched_status(svc_.writer, &pm);
    dds_get_subscription_matched_status(svc_.reader, &sm);
    return pm.current_count > 0 && sm.current_count > 0;
  }
  // Sends `n` requests from `fill(i, &sample)`, at most 32 ahead of the replies; returns the
  // replies received (valid data, status ok counted in *ok_replies).
  size_t Run(size_t n, const std::function<void(size_t, Request*)>& fill, size_t* ok_replies) {
    size_t replies = 0;
    auto take = [&] {
      void* samples[64] = {nullptr};
      dds_sample_info_t infos[64];
      dds_return_t got;
      while ((got = dds_take(svc_.reader, samples, infos, 64, 64)) > 0) {
        for (int i = 0; i < got; ++i) {
          if (!infos[i].valid_data || static_cast<const Reply*>(samples[i])->request_id == 0) continue;
          ++replies;
          *ok_replies += static_cast<const Reply*>(samples[i])->status.code == 0;
        }
        dds_return_loan(svc_.reader, samples, got);
      }
    };
    const auto start = Clock::now();
    for (size_t i = 0; i < n; ++i) {
      Request rq{};
      fill(i, &rq);
      if (dds_write(svc_.writer, &rq) != DDS_RETCODE_OK) return replies;
      while (i + 1 > replies + 32 && Clock::now() - start < 120s) {
        take();
        if (i + 1 > replies + 32) std::this_thread::sleep_for(200us);
      }
    }
    while (replies < n && Clock::now() - start < 120s) {
      take();
      std::this_thread::sleep_for(1ms);
    }
    return replies;
  }

 private:
  RawService svc_;
};

class ServeProcess {
 public:
  explicit ServeProcess(const std::vector<std::string>& args) {
    pid_ = fork();
    if (pid_ == 0) {
      std::vector<char*> argv;
      argv.push_back(const_cast<char*>(kCage.c_str()));
      for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
      argv.push_back(nullptr);
      execv(kCage.c_str(), argv.data());
      _exit(127);
    }
  }
  ~ServeProcess() {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      int status = 0;
      waitpid(pid_, &status, 0);
    }
  }
  pid_t pid() const { return pid_; }

 private:
  pid_t pid_ = -1;
};

TEST(ReplyMemory, RepliesCyclingEverySlotStayWithinTheByteBudget) {
  ASSERT_TRUE(std::filesystem::exists(kCage)) << kCage;
  const std::string dir = std::filesystem::temp_directory_path() / ("cage_reply_memory_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  const std::string db = dir + "/starter.db", model = dir + "/starter.cage";
  ASSERT_EQ(testing::RunShell(kCage + " graph import --store " + db + " --rdf " + kStarter + "/starter.ttl").code, 0);
  ASSERT_EQ(testing::RunShell(kCage + " train --store " + db + " --out " + model +
                              " --no-grasp-descriptor --no-object-descriptor").code, 0);
  ServeProcess serve({"serve", "--store", db, "--model", model, "--domain", std::to_string(kDomain), "--no-follow",
                      "--log-level", "warn"});
  ASSERT_GT(serve.pid(), 0);

  auto participant = internal::Participant::Create(testing::Loopback(kDomain));
  ASSERT_TRUE(participant.ok()) << participant.status().ToString();
  const dds_entity_t p = participant->get();
  Flood<cage_idl_RankRequest, cage_idl_RankReply> rank(p, &cage_idl_RankRequest_desc, internal::kRankRequestTopic,
                                                       &cage_idl_RankReply_desc, internal::kRankReplyTopic);
  Flood<cage_idl_GraphQueryRequest, cage_idl_GraphQueryReply> query(
      p, &cage_idl_GraphQueryRequest_desc, internal::kQueryRequestTopic, &cage_idl_GraphQueryReply_desc,
      internal::kQueryReplyTopic);
  ASSERT_TRUE(rank.ok() && query.ok());
  const auto up = Clock::now();
  while (!(rank.Matched() && query.Matched()) && Clock::now() - up < 30s) std::this_thread::sleep_for(50ms);
  ASSERT_TRUE(rank.Matched() && query.Matched()) << "cage serve on domain " << kDomain << " not matched";
  std::this_thread::sleep_for(500ms);  // its start-up allocations settle

  const dds_entity_t rank_writer_for_routes = rank.writer();
  const size_t slots = cage_idl_REPLY_SLOTS;
  const size_t n = static_cast<size_t>(Rounds()) * slots;
  const embeddings::RankRequest traced = TracedRequest();
  const internal::RankBodyWire body(traced);
  const std::string pattern = "?s ?p ?o LIMIT 400";
  auto rank_fill = [&](size_t i, cage_idl_RankRequest* rq) {
    rq->client = 0x7ea1000000000000ull + i % SlotsUsed();  // slot i % REPLY_SLOTS
    rq->request_id = i + 1;
    rq->body = body.body();
  };
  auto query_fill = [&](size_t i, cage_idl_GraphQueryRequest* rq) {
    rq->client = 0x7ea2000000000000ull + i % SlotsUsed();
    rq->request_id = i + 1;
    internal::CopyBounded(pattern, rq->pattern);
  };
  const long rss_start = RssKb(serve.pid());
  struct Phase {
    const char* what;
    size_t replies, ok;
    long rss_after_first_round, rss_end;
    double seconds;
  };
  std::vector<Phase> phases;
  auto run = [&](const char* what, auto& flood, auto fill) {
    Phase ph{what, 0, 0, 0, 0, 0};
    const auto t0 = Clock::now();
    ph.replies = flood.Run(slots, fill, &ph.ok);
    ph.rss_after_first_round = RssKb(serve.pid());
    auto shifted = [&](size_t i, auto* rq) { fill(i + slots, rq); };
    ph.replies += flood.Run(n - slots, shifted, &ph.ok);
    ph.rss_end = RssKb(serve.pid());
    ph.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
    phases.push_back(ph);
  };
  run("rank, 50 grasps traced", rank, rank_fill);
  run("graph query, 400 rows", query, query_fill);

  std::printf("cage serve (starter store and model), %zu requests per kind, each with a new client id (%zu rounds "
              "over the %zu reply slots); server VmRSS %ld kB at the start\n",
              n, n / slots, slots, rss_start);
  long previous = rss_start;
  for (const Phase& ph : phases) {
    std::printf("  %-24s %zu replies (%zu ok) in %.1f s: %ld kB after the first round (%+ld kB), %ld kB at the end "
                "(%+ld kB over the later rounds)\n",
                ph.what, ph.replies, ph.ok, ph.seconds, ph.rss_after_first_round, ph.rss_after_first_round - previous,
                ph.rss_end, ph.rss_end - ph.rss_after_first_round);
    previous = ph.rss_end;
    EXPECT_EQ(ph.replies, n) << ph.what << ": every request is answered";
    EXPECT_EQ(ph.ok, n) << ph.what << ": every reply is a result, not an error";
  }
  // Clients with reply partitions of their own: each reader is a route (reply_routes.h), at most
  // max_reply_routes (1024) of them, and their replies count in the same byte budget.
  const size_t readers = RouteReaders();
  long rss_routes_before = RssKb(serve.pid()), rss_routes_end = 0;
  size_t routed_replies = 0;
  {
    const dds_entity_t rr_topic = dds_create_topic(p, &cage_idl_RankReply_desc, internal::kRankReplyTopic, nullptr, nullptr);
    std::vector<dds_entity_t> own(readers);
    for (size_t r = 0; r < readers; ++r) {
      auto qos = internal::Qos(dds_create_qos());
      const std::string partition = internal::ReplyPartition("", 0x7ea3000000000000ull + r);
      const char* names[] = {partition.c_str()};
      dds_qset_partition(qos.get(), 1, names);
      const dds_entity_t sub = dds_create_subscriber(p, qos.get(), nullptr);
      auto rqos = internal::ServiceQos(internal::kReplyDepth);
      own[r] = dds_create_reader(sub, rr_topic, rqos.get(), nullptr);
      ASSERT_GT(own[r], 0);
    }
    auto matched = [&] {
      size_t m = 0;
      for (dds_entity_t rd : own) {
        dds_subscription_matched_status_t sm{};
        dds_get_subscription_matched_status(rd, &sm);
        m += sm.current_count > 0;
      }
      return m;
    };
    const auto t0 = Clock::now();
    // At most ServerOptions::max_reply_routes (1024) routes at once: beyond, the least recently
    // used one goes, and is made again when its client calls.
    const size_t routable = std::min<size_t>(readers, 1024);
    while (matched() < routable && Clock::now() - t0 < 60s) std::this_thread::sleep_for(100ms);
    const size_t routes = matched();
    rss_routes_before = RssKb(serve.pid());
    // Every reply read as it arrives (a traced rank takes milliseconds on a loaded machine: the
    // replies keep coming after the requests are written), until all are in or 60 s passed.
    auto take_replies = [&] {
      for (dds_entity_t rd : own) {
        void* samples[16] = {nullptr};
        dds_sample_info_t infos[16];
        dds_return_t got;
        while ((got = dds_take(rd, samples, infos, 16, 16)) > 0) {
          for (int i = 0; i < got; ++i) routed_replies += infos[i].valid_data;
          dds_return_loan(rd, samples, got);
        }
      }
    };
    for (size_t round = 0; round < 2; ++round) {
      for (size_t r = 0; r < readers; ++r) {
        cage_idl_RankRequest rq{};
        rank_fill(r, &rq);
        rq.client = 0x7ea3000000000000ull + r;
        rq.request_id = 100000 + round * readers + r;
        ASSERT_EQ(dds_write(rank_writer_for_routes, &rq), DDS_RETCODE_OK);
        if (r % 64 == 63) {  // within the server's request queue (256)
          std::this_thread::sleep_for(100ms);
          take_replies();
        }
      }
      for (int k = 0; k < 20; ++k, std::this_thread::sleep_for(100ms)) take_replies();
    }
    for (const auto until = Clock::now() + 60s; routed_replies < 2 * readers && Clock::now() < until;) {
      std::this_thread::sleep_for(100ms);
      take_replies();
    }
    rss_routes_end = RssKb(serve.pid());
    std::printf("  %zu clients with reply partitions of their own (%zu routes matched in %.1f s): %zu of %zu replies "
                "read there; server VmRSS %ld kB before their requests, %ld kB after (%+ld kB)\n",
                readers, routes, std::chrono::duration<double>(Clock::now() - t0).count(), routed_replies, 2 * readers,
                rss_routes_before, rss_routes_end, rss_routes_end - rss_routes_before);
    EXPECT_EQ(routes, routable) << "every reply reader in its own partition gets a route, up to the bound";
    EXPECT_GE(routed_replies, 2 * readers * 9 / 10) << "the replies reach their partitions";
    for (dds_entity_t rd : own) dds_delete(rd);
  }
  EXPECT_LT(rss_routes_end - rss_routes_before, 48 * 1024) << "routes kept memory beyond the reply budget";

  const long total = phases.back().rss_end - rss_start;
  std::printf("  in all: %+ld kB over both floods\n", total);
  // The budget (docs/service.md, "Reply memory"): what stays for replies already written is a
  // few MB whatever the slots; before, 4096 slots held about one reply each (~60 KB traced).
  EXPECT_LT(total, 48 * 1024) << "the server kept memory per reply slot";
  for (const Phase& ph : phases) EXPECT_LT(ph.rss_end - ph.rss_after_first_round, 8 * 1024) << ph.what;
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace cage::api
