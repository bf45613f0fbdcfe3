// SPARQL over a small kitchen graph: each feature, the result formats, errors with positions and
// the budget. The same features against Oxigraph on a real store: sparql_oxigraph_test.
#include "cage/kg/sparql.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>

#include "kitchen_graph.h"

namespace cage::kg {
namespace {

std::unique_ptr<TripleStore> Kitchen() { return testing::KitchenGraph({.name = "Mug number ", .grasps = true}); }

constexpr const char* kPrefix = "PREFIX cage: <https://w3id.org/cage/ns#>\n";

// The rows as sorted strings "a|b|" (compact terms; "-" for unbound), for set comparisons.
std::vector<std::string> Rows(const SparqlResult& r) {
  std::vector<std::string> out;
  for (const auto& row : r.rows) {
    std::string line;
    for (const auto& v : row) line += (!v ? "-" : v->is_boolean ? (v->boolean ? "true" : "false") : v->term.ToCompact()) + "|";
    out.push_back(line);
  }
  std::sort(out.begin(), out.end());
  return out;
}

SparqlResult Select(const TripleStore& s, const std::string& body) {
  auto r = RunSparql(s, std::string(kPrefix) + body);
  EXPECT_TRUE(r.ok()) << body << ": " << r.status().ToString();
  return r.ok() ? *r : SparqlResult{};
}

TEST(Sparql, BasicGraphPatternWithPropertyAndObjectLists) {
  auto s = Kitchen();
  auto r = Select(*s, "SELECT ?o ?p WHERE { ?o cage:instanceOf cage:mug ; cage:hasPart ?p . ?p cage:affordance cage:handle }");
  EXPECT_EQ(r.variables, (std::vector<std::string>{"o", "p"}));
  EXPECT_EQ(r.rows.size(), 5u);
  auto two = Select(*s, "SELECT ?o WHERE { ?o cage:hasPart cage:mug_1_handle, cage:mug_1_body }");
  EXPECT_EQ(Rows(two), (std::vector<std::string>{"cage:mug_1|"}));
  auto star = Select(*s, "SELECT * { ?o cage:instanceOf cage:bowl }");
  EXPECT_EQ(star.variables, (std::vector<std::string>{"o"}));
}

TEST(Sparql, FilterComparisonRegexLogicalAndDatatype) {
  auto s = Kitchen();
  EXPECT_EQ(Select(*s, "SELECT ?g { ?g cage:graspIndex ?i FILTER(?i >= 3 && ?i != 4) }").rows.size(), 1u);
  EXPECT_EQ(Select(*s, "SELECT ?g { ?g cage:graspIndex ?i FILTER(?i < 1 || ?i > 3) }").rows.size(), 2u);
  EXPECT_EQ(Select(*s, "SELECT ?g { ?g cage:graspIndex ?i FILTER(!(?i IN (1, 2))) }").rows.size(), 3u);
  EXPECT_EQ(Select(*s, "SELECT ?o { ?o cage:name ?n FILTER regex(?n, \"number [34]$\") }").rows.size(), 2u);
  EXPECT_EQ(Select(*s, "SELECT ?o { ?o cage:name ?n FILTER regex(?n, \"^mug\", \"i\") }").rows.size(), 5u);
  EXPECT_EQ(Select(*s, "SELECT ?o { ?o cage:name ?n FILTER regex(?n, \"^mug\") }").rows.size(), 0u);
  EXPECT_EQ(Select(*s, "SELECT ?x { ?x ?p ?v FILTER(datatype(?v) = <http://www.w3.org/2001/XMLSchema#integer>) }").rows.size(), 5u);
  EXPECT_EQ(Select(*s, "SELECT ?x { ?x cage:name ?v FILTER(lang(?v) = \"\" && isLiteral(?v) && !isIRI(?v)) }").rows.size(), 5u);
  EXPECT_EQ(Select(*s, "SELECT ?x { ?x cage:name ?v FILTER(strlen(?v) = 12 && contains(lcase(?v), \"mug\")) }").rows.size(), 5u);
  // A type error is false in a FILTER, and stays an error under '!'.
  EXPECT_EQ(Select(*s, "SELECT ?x { ?x cage:name ?v FILTER(!(?v > 3)) }").rows.size(), 0u);
}

TEST(Sparql, OptionalBoundUnionMinus) {
  auto s = Kitchen();
  auto opt = Select(*s, "SELECT ?p ?m { ?o cage:hasPart ?p OPTIONAL { ?p cage:material ?m } }");
  EXPECT_EQ(opt.rows.size(), 11u);
  EXPECT_EQ(std::count_if(opt.rows.begin(), opt.rows.end(), [](const auto& r) { return !r[1]; }), 6);
  EXPECT_EQ(Select(*s, "SELECT ?p { ?o cage:hasPart ?p OPTIONAL { ?p cage:material ?m } FILTER(!bound(?m)) }").rows.size(), 6u);
  // An OPTIONAL's FILTER decides whether it matched; the solution stays either way.
  auto f = Select(*s, "SELECT ?p ?m { ?o cage:hasPart ?p OPTIONAL { ?p cage:material ?m FILTER(?m = cage:glass) } }");
  EXPECT_EQ(f.rows.size(), 11u);
  EXPECT_EQ(std::count_if(f.rows.begin(), f.rows.end(), [](const auto& r) { return r[1].has_value(); }), 3);
  auto u = Select(*s, "SELECT ?x { { ?x cage:instanceOf cage:bowl } UNION { ?x cage:affordance cage:handle } }");
  EXPECT_EQ(u.rows.size(), 6u);
  auto m = Select(*s, "SELECT ?o { ?o cage:hasPart ?p MINUS { ?p cage:affordance cage:handle } }");
  EXPECT_EQ(m.rows.size(), 6u);  // every body
}

TEST(Sparql, DistinctOrderLimitOffset) {
  auto s = Kitchen();
  auto d = Select(*s, "SELECT DISTINCT ?a { ?p cage:affordance ?a }");
  EXPECT_EQ(Rows(d), (std::vector<std::string>{"cage:contain|", "cage:handle|"}));
  auto o = Select(*s, "SELECT ?g ?i { ?g cage:graspIndex ?i } ORDER BY DESC(?i) LIMIT 2 OFFSET 1");
  ASSERT_EQ(o.rows.size(), 2u);
  EXPECT_EQ(o.rows[0][1]->term, Term::Integer(3));
  EXPECT_EQ(o.rows[1][1]->term, Term::Integer(2));
  auto names = Select(*s, "SELECT ?n { ?o cage:name ?n } ORDER BY ?n LIMIT 1");
  ASSERT_EQ(names.rows.size(), 1u);
  EXPECT_EQ(names.rows[0][0]->term, Term::String("Mug number 0"));
}

TEST(Sparql, CountGroupByHaving) {
  auto s = Kitchen();
  auto g = Select(*s, "SELECT ?c (COUNT(?p) AS ?n) { ?o cage:instanceOf ?c ; cage:hasPart ?p } GROUP BY ?c ORDER BY ?c");
  EXPECT_EQ(Rows(g), (std::vector<std::string>{"cage:bowl|1|", "cage:mug|10|"}));
  auto h = Select(*s, "SELECT ?c { ?o cage:instanceOf ?c } GROUP BY ?c HAVING (COUNT(*) > 1)");
  EXPECT_EQ(Rows(h), (std::vector<std::string>{"cage:mug|"}));
  auto all = Select(*s, "SELECT (COUNT(DISTINCT ?a) AS ?n) (SUM(?i) AS ?sum) (MAX(?i) AS ?max) "
                     "{ { ?p cage:affordance ?a } UNION { ?g cage:graspIndex ?i } }");
  // ?i is unbound in the affordance branch: an error, which makes SUM and MAX errors (unbound) but
  // which COUNT skips — as Oxigraph answers (tests/kg/sparql/43_aggregates_over_unbound.rq).
  EXPECT_EQ(Rows(all), (std::vector<std::string>{"2|-|-|"}));
  auto sums = Select(*s, "SELECT (SUM(?i) AS ?sum) (MAX(?i) AS ?max) (MIN(?i) AS ?min) { ?g cage:graspIndex ?i }");
  EXPECT_EQ(Rows(sums), (std::vector<std::string>{"10|4|0|"}));
  auto none = Select(*s, "SELECT (COUNT(*) AS ?n) { ?x cage:instanceOf cage:pan }");
  EXPECT_EQ(Rows(none), (std::vector<std::string>{"0|"}));
}

TEST(Sparql, AskBindValues) {
  auto s = Kitchen();
  EXPECT_TRUE(Select(*s, "ASK { cage:mug_1 cage:hasPart ?p }").ask);
  EXPECT_FALSE(Select(*s, "ASK { cage:mug_1 cage:hasPart cage:bowl_0_body }").ask);
  auto b = Select(*s, "SELECT ?g ?j { ?g cage:graspIndex ?i BIND(?i * 10 AS ?j) FILTER(?j > 20) }");
  EXPECT_EQ(b.rows.size(), 2u);
  auto v = Select(*s, "SELECT ?o ?n { VALUES ?o { cage:mug_2 cage:bowl_0 } ?o cage:name ?n }");
  EXPECT_EQ(Rows(v), (std::vector<std::string>{"cage:mug_2|\"Mug number 2\"|"}));
}

TEST(Sparql, ResultFormatsFollowTheW3cFormats) {
  auto s = Kitchen();
  auto r = Select(*s, "SELECT ?o ?n ?i ?m { ?g cage:graspOf ?o ; cage:graspIndex ?i . ?o cage:name ?n "
                   "OPTIONAL { ?o cage:material ?m } FILTER(?i = 1) }");
  EXPECT_EQ(r.ToJson(),
            "{\"head\": {\"vars\": [\"o\", \"n\", \"i\", \"m\"]}, \"results\": {\"bindings\": [\n"
            "  {\"o\": {\"type\": \"uri\", \"value\": \"https://w3id.org/cage/ns#mug_1\"}, "
            "\"n\": {\"type\": \"literal\", \"value\": \"Mug number 1\"}, "
            "\"i\": {\"type\": \"literal\", \"value\": \"1\", \"datatype\": \"http://www.w3.org/2001/XMLSchema#integer\"}}\n]}}\n");
  EXPECT_EQ(r.ToCsv(), "o,n,i,m\r\nhttps://w3id.org/cage/ns#mug_1,Mug number 1,1,\r\n");
  EXPECT_EQ(r.ToTsv(), "?o\t?n\t?i\t?m\n<https://w3id.org/cage/ns#mug_1>\t\"Mug number 1\"\t"
                       "\"1\"^^<http://www.w3.org/2001/XMLSchema#integer>\t\n");
  EXPECT_EQ(Select(*s, "ASK { ?x cage:graspIndex 4 }").ToJson(), "{\"head\": {}, \"boolean\": true}\n");
}

TEST(Sparql, ErrorsNameLineAndColumn) {
  auto s = Kitchen();
  struct Case {
    const char* text;
    StatusCode code;
    const char* expected;
  };
  const Case cases[] = {
      {"", StatusCode::kInvalidArgument, "line 1, column 1: empty query"},
      {"SELECT ?x\nWHERE { ?x cage:hasPart }", StatusCode::kInvalidArgument, "line 2, column 25: expected an IRI or a literal, got '}'"},
      {"SELECT ?x { ?x foo:bar ?y }", StatusCode::kInvalidArgument, "line 1, column 16: unknown prefix 'foo:'"},
      {"SELECT ?x { ?x cage:name \"open }", StatusCode::kInvalidArgument, "line 1, column 26: unterminated string"},
      {"SELECT ?x { ?x ?p ?y ", StatusCode::kInvalidArgument, "line 1, column 22: expected '}' to close the group"},
      {"SELECT ?x { ?x ?p ?y } LIMIT x", StatusCode::kInvalidArgument, "line 1, column 30: expected a non-negative integer after LIMIT"},
      {"SELECT ?o ?p { ?o cage:hasPart ?p } GROUP BY ?o", StatusCode::kInvalidArgument, "?p is projected but neither grouped"},
      {"SELECT ?x { ?x cage:name ?n FILTER(regex(?n)) }", StatusCode::kInvalidArgument, "line 1, column 36: REGEX takes 2 to 3 arguments, got 1"},
      {"INSERT DATA { cage:a cage:b cage:c }", StatusCode::kInvalidArgument, "queries never write"},
      {"CONSTRUCT { ?s ?p ?o } WHERE { ?s ?p ?o }", StatusCode::kUnimplemented, "line 1, column 1: CONSTRUCT"},
      {"SELECT ?x { ?x cage:hasPart/cage:affordance ?a }", StatusCode::kUnimplemented, "line 1, column 28: property paths"},
      {"SELECT ?x {\n  ?x ?p ?y FILTER NOT EXISTS { ?x ?p 1 } }", StatusCode::kUnimplemented, "line 2, column 19: EXISTS"},
      {"SELECT ?x { ?x ?p \"a\xff\" }", StatusCode::kInvalidArgument, "line 1, column 21: the query contains bytes that are not valid UTF-8"},
  };
  // Nesting is bounded: no text exhausts the parser's stack.
  const std::string deep = "SELECT ?x { ?x ?p ?o FILTER(" + std::string(30000, '(') + "1" + std::string(30000, ')') + ") }";
  auto too_deep = RunSparql(*s, deep);
  ASSERT_FALSE(too_deep.ok());
  EXPECT_NE(too_deep.status().message().find("nested more than 128 levels deep"), std::string::npos) << too_deep.status().ToString();
  std::string groups = "SELECT ?x ";
  for (int i = 0; i < 20000; ++i) groups += "{ ";
  auto too_many = RunSparql(*s, groups);
  ASSERT_FALSE(too_many.ok());
  EXPECT_NE(too_many.status().message().find("nested more than"), std::string::npos);
  std::string ors = "SELECT ?x { ?x ?p ?o FILTER(1";
  for (int i = 0; i < 5000; ++i) ors += "||1";
  auto long_chain = RunSparql(*s, ors + ") }");
  ASSERT_FALSE(long_chain.ok());
  EXPECT_NE(long_chain.status().message().find("more than 1024 operands"), std::string::npos);
  std::string triples = "SELECT * {";
  for (int i = 0; i < 300; ++i) triples += " ?a" + std::to_string(i) + " ?p ?b" + std::to_string(i) + " .";
  auto many = RunSparql(*s, triples + " }");
  ASSERT_FALSE(many.ok());
  EXPECT_NE(many.status().message().find("more than 256 triple patterns"), std::string::npos);
  std::string nots = "SELECT ?x { ?x ?p ?o FILTER(" + std::string(50000, '!') + "true) }";
  EXPECT_FALSE(RunSparql(*s, nots).ok());
  for (const Case& c : cases) {
    const size_t before = s->size();
    auto r = RunSparql(*s, c.text);
    ASSERT_FALSE(r.ok()) << c.text;
    EXPECT_EQ(r.status().code(), c.code) << c.text << ": " << r.status().ToString();
    EXPECT_NE(r.status().message().find(c.expected), std::string::npos) << c.text << ": " << r.status().message();
    EXPECT_EQ(s->size(), before);
  }
}

TEST(Sparql, BudgetStopsTheQueryAndSaysWhy) {
  auto s = Kitchen();
  const std::string cross = std::string(kPrefix) + "SELECT * { ?a ?p ?b . ?c ?q ?d . ?e ?r ?f }";
  QueryBudget rows;
  rows.max_rows_scanned = 1000;
  QueryCost cost;
  auto r = RunSparql(*s, cross, 0, rows, &cost);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kOutOfRange);
  EXPECT_NE(r.status().message().find("max_rows_scanned"), std::string::npos);
  EXPECT_EQ(cost.rows_scanned, 1001u);

  std::atomic<bool> cancel{true};
  QueryBudget cancelled;
  cancelled.cancel = &cancel;
  auto c = RunSparql(*s, cross, 0, cancelled);
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(c.status().message().find("cancelled"), std::string::npos);

  QueryBudget late;
  late.max_rows_scanned = 0;
  late.deadline = std::chrono::steady_clock::now();
  late.deadline_source = "the test's deadline";
  auto d = RunSparql(*s, cross, 0, late);
  ASSERT_FALSE(d.ok());
  EXPECT_EQ(d.status().code(), StatusCode::kDeadlineExceeded);
  EXPECT_NE(d.status().message().find("the test's deadline"), std::string::npos);

  auto capped = RunSparql(*s, std::string(kPrefix) + "SELECT ?p { ?o cage:hasPart ?p }", 3);
  ASSERT_TRUE(capped.ok());
  EXPECT_EQ(capped->rows.size(), 3u);
  EXPECT_TRUE(capped->truncated);
}

TEST(Sparql, LooksLikeSparqlTellsTheTwoForms) {
  EXPECT_TRUE(LooksLikeSparql("  # comment\n select ?x { ?x ?p ?o }"));
  EXPECT_TRUE(LooksLikeSparql("PREFIX ex: <http://e/> ASK { ?x ?p ?o }"));
  EXPECT_FALSE(LooksLikeSparql("?o cage:hasPart ?p"));
  EXPECT_FALSE(LooksLikeSparql("cage:mug_1 cage:hasPart ?p"));
}

}  // namespace
}  // namespace cage::kg
