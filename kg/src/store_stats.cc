#include "cage/kg/store_stats.h"

#include <map>

#include "cage/kg/affordances.h"
#include "cage/kg/classes.h"

namespace cage::kg {

StoreStats ComputeStoreStats(const TripleStore& store) {
  StoreStats out;
  out.triples = store.size();
  out.terms = store.term_count();
  std::map<std::pair<std::string, std::string>, size_t> sources;
  store.Match(std::nullopt, std::nullopt, std::nullopt, [&](const EncodedTriple& t) {
    const Provenance p = store.provenance(t);
    ++sources[{OriginName(p.origin), p.source}];
    return true;
  });
  for (const auto& [k, n] : sources) out.provenance.push_back({k.first, k.second, n});
  out.classes = store.ClassCounts();
  out.predicates = store.PredicateCounts();
  out.affordance_ontology = HasAffordanceOntology(store);
  out.unmapped_affordances = UnmappedAffordances(store);
  out.class_ontology = HasClassOntology(store);
  out.unmapped_classes = UnmappedClasses(store);
  return out;
}

}  // namespace cage::kg
