// Turtle and N-Triples import (serd underneath) into a validating store. The first byte picks
// the syntax. Invariant: a rejected document imports nothing; an accepted one exports and
// re-imports to the same number of triples.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "cage/kg/rdf_io.h"
#include "cage/kg/triple_store.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cage;
  if (size == 0) return 0;
  const kg::RdfFormat format = data[0] & 1 ? kg::RdfFormat::kTurtle : kg::RdfFormat::kNTriples;
  const std::string_view text(reinterpret_cast<const char*>(data) + 1, size - 1);
  auto store = kg::TripleStore::InMemory();
  auto summary = kg::ImportRdfString(*store, text, format, "fuzz");
  fuzz::CheckError(summary.status());
  if (!summary.ok()) {
    FUZZ_CHECK(store->size() == 0, "a rejected document changed the store");
    return 0;
  }
  auto exported = kg::ExportRdfString(*store, kg::RdfFormat::kNTriples);
  FUZZ_CHECK(exported.ok(), "cannot export an imported store");
  auto again = kg::TripleStore::InMemory();
  auto reimported = kg::ImportRdfString(*again, *exported, kg::RdfFormat::kNTriples, "export");
  FUZZ_CHECK(reimported.ok(), ("our own export does not import: " + reimported.status().ToString()).c_str());
  FUZZ_CHECK(again->size() == store->size(), "export + import changed the triple count");
  return 0;
}
