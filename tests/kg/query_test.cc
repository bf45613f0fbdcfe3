#include "cage/kg/query.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>

#include "cage/kg/vocabulary.h"
#include "kitchen_graph.h"

namespace cage::kg {
namespace {

using vocab::Node;

std::unique_ptr<TripleStore> Kitchen() { return testing::KitchenGraph(); }

TEST(QueryParser, ParsesTermsVariablesAndLimit) {
  auto q = ParseQuery(" ?o cage:hasPart ?p . ?p a cage:Part . ?p <https://w3id.org/cage/ns#affordance> cage:handle LIMIT 3");
  ASSERT_TRUE(q.ok()) << q.status().ToString();
  ASSERT_EQ(q->patterns.size(), 3u);
  EXPECT_EQ(q->limit, 3u);
  EXPECT_EQ(q->variables, (std::vector<std::string>{"o", "p"}));
  EXPECT_EQ(q->patterns[1].p.term, vocab::Type());
  EXPECT_EQ(q->patterns[2].p.term, Node("affordance"));
  auto lit = ParseQuery("?l cage:label -1 . ?x cage:name \"a \\\"b\\\"\" . ?g cage:graspIndex 3.");
  ASSERT_TRUE(lit.ok()) << lit.status().ToString();
  EXPECT_EQ(lit->patterns[0].o.term, Term::Integer(-1));
  EXPECT_EQ(lit->patterns[1].o.term, Term::String("a \"b\""));
  EXPECT_EQ(lit->patterns[2].o.term, Term::Integer(3));
}

TEST(QueryParser, ErrorsNameTheColumn) {
  struct Case { const char* text; const char* expected; };
  const Case cases[] = {
      {"", "column 1: empty query"},
      {"?o cage:hasPart", "column 16: expected an object, got the end of the query"},
      {"?o cage:hasPart ?p ?q", "column 20: expected '.' or LIMIT"},
      {"?o foo:bar ?p", "column 4: unknown prefix 'foo:'"},
      {"?o cage:hasPart . ?p", "column 17: expected an object term, got '.'"},
      {"?o cage:hasPart <oops", "column 17: unterminated IRI"},
      {"?o cage:name \"open", "column 14: unterminated string"},
      {"?o cage:hasPart ?p LIMIT x", "column 26: LIMIT needs a positive integer"},
      {"?o cage:hasPart ?p LIMIT 0", "column 26: LIMIT must be at least 1"},
      {"?o cage:hasPart ?p LIMIT 2 ?x", "column 28: unexpected"},
      {"? cage:hasPart ?p", "column 1: '?' must be followed by a variable name"},
      {"?o 12 ?p", "column 4: a predicate must be an IRI"},
      {"?o cage: ?p", "column 4: missing local name"},
  };
  for (const Case& c : cases) {
    auto q = ParseQuery(c.text);
    ASSERT_FALSE(q.ok()) << "parsed: " << c.text;
    EXPECT_EQ(q.status().code(), StatusCode::kInvalidArgument);
    EXPECT_EQ(q.status().message().rfind(c.expected, 0), 0u) << c.text << " -> " << q.status().message();
  }
}

TEST(Query, JoinsPatternsOnSharedVariables) {
  auto store = Kitchen();
  auto r = RunQuery(*store, "?o cage:hasPart ?p . ?p cage:affordance cage:handle");
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->variables, (std::vector<std::string>{"o", "p"}));
  ASSERT_EQ(r->rows.size(), 5u);
  for (const auto& row : r->rows) EXPECT_EQ(row[1].text(), row[0].text() + "_handle");

  auto three = RunQuery(*store, "?o cage:instanceOf cage:mug . ?o cage:hasPart ?p . ?p cage:material cage:ceramic");
  ASSERT_TRUE(three.ok());
  EXPECT_EQ(three->rows.size(), 2u);  // mug_1, mug_3

  auto contain = RunQuery(*store, "?p cage:affordance cage:contain . ?o cage:hasPart ?p . ?o cage:instanceOf ?c");
  ASSERT_TRUE(contain.ok());
  EXPECT_EQ(contain->rows.size(), 6u);

  // A variable predicate, and a variable used twice in one pattern.
  auto preds = RunQuery(*store, "cage:mug_0 ?p ?x");
  ASSERT_TRUE(preds.ok());
  EXPECT_EQ(preds->rows.size(), 4u);
  auto self = RunQuery(*store, "?x ?p ?x");
  ASSERT_TRUE(self.ok());
  EXPECT_TRUE(self->rows.empty());

  // Literals as constants.
  auto byname = RunQuery(*store, "?o cage:name \"mug number 3\"");
  ASSERT_TRUE(byname.ok());
  ASSERT_EQ(byname->rows.size(), 1u);
  EXPECT_EQ(byname->rows[0][0], Node("mug_3"));

  // An unknown constant matches nothing (not an error).
  auto none = RunQuery(*store, "?o cage:hasPart cage:no_such_part");
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->rows.empty());
}

TEST(Query, LimitCapsRowsAndMarksTruncation) {
  auto store = Kitchen();
  auto r = RunQuery(*store, "?o cage:hasPart ?p LIMIT 4");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->rows.size(), 4u);
  EXPECT_TRUE(r->truncated);
  auto cap = RunQuery(*store, "?o cage:hasPart ?p LIMIT 4", 2);
  ASSERT_TRUE(cap.ok());
  EXPECT_EQ(cap->rows.size(), 2u);
  auto all = RunQuery(*store, "?o cage:hasPart ?p LIMIT 11");
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->rows.size(), 11u);
  EXPECT_FALSE(all->truncated);
}

TEST(Query, TableAndJsonOutput) {
  auto store = Kitchen();
  auto r = RunQuery(*store, "?o cage:name ?n . ?o cage:hasPart cage:mug_2_body");
  ASSERT_TRUE(r.ok());
  std::string table = r->ToTable();
  EXPECT_NE(table.find("?o"), std::string::npos);
  EXPECT_NE(table.find("cage:mug_2"), std::string::npos);
  EXPECT_NE(table.find("1 row"), std::string::npos);
  EXPECT_EQ(r->ToJson(), "{\"variables\": [\"o\", \"n\"], \"rows\": [{\"o\": \"cage:mug_2\", \"n\": \"mug number 2\"}], \"truncated\": false}");
}

// `n` objects of one class: the probe's pattern has n^3 solutions on it, far too many to list.
std::unique_ptr<TripleStore> Crowd(int n) {
  auto store = TripleStore::InMemory();
  Batch b;
  for (int i = 0; i < n; ++i) b.Add(Node("mug_" + std::to_string(i)), Node("instanceOf"), Node("mug"));
  EXPECT_TRUE(store->Apply(b).ok());
  return store;
}
constexpr const char* kExplosive = "?a ?p ?o . ?b ?p ?o . ?c ?p ?o . ?a ?q ?c";

TEST(QueryBudget, RowsScannedBoundStopsAnExplodingJoinNamingTheBound) {
  auto store = Crowd(2000);  // 8e9 solutions: unbounded, this would run for hours
  QueryCost cost;
  auto r = RunQuery(*store, kExplosive, 0, {}, &cost);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kOutOfRange);
  EXPECT_NE(r.status().message().find("10000000 index rows"), std::string::npos) << r.status().message();
  EXPECT_NE(r.status().message().find("max_rows_scanned"), std::string::npos);
  EXPECT_EQ(cost.rows_scanned, QueryBudget::kDefaultMaxRowsScanned + 1);
  // A small bound stops it at once, whatever the pattern.
  auto small = RunQuery(*store, "?a ?p ?o . ?b ?p ?o", 0, {.max_rows_scanned = 1000}, &cost);
  ASSERT_FALSE(small.ok());
  EXPECT_EQ(small.status().code(), StatusCode::kOutOfRange);
  EXPECT_EQ(cost.rows_scanned, 1001u);
}

TEST(QueryBudget, DeadlineAndCancelStopTheJoinInsideItsLoop) {
  auto store = Crowd(2000);
  const auto t0 = std::chrono::steady_clock::now();
  QueryBudget late{.max_rows_scanned = 0,
                   .deadline = t0 + std::chrono::milliseconds(200),
                   .deadline_source = "the test's 200 ms deadline"};
  auto timed = RunQuery(*store, kExplosive, 0, late);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_FALSE(timed.ok());
  EXPECT_EQ(timed.status().code(), StatusCode::kDeadlineExceeded);
  EXPECT_NE(timed.status().message().find("the test's 200 ms deadline"), std::string::npos) << timed.status().message();
  EXPECT_LT(seconds, 5.0) << "the deadline is checked inside the join loop";

  std::atomic<bool> cancel{true};
  QueryCost cost;
  auto cancelled = RunQuery(*store, kExplosive, 0, {.max_rows_scanned = 0, .cancel = &cancel}, &cost);
  ASSERT_FALSE(cancelled.ok());
  EXPECT_EQ(cancelled.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(cancelled.status().message().find("cancelled"), std::string::npos);
  EXPECT_EQ(cost.rows_scanned, kQueryCheckInterval);
}

TEST(QueryBudget, SelectiveQueriesAreUnaffectedAndUnboundedLiftsTheBounds) {
  auto store = Kitchen();
  const char* pattern = "?o cage:hasPart ?p . ?p cage:affordance cage:handle";
  QueryCost cost;
  auto bounded = RunQuery(*store, pattern, 0, {}, &cost);
  auto unbounded = RunQuery(*store, pattern, 0, QueryBudget::Unbounded());
  ASSERT_TRUE(bounded.ok());
  ASSERT_TRUE(unbounded.ok());
  EXPECT_EQ(bounded->ToJson(), unbounded->ToJson());
  EXPECT_EQ(bounded->rows.size(), 5u);
  EXPECT_GT(cost.rows_scanned, 0u);
  EXPECT_LT(cost.rows_scanned, 50u);
  // Unbounded really is: on 250 objects the probe's pattern visits 250^3 = 1.6e7 rows (past
  // the default bound) to find that no ?a links to a ?c.
  auto crowd = Crowd(250);
  EXPECT_EQ(RunQuery(*crowd, kExplosive).status().code(), StatusCode::kOutOfRange);
  auto all = RunQuery(*crowd, kExplosive, 0, QueryBudget::Unbounded(), &cost);
  ASSERT_TRUE(all.ok()) << all.status().ToString();
  EXPECT_TRUE(all->rows.empty());
  EXPECT_GT(cost.rows_scanned, QueryBudget::kDefaultMaxRowsScanned);
}

}  // namespace
}  // namespace cage::kg
