#include "cage/kg/affordances.h"

#include <algorithm>
#include <set>
#include <string>

#include "cage/kg/vocabulary.h"
#include "rdf_parse_internal.h"
#include "stored_statement_internal.h"

namespace cage::kg {
namespace internal {
extern const char kAffordancesTtl[];
}  // namespace internal

namespace {

bool IsBasic(const TripleStore& store, const Term& affordance) {
  static const Term type = vocab::Type();
  static const Term basic = vocab::Node("BasicAffordance");
  return store.Contains(affordance, type, basic);
}

}  // namespace

const std::vector<Statement>& AffordanceOntology() {
  static const std::vector<Statement> ontology = internal::ParseEmbeddedVocabulary(
      internal::kAffordancesTtl, "affordances.ttl", {Origin::kAsserted, std::string(kAffordanceOntologySource)});
  return ontology;
}

void AddAffordanceOntology(Batch* batch) {
  for (const Statement& st : AffordanceOntology())
    batch->Add(st.subject, st.predicate, st.object, st.provenance, {"affordances.ttl", 0});
}

bool HasAffordanceOntology(const TripleStore& store) { return IsBasic(store, vocab::Node("grasp")); }

AffordanceResolution ResolveAffordance(const TripleStore& store, const Term& affordance) {
  static const Term affords = vocab::Node("affords");
  static const Term sub_kind_of = vocab::Node("subKindOf");
  AffordanceResolution r;
  r.canonical = affordance;
  Term at = affordance;
  for (int step = 0; step <= kMaxAffordanceChain; ++step) {
    if (IsBasic(store, at)) {
      r.canonical = at;
      r.mapped = true;
      return r;
    }
    if (step == kMaxAffordanceChain) break;
    std::optional<Term> next = store.Object(at, affords);
    const Term* via = &affords;
    if (!next) next = store.Object(at, sub_kind_of), via = &sub_kind_of;
    if (!next) break;
    // Found by store.Object, so it is stored: its provenance says the ontology's or a user's.
    r.evidence.push_back(*internal::StoredStatement(store, at, *via, *next));
    at = *next;
  }
  r.evidence.clear();  // unmapped: no chain to a basic affordance (none, a cycle or too long)
  return r;
}

std::vector<Term> UnmappedAffordances(const TripleStore& store) {
  std::vector<Term> out;
  const auto predicate = store.Lookup(vocab::Node(vocab::kAffordanceP));
  if (!predicate) return out;
  std::set<TermId> values;
  store.Match(std::nullopt, *predicate, std::nullopt, [&](const EncodedTriple& t) {
    values.insert(t.o);
    return true;
  });
  for (TermId id : values) {
    const Term& value = store.term(id);
    if (!ResolveAffordance(store, value).mapped) out.push_back(value);
  }
  std::sort(out.begin(), out.end(), [](const Term& a, const Term& b) { return a.Key() < b.Key(); });
  return out;
}

}  // namespace cage::kg
