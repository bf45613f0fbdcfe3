// The affordance ontology: one vocabulary of what parts afford, in the graph.
//
// Parts are written by different sources in different words: SG14000-R labels a bottle's body
// cage:grasp (an affordance), `cage perceive` labels a mug's handle cage:handle (a part kind),
// a request may say "rim". The ontology (kg/vocab/affordances.ttl, embedded) says what each
// part kind affords in the basic vocabulary the model learns about (cage:BasicAffordance:
// contain, grasp, w_grasp, support, display, pound, cutting, scooping, piercing, cover):
//
//   cage:handle cage:affords  cage:grasp .
//   cage:rim    cage:subKindOf cage:opening .     cage:opening cage:affords cage:contain .
//
// Importers and perception write the ontology into the store (AddAffordanceOntology), so the
// mapping a model was trained with lives beside the data and `cage graph show cage:handle`
// shows it. The graph walk (reasoning.h: ObjectParts, GraspPart; the rank request's inline
// parts) reads every part's affordance through ResolveAffordance, FROM THE STORE: a perceived
// mug's handle arrives as something that affords grasping, with the ontology triples it
// followed as evidence. A name the store's ontology does not map is kept as it is and reported
// as unmapped (UnmappedAffordances; `cage graph stats`, the import summaries, the rank reply's
// notes) — never silently out of vocabulary.
//
// Deterministic (at most one cage:affords / cage:subKindOf per kind: the schema's
// maxCardinality); cycles and chains longer than kMaxAffordanceChain are unmapped. Thread-safe
// (reads only).
#pragma once

#include <string_view>
#include <vector>

#include "cage/kg/term.h"
#include "cage/kg/triple_store.h"

namespace cage::kg {

// The provenance source of the ontology's triples in a store.
inline constexpr std::string_view kAffordanceOntologySource = "ontology:cage-affordances-v1";
// Longest sub-kind / affords chain followed.
inline constexpr int kMaxAffordanceChain = 8;

// The ontology's triples, parsed once from the embedded kg/vocab/affordances.ttl (asserted,
// source kAffordanceOntologySource).
const std::vector<Statement>& AffordanceOntology();

// Adds the ontology to `batch` (applying it twice adds nothing the second time).
void AddAffordanceOntology(Batch* batch);

// Whether the store holds the ontology (its basic affordances are typed in it).
bool HasAffordanceOntology(const TripleStore& store);

struct AffordanceResolution {
  Term canonical;  // what the model reads: a basic affordance (cage:grasp), or the input if unmapped
  bool mapped = false;  // canonical is a cage:BasicAffordance of the store
  // The ontology triples followed, in order (empty for a basic affordance itself).
  std::vector<Statement> evidence;
};

// `affordance` read through the store's ontology.
AffordanceResolution ResolveAffordance(const TripleStore& store, const Term& affordance);

// Every value of cage:affordance in the store that its ontology does not map, in term order.
std::vector<Term> UnmappedAffordances(const TripleStore& store);

}  // namespace cage::kg
