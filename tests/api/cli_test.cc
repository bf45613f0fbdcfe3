// The command line end to end: `cage serve` in a child process, `cage rank` over DDS and
// `cage rank --offline` print exactly the same thing; exit codes for a rejected context, an
// error reply and no server. Uses the `cage` binary of this build (domain 112).
#include <gtest/gtest.h>

#include "test_data.h"

#include <chrono>
#include <thread>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "../datasets/sg14000_fixture.h"
#include "shell.h"

namespace {

const std::string kCage = std::string(CAGE_BINARY_DIR) + "/bin/cage";
const std::string kStarter = std::string(CAGE_SOURCE_DIR) + "/datasets/starter";

using cage::api::testing::ShellRun;
// The cage binary's stdout (and stderr when asked) and exit code.
ShellRun Sh(const std::string& cmd, bool with_stderr = false) {
  return cage::api::testing::RunShell(cmd, with_stderr);
}

TEST(Cli, RankOverDdsPrintsExactlyWhatOfflinePrints) {
  ASSERT_TRUE(std::filesystem::exists(kCage)) << kCage;
  const std::string dir = std::filesystem::temp_directory_path() / ("cage_cli_test_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  const std::string db = dir + "/starter.db", model = dir + "/starter.cage";
  ASSERT_EQ(Sh(kCage + " graph import --store " + db + " --rdf " + kStarter + "/starter.ttl").code, 0);
  ASSERT_EQ(Sh(kCage + " train --store " + db + " --out " + model +
               " --no-grasp-descriptor --no-object-descriptor").code, 0);

  const pid_t server = fork();
  ASSERT_GE(server, 0);
  if (server == 0) {
    execl(kCage.c_str(), kCage.c_str(), "serve", "--store", db.c_str(), "--model", model.c_str(), "--domain", "112",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  const std::string remote = " --domain 112 --timeout-ms 5000";
  // Wait until the server answers (start-up and discovery take longer on a loaded machine).
  bool up = false;
  for (int attempt = 0; attempt < 30 && !up; ++attempt) {
    up = Sh(kCage + " graph query --remote --domain 112 --timeout-ms 2000 '?p cage:affordance cage:handle' --limit 1").code == 0;
    if (!up) std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  ASSERT_TRUE(up) << "cage serve on domain 112 did not answer";
  const std::string offline = " --offline --store " + db + " --model " + model;
  for (const char* request : {"hot_mug_handover.json", "bottle_lid_on_pour.json"}) {
    const std::string req = " --request " + kStarter + "/requests/" + request;
    for (const char* format : {"", " --json"}) {
      ShellRun dds = Sh(kCage + " rank" + req + remote + format);
      ShellRun local = Sh(kCage + " rank" + req + offline + format);
      EXPECT_EQ(dds.code, local.code) << request;
      EXPECT_EQ(dds.out, local.out) << request << format;
      EXPECT_FALSE(dds.out.empty());
    }
  }
  // --top-k: the best N only, the same over DDS as offline, the same N first as the whole ranking;
  // out of range is a usage error.
  {
    const std::string req = " --request " + kStarter + "/requests/hot_mug_handover.json";
    ShellRun all = Sh(kCage + " rank" + req + offline + " --json");
    ShellRun two = Sh(kCage + " rank" + req + offline + " --json --top-k 2");
    ShellRun two_dds = Sh(kCage + " rank" + req + remote + " --json --top-k 2");
    ASSERT_EQ(two.code, 0) << two.out;
    EXPECT_EQ(two_dds.out, two.out);
    auto ids = [](const std::string& json) {
      std::vector<std::string> out;
      for (size_t at = json.find("\"id\": \""); at != std::string::npos; at = json.find("\"id\": \"", at + 1))
        out.push_back(json.substr(at + 7, json.find('"', at + 7) - at - 7));
      return out;
    };
    const std::vector<std::string> every = ids(all.out), best = ids(two.out);
    ASSERT_GT(every.size(), 2u) << all.out;
    ASSERT_EQ(best.size(), 2u) << two.out;
    EXPECT_EQ(best[0], every[0]);
    EXPECT_EQ(best[1], every[1]);
    EXPECT_EQ(Sh(kCage + " rank" + req + offline + " --top-k -1").code, 2);
    EXPECT_EQ(Sh(kCage + " rank" + req + offline + " --top-k 513").code, 2);
  }
  EXPECT_EQ(Sh(kCage + " rank --request " + kStarter + "/requests/bottle_lid_on_pour.json" + remote).code, 3)
      << "rejected context";
  // An error reply (unknown task) and no server (another domain).
  const std::string bad = dir + "/bad.json";
  {
    std::ifstream in(kStarter + "/requests/hot_mug_handover.json");
    std::stringstream text;
    text << in.rdbuf();
    std::string s = text.str();
    s.replace(s.find("\"handover\""), 10, "\"juggle\"");
    std::ofstream(bad) << s;
  }
  EXPECT_EQ(Sh(kCage + " rank --request " + bad + remote).code, 4);
  EXPECT_EQ(Sh(kCage + " rank --request " + bad + " --domain 113 --timeout-ms 300").code, 5);
  ShellRun query = Sh(kCage + " graph query --remote --domain 112 --timeout-ms 5000 '?p cage:affordance cage:handle' --limit 2");
  EXPECT_EQ(query.code, 0);
  EXPECT_NE(query.out.find("starter_"), std::string::npos) << query.out;

  kill(server, SIGTERM);
  int status = 0;
  waitpid(server, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "clean shutdown on SIGTERM";
  std::filesystem::remove_all(dir);
}

// Runs `cmd` with stderr folded into the output.
ShellRun ShAll(const std::string& cmd) { return Sh(cmd, /*with_stderr=*/true); }

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Issue 17, rows 1 and 2: the probe's query against a served store is answered with the
// bound's error (exit 4) and rank requests keep working; SIGINT stops `cage serve` within
// 1 s even while a query with no row bound runs. Domain 143.
TEST(Cli, ServedQueriesAreBoundedAndSigintStopsTheServerWithinASecond) {
  const std::string dir = std::filesystem::temp_directory_path() / ("cage_cli_bounds_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  const std::string db = dir + "/crowd.db", model = dir + "/crowd.cage", crowd = dir + "/crowd.ttl";
  {
    std::ofstream out(crowd);
    out << "@prefix cage: <https://w3id.org/cage/ns#> .\n";
    for (int i = 0; i < 2000; ++i) out << "cage:crowd_mug_" << i << " cage:instanceOf cage:mug .\n";
  }
  ASSERT_EQ(Sh(kCage + " graph import --store " + db + " --rdf " + kStarter + "/starter.ttl --rdf " + crowd).code, 0);
  ASSERT_EQ(Sh(kCage + " train --store " + db + " --out " + model + " --no-grasp-descriptor --no-object-descriptor").code, 0);
  // Locally the same bound applies (exit 1), and --unbounded lifts it (a selective query).
  ShellRun local = ShAll(kCage + " graph query --store " + db + " '?a ?p ?o . ?b ?p ?o . ?c ?p ?o . ?a ?q ?c'");
  EXPECT_EQ(local.code, 1);
  EXPECT_NE(local.out.find("out_of_range"), std::string::npos) << local.out;
  EXPECT_NE(local.out.find("max_rows_scanned"), std::string::npos) << local.out;
  EXPECT_EQ(Sh(kCage + " graph query --unbounded --store " + db + " '?p cage:affordance cage:handle'").code, 0);

  auto serve = [&](const char* rows_bound) {
    const pid_t pid = fork();
    if (pid == 0) {
      execl(kCage.c_str(), kCage.c_str(), "serve", "--store", db.c_str(), "--model", model.c_str(), "--domain", "143",
            "--query-max-rows-scanned", rows_bound, "--log-level", "warn", static_cast<char*>(nullptr));
      _exit(127);
    }
    bool up = false;
    for (int attempt = 0; attempt < 30 && !up; ++attempt) {
      up = Sh(kCage + " graph query --remote --domain 143 --timeout-ms 2000 '?p cage:affordance cage:handle' --limit 1").code == 0;
      if (!up) std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
    EXPECT_TRUE(up) << "cage serve on domain 143 did not answer";
    return pid;
  };
  const std::string rank = kCage + " rank --request " + kStarter + "/requests/hot_mug_handover.json --domain 143";
  {
    const pid_t server = serve("10000000");
    ShellRun q = ShAll(kCage + " graph query --remote --domain 143 --timeout-ms 20000 "
                              "'?a ?p ?o . ?b ?p ?o . ?c ?p ?o . ?a ?q ?c'");
    EXPECT_EQ(q.code, 4) << q.out;
    EXPECT_NE(q.out.find("max_rows_scanned"), std::string::npos) << q.out;
    EXPECT_EQ(Sh(rank + " --timeout-ms 2000").code, 0) << "the server still ranks";
    kill(server, SIGTERM);
    int status = 0;
    waitpid(server, &status, 0);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  }
  {
    const pid_t server = serve("0");  // no row bound: the query runs until its deadline
    std::thread query([&] {
      Sh(kCage + " graph query --remote --domain 143 --timeout-ms 30000 '?a ?p ?o . ?b ?p ?o . ?c ?p ?o . ?a ?q ?c'");
    });
    std::this_thread::sleep_for(std::chrono::milliseconds(700));
    EXPECT_EQ(Sh(rank + " --timeout-ms 1000").code, 0) << "a rank request is answered while the query runs";
    const auto t0 = std::chrono::steady_clock::now();
    kill(server, SIGINT);
    int status = 0;
    waitpid(server, &status, 0);
    const double seconds = SecondsSince(t0);
    query.join();
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
    EXPECT_LT(seconds, 1.0) << "cage serve stops within 1 s of SIGINT while a query runs";
  }
  std::filesystem::remove_all(dir);
}

// Issue 17, row 4: request, model, graph and config files are read only if they are regular
// files below their bound; otherwise a typed error at once (the probe saw /dev/zero hang).
TEST(Cli, EveryReaderRefusesDevicesFifosDirectoriesAndHugeFiles) {
  const std::string dir = std::filesystem::temp_directory_path() / ("cage_cli_reads_" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  const std::string db = dir + "/st.db", model = dir + "/st.cage", fifo = dir + "/fifo.ttl", sparse = dir + "/big.json";
  ASSERT_EQ(Sh(kCage + " graph import --store " + db + " --rdf " + kStarter + "/starter.ttl").code, 0);
  ASSERT_EQ(Sh(kCage + " train --store " + db + " --out " + model + " --no-grasp-descriptor --no-object-descriptor --epochs 2").code, 0);
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  ASSERT_EQ(Sh("truncate -s 1G " + sparse).code, 0);
  const std::string req = kStarter + "/requests/hot_mug_handover.json";
  const std::string offline = kCage + " rank --offline --store " + db;
  struct Case { std::string cmd, expected; };
  const Case cases[] = {
      {offline + " --model " + model + " --request /dev/zero", "request file /dev/zero is a device"},
      {offline + " --model " + model + " --request " + dir, "is a directory"},
      {offline + " --model " + model + " --request " + sparse, "above the bound of 67108864 bytes"},
      {offline + " --model /dev/zero --request " + req, "model file /dev/zero is a device"},
      {offline + " --model " + fifo + " --request " + req, "is a FIFO"},
      {kCage + " graph import --store " + dir + "/x.db --rdf " + fifo, "graph file " + fifo + " is a FIFO"},
      {kCage + " graph stats --store /dev/zero", "store file /dev/zero is a device"},
      {kCage + " rank --request " + req + " --config " + fifo + " --domain 146 --timeout-ms 200", "is a FIFO"},
  };
  for (const Case& c : cases) {
    const auto t0 = std::chrono::steady_clock::now();
    ShellRun r = ShAll("timeout 20 " + c.cmd);
    EXPECT_TRUE(r.code == 1 || r.code == 2) << c.cmd << "\n" << r.out;
    EXPECT_NE(r.out.find(c.expected), std::string::npos) << c.cmd << "\n" << r.out;
    EXPECT_LT(SecondsSince(t0), 10.0) << c.cmd;
  }
  std::filesystem::remove_all(dir);
}

// Issue 17, row 9: the demo's table and explanations say what the ranking holds.
TEST(Cli, DemoOnSg14000ShowsPartsTheRankingsLastAndGoodGrammar) {
  CAGE_REQUIRE_DATA(::cage::testing::Sg14000Dir() + "/objects.csv", "SG14000-R");
  ShellRun demo = Sh(kCage + " demo --sg14000 --domain 145");
  ASSERT_EQ(demo.code, 0) << demo.out;
  std::istringstream lines(demo.out);
  std::string line;
  int rows = 0, lasts = 0;
  while (std::getline(lines, line)) {
    if (line.find("  cage:sg14000_obj_") != std::string::npos && line.find("grasp_") != std::string::npos &&
        line.find("Why") == std::string::npos) {
      ++rows;  // a table row of a stored grasp: its part comes from its onPart fact
      EXPECT_NE(line.find("_part_"), std::string::npos) << "part column: " << line;
    }
    if (auto at = line.find("comes last (rank "); at != std::string::npos) {
      ++lasts;
      int rank = 0, of = 0;
      ASSERT_EQ(std::sscanf(line.c_str() + at, "comes last (rank %d of %d)", &rank, &of), 2) << line;
      EXPECT_EQ(rank, of) << "the ranking's last, not the last of the top 5: " << line;
      EXPECT_GT(of, 5) << line;
    }
    for (const char* bad : {" a empty", " a a", " a e", " a i", " a o", " a u"})
      EXPECT_EQ(line.find(bad), std::string::npos) << "grammar: " << line;
  }
  EXPECT_GT(rows, 10);
  EXPECT_GT(lasts, 2);
}

// `cage eval` trained on one labelled set and tested on another whose class, and one of whose
// states, training never saw: every method runs, the unseen vocabulary is counted, nothing
// crashes; a half-given pair of sets is a usage error.
TEST(Cli, EvalTrainTestHandlesAnUnseenClass) {
  ASSERT_TRUE(std::filesystem::exists(kCage)) << kCage;
  namespace t = cage::datasets::testing;
  const std::string train = t::TinySg14000::Write("train_test_train");
  std::string cup = "50,cup,ceramic,contain grasp,a cup,0.5,0.4,0.8,0.7,300,1";
  for (int i = 0; i < 640; ++i) cup += ",0.01";
  cup += "\n";
  std::string grasps, labels = "object_id,grasp_idx,task,state,label\n";
  for (int k = 0; k < 4; ++k) {
    grasps += "50," + std::to_string(k) + "," + std::to_string(0.1 * k) + ",0.1," + std::to_string(0.4 - 0.2 * k) + "," +
              (k % 2 ? "0.9" : "0.1") + ",0.02,0.5,0.5\n";
    for (const char* state : {"hot", "filled"})
      labels += "50," + std::to_string(k) + ",pour," + state + "," + (k == 1 ? "1" : k == 2 ? "0" : "-1") + "\n";
  }
  const std::string test = t::TinySg14000::Write("train_test_test", labels, grasps, cup);
  ShellRun r = Sh(kCage + " eval --train-data " + train + " --test-data " + test +
                      " --methods wd,ft,vf,ca --splits 2 --epochs 3 --jobs 1",
                  true);
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("splits: train-test 2"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("Test vocabulary unseen in training: object class cup (2 test contexts"), std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("state hot (1 test contexts"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("train -> test: headline MAP per test class"), std::string::npos) << r.out;
  EXPECT_EQ(Sh(kCage + " eval --train-data " + train).code, 2);
  EXPECT_EQ(Sh(kCage + " eval --train-data " + train + " --test-data " + test + " --store x.db").code, 2);
  std::filesystem::remove_all(train);
  std::filesystem::remove_all(test);
}

}  // namespace
