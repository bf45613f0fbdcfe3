// Replicas and fail-over (docs/service.md, "Replicas"): several servers on one domain, each in
// a process of its own (replica_peer), so that a test can kill one with SIGKILL, stop it with
// SIGSTOP, or start one after its clients exist. Domain ids 210-219, one per TEST (215: --json output, 216: graphs and store state, 217: routing by model version).
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <future>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "cage/api/client.h"
#include "cage/embeddings/rank_request.h"
#include "replicas.h"  // RendezvousScore: which replica a client ranks first
#include "test_util.h"

extern char** environ;

namespace cage::api {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;
using testing::Loopback;
using testing::MugRequest;

const std::string kPeer = std::string(CAGE_BINARY_DIR) + "/tests/replica_peer";
const std::string kCage = std::string(CAGE_BINARY_DIR) + "/bin/cage";

// A replica_peer child: stopped by closing its standard input, or killed.
class Replica {
 public:
  Replica(int domain, const std::string& name, const std::string& version = "v1", int delay_ms = 0,
          const std::string& graph = "", const std::string& store_error = "")
      : name_(name) {
    std::vector<std::string> args = {kPeer, std::to_string(domain), name, version, std::to_string(delay_ms), graph, store_error};
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    int in[2], out[2];
    if (pipe2(in, O_CLOEXEC) != 0) return;
    if (pipe2(out, O_CLOEXEC) != 0) return;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, in[0], STDIN_FILENO);
    posix_spawn_file_actions_adddup2(&fa, out[1], STDOUT_FILENO);
    const int rc = posix_spawn(&pid_, kPeer.c_str(), &fa, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    close(in[0]);
    close(out[1]);
    stdin_ = in[1];
    if (rc != 0) {
      pid_ = -1;
      close(out[0]);
      return;
    }
    // "ready NAME" once it serves, after its log lines (it ends early with "error ...").
    std::string line;
    char c;
    while (read(out[0], &c, 1) == 1) {
      if (c != '\n') {
        line.push_back(c);
        continue;
      }
      if (line == "ready " + name) {
        ready_ = true;
        break;
      }
      line.clear();
    }
    close(out[0]);
  }
  ~Replica() { Kill(); }
  bool ready() const { return ready_; }
  pid_t pid() const { return pid_; }
  const std::string& name() const { return name_; }
  // SIGSTOP returns once the replica is stopped (kill only queues it: a request sent at once
  // could still be answered by the replica "stopped" for it).
  void Signal(int sig) const {
    if (pid_ <= 0) return;
    kill(pid_, sig);
    if (sig == SIGSTOP) {
      int status = 0;
      waitpid(pid_, &status, WUNTRACED);
    }
  }
  void Kill() {
    if (pid_ > 0) {
      kill(pid_, SIGCONT);
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
      pid_ = -1;
    }
    if (stdin_ >= 0) close(stdin_);
    stdin_ = -1;
  }

 private:
  std::string name_;
  pid_t pid_ = -1;
  int stdin_ = -1;
  bool ready_ = false;
};

std::unique_ptr<Client> Connect(int domain, ClientOptions options = {}) {
  options.dds = Loopback(domain);
  auto client = Client::Connect(options);
  EXPECT_TRUE(client.ok()) << client.status().ToString();
  if (!client.ok()) return nullptr;
  EXPECT_TRUE((*client)->WaitForServer(10s).ok());
  return std::move(*client);
}

// `cage` commands against the replicas of one domain, as a user runs them: each with its
// standard error into a file of a temporary folder of its own (removed at the end).
class CageRuns {
 public:
  CageRuns(int domain, const std::string& name)
      : dir_(::testing::TempDir() + "cage_" + name + "_" + std::to_string(getpid())),
        err_(dir_ + "/stderr.txt"),
        domain_(" --domain " + std::to_string(domain)) {
    std::filesystem::create_directories(dir_);
  }
  ~CageRuns() { std::filesystem::remove_all(dir_); }
  // `text` written into the folder's file `file`; returns its path.
  std::string Write(const std::string& file, const std::string& text) const {
    const std::string path = dir_ + "/" + file;
    std::ofstream(path) << text;
    return path;
  }
  // `cage <args> --domain D`: its exit code and standard output (standard error: Err()).
  testing::ShellRun Run(const std::string& args) const {
    return testing::RunShell("(" + kCage + " " + args + domain_ + " 2>" + err_ + ")", false);
  }
  // What the last Run wrote on standard error.
  std::string Err() const {
    std::ifstream in(err_);
    return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }

 private:
  std::string dir_, err_, domain_;
};

// Waits until `client` sees `n` live replicas (bounded).
bool SeesReplicas(Client& client, size_t n, std::chrono::milliseconds timeout = 10s) {
  const auto end = Clock::now() + timeout;
  while (Clock::now() < end) {
    if (client.Replicas(0ms).size() == n) return true;
    std::this_thread::sleep_for(20ms);
  }
  return false;
}

// Every reply is the one for its own request: its grasps carry the call's own prefix.
bool RepliesToItsOwnRequest(const embeddings::RankReply& reply, const std::string& prefix) {
  if (reply.grasps.empty()) return false;
  for (const auto& g : reply.grasps)
    if (g.id.rfind(prefix, 0) != 0) return false;
  return true;
}

TEST(Replicas, TwoReplicasNeverGiveAClientTwoReplies) {
  constexpr int kDomain = 210;
  Replica a(kDomain, "ra"), b(kDomain, "rb");
  ASSERT_TRUE(a.ready() && b.ready());
  auto client = Connect(kDomain);
  ASSERT_TRUE(client);
  ASSERT_TRUE(SeesReplicas(*client, 2));
  constexpr int kCalls = 200;
  std::set<std::string> answered_by;
  for (int i = 0; i < kCalls; ++i) {
    const std::string prefix = "c" + std::to_string(i) + "_g";
    auto reply = client->Rank(MugRequest(3, false, prefix), 5s);
    ASSERT_TRUE(reply.ok()) << reply.status().ToString();
    EXPECT_TRUE(RepliesToItsOwnRequest(*reply, prefix)) << "call " << i << " got another call's reply";
    answered_by.insert(client->last_replica());
  }
  const ClientStats stats = client->stats();
  EXPECT_EQ(stats.calls, static_cast<size_t>(kCalls));
  // Sticky: one replica answers this client while both live (unless a call was hedged).
  if (stats.hedges == 0) EXPECT_EQ(answered_by.size(), 1u);
  // Each request was computed once: the replicas' counts (published every second) add up to
  // the calls (plus any hedge or re-send). The other replica is not even sent them (they go in
  // the partition of the replica asked), but for the first few, written in the default
  // partition before that writer was matched: those it ignores.
  std::this_thread::sleep_for(1500ms);
  const std::vector<ReplicaInfo> replicas = client->Replicas(0ms);
  ASSERT_EQ(replicas.size(), 2u);
  uint64_t computed = 0, ignored = 0;
  for (const ReplicaInfo& r : replicas) {
    computed += r.rank_requests;
    ignored += r.other_replicas_requests;
    EXPECT_EQ(r.model_version, "v1");
    EXPECT_EQ(r.store, "fake-store");
  }
  EXPECT_GE(computed, static_cast<uint64_t>(kCalls));
  EXPECT_LE(computed, static_cast<uint64_t>(kCalls) + stats.hedges + stats.resends + 1);
  EXPECT_LE(ignored, static_cast<uint64_t>(kCalls) / 10);
  std::printf("%zu calls: %llu computed, %llu reached the other replica (ignored); %zu hedges, %zu resends, %zu late replies dropped\n",
              stats.calls, static_cast<unsigned long long>(computed), static_cast<unsigned long long>(ignored),
              stats.hedges, stats.resends, stats.late_replies_dropped);
}

TEST(Replicas, KillOfTheReplicaInUseMidCallStillCompletesTheCall) {
  constexpr int kDomain = 211;
  Replica a(kDomain, "ka", "v1", 300), b(kDomain, "kb", "v1", 300);
  ASSERT_TRUE(a.ready() && b.ready());
  // No hedging: the call can only complete by moving when its replica's liveliness is lost.
  auto client = Connect(kDomain, {.hedge_after = 0ms});
  ASSERT_TRUE(client);
  ASSERT_TRUE(SeesReplicas(*client, 2));
  ASSERT_TRUE(client->Rank(MugRequest(2), 5s).ok());
  const std::string used = client->last_replica();
  Replica& victim = used == a.name() ? a : b;
  ASSERT_EQ(victim.name(), used);
  auto call = std::async(std::launch::async, [&] {
    const auto start = Clock::now();
    auto reply = client->Rank(MugRequest(2, false, "mid_g"), 5s);
    return std::make_pair(std::move(reply), std::chrono::duration<double>(Clock::now() - start).count());
  });
  std::this_thread::sleep_for(100ms);  // the replica is computing it (300 ms)
  victim.Signal(SIGKILL);
  auto [reply, seconds] = call.get();
  ASSERT_TRUE(reply.ok()) << reply.status().ToString();
  EXPECT_TRUE(RepliesToItsOwnRequest(*reply, "mid_g"));
  EXPECT_NE(client->last_replica(), used);
  EXPECT_GE(client->stats().failovers, 1u);
  EXPECT_LT(seconds, 5.0);
  std::printf("replica %s killed mid-call: answered by %s after %.2f s\n", used.c_str(), client->last_replica().c_str(),
              seconds);
}

TEST(Replicas, ALaterReplicaJoinsAndTheFirstCallAfterARestartDoesNotTimeOut) {
  constexpr int kDomain = 212;
  auto first = std::make_unique<Replica>(kDomain, "ja");
  ASSERT_TRUE(first->ready());
  // At least 8 clients, and more until the rendezvous hash puts one on each replica (ids are
  // random: 8 clients would all rank the same replica first once in 128 runs).
  std::vector<std::unique_ptr<Client>> clients;
  std::set<std::string> expected;
  while (clients.size() < 8 || (expected.size() < 2 && clients.size() < 64)) {
    clients.push_back(Connect(kDomain));
    ASSERT_TRUE(clients.back());
    ASSERT_TRUE(clients.back()->Rank(MugRequest(2), 5s).ok());
    EXPECT_EQ(clients.back()->last_replica(), "ja");
    const uint64_t id = clients.back()->id();
    expected.insert(internal::RendezvousScore(id, "jb") > internal::RendezvousScore(id, "ja") ? "jb" : "ja");
  }
  ASSERT_EQ(expected.size(), 2u);
  const int kClients = static_cast<int>(clients.size());
  // A second replica, started while the clients run: they see it and some move to it.
  auto second = std::make_unique<Replica>(kDomain, "jb");
  ASSERT_TRUE(second->ready());
  std::set<std::string> answered_by;
  for (auto& c : clients) {
    ASSERT_TRUE(SeesReplicas(*c, 2));
    for (int k = 0; k < 3; ++k) {
      auto reply = c->Rank(MugRequest(2), 5s);
      ASSERT_TRUE(reply.ok()) << reply.status().ToString();
      answered_by.insert(c->last_replica());
    }
  }
  EXPECT_EQ(answered_by.size(), 2u) << kClients << " clients, 2 replicas: rendezvous hashing puts some on each";
  // Both killed, one started again under the same name: every client's first call works.
  first->Signal(SIGKILL);
  second->Signal(SIGKILL);
  first.reset();
  second.reset();
  Replica again(kDomain, "ja");
  ASSERT_TRUE(again.ready());
  int ok = 0;
  for (auto& c : clients) {
    const auto start = Clock::now();
    auto reply = c->Rank(MugRequest(2), 2s);  // the command line's default timeout
    EXPECT_TRUE(reply.ok()) << reply.status().ToString() << " after "
                            << std::chrono::duration<double>(Clock::now() - start).count() << " s";
    ok += reply.ok();
  }
  EXPECT_EQ(ok, kClients);
}

TEST(Replicas, AStoppedReplicaIsSurvivedWithinTheDeadline) {
  constexpr int kDomain = 213;
  Replica a(kDomain, "sa"), b(kDomain, "sb");
  ASSERT_TRUE(a.ready() && b.ready());
  auto moving = Connect(kDomain, {.hedge_after = 0ms});  // moves on liveliness only
  auto hedging = Connect(kDomain);                          // hedges after 100 ms
  ASSERT_TRUE(moving && hedging);
  ASSERT_TRUE(SeesReplicas(*moving, 2) && SeesReplicas(*hedging, 2));
  ASSERT_TRUE(moving->Rank(MugRequest(2), 5s).ok());
  const std::string used = moving->last_replica();
  Replica& victim = used == a.name() ? a : b;
  victim.Signal(SIGSTOP);
  for (Client* c : {moving.get(), hedging.get()}) {
    for (int k = 0; k < 3; ++k) {
      const auto start = Clock::now();
      auto reply = c->Rank(MugRequest(2), 2s);
      const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
      ASSERT_TRUE(reply.ok()) << reply.status().ToString();
      EXPECT_NE(c->last_replica(), used);
      EXPECT_LT(seconds, 1.5);
      if (k == 0) std::printf("%s stopped: first call answered by %s in %.3f s\n", used.c_str(), c->last_replica().c_str(), seconds);
    }
  }
  victim.Signal(SIGCONT);
  ASSERT_TRUE(SeesReplicas(*moving, 2));
  EXPECT_TRUE(moving->Rank(MugRequest(2), 2s).ok());
}

TEST(Replicas, AClientMayRequireAModelVersionAndDisagreementIsReported) {
  constexpr int kDomain = 214;
  Replica a(kDomain, "va", "v1"), b(kDomain, "vb", "v2");
  ASSERT_TRUE(a.ready() && b.ready());
  auto v2 = Connect(kDomain, {.model_version = "v2"});
  ASSERT_TRUE(v2);
  for (int k = 0; k < 5; ++k) {
    auto reply = v2->Rank(MugRequest(2), 5s);
    ASSERT_TRUE(reply.ok()) << reply.status().ToString();
    EXPECT_EQ(reply->model_version, "v2");
    EXPECT_EQ(v2->last_replica(), "vb");
  }
  auto v3 = Connect(kDomain, {.model_version = "v3"});
  ASSERT_TRUE(v3);
  auto none = v3->Rank(MugRequest(2), 2s);
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.status().code(), StatusCode::kFailedPrecondition) << none.status().ToString();
  EXPECT_NE(none.status().message().find("v3"), std::string::npos) << none.status().ToString();
  // `cage status`: both replicas, and that they disagree (exit 1).
  const auto status = testing::RunShell(kCage + " status --domain " + std::to_string(kDomain) + " --json", false);
  EXPECT_EQ(status.code, 1) << status.out;
  EXPECT_NE(status.out.find("\"va\""), std::string::npos) << status.out;
  EXPECT_NE(status.out.find("\"vb\""), std::string::npos) << status.out;
  EXPECT_NE(status.out.find("\"model_versions_disagree\": true"), std::string::npos) << status.out;
}

// `--json` stays JSON when replicas disagree: the client's warning (and `cage status`'s
// WARNING lines) go to standard error. `cage status --json` failed to parse 5 of 5 times and
// `cage rank --json` 5 of 20 with the warning on standard output.
TEST(Replicas, JsonOutputStaysJsonWhenReplicasDisagree) {
  constexpr int kDomain = 215;
  Replica a(kDomain, "ja", "v1"), b(kDomain, "jb", "v2");
  ASSERT_TRUE(a.ready() && b.ready());
  const CageRuns runs(kDomain, "json");
  const std::string request = runs.Write("mug.json", embeddings::RankRequestToJson(MugRequest(3)));
  for (int k = 0; k < 3; ++k) {
    const auto status = runs.Run("status --json");
    EXPECT_EQ(status.code, 1) << status.out;
    EXPECT_TRUE(nlohmann::json::accept(status.out)) << "run " << k << ": not JSON:\n" << status.out;
    EXPECT_NE(runs.Err().find("the live replicas disagree on their model version"), std::string::npos)
        << "the warning is on standard error: " << runs.Err();
  }
  const auto human = runs.Run("status");
  EXPECT_EQ(human.out.find("WARNING"), std::string::npos) << human.out;
  EXPECT_NE(runs.Err().find("WARNING: the replicas serve 2 different model versions"), std::string::npos) << runs.Err();
  int parsed = 0;
  constexpr int kRuns = 10;
  for (int k = 0; k < kRuns; ++k) {
    const auto rank = runs.Run("rank --json --request " + request);
    EXPECT_EQ(rank.code, 0) << runs.Err();
    parsed += nlohmann::json::accept(rank.out);
    EXPECT_TRUE(nlohmann::json::accept(rank.out)) << "run " << k << ": not JSON:\n" << rank.out;
  }
  EXPECT_EQ(parsed, kRuns);
}

// `cage status` notices replicas of one store whose graphs differ (a copy of the store, or one
// not following it) and a replica whose store does not answer: exit 1 and a WARNING on
// standard error (it exited 0).
TEST(Replicas, StatusNoticesDifferentGraphsAndAStoreThatIsDown) {
  constexpr int kDomain = 216;
  const CageRuns runs(kDomain, "graphs");
  auto status = [&] {
    auto r = runs.Run("status --json");
    return std::make_pair(r, runs.Err());
  };
  {
    Replica a(kDomain, "ga", "v1", 0, "10 triples, commit 3"), b(kDomain, "gb", "v1", 0, "10 triples, commit 3");
    ASSERT_TRUE(a.ready() && b.ready());
    auto [same, same_err] = status();
    EXPECT_EQ(same.code, 0) << same.out << same_err;
    auto j = nlohmann::json::parse(same.out, nullptr, false);
    EXPECT_EQ(j["graphs_disagree"], false) << same.out;
    EXPECT_EQ(j["replicas"][0]["graph"], "10 triples, commit 3") << same.out;
  }
  {
    Replica a(kDomain, "ga", "v1", 0, "10 triples, commit 3"), b(kDomain, "gb", "v1", 0, "12 triples, commit 5");
    ASSERT_TRUE(a.ready() && b.ready());
    auto [differ, differ_err] = status();
    EXPECT_EQ(differ.code, 1) << differ.out << differ_err;
    auto j = nlohmann::json::parse(differ.out, nullptr, false);
    EXPECT_EQ(j["graphs_disagree"], true) << differ.out;
    EXPECT_EQ(j["model_versions_disagree"], false) << differ.out;
  }
  {
    Replica a(kDomain, "ga", "v1", 0, "10 triples, commit 3", "unavailable: the PostgreSQL server does not answer");
    ASSERT_TRUE(a.ready());
    auto [down, down_err] = status();
    EXPECT_EQ(down.code, 1) << down.out << down_err;
    auto j = nlohmann::json::parse(down.out, nullptr, false);
    EXPECT_EQ(j["stores_unavailable"], 1) << down.out;
    EXPECT_NE(down_err.find("WARNING: the store of replica ga does not answer: unavailable: the PostgreSQL server"),
              std::string::npos)
        << down_err;
  }
}

// Replicas serving different models: every client that names no model version goes to the one
// RoutedModelVersion picks — here the newer replica's (one replica each, b started last) —
// run after run; each run warns on standard error and `cage status` says which. (A one-shot
// `cage rank` got each model half of the time, exit 0, and warned in 3 of 10 runs.)
TEST(Replicas, OneShotClientsGetTheSameModelWhenReplicasDisagree) {
  constexpr int kDomain = 217;
  Replica a(kDomain, "ma", "v1");
  ASSERT_TRUE(a.ready());
  std::this_thread::sleep_for(20ms);  // b starts later: its started_unix_ms is greater
  Replica b(kDomain, "mb", "v2");
  ASSERT_TRUE(b.ready());
  const CageRuns runs(kDomain, "routed");
  const std::string request = runs.Write("mug.json", embeddings::RankRequestToJson(MugRequest(3)));
  constexpr int kRuns = 20;
  int v2 = 0, warned = 0;
  for (int k = 0; k < kRuns; ++k) {
    const auto rank = runs.Run("rank --json --request " + request);
    EXPECT_EQ(rank.code, 0) << runs.Err();
    const auto j = nlohmann::json::parse(rank.out, nullptr, false);
    ASSERT_FALSE(j.is_discarded()) << rank.out;
    v2 += j.value("model_version", "") == "v2";
    warned += runs.Err().find("requests that name no model version go to model version v2") != std::string::npos;
  }
  EXPECT_EQ(v2, kRuns) << "every one-shot run is answered by model v2";
  EXPECT_EQ(warned, kRuns) << "every run warns on standard error";
  // In-process clients with different ids: the same.
  for (int k = 0; k < 5; ++k) {
    auto client = Connect(kDomain);
    ASSERT_TRUE(client);
    auto reply = client->Rank(MugRequest(2), 5s);
    ASSERT_TRUE(reply.ok()) << reply.status().ToString();
    EXPECT_EQ(reply->model_version, "v2");
    EXPECT_EQ(client->last_replica(), "mb");
  }
  // Asking for v1 still gets v1.
  auto v1 = Connect(kDomain, {.model_version = "v1"});
  ASSERT_TRUE(v1);
  auto old = v1->Rank(MugRequest(2), 5s);
  ASSERT_TRUE(old.ok()) << old.status().ToString();
  EXPECT_EQ(old->model_version, "v1");
  const auto status = runs.Run("status --json");
  const auto j = nlohmann::json::parse(status.out, nullptr, false);
  EXPECT_EQ(j["routed_model_version"], "v2") << status.out;
}

}  // namespace
}  // namespace cage::api
