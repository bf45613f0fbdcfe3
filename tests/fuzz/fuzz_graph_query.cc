// The graph query parser and the bounded join over the starter knowledge base. Invariants:
// every accepted query finishes within its budget; rows have one term per variable.
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string_view>

#include "cage/kg/query.h"
#include "cage/kg/rdf_io.h"
#include "cage/kg/triple_store.h"
#include "fuzz_starter_store.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cage;
  const kg::TripleStore* store = &fuzz::StarterStore();
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto parsed = kg::ParseQuery(text);
  fuzz::CheckError(parsed.status());
  if (!parsed.ok()) return 0;
  kg::QueryBudget budget{.max_rows_scanned = 200000};
  kg::QueryCost cost;
  auto result = kg::RunQuery(*store, *parsed, 1000, budget, &cost);
  fuzz::CheckError(result.status());
  FUZZ_CHECK(cost.rows_scanned <= budget.max_rows_scanned + 1, "the join scanned past its bound");
  if (!result.ok()) return 0;
  FUZZ_CHECK(result->rows.size() <= 1000, "more rows than the limit");
  for (const auto& row : result->rows) FUZZ_CHECK(row.size() == result->variables.size(), "ragged row");
  (void)result->ToTable();
  (void)result->ToJson();
  return 0;
}
