// SPARQL answers from a store reopened from each backend (SQLite, PostgreSQL) equal the answers
// from the in-memory store it was written from: the engine reads the same indexes on every
// backend, and nothing it does writes (the commit number stays).
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "cage/kg/sparql.h"
#include "cage/kg/vocabulary.h"
#include "postgres_test_cluster.h"

namespace cage::kg {
namespace {

using vocab::Node;

Batch Kitchen() {
  Batch b;
  for (int i = 0; i < 6; ++i) {
    const std::string obj = "mug_" + std::to_string(i);
    b.Add(Node(obj), Node("instanceOf"), Node(i % 3 ? "mug" : "bowl"));
    b.Add(Node(obj), Node("hasPart"), Node(obj + "_body"));
    b.Add(Node(obj + "_body"), Node("affordance"), Node("contain"));
    if (i % 2) b.Add(Node(obj + "_body"), Node("material"), Node("ceramic"));
    b.Add(Node(obj), Node("name"), Term::String("mug " + std::to_string(i)));
  }
  return b;
}

const char* kQueries[] = {
    "SELECT ?c (COUNT(?o) AS ?n) { ?o cage:instanceOf ?c } GROUP BY ?c ORDER BY ?c",
    "SELECT ?p ?m { ?o cage:hasPart ?p OPTIONAL { ?p cage:material ?m } } ORDER BY ?p",
    "SELECT ?o { ?o cage:name ?n FILTER regex(?n, \"[135]$\") } ORDER BY DESC(?o)",
    "ASK { cage:mug_1 cage:hasPart cage:mug_1_body }",
};

void ExpectSameAnswers(const std::string& location) {
  auto memory = TripleStore::InMemory();
  ASSERT_TRUE(memory->Apply(Kitchen()).ok());
  {
    auto written = TripleStore::Open({.path = location});
    ASSERT_TRUE(written.ok()) << written.status().ToString();
    ASSERT_TRUE((*written)->Apply(Kitchen()).ok());
  }
  auto reopened = TripleStore::Open({.path = location, .read_only = true});
  ASSERT_TRUE(reopened.ok()) << reopened.status().ToString();
  const uint64_t commits = (*reopened)->commit_number();
  for (const char* q : kQueries) {
    auto a = RunSparql(*memory, q);
    auto b = RunSparql(**reopened, q);
    ASSERT_TRUE(a.ok() && b.ok()) << q;
    EXPECT_EQ(a->ToJson(), b->ToJson()) << q;
    EXPECT_FALSE(a->ToJson().empty());
  }
  EXPECT_EQ((*reopened)->commit_number(), commits);
}

TEST(SparqlOnBackends, SqliteAnswersAsInMemory) {
  const std::string path = (std::filesystem::temp_directory_path() / ("cage_sparql_" + std::to_string(getpid()) + ".db")).string();
  ExpectSameAnswers(path);
  ASSERT_TRUE(DropStore(path).ok());
}

TEST(SparqlOnBackends, PostgresAnswersAsInMemory) {
  std::string uri;
  CAGE_REQUIRE_POSTGRES(uri);
  ExpectSameAnswers(uri);
}

}  // namespace
}  // namespace cage::kg
