// `cage graph query` with SPARQL as a user runs it (the cage binary of this build): the W3C
// formats, an error pointing at its position, the bounds; and the same query asked of a running
// `cage serve` over DDS (domain 229), with the server's bounds and cancellation.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

#include "shell.h"

namespace {

const std::string kCage = std::string(CAGE_BINARY_DIR) + "/bin/cage";
const std::string kStarter = std::string(CAGE_SOURCE_DIR) + "/datasets/starter";
using cage::api::testing::RunShell;
using cage::api::testing::ShellRun;

class CliSparql : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() / ("cage_cli_sparql_" + std::to_string(getpid()));
    std::filesystem::create_directories(dir_);
    db_ = dir_ + "/starter.db";
    ASSERT_EQ(RunShell(kCage + " graph import --store " + db_ + " --rdf " + kStarter + "/starter.ttl").code, 0);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  ShellRun Query(const std::string& args) { return RunShell(kCage + " graph query --store " + db_ + " " + args); }
  std::string dir_, db_;
};

TEST_F(CliSparql, LocalQueriesPrintTheW3cFormats) {
  const std::string q = "'SELECT ?p WHERE { cage:starter_mug_1 cage:hasPart ?p } ORDER BY ?p'";
  ShellRun table = Query(q);
  ASSERT_EQ(table.code, 0) << table.out;
  EXPECT_NE(table.out.find("cage:starter_mug_1_handle"), std::string::npos) << table.out;
  ShellRun json = Query("--format json " + q);
  ASSERT_EQ(json.code, 0) << json.out;
  EXPECT_EQ(json.out.rfind("{\"head\": {\"vars\": [\"p\"]}, \"results\": {\"bindings\": [", 0), 0u) << json.out;
  EXPECT_NE(json.out.find("{\"type\": \"uri\", \"value\": \"https://w3id.org/cage/ns#starter_mug_1_handle\"}"), std::string::npos);
  ShellRun csv = Query("--format csv " + q);
  EXPECT_EQ(csv.out.rfind("p\r\nhttps://w3id.org/cage/ns#starter_mug_1_", 0), 0u) << csv.out;
  ShellRun tsv = Query("--format tsv " + q);
  EXPECT_EQ(tsv.out.rfind("?p\n<https://w3id.org/cage/ns#starter_mug_1_", 0), 0u) << tsv.out;
  ShellRun ask = Query("--json 'ASK { cage:starter_mug_1 cage:hasPart cage:starter_mug_1_handle }'");
  EXPECT_EQ(ask.out, "{\"head\": {}, \"boolean\": true}\n");
  // A query from a file; the short pattern form still works beside it.
  {
    std::ofstream f(dir_ + "/q.rq");
    f << "PREFIX cage: <https://w3id.org/cage/ns#>\nSELECT (COUNT(*) AS ?n) { ?o cage:hasPart ?p }\n";
  }
  ShellRun file = Query("--format csv --file " + dir_ + "/q.rq");
  ASSERT_EQ(file.code, 0) << file.out;
  EXPECT_EQ(file.out.rfind("n\r\n", 0), 0u) << file.out;
  EXPECT_EQ(Query("'cage:starter_mug_1 cage:hasPart ?p'").code, 0);
}

TEST_F(CliSparql, BadSparqlPointsAtItsPositionAndBoundsStopTheQuery) {
  {
    std::ofstream f(dir_ + "/bad.rq");
    f << "SELECT ?x\nWHERE { ?x cage:hasPart . }\n";
  }
  ShellRun bad = Query("--file " + dir_ + "/bad.rq");
  EXPECT_EQ(bad.code, 2) << bad.out;
  EXPECT_NE(bad.out.find("line 2, column 25: expected an IRI or a literal, got '.'\n  WHERE { ?x cage:hasPart . }\n"
                         "                          ^"),
            std::string::npos)
      << bad.out;
  ShellRun construct = Query("'CONSTRUCT { ?s ?p ?o } WHERE { ?s ?p ?o }'");
  EXPECT_EQ(construct.code, 2);
  EXPECT_NE(construct.out.find("unimplemented: line 1, column 1: CONSTRUCT"), std::string::npos) << construct.out;
  ShellRun update = Query("'INSERT DATA { cage:a cage:b cage:c }'");
  EXPECT_EQ(update.code, 2);
  EXPECT_NE(update.out.find("queries never write"), std::string::npos) << update.out;
  ShellRun rows = Query("--max-rows-scanned 5000 'SELECT * { ?a ?p ?b . ?c ?q ?d }'");
  EXPECT_EQ(rows.code, 1);
  EXPECT_NE(rows.out.find("out_of_range"), std::string::npos) << rows.out;
  ShellRun time = Query("--max-rows-scanned 0 --timeout-ms 200 'SELECT * { ?a ?p ?b . ?c ?q ?d . ?e ?r ?f }'");
  EXPECT_EQ(time.code, 1);
  EXPECT_NE(time.out.find("deadline_exceeded"), std::string::npos) << time.out;
  EXPECT_NE(time.out.find("--timeout-ms 200"), std::string::npos) << time.out;
  ShellRun stats = RunShell(kCage + " graph stats --store " + db_);
  EXPECT_EQ(stats.code, 0);
}

// The DDS GraphQuery service answers SPARQL (kg::RunPatternOrSparql) with the server's bounds;
// the client prints the W3C formats from the reply. Domain 229.
TEST_F(CliSparql, RemoteQueriesAreSparqlWithTheServersBounds) {
  const std::string model = dir_ + "/starter.cage";
  ASSERT_EQ(RunShell(kCage + " train --store " + db_ + " --out " + model + " --no-grasp-descriptor --no-object-descriptor").code, 0);
  const pid_t server = fork();
  ASSERT_GE(server, 0);
  if (server == 0) {
    execl(kCage.c_str(), kCage.c_str(), "serve", "--store", db_.c_str(), "--model", model.c_str(), "--domain", "229",
          "--query-max-rows-scanned", "100000", "--log-level", "warn", static_cast<char*>(nullptr));
    _exit(127);
  }
  const std::string remote = kCage + " graph query --remote --domain 229 --timeout-ms 3000 ";
  bool up = false;
  for (int attempt = 0; attempt < 40 && !up; ++attempt) {
    up = RunShell(remote + "'ASK { ?p cage:affordance cage:handle }'").code == 0;
    if (!up) std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  ASSERT_TRUE(up) << "cage serve on domain 229 did not answer";
  const std::string q = "'SELECT ?p ?m WHERE { cage:starter_mug_1 cage:hasPart ?p OPTIONAL { ?p cage:description ?m } } ORDER BY ?p'";
  ShellRun local = Query("--format json " + q);
  ShellRun over_dds = RunShell(remote + "--format json " + q);
  ASSERT_EQ(over_dds.code, 0) << over_dds.out;
  EXPECT_EQ(over_dds.out, local.out) << "the same answer, unbound values included";
  EXPECT_EQ(RunShell(remote + "--format csv 'ASK { cage:starter_mug_1 cage:hasPart cage:starter_mug_2_body }'").out, "_askResult\r\nfalse\r\n");
  ShellRun bad = RunShell(remote + "'SELECT ?x { ?x cage:nope'");
  EXPECT_EQ(bad.code, 2) << bad.out;  // refused before any DDS, with the position
  EXPECT_NE(bad.out.find("line 1, column 25"), std::string::npos) << bad.out;
  // ORDER BY needs every solution (a plain SELECT would stop at the reply's row cap, truncated).
  ShellRun bounded = RunShell(remote + "'SELECT * { ?a ?p ?b . ?c ?q ?d } ORDER BY ?a'");
  EXPECT_EQ(bounded.code, 4) << bounded.out;
  EXPECT_NE(bounded.out.find("max_rows_scanned"), std::string::npos) << bounded.out;
  kill(server, SIGTERM);
  int status = 0;
  waitpid(server, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
}

}  // namespace
