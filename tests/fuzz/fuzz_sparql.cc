// The SPARQL parser and evaluator (kg/sparql.h) over the starter knowledge base. Invariants: every
// query finishes within its budget; a refused one says where; rows have one value per variable.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string_view>

#include "cage/kg/rdf_io.h"
#include "cage/kg/sparql.h"
#include "cage/kg/triple_store.h"
#include "fuzz_starter_store.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cage;
  const kg::TripleStore* store = &fuzz::StarterStore();
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  kg::QueryBudget budget{.max_rows_scanned = 200000};
  kg::QueryCost cost;
  auto result = kg::RunSparql(*store, text, 1000, budget, &cost);
  fuzz::CheckError(result.status());
  FUZZ_CHECK(cost.rows_scanned <= budget.max_rows_scanned + 1, "the evaluation scanned past its bound");
  if (!result.ok()) {
    const StatusCode c = result.status().code();
    if (c == StatusCode::kInvalidArgument || c == StatusCode::kUnimplemented)
      FUZZ_CHECK(result.status().message().rfind("line ", 0) == 0, "a refused query does not say where");
    return 0;
  }
  FUZZ_CHECK(result->rows.size() <= 1000, "more rows than the cap");
  for (const auto& row : result->rows) FUZZ_CHECK(row.size() == result->variables.size(), "ragged row");
  (void)result->ToJson();
  (void)result->ToCsv();
  (void)result->ToTsv();
  return 0;
}
