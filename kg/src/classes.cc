#include "cage/kg/classes.h"

#include <algorithm>
#include <set>
#include <string>

#include "cage/kg/vocabulary.h"
#include "rdf_parse_internal.h"

namespace cage::kg {
namespace internal {
extern const char kClassesTtl[];
}  // namespace internal

namespace {

std::vector<Term> SortedByKey(std::vector<Term> terms) {
  std::sort(terms.begin(), terms.end(), [](const Term& a, const Term& b) { return a.Key() < b.Key(); });
  return terms;
}

}  // namespace

const std::vector<Statement>& ClassOntology() {
  static const std::vector<Statement> ontology = internal::ParseEmbeddedVocabulary(
      internal::kClassesTtl, "classes.ttl", {Origin::kAsserted, std::string(kClassOntologySource)});
  return ontology;
}

void AddClassOntology(Batch* batch) {
  for (const Statement& st : ClassOntology())
    batch->Add(st.subject, st.predicate, st.object, st.provenance, {"classes.ttl", 0});
}

bool HasClassOntology(const TripleStore& store) {
  return store.Contains(vocab::Node("wn_entity_n_01"), vocab::Type(), vocab::Node("Synset"));
}

std::vector<Term> Hypernyms(const TripleStore& store, const Term& node) {
  static const Term hypernym = vocab::Node("hypernym");
  std::vector<Term> out;
  std::set<std::string> seen{node.Key()};
  std::vector<Term> level{node};
  while (!level.empty()) {  // WordNet's hypernyms form a DAG; `seen` also ends a user's cycle
    std::vector<Term> next;
    for (const Term& n : level)
      for (const Term& h : SortedByKey(store.Objects(n, hypernym)))
        if (seen.insert(h.Key()).second) next.push_back(h);
    out.insert(out.end(), next.begin(), next.end());
    level = std::move(next);
  }
  return out;
}

std::vector<Term> UnmappedClasses(const TripleStore& store) {
  std::vector<Term> out;
  const auto instance_of = store.Lookup(vocab::Node(vocab::kInstanceOf));
  if (!instance_of) return out;
  std::set<TermId> classes;
  store.Match(std::nullopt, *instance_of, std::nullopt, [&](const EncodedTriple& t) {
    classes.insert(t.o);
    return true;
  });
  static const Term synset = vocab::Node("synset");
  for (TermId id : classes) {
    const Term& c = store.term(id);
    if (!store.Object(c, synset)) out.push_back(c);
  }
  return SortedByKey(std::move(out));
}

}  // namespace cage::kg
