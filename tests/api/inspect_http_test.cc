// `cage inspect` over HTTP (the cage binary of this build, on a free loopback port): the SPARQL
// 1.1 Protocol as a SPARQL client speaks it, the inspector's JSON, and the server's limits —
// bad SPARQL (400 naming the position), bounds (503), oversized requests (413/414), no write
// unless --writable, loopback unless --allow-remote.
#include <gtest/gtest.h>
#include <httplib.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>

#include "inspect_process.h"
#include "shell.h"

namespace {

const std::string kCage = std::string(CAGE_BINARY_DIR) + "/bin/cage";
const std::string kStarter = std::string(CAGE_SOURCE_DIR) + "/datasets/starter";
using cage::api::testing::InspectProcess;
using cage::api::testing::RunShell;
using nlohmann::json;

class InspectHttp : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() / ("cage_inspect_http_" + std::to_string(getpid()));
    std::filesystem::create_directories(dir_);
    db_ = dir_ + "/starter.db";
    ASSERT_EQ(RunShell(kCage + " graph import --store " + db_ + " --rdf " + kStarter + "/starter.ttl").code, 0);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string dir_, db_;
};

TEST_F(InspectHttp, AnswersTheSparqlProtocolInEachFormat) {
  InspectProcess server(kCage, {"--store", db_});
  ASSERT_FALSE(server.url().empty()) << server.first_line();
  httplib::Client http("127.0.0.1", server.port());
  const std::string q = "SELECT ?p WHERE { cage:starter_mug_1 cage:hasPart ?p } ORDER BY ?p";
  auto get = http.Get("/sparql?query=" + httplib::detail::encode_query_param(q));
  ASSERT_TRUE(get);
  EXPECT_EQ(get->status, 200);
  EXPECT_EQ(get->get_header_value("Content-Type"), "application/sparql-results+json");
  const json j = json::parse(get->body);
  EXPECT_EQ(j["head"]["vars"], json::array({"p"}));
  EXPECT_EQ(j["results"]["bindings"].size(), 3u);
  EXPECT_EQ(j["results"]["bindings"][0]["p"]["value"], "https://w3id.org/cage/ns#starter_mug_1_base");

  auto form = http.Post("/sparql", {{"Accept", "text/csv"}}, "query=" + httplib::detail::encode_query_param(q),
                        "application/x-www-form-urlencoded");
  ASSERT_TRUE(form);
  EXPECT_EQ(form->status, 200);
  EXPECT_EQ(form->body.rfind("p\r\nhttps://w3id.org/cage/ns#starter_mug_1_base\r\n", 0), 0u) << form->body;
  auto direct = http.Post("/sparql", {{"Accept", "text/tab-separated-values"}}, "ASK { cage:starter_mug_1 ?p ?o }",
                          "application/sparql-query");
  ASSERT_TRUE(direct);
  EXPECT_EQ(direct->body, "?_askResult\ntrue\n");
}

TEST_F(InspectHttp, RefusesBadQueriesOversizedRequestsAndWrites) {
  InspectProcess server(kCage, {"--store", db_, "--max-body-bytes", "4096", "--query-max-rows-scanned", "5000"});
  ASSERT_FALSE(server.url().empty()) << server.first_line();
  httplib::Client http("127.0.0.1", server.port());
  auto bad = http.Post("/sparql", "SELECT ?x WHERE {\n  ?x cage:hasPart }", "application/sparql-query");
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 400);
  EXPECT_NE(bad->body.find("line 2, column 19: expected an IRI or a literal, got '}'"), std::string::npos) << bad->body;
  auto big = http.Post("/sparql", "SELECT * { ?s ?p ?o } #" + std::string(5000, 'x'), "application/sparql-query");
  ASSERT_TRUE(big);
  EXPECT_EQ(big->status, 413);
  auto long_uri = http.Get("/sparql?query=" + std::string(10000, 'a'));
  ASSERT_TRUE(long_uri);
  EXPECT_EQ(long_uri->status, 414);
  auto bounded = http.Get("/sparql?query=" + httplib::detail::encode_query_param("SELECT * { ?a ?p ?b . ?c ?q ?d } ORDER BY ?a"));
  ASSERT_TRUE(bounded);
  EXPECT_EQ(bounded->status, 503);
  EXPECT_NE(bounded->body.find("out_of_range"), std::string::npos) << bounded->body;
  auto update = http.Post("/sparql", "update=" + httplib::detail::encode_query_param("INSERT DATA { cage:a cage:b cage:c }"),
                          "application/x-www-form-urlencoded");
  ASSERT_TRUE(update);
  EXPECT_EQ(update->status, 403);
  auto insert_as_query = http.Post("/sparql", "INSERT DATA { cage:a cage:name \"x\" }", "application/sparql-query");
  ASSERT_TRUE(insert_as_query);
  EXPECT_EQ(insert_as_query->status, 400);
  EXPECT_NE(insert_as_query->body.find("queries never write"), std::string::npos);
  auto store = http.Post("/store", "cage:starter_mug_1 cage:name \"renamed\" .", "text/turtle");
  ASSERT_TRUE(store);
  EXPECT_EQ(store->status, 405);
  EXPECT_NE(store->body.find("--writable"), std::string::npos);
  auto put = http.Put("/sparql", "x", "text/plain");
  ASSERT_TRUE(put);
  EXPECT_EQ(put->status, 405);
  EXPECT_EQ(server.Stop(), 0);
  // Nothing was written.
  auto count = RunShell(kCage + " graph query --store " + db_ + " --format csv 'SELECT (COUNT(*) AS ?n) { ?s cage:name \"renamed\" }'");
  EXPECT_EQ(count.out, "n\r\n0\r\n");
}

// What another process commits to the store is served without a restart (kg::StoreFollower).
TEST_F(InspectHttp, ServesWhatAnotherProcessCommits) {
  InspectProcess server(kCage, {"--store", db_});
  ASSERT_FALSE(server.url().empty()) << server.first_line();
  httplib::Client http("127.0.0.1", server.port());
  const std::string ask = "/sparql?query=" + httplib::detail::encode_query_param("ASK { cage:starter_mug_7 cage:instanceOf cage:mug }");
  auto before = http.Get(ask);
  ASSERT_TRUE(before);
  EXPECT_EQ(json::parse(before->body)["boolean"], false);
  {
    std::ofstream f(dir_ + "/more.ttl");
    f << "@prefix cage: <https://w3id.org/cage/ns#> .\ncage:starter_mug_7 cage:instanceOf cage:mug .\n";
  }
  ASSERT_EQ(RunShell(kCage + " graph import --store " + db_ + " --rdf " + dir_ + "/more.ttl").code, 0);
  bool seen = false;
  for (int i = 0; i < 100 && !seen; ++i) {  // the follower polls SQLite every 10 ms, refreshes every 2 s
    auto after = http.Get(ask);
    seen = after && json::parse(after->body)["boolean"] == true;
    if (!seen) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(seen) << "the commit of another process was not served within 5 s";
}

TEST_F(InspectHttp, WritableAddsRdfAsOneValidatedBatch) {
  InspectProcess server(kCage, {"--store", db_, "--writable"});
  ASSERT_FALSE(server.url().empty()) << server.first_line();
  httplib::Client http("127.0.0.1", server.port());
  auto bad = http.Post("/store", "@prefix cage: <https://w3id.org/cage/ns#> .\ncage:starter_mug_1 cage:affordance cage:handle .",
                       "text/turtle");
  ASSERT_TRUE(bad);
  EXPECT_EQ(bad->status, 400);
  EXPECT_NE(bad->body.find("schema_violation"), std::string::npos) << bad->body;
  auto ok = http.Post("/store", "<https://w3id.org/cage/ns#starter_mug_9> <https://w3id.org/cage/ns#instanceOf> "
                                "<https://w3id.org/cage/ns#mug> .\n", "application/n-triples");
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200) << ok->body;
  auto ask = http.Get("/sparql?query=" + httplib::detail::encode_query_param("ASK { cage:starter_mug_9 cage:instanceOf cage:mug }"));
  ASSERT_TRUE(ask);
  EXPECT_EQ(json::parse(ask->body)["boolean"], true);
}

TEST_F(InspectHttp, ServesThePagesJson) {
  const std::string model = dir_ + "/starter.cage";
  ASSERT_EQ(RunShell(kCage + " train --store " + db_ + " --out " + model + " --no-grasp-descriptor --no-object-descriptor").code, 0);
  ASSERT_EQ(RunShell(kCage + " graph models --store " + db_ + " --put " + model).code, 0);
  InspectProcess server(kCage, {"--store", db_});
  ASSERT_FALSE(server.url().empty()) << server.first_line();
  httplib::Client http("127.0.0.1", server.port());
  auto search = http.Get("/api/search?q=MUG_1");
  ASSERT_TRUE(search);
  const json s = json::parse(search->body);
  ASSERT_FALSE(s["results"].empty());
  EXPECT_EQ(s["results"][0]["id"], "cage:starter_mug_1");
  auto node = http.Get("/api/node?id=starter_mug_1");
  ASSERT_TRUE(node);
  const json n = json::parse(node->body);
  EXPECT_EQ(n["object"]["class"]["value"]["id"], "cage:mug");
  EXPECT_EQ(n["object"]["parts"].size(), 3u);
  for (const auto& f : n["facts"]) EXPECT_TRUE(f["provenance"].contains("origin")) << f.dump();
  auto unknown = http.Get("/api/node?id=starter_mug_l");
  ASSERT_TRUE(unknown);
  EXPECT_EQ(unknown->status, 404);
  EXPECT_NE(unknown->body.find("did you mean cage:starter_mug_1?"), std::string::npos) << unknown->body;
  auto graph = http.Get("/api/graph?id=starter_mug_1&depth=1");
  ASSERT_TRUE(graph);
  EXPECT_GE(json::parse(graph->body)["edges"].size(), 4u);
  auto models = http.Get("/api/models");
  ASSERT_TRUE(models);
  EXPECT_EQ(json::parse(models->body)["models"].size(), 1u);
  // A context's grasps ranked by the active model, with traces, beside the stored labels.
  auto contexts = http.Get("/sparql?query=" + httplib::detail::encode_query_param("SELECT ?c { ?c cage:object ?o ; cage:task ?t } LIMIT 1"));
  ASSERT_TRUE(contexts);
  const std::string ctx = json::parse(contexts->body)["results"]["bindings"][0]["c"]["value"];
  auto ranked = http.Get("/api/context?id=" + httplib::detail::encode_query_param("<" + ctx + ">"));
  ASSERT_TRUE(ranked);
  const json r = json::parse(ranked->body);
  ASSERT_TRUE(r.contains("ranking")) << ranked->body;
  ASSERT_FALSE(r["ranking"]["grasps"].empty());
  EXPECT_EQ(r["ranking"]["grasps"][0]["rank"], 1);
  EXPECT_TRUE(r["ranking"]["grasps"][0].contains("trace"));
  auto page = http.Get("/");
  ASSERT_TRUE(page);
  EXPECT_NE(page->body.find("CAGE inspector"), std::string::npos);
  auto cytoscape = http.Get("/cytoscape.min.js");
  ASSERT_TRUE(cytoscape);
  EXPECT_GT(cytoscape->body.size(), 100000u);  // vendored at build time, served from the binary
}

// A SPARQL client as people use it: rdflib's SPARQLStore (Debian's python3-rdflib) over the
// protocol, a SELECT and an ASK.
TEST_F(InspectHttp, RdflibsSparqlStoreQueriesIt) {
  InspectProcess server(kCage, {"--store", db_});
  ASSERT_FALSE(server.url().empty()) << server.first_line();
  const std::string script =
      "import sys, rdflib\n"
      "from rdflib.plugins.stores.sparqlstore import SPARQLStore\n"
      "g = rdflib.Graph(store=SPARQLStore(sys.argv[1] + 'sparql', returnFormat='json'))\n"
      "p = 'PREFIX cage: <https://w3id.org/cage/ns#> '\n"
      "rows = list(g.query(p + 'SELECT ?part WHERE { cage:starter_mug_1 cage:hasPart ?part } ORDER BY ?part'))\n"
      "print(len(rows), rows[0][0])\n"
      "print(g.query(p + 'ASK { cage:starter_mug_1 a cage:Object }').askAnswer)\n";
  {
    std::ofstream f(dir_ + "/client.py");
    f << script;
  }
  // Debian's interpreter, where python3-rdflib is installed (scripts/deps.sh).
  auto r = RunShell("/usr/bin/python3 " + dir_ + "/client.py " + server.url());
  EXPECT_EQ(r.code, 0) << r.out;
  EXPECT_EQ(r.out, "3 https://w3id.org/cage/ns#starter_mug_1_base\nTrue\n");
}

TEST(InspectCommand, NonLoopbackNeedsAnExplicitFlag) {
  auto r = RunShell(kCage + " inspect --store " + kStarter + "/starter.ttl --http 0.0.0.0:0");
  EXPECT_EQ(r.code, 2);
  EXPECT_NE(r.out.find("not a loopback address"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("--allow-remote"), std::string::npos);
  auto bad = RunShell(kCage + " inspect --store " + kStarter + "/starter.ttl --http localhost");
  EXPECT_EQ(bad.code, 2);
}

}  // namespace
