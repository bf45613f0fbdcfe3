// The starter knowledge base (datasets/starter/starter.ttl) in memory, loaded once per fuzzer
// process: the graph the query fuzzers (fuzz_graph_query, fuzz_sparql) run their inputs over.
#pragma once

#include <memory>
#include <string>

#include "cage/kg/rdf_io.h"
#include "cage/kg/triple_store.h"
#include "fuzz_util.h"

namespace cage::fuzz {

inline const kg::TripleStore& StarterStore() {
  static const std::unique_ptr<kg::TripleStore> store = [] {
    auto s = kg::TripleStore::InMemory();
    auto r = kg::ImportRdfFile(*s, std::string(CAGE_SOURCE_DIR) + "/datasets/starter/starter.ttl");
    FUZZ_CHECK(r.ok(), "cannot load the starter knowledge base");
    return s;
  }();
  return *store;
}

}  // namespace cage::fuzz
