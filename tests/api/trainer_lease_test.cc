// One trainer per fleet (cage/api/trainer_lease.h; docs/service.md, "One trainer per fleet"), on a
// temporary PostgreSQL cluster (tests/postgres_test_cluster.h): of the leases on one database
// exactly one is held, and it passes to the other when its holder goes; then three `cage serve`
// replicas of one store (domain 226), a kill -9 of the one that trains, and a label taught
// afterwards is learned by the replica that took the lease and served by the other.
#include "cage/api/trainer_lease.h"

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "postgres_test_cluster.h"
#include "shell.h"

namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using cage::api::TrainerLease;

template <typename Pred>
bool Eventually(Pred pred, std::chrono::milliseconds within) {
  const auto until = std::chrono::steady_clock::now() + within;
  while (std::chrono::steady_clock::now() < until) {
    if (pred()) return true;
    std::this_thread::sleep_for(50ms);
  }
  return pred();
}

TEST(TrainerLease, OneOfTwoHoldsItAndItPassesWhenTheHolderGoes) {
  std::string uri;
  CAGE_REQUIRE_POSTGRES(uri);
  std::atomic<int> changes_a{0}, changes_b{0};
  auto a = std::make_unique<TrainerLease>(uri, [&](bool) { ++changes_a; }, 100ms);
  ASSERT_TRUE(Eventually([&] { return a->held(); }, 5s)) << "the first lease on an empty database";
  TrainerLease b(uri, [&](bool) { ++changes_b; }, 100ms);
  std::this_thread::sleep_for(500ms);  // b tried several times
  EXPECT_TRUE(a->shared() && b.shared());
  EXPECT_TRUE(a->held());
  EXPECT_FALSE(b.held()) << "two holders";
  EXPECT_EQ(changes_b, 0);
  a.reset();  // its session ends: the lease is free
  EXPECT_EQ(changes_a, 2) << "held, then released";
  EXPECT_TRUE(Eventually([&] { return b.held(); }, 5s)) << "handed over";
  EXPECT_EQ(changes_b, 1);
}

TEST(TrainerLease, AStoreThatIsNotPostgresHoldsItAtOnce) {
  bool held = false;
  TrainerLease lease("/tmp/some.db", [&](bool h) { held = h; });
  EXPECT_FALSE(lease.shared());
  EXPECT_TRUE(lease.held());
  EXPECT_TRUE(held) << "on_change(true) from the constructor";
}

cage::api::testing::ShellRun Cage(const std::string& args) {
  return cage::api::testing::RunShell(std::string(CAGE_BINARY_DIR) + "/bin/cage " + args);
}
std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}
size_t Count(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

TEST(TrainerLease, ThreeReplicasOneTrainerKillNineHandsItOverAndALabelIsLearned) {
  std::string uri;
  CAGE_REQUIRE_POSTGRES(uri);
  const fs::path dir = fs::temp_directory_path() / ("cage_lease_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const std::string store = "'" + uri + "'", model = (dir / "starter.cage").string();
  const std::string starter = std::string(CAGE_SOURCE_DIR) + "/datasets/starter/starter.ttl";
  ASSERT_EQ(Cage("graph import --store " + store + " --rdf " + starter).code, 0);
  cage::api::testing::ShellRun train = Cage("train --store " + store + " --out " + model +
                       " --epochs 20 --no-grasp-descriptor --no-object-descriptor");
  ASSERT_EQ(train.code, 0) << train.out;
  cage::api::testing::ShellRun put = Cage("graph models --store " + store + " --put " + model);
  ASSERT_EQ(put.code, 0) << put.out;

  const std::string domain = "226";
  std::vector<pid_t> pids;
  std::vector<fs::path> logs;
  for (int k = 0; k < 3; ++k) {
    logs.push_back(dir / ("serve_" + std::to_string(k) + ".log"));
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      const std::string cmd = "exec " + std::string(CAGE_BINARY_DIR) + "/bin/cage serve --store " + store +
                              " --domain " + domain + " --replica-name r" + std::to_string(k) +
                              " --retrain-after 1 --retrain-tolerance 1 --log-level debug >" + logs.back().string() + " 2>&1";
      execl("/bin/sh", "sh", "-c", cmd.c_str(), nullptr);
      _exit(127);
    }
    pids.push_back(pid);
  }
  auto holders = [&] {
    std::vector<int> out;
    for (int k = 0; k < 3; ++k)
      if (pids[k] > 0 && ReadAll(logs[k]).find("trainer lease: held") != std::string::npos) out.push_back(k);
    return out;
  };
  const bool up = Eventually(
      [&] {
        for (const auto& log : logs)
          if (ReadAll(log).find("ready as replica") == std::string::npos) return false;
        return true;
      },
      30s);
  ASSERT_TRUE(up) << ReadAll(logs[0]) << ReadAll(logs[1]) << ReadAll(logs[2]);
  std::this_thread::sleep_for(1500ms);  // every replica tried the lease a few times
  std::vector<int> first = holders();
  ASSERT_EQ(first.size(), 1u) << "exactly one trainer\n" << ReadAll(logs[0]) << ReadAll(logs[1]) << ReadAll(logs[2]);
  for (int k = 0; k < 3; ++k)
    if (k != first[0]) EXPECT_NE(ReadAll(logs[k]).find("trainer lease: not held"), std::string::npos) << ReadAll(logs[k]);

  // kill -9 of the trainer: PostgreSQL ends its session, another replica takes the lease.
  const int dead = first[0];
  kill(pids[dead], SIGKILL);
  waitpid(pids[dead], nullptr, 0);
  pids[dead] = -1;
  ASSERT_TRUE(Eventually([&] { return holders().size() == 1; }, 15s))
      << "the lease was not taken over\n" << ReadAll(logs[0]) << ReadAll(logs[1]) << ReadAll(logs[2]);
  const int trainer = holders()[0];
  const int follower = 3 - dead - trainer;

  // A label taught over DDS (whichever replica the client is routed to) is learned by the new
  // trainer. A new pair (pour without a state: a context the starter lacks), so that the label
  // node is the teach's own and the retrainer counts it as taught.
  cage::api::testing::ShellRun teach = Cage("teach --domain " + domain + " --timeout-ms 5000 --object cage:starter_mug_1 --task pour "
                       "--grasp cage:starter_mug_1_grasp_0 --label suitable --by lease-test");
  ASSERT_EQ(teach.code, 0) << teach.out;
  ASSERT_TRUE(Eventually([&] { return ReadAll(logs[trainer]).find("retrain accepted") != std::string::npos; }, 30s))
      << "the new trainer did not retrain\n" << ReadAll(logs[trainer]);
  const std::string trained = ReadAll(logs[trainer]);
  EXPECT_NE(trained.find("127 examples, 1 taught;"), std::string::npos) << "the taught label is in its training\n" << trained;
  const size_t at = trained.find("retrain accepted ");
  const std::string version = trained.substr(at + 17, 16);
  // The other live replica does not train and serves the new version from the store.
  EXPECT_TRUE(Eventually([&] { return ReadAll(logs[follower]).find("now serving model version " + version) != std::string::npos; }, 15s))
      << version << "\n" << ReadAll(logs[follower]);
  EXPECT_EQ(ReadAll(logs[follower]).find("retrain accepted"), std::string::npos) << "a second trainer";
  for (int k = 0; k < 3; ++k)
    if (pids[k] > 0) {
      kill(pids[k], SIGTERM);
      int status = 0;
      waitpid(pids[k], &status, 0);
      EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "replica " << k << " did not stop cleanly";
    }
  std::error_code ec;
  fs::remove_all(dir, ec);
}

}  // namespace
