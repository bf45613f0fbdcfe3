// What `cage graph stats` (and the Python Store.stats) report about a store, computed once here.
//
//   kg::StoreStats s = kg::ComputeStoreStats(store);   // one scan of the triples
//
// Thread-safe for a const store (reads only).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "cage/kg/term.h"
#include "cage/kg/triple_store.h"

namespace cage::kg {

struct StoreStats {
  size_t triples = 0, terms = 0;
  std::vector<std::pair<std::string, size_t>> classes;  // class IRI, members (TripleStore::ClassCounts)
  std::vector<std::pair<Term, size_t>> predicates;      // most frequent first (TripleStore::PredicateCounts)
  struct Source {
    std::string origin, source;  // OriginName, Provenance::source
    size_t triples = 0;
  };
  std::vector<Source> provenance;  // by (origin, source)
  // The affordance ontology (affordances.h): whether the store holds it, and the part
  // affordances it does not map (the model reads those as they are).
  bool affordance_ontology = false;
  std::vector<Term> unmapped_affordances;
  // The class ontology (classes.h): whether the store holds it, and the object classes it does
  // not map to a WordNet synset.
  bool class_ontology = false;
  std::vector<Term> unmapped_classes;
};

StoreStats ComputeStoreStats(const TripleStore& store);

}  // namespace cage::kg
