// Reasoning helpers over the graph used by the scorer and the explanations.
//
// They never modify the store: inferred facts are returned with Origin::kInferred and the rule
// that produced them, so an explanation can say where each fact came from.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "cage/kg/affordances.h"
#include "cage/kg/status.h"
#include "cage/kg/term.h"
#include "cage/kg/triple_store.h"

namespace cage::kg {

// One part of an object with its affordance and material.
struct PartFact {
  Term part;
  // What the part affords in the basic vocabulary: its cage:affordance read through the
  // store's affordance ontology (affordances.h; cage:handle -> cage:grasp), or the stored
  // value as it is when the ontology does not map it (`affordance_mapped` false).
  Term affordance;
  Term kind;  // the part's cage:affordance as stored (cage:handle); == affordance when basic
  bool affordance_mapped = false;
  std::optional<Term> material;  // the part's own, else the object's (inferred), else none
  // kAsserted when the object lists the part (hasPart); kInferred ("rule:typicalPart") when it
  // comes from the class defaults because the object lists no parts.
  Provenance provenance;
  // The triples this fact rests on (hasPart / typicalPart, affordance, material ...), with
  // their own provenance; inferred links are included as inferred statements.
  std::vector<Statement> evidence;
};

// The class of an object (cage:instanceOf), NotFound if the object is unknown or has none.
StatusOr<Term> ObjectClassOf(const TripleStore& store, const Term& object);

// Superclasses of `object_class` via cage:subClassOf, nearest first (not including itself).
std::vector<Term> SuperClassesOf(const TripleStore& store, const Term& object_class);

// The parts of `object`: its asserted cage:hasPart parts; if it lists none, the cage:typicalPart
// parts of its class (or the nearest superclass that has some), marked inferred.
// NotFound if the object is not in the graph.
StatusOr<std::vector<PartFact>> ObjectParts(const TripleStore& store, const Term& object);

// The part a grasp lies on (cage:onPart), if known, with its affordance/material.
StatusOr<std::optional<PartFact>> GraspPart(const TripleStore& store, const Term& grasp);

}  // namespace cage::kg
