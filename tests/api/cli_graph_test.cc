// `cage graph` as a user runs it: build/bin/cage as a subprocess; error cases print a message a
// user can act on and exit with the documented code. The store is a SQLite file and a
// PostgreSQL database (the tests' throwaway cluster, tests/postgres_test_cluster.h) in turn;
// `cage graph copy` moves SG14000-R between the two without changing a byte of its export;
// `cage serve` on either sees what another process commits while it serves — facts, and the
// active model version (domains 186-189).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "postgres_test_cluster.h"
#include "test_data.h"

namespace {

namespace fs = std::filesystem;

struct CageRun {
  int code = -1;
  std::string out;  // stdout + stderr
};

CageRun Cage(const std::string& args) {
  const std::string cmd = std::string(CAGE_BINARY_DIR) + "/bin/cage " + args + " 2>&1";
  CageRun r;
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) return r;
  char buf[4096];
  while (size_t n = fread(buf, 1, sizeof buf, pipe)) r.out.append(buf, n);
  int status = pclose(pipe);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// A shell word: URIs hold '?' and '&'.
std::string Quoted(const std::string& s) { return "'" + s + "'"; }

class CageGraph : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_TRUE(fs::exists(std::string(CAGE_BINARY_DIR) + "/bin/cage")) << "build/bin/cage not built (a dependency of this test)";
    dir_ = fs::temp_directory_path() / ("cage_cli_graph_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    if (!dir_.empty()) fs::remove_all(dir_, ec);
  }
  fs::path dir_;
};

// The same commands on each backend, from a small knowledge base imported in SetUp.
class CageGraphOnBackend : public CageGraph, public ::testing::WithParamInterface<std::string> {
 protected:
  void SetUp() override {
    CageGraph::SetUp();
    if (GetParam() == "postgresql") {
      std::string uri;
      CAGE_REQUIRE_POSTGRES(uri);
      store_ = Quoted(uri);
    } else {
      store_ = (dir_ / "s.db").string();
    }
    std::ofstream(dir_ / "kb.ttl") << "@prefix cage: <https://w3id.org/cage/ns#> .\n"
                                      "cage:mug a cage:ObjectClass .\n"
                                      "cage:pour a cage:Task .\n"
                                      "cage:mug_1 cage:instanceOf cage:mug ; cage:material cage:ceramic ;\n"
                                      "  cage:hasPart cage:mug_1_handle, cage:mug_1_body .\n"
                                      "cage:mug_1_handle cage:affordance cage:handle .\n"
                                      "cage:mug_1_body cage:affordance cage:contain .\n"
                                      "cage:g0 cage:graspOf cage:mug_1 ; cage:graspIndex 0 ; cage:onPart cage:mug_1_handle .\n"
                                      "cage:g1 cage:graspOf cage:mug_1 ; cage:graspIndex 1 ; cage:onPart cage:mug_1_body .\n"
                                      "cage:ctx cage:task cage:pour ; cage:object cage:mug_1 .\n"
                                      "cage:l0 cage:context cage:ctx ; cage:grasp cage:g0 ; cage:label 1 .\n"
                                      "cage:l1 cage:context cage:ctx ; cage:grasp cage:g1 ; cage:label -1 .\n";
    CageRun r = Cage("graph import --store " + store_ + " --rdf " + (dir_ / "kb.ttl").string());
    ASSERT_EQ(r.code, 0) << r.out;
  }
  std::string store_;  // as a shell word
};

INSTANTIATE_TEST_SUITE_P(Backends, CageGraphOnBackend, ::testing::Values("sqlite", "postgresql"),
                         [](const auto& info) { return info.param; });

TEST_P(CageGraphOnBackend, HappyPathImportStatsQueryShowExportDraw) {
  CageRun stats = Cage("graph stats --store " + store_ + " --json");
  ASSERT_EQ(stats.code, 0) << stats.out;
  EXPECT_NE(stats.out.find("\"triples\": 22"), std::string::npos) << stats.out;
  EXPECT_NE(stats.out.find("\"cage:Label\": 2"), std::string::npos) << stats.out;

  CageRun q = Cage("graph query --store " + store_ + " '?o cage:hasPart ?p . ?p cage:affordance cage:handle'");
  ASSERT_EQ(q.code, 0) << q.out;
  EXPECT_NE(q.out.find("cage:mug_1_handle"), std::string::npos) << q.out;
  EXPECT_NE(q.out.find("1 row"), std::string::npos) << q.out;
  CageRun qj = Cage("graph query --store " + store_ + " --json '?l cage:label ?v LIMIT 1'");
  ASSERT_EQ(qj.code, 0) << qj.out;
  EXPECT_NE(qj.out.find("\"truncated\": true"), std::string::npos) << qj.out;

  CageRun show = Cage("graph show mug_1 --store " + store_ + " --depth 1");
  ASSERT_EQ(show.code, 0) << show.out;
  EXPECT_NE(show.out.find("cage:hasPart"), std::string::npos);
  EXPECT_NE(show.out.find("rdf:kb.ttl"), std::string::npos) << "provenance missing:\n" << show.out;

  const std::string nt = (dir_ / "out.nt").string();
  CageRun ex = Cage("graph export --store " + store_ + " --format nt --out " + nt);
  ASSERT_EQ(ex.code, 0) << ex.out;
  std::ifstream in(nt);
  int lines = 0;
  for (std::string line; std::getline(in, line);) lines += !line.empty();
  EXPECT_EQ(lines, 22);

  const std::string dot = (dir_ / "ctx.dot").string();
  CageRun draw = Cage("graph draw cage:ctx --store " + store_ + " --out " + dot);
  ASSERT_EQ(draw.code, 0) << draw.out;
  std::ifstream dot_in(dot);
  std::string dot_text((std::istreambuf_iterator<char>(dot_in)), std::istreambuf_iterator<char>());
  EXPECT_NE(dot_text.find("#68d391"), std::string::npos) << "no suitable (green) grasp";
  EXPECT_NE(dot_text.find("#fc8181"), std::string::npos) << "no unsuitable (red) grasp";
  // graphviz is a dependency (scripts/deps.sh): without it this test fails, it does not skip.
  ASSERT_EQ(std::system("command -v dot > /dev/null 2>&1"), 0) << "graphviz `dot` is not on PATH: run scripts/deps.sh";
  const std::string svg = (dir_ / "mug.svg").string();
  CageRun pic = Cage("graph draw '<https://w3id.org/cage/ns#mug_1>' --store " + store_ + " --out " + svg + " --grasps");
  ASSERT_EQ(pic.code, 0) << pic.out;
  EXPECT_GT(fs::file_size(svg), 1000u);
  std::ifstream svg_in(svg);
  const std::string svg_text((std::istreambuf_iterator<char>(svg_in)), std::istreambuf_iterator<char>());
  EXPECT_NE(svg_text.find("<svg"), std::string::npos) << "dot wrote an SVG picture";
}

struct ErrorCase { std::string args; int code; std::string expected; };

void ExpectErrors(const std::vector<ErrorCase>& cases) {
  for (const ErrorCase& c : cases) {
    CageRun r = Cage(c.args);
    if (c.code < 0) EXPECT_NE(r.code, 0) << c.args << "\n" << r.out;
    else EXPECT_EQ(r.code, c.code) << c.args << "\n" << r.out;
    EXPECT_NE(r.out.find(c.expected), std::string::npos) << c.args << "\n" << r.out;
  }
}

TEST_P(CageGraphOnBackend, QueryAndShowErrorsAreActionable) {
  const std::string s = " --store " + store_;
  ExpectErrors({
      {"graph stats --store " + (dir_ / "missing.db").string(), 1, "does not exist (create one with `cage graph import"},
      {"graph query" + s + " '?o cage:hasPart . ?p'", 2, "column 17: expected an object term, got '.'"},
      {"graph query" + s + " '?o foo:bar ?p'", 2, "column 4: unknown prefix 'foo:'"},
      {"graph query '?o cage:hasPart ?p'", 2, "--store FILE|URI is required"},
      {"graph show mug_2" + s, 1, "unknown node cage:mug_2"},
      {"graph show mug_l" + s, 1, "did you mean cage:mug_1?"},
      {"graph show mug_1 --depth -1" + s, 2, "--depth must be >= 0"},
      // Command-line parse errors come from CLI11 via main(): any non-zero code (-1 below).
      {"graph frobnicate", -1, "subcommand is required"},
      {"graph stats", -1, "--store is required"},
  });
}

TEST_P(CageGraphOnBackend, ImportExportDrawErrorsAreActionable) {
  const std::string s = " --store " + store_;
  ExpectErrors({
      {"graph import" + s, 2, "nothing to import"},
      {"graph import" + s + " --rdf x.rdf", 2, "use a .nt (N-Triples) or .ttl (Turtle)"},
      {"graph import" + s + " --rdf " + (dir_ / "nope.ttl").string(), 1, "does not exist"},
      {"graph import" + s + " --sg14000 " + (dir_ / "nodir").string(), 1, "SG14000 folder"},
      {"graph export" + s + " --format xml", 2, "unknown --format 'xml' (use nt, ttl or dot)"},
      {"graph draw mug_1" + s + " --out x.jpg", 2, "--out must end in .svg, .png or .dot"},
      {"graph draw nothing_like_it_at_all" + s + " --out x.svg", 1, "unknown node"},
  });
}

TEST_P(CageGraphOnBackend, BadImportNamesFileAndLineAndChangesNothing) {
  const std::string bad = (dir_ / "bad.ttl").string();
  std::ofstream(bad) << "@prefix cage: <https://w3id.org/cage/ns#> .\n"
                        "cage:new_1 cage:name \"fine\" .\n"
                        "cage:mug_1 cage:affordance cage:handle .\n";
  CageRun r = Cage("graph import --store " + store_ + " --rdf " + bad);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("bad.ttl:3: cage:mug_1 would be a cage:Part"), std::string::npos) << r.out;
  CageRun q = Cage("graph query --store " + store_ + " 'cage:new_1 ?p ?o'");
  ASSERT_EQ(q.code, 0) << q.out;
  EXPECT_NE(q.out.find("0 rows"), std::string::npos) << q.out;
}

// `cage serve` follows its store (docs/knowledge-graph.md, "Live updates"): a stored object
// another process imports while it serves is found by a remote query and ranked by
// `cage rank --object`, without a restart. Domains 186 (SQLite) and 187 (PostgreSQL).
TEST_P(CageGraphOnBackend, ServeSeesWhatAnotherProcessCommitsWithoutARestart) {
  const std::string domain = GetParam() == "sqlite" ? "186" : "187";
  const std::string starter = std::string(CAGE_SOURCE_DIR) + "/datasets/starter/starter.ttl";
  const std::string model = (dir_ / "starter.cage").string(), log = (dir_ / "serve.log").string();
  ASSERT_EQ(Cage("graph import --store " + (dir_ / "starter.db").string() + " --rdf " + starter).code, 0);
  CageRun train = Cage("train --store " + (dir_ / "starter.db").string() + " --out " + model +
                       " --no-grasp-descriptor --no-object-descriptor");
  ASSERT_EQ(train.code, 0) << train.out;
  const pid_t serve = fork();
  ASSERT_GE(serve, 0);
  if (serve == 0) {
    const std::string cmd = "exec " + std::string(CAGE_BINARY_DIR) + "/bin/cage serve --store " + store_ + " --model " +
                            model + " --domain " + domain + " >" + log + " 2>&1";
    execl("/bin/sh", "sh", "-c", cmd.c_str(), nullptr);
    _exit(127);
  }
  const std::string remote = " --domain " + domain + " --timeout-ms 3000 ";
  bool up = false;
  for (int i = 0; i < 100 && !up; ++i) up = Cage("graph query --remote" + remote + "'?t a cage:Task' --limit 1").code == 0;
  EXPECT_TRUE(up) << "cage serve on domain " << domain << " did not answer";
  const std::string rank = "rank --object cage:mug_2 --task pour" + remote;
  CageRun before = Cage(rank);
  EXPECT_EQ(before.code, 4) << "mug_2 is not in the graph yet\n" << before.out;
  std::ofstream(dir_ / "more.ttl") << "@prefix cage: <https://w3id.org/cage/ns#> .\n"
                                      "cage:mug_2 cage:instanceOf cage:mug ; cage:material cage:glass ;\n"
                                      "  cage:hasPart cage:mug_2_handle .\n"
                                      "cage:mug_2_handle cage:affordance cage:handle .\n"
                                      "cage:g20 cage:graspOf cage:mug_2 ; cage:graspIndex 0 ; cage:onPart cage:mug_2_handle .\n";
  CageRun more = Cage("graph import --store " + store_ + " --rdf " + (dir_ / "more.ttl").string());
  EXPECT_EQ(more.code, 0) << more.out;
  bool seen = false;
  for (int i = 0; i < 100 && !seen; ++i) {
    CageRun q = Cage("graph query --remote" + remote + "'?g cage:graspOf cage:mug_2'");
    seen = q.code == 0 && q.out.find("cage:g20") != std::string::npos;
  }
  EXPECT_TRUE(seen) << "the running server never saw the other process's commit";
  CageRun after = Cage(rank);
  EXPECT_TRUE(after.code == 0 || after.code == 3) << after.out;
  EXPECT_NE(after.out.find("cage:g20"), std::string::npos) << "the stored grasp is ranked\n" << after.out;
  kill(serve, SIGTERM);
  int status = 0;
  waitpid(serve, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "cage serve did not stop cleanly";
  const std::string served = ReadAll(log);
  // What the import added (its "N triples (K new)") is what the server merged, in one commit.
  const size_t open = more.out.find(" ("), close = more.out.find(" new)");
  ASSERT_TRUE(open != std::string::npos && close != std::string::npos) << more.out;
  const std::string added = more.out.substr(open + 2, close - open - 2);
  EXPECT_NE(served.find("merged 1 commit(s) by other writers (+" + added + " -0 triples)"), std::string::npos)
      << "import: " << more.out << "\nserve: " << served;
}

// `cage serve` without --model serves the store's active model version and follows it: a new
// version activated by another process (`cage graph models --put`), then a rollback
// (`--activate` the old id), each answers the next requests without a restart. Domains 188
// (SQLite) and 189 (PostgreSQL).
TEST_P(CageGraphOnBackend, ServeFollowsTheStoresActiveModelVersion) {
  const std::string domain = GetParam() == "sqlite" ? "188" : "189";
  const std::string starter = std::string(CAGE_SOURCE_DIR) + "/datasets/starter/starter.ttl";
  const std::string log = (dir_ / "serve.log").string();
  // Trained from this backend's store: the starter knowledge base beside the fixture's.
  ASSERT_EQ(Cage("graph import --store " + store_ + " --rdf " + starter).code, 0);
  const std::string a = (dir_ / "a.cage").string(), b = (dir_ / "b.cage").string();
  for (const auto& [out, seed] : {std::pair{a, "1"}, std::pair{b, "7"}}) {
    CageRun t = Cage("train --store " + store_ + " --out " + out + " --seed " + seed + " --no-grasp-descriptor --no-object-descriptor");
    ASSERT_EQ(t.code, 0) << t.out;
  }
  CageRun offline = Cage("rank --offline --store " + store_ + " --model " + a + " --object cage:mug_1 --task pour");
  EXPECT_TRUE(offline.code == 0 || offline.code == 3) << offline.out;
  EXPECT_NE(offline.out.find("cage:g0"), std::string::npos) << "the stored grasps ranked offline\n" << offline.out;
  const std::string serve = "serve --store " + store_ + " --domain " + domain;
  CageRun none = Cage(serve);
  EXPECT_EQ(none.code, 2) << none.out;
  EXPECT_NE(none.out.find("has no active model version"), std::string::npos) << none.out;
  CageRun not_a_model = Cage("graph models --store " + store_ + " --put " + starter);
  EXPECT_EQ(not_a_model.code, 1);
  EXPECT_NE(not_a_model.out.find("is not a CAGE model file"), std::string::npos) << not_a_model.out;
  auto put = [&](const std::string& file) {
    CageRun r = Cage("graph models --store " + store_ + " --put " + file);
    EXPECT_EQ(r.code, 0) << r.out;
    const size_t at = r.out.find(" as version ");
    return at == std::string::npos ? std::string("?") : r.out.substr(at + 12, 16);
  };
  const std::string id_a = put(a);
  const pid_t server = fork();
  ASSERT_GE(server, 0);
  if (server == 0) {
    const std::string cmd = "exec " + std::string(CAGE_BINARY_DIR) + "/bin/cage " + serve + " >" + log + " 2>&1";
    execl("/bin/sh", "sh", "-c", cmd.c_str(), nullptr);
    _exit(127);
  }
  const std::string rank = "rank --object cage:mug_1 --task pour --domain " + domain + " --timeout-ms 3000";
  // The version the server answers with, once it says `model <id>@...` for `id`.
  auto answers_with = [&](const std::string& id) {
    for (int i = 0; i < 100; ++i)
      if (Cage(rank).out.find("model " + id + "@") != std::string::npos) return true;
    return false;
  };
  EXPECT_TRUE(answers_with(id_a)) << "the active version at start\n" << Cage(rank).out;
  const std::string id_b = put(b);
  EXPECT_NE(id_a, id_b);
  EXPECT_TRUE(answers_with(id_b)) << "the version another process activated\n" << Cage(rank).out;
  CageRun back = Cage("graph models --store " + store_ + " --activate " + id_a);
  EXPECT_EQ(back.code, 0) << back.out;
  EXPECT_NE(back.out.find("* " + id_a), std::string::npos) << "listed as the active one\n" << back.out;
  EXPECT_TRUE(answers_with(id_a)) << "the rollback\n" << Cage(rank).out;
  EXPECT_EQ(Cage("graph models --store " + store_ + " --activate 0123456789abcdef").code, 1) << "no such version";
  kill(server, SIGTERM);
  int status = 0;
  waitpid(server, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "cage serve did not stop cleanly";
  const std::string served = ReadAll(log);
  EXPECT_NE(served.find("now serving model version " + id_b), std::string::npos) << served;
  EXPECT_NE(served.find("now serving model version " + id_a), std::string::npos) << served;
}

TEST_F(CageGraph, CorruptStoreIsDataLoss) {
  const std::string junk = (dir_ / "junk.db").string();
  std::ofstream(junk) << std::string(8192, 'x');
  CageRun r = Cage("graph stats --store " + junk);
  EXPECT_EQ(r.code, 1);
  EXPECT_NE(r.out.find("data_loss"), std::string::npos) << r.out;
}

TEST_F(CageGraph, EverySubcommandHasHelp) {
  for (const char* sub : {"import", "stats", "query", "show", "export", "draw", "models"}) {
    CageRun r = Cage(std::string("graph ") + sub + " --help");
    EXPECT_EQ(r.code, 0) << sub;
    EXPECT_NE(r.out.find("--store"), std::string::npos) << sub << "\n" << r.out;
    EXPECT_NE(r.out.find("postgresql://"), std::string::npos) << sub << " --store takes a URI too\n" << r.out;
  }
  CageRun c = Cage("graph copy --help");
  EXPECT_EQ(c.code, 0);
  EXPECT_NE(c.out.find("--from"), std::string::npos) << c.out;
  CageRun g = Cage("graph --help");
  for (const char* sub : {"import", "stats", "query", "show", "export", "draw", "copy", "models"})
    EXPECT_NE(g.out.find(sub), std::string::npos);
  CageRun b = Cage("bench graph --help");
  EXPECT_EQ(b.code, 0);
  EXPECT_NE(b.out.find("--triples"), std::string::npos);
}

TEST_F(CageGraph, CopyRoundTripsSg14000BetweenSqliteAndPostgresExactly) {
  CAGE_REQUIRE_DATA(cage::testing::Sg14000Dir() + "/labels.csv", "SG14000-R");
  std::string uri;
  CAGE_REQUIRE_POSTGRES(uri);
  const std::string sqlite = (dir_ / "sg.db").string(), back = (dir_ / "back.db").string();
  CageRun import = Cage("graph import --store " + sqlite + " --sg14000 " + cage::testing::Sg14000Dir() + " --assign-grasp-parts");
  ASSERT_EQ(import.code, 0) << import.out;
  CageRun to_pg = Cage("graph copy --from " + sqlite + " --to " + Quoted(uri));
  ASSERT_EQ(to_pg.code, 0) << to_pg.out;
  EXPECT_NE(to_pg.out.find("copied 44538 triples, 12057 terms"), std::string::npos) << to_pg.out;
  CageRun to_file = Cage("graph copy --from " + Quoted(uri) + " --to " + back);
  ASSERT_EQ(to_file.code, 0) << to_file.out;
  std::vector<std::string> exports;
  for (const std::string& store : {sqlite, Quoted(uri), back}) {
    const fs::path out = dir_ / ("export" + std::to_string(exports.size()) + ".nt");
    CageRun ex = Cage("graph export --store " + store + " --format nt --out " + out.string());
    ASSERT_EQ(ex.code, 0) << ex.out;
    exports.push_back(ReadAll(out));
  }
  ASSERT_GT(exports[0].size(), 1000000u) << "SG14000-R exports megabytes";
  EXPECT_TRUE(exports[0] == exports[1]) << "SQLite and PostgreSQL exports differ";
  EXPECT_TRUE(exports[0] == exports[2]) << "the round trip changed the export";
  // A destination that is not empty is refused, and keeps what it holds.
  CageRun again = Cage("graph copy --from " + sqlite + " --to " + Quoted(uri));
  EXPECT_EQ(again.code, 1);
  EXPECT_NE(again.out.find("is not empty (44538 triples"), std::string::npos) << again.out;
  EXPECT_EQ(Cage("graph copy --from " + sqlite + " --to " + sqlite).code, 2) << "the same store";
}

}  // namespace
