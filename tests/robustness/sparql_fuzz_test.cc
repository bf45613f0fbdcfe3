// Seeded mutations of every query of tests/kg/sparql/*.rq, run against a small graph: each
// mutant is answered within its budget or refused with a typed error naming its position — no
// crash, no hang, nothing written.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>

#include "cage/kg/sparql.h"
#include "cage/kg/vocabulary.h"
#include "mutator.h"

namespace cage {
namespace {

using testing::Mutator;
using testing::Outcomes;

TEST(Fuzz, SparqlQueriesRunWithinTheirBudgetOrFailWithAPosition) {
  auto store = kg::TripleStore::InMemory();
  kg::Batch b;
  for (int i = 0; i < 8; ++i) {
    const std::string o = "sg14000_obj_" + std::to_string(i);
    b.Add(kg::vocab::Node(o), kg::vocab::Node("instanceOf"), kg::vocab::Node(i % 2 ? "bottle" : "pan"));
    b.Add(kg::vocab::Node(o), kg::vocab::Node("hasPart"), kg::vocab::Node(o + "_part_0"));
    b.Add(kg::vocab::Node(o + "_part_0"), kg::vocab::Node("affordance"), kg::vocab::Node(i % 3 ? "grasp" : "contain"));
    b.Add(kg::vocab::Node(o), kg::vocab::Node("description"), kg::Term::String("metal thing ||| " + std::to_string(i)));
    for (int g = 0; g < 3; ++g) {
      const std::string grasp = o + "_grasp_" + std::to_string(g);
      b.Add(kg::vocab::Node(grasp), kg::vocab::Node("graspOf"), kg::vocab::Node(o));
      b.Add(kg::vocab::Node(grasp), kg::vocab::Node("graspIndex"), kg::Term::Integer(g));
    }
  }
  ASSERT_TRUE(store->Apply(b).ok());
  const uint64_t commits = store->commit_number();
  std::vector<std::string> seeds;
  for (const auto& e : std::filesystem::directory_iterator(std::string(CAGE_SOURCE_DIR) + "/tests/kg/sparql"))
    if (e.path().extension() == ".rq") seeds.push_back(testing::ReadAll(e.path()));
  std::sort(seeds.begin(), seeds.end());
  ASSERT_GE(seeds.size(), 30u);
  Mutator mutator(61, {"{", "}", "(", ")", "?x", " . ", ";", ",", "OPTIONAL {", "UNION", "FILTER(", "||", "&&", "!",
                       "COUNT(*)", "GROUP BY ?x", "ORDER BY", "LIMIT 99999999999999999999", "OFFSET 3", "\"", "'''",
                       "\\u0000", "cage:", "<", ">", "a", "1e400", "-", "DISTINCT", "regex(", "BIND(", "VALUES ?x {"});
  Outcomes outcomes;
  for (int i = 0; i < 6000; ++i) {
    const std::string text = mutator.Mutate(seeds[static_cast<size_t>(i) % seeds.size()]);
    kg::QueryBudget budget{.max_rows_scanned = 200000};
    kg::QueryCost cost;
    auto result = kg::RunSparql(*store, text, 500, budget, &cost);
    outcomes.Check(result.status(), i);
    EXPECT_LE(cost.rows_scanned, budget.max_rows_scanned + 1) << "iteration " << i;
    if (!result.ok()) {
      const Status& s = result.status();
      if (s.code() == StatusCode::kInvalidArgument || s.code() == StatusCode::kUnimplemented)
        EXPECT_EQ(s.message().rfind("line ", 0), 0u) << "iteration " << i << ": " << s.ToString();
      continue;
    }
    EXPECT_LE(result->rows.size(), 500u);
    for (const auto& row : result->rows) EXPECT_EQ(row.size(), result->variables.size()) << "iteration " << i;
    EXPECT_FALSE(result->ToJson().empty());
    (void)result->ToCsv();
    (void)result->ToTsv();
  }
  EXPECT_EQ(store->commit_number(), commits);
  EXPECT_GT(outcomes.accepted, 300);
  EXPECT_GT(outcomes.rejected, 300);
}

}  // namespace
}  // namespace cage
