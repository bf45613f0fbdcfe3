#include "cage/kg/reasoning.h"

#include <set>

#include "cage/kg/vocabulary.h"
#include "stored_statement_internal.h"

namespace cage::kg {

std::optional<Statement> internal::StoredStatement(const TripleStore& store, const Term& s, const Term& p, const Term& o) {
  auto si = store.Lookup(s), pi = store.Lookup(p), oi = store.Lookup(o);
  if (!si || !pi || !oi) return std::nullopt;
  std::optional<Statement> out;
  store.Match(si, pi, oi, [&](const EncodedTriple& t) { out = store.Decode(t); return false; });
  return out;
}

namespace {

using internal::StoredStatement;

// Affordance and (own) material of a part, with the statements they come from.
PartFact DescribePart(const TripleStore& store, const Term& part) {
  PartFact fact;
  fact.part = part;
  const Term affordance_p = vocab::Node(vocab::kAffordanceP);
  const Term material_p = vocab::Node(vocab::kMaterialP);
  if (auto a = store.Object(part, affordance_p)) {
    fact.kind = *a;
    if (auto st = StoredStatement(store, part, affordance_p, *a)) fact.evidence.push_back(*st);
    // Through the ontology: a part kind arrives as what it affords, with the triples followed.
    AffordanceResolution resolved = ResolveAffordance(store, *a);
    fact.affordance = std::move(resolved.canonical);
    fact.affordance_mapped = resolved.mapped;
    for (Statement& st : resolved.evidence) fact.evidence.push_back(std::move(st));
  }
  if (auto m = store.Object(part, material_p)) {
    fact.material = *m;
    if (auto st = StoredStatement(store, part, material_p, *m)) fact.evidence.push_back(*st);
  }
  return fact;
}

}  // namespace

StatusOr<Term> ObjectClassOf(const TripleStore& store, const Term& object) {
  if (!store.Lookup(object)) return NotFoundError("unknown object " + object.ToCompact());
  auto cls = store.Object(object, vocab::Node(vocab::kInstanceOf));
  if (!cls) return NotFoundError("object " + object.ToCompact() + " has no cage:instanceOf");
  return *cls;
}

std::vector<Term> SuperClassesOf(const TripleStore& store, const Term& object_class) {
  std::vector<Term> out;
  std::set<std::string> seen{object_class.Key()};
  std::vector<Term> frontier{object_class};
  const Term sub = vocab::Node(vocab::kSubClassOf);
  while (!frontier.empty()) {  // breadth first: nearest superclasses first
    std::vector<Term> next;
    for (const Term& c : frontier)
      for (const Term& parent : store.Objects(c, sub))
        if (seen.insert(parent.Key()).second) {
          out.push_back(parent);
          next.push_back(parent);
        }
    frontier = std::move(next);
  }
  return out;
}

StatusOr<std::vector<PartFact>> ObjectParts(const TripleStore& store, const Term& object) {
  if (!store.Lookup(object)) return NotFoundError("unknown object " + object.ToCompact());
  const Term has_part = vocab::Node(vocab::kHasPart);
  const Term material_p = vocab::Node(vocab::kMaterialP);
  const std::optional<Term> object_material = store.Object(object, material_p);

  std::vector<PartFact> parts;
  for (const Term& part : store.Objects(object, has_part)) {
    PartFact fact = DescribePart(store, part);
    if (auto st = StoredStatement(store, object, has_part, part)) {
      fact.provenance = st->provenance;
      fact.evidence.insert(fact.evidence.begin(), *st);
    }
    parts.push_back(std::move(fact));
  }

  if (parts.empty()) {
    // Class defaults: the typical parts of the object's class or its nearest superclass.
    auto cls = store.Object(object, vocab::Node(vocab::kInstanceOf));
    if (cls) {
      std::vector<Term> classes{*cls};
      for (Term& c : SuperClassesOf(store, *cls)) classes.push_back(std::move(c));
      const Term typical = vocab::Node(vocab::kTypicalPart);
      for (const Term& c : classes) {
        for (const Term& part : store.Objects(c, typical)) {
          PartFact fact = DescribePart(store, part);
          fact.provenance = {Origin::kInferred, "rule:typicalPart(" + c.ToCompact() + ")"};
          if (auto st = StoredStatement(store, c, typical, part)) fact.evidence.insert(fact.evidence.begin(), *st);
          fact.evidence.insert(fact.evidence.begin(), Statement{object, has_part, part, fact.provenance});
          parts.push_back(std::move(fact));
        }
        if (!parts.empty()) break;
      }
    }
  }

  for (PartFact& fact : parts) {
    if (!fact.material && object_material) {
      fact.material = object_material;
      Provenance inherited{Origin::kInferred, "rule:objectMaterial"};
      fact.evidence.push_back(Statement{fact.part, material_p, *object_material, inherited});
    }
  }
  return parts;
}

StatusOr<std::optional<PartFact>> GraspPart(const TripleStore& store, const Term& grasp) {
  if (!store.Lookup(grasp)) return NotFoundError("unknown grasp " + grasp.ToCompact());
  const Term on_part = vocab::Node(vocab::kOnPart);
  auto part = store.Object(grasp, on_part);
  if (!part) return std::optional<PartFact>();
  PartFact fact = DescribePart(store, *part);
  if (auto st = StoredStatement(store, grasp, on_part, *part)) {
    fact.provenance = st->provenance;
    fact.evidence.insert(fact.evidence.begin(), *st);
  }
  if (!fact.material) {
    auto object = store.Object(grasp, vocab::Node(vocab::kGraspOf));
    if (object) {
      if (auto m = store.Object(*object, vocab::Node(vocab::kMaterialP))) {
        fact.material = *m;
        fact.evidence.push_back(Statement{*part, vocab::Node(vocab::kMaterialP), *m,
                                          {Origin::kInferred, "rule:objectMaterial"}});
      }
    }
  }
  return std::optional<PartFact>(std::move(fact));
}

}  // namespace cage::kg
