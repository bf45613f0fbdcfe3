// The fact pool and the graph reads that fill it: an object's class, parts, descriptors and
// shape facts (WalkObject), a grasp's part, descriptor and site facts (WalkGrasp).
#include "cage/embeddings/features.h"

#include <algorithm>

#include "cage/kg/affordances.h"
#include "cage/kg/reasoning.h"

#include "features_internal.h"

namespace cage::embeddings::feature_walk {

// The first stored statement (s, p, ?) with its provenance.
std::optional<kg::Statement> FirstStatement(const kg::TripleStore& store, const kg::Term& s,
                                            const kg::Term& p) {
  auto si = store.Lookup(s), pi = store.Lookup(p);
  if (!si || !pi) return std::nullopt;
  std::optional<kg::Statement> out;
  store.Match(si, pi, std::nullopt, [&](const kg::EncodedTriple& t) {
    out = store.Decode(t);
    return false;
  });
  return out;
}

std::string LocalOf(const kg::Term& t) { return std::string(vocab::LocalName(t.text())); }

// A float vector literal (s, p, vec) or nullopt; the statement is added to `facts`.
std::optional<std::vector<float>> VectorOf(const kg::TripleStore& store, const kg::Term& s,
                                           std::string_view predicate, FactPool& pool,
                                           std::vector<uint32_t>* facts) {
  auto st = FirstStatement(store, s, vocab::Node(predicate));
  if (!st || st->object.kind() != kg::TermKind::kFloatVector) return std::nullopt;
  facts->push_back(pool.Add(*st));
  return st->object.vector();
}

namespace {

// The local name of the IRI object of the first (s, predicate, ?) statement, recorded in `facts`;
// "" when there is none.
std::string FactValue(const kg::TripleStore& store, const kg::Term& s, std::string_view predicate, FactPool& pool,
                      std::vector<uint32_t>* facts) {
  auto st = FirstStatement(store, s, vocab::Node(predicate));
  if (!st || !st->object.is_iri()) return "";
  facts->push_back(pool.Add(*st));
  return LocalOf(st->object);
}

void ReadObjectSemantics(const kg::TripleStore& store, const kg::Term& object, FactPool& pool, ObjectFeatures* of,
                         std::vector<uint32_t>* facts) {
  of->upright = FactValue(store, object, vocab::kUprightShapeP, pool, facts);
  of->footprint = FactValue(store, object, vocab::kFootprintP, pool, facts);
  of->containment = FactValue(store, object, vocab::kContainmentP, pool, facts);
  of->size = FactValue(store, object, vocab::kSizeClassP, pool, facts);
}

}  // namespace

Status ReadGraspPart(const kg::TripleStore& store, const kg::Term& grasp, FactPool& pool, GraspFeatures* gf,
                     std::vector<uint32_t>* facts) {
  CAGE_ASSIGN_OR_RETURN(const std::optional<kg::PartFact> part, kg::GraspPart(store, grasp));
  if (!part) return Status::Ok();
  gf->part = part->part.ToCompact();
  gf->affordance = LocalOf(part->affordance);
  gf->kind = LocalOf(part->kind);
  if (part->material) gf->material = LocalOf(*part->material);
  for (const kg::Statement& st : part->evidence) facts->push_back(pool.Add(st));
  return Status::Ok();
}

void ReadGraspSemantics(const kg::TripleStore& store, const kg::Term& grasp, FactPool& pool, GraspFeatures* gf,
                        std::vector<uint32_t>* facts) {
  gf->approach = FactValue(store, grasp, vocab::kApproachP, pool, facts);
  gf->region = FactValue(store, grasp, vocab::kHeightRegionP, pool, facts);
  gf->protrusion = FactValue(store, grasp, vocab::kProtrusionP, pool, facts);
  gf->along = FactValue(store, grasp, vocab::kAlongAxisP, pool, facts);
  if (auto v = VectorOf(store, grasp, vocab::kSiteGeometryP, pool, facts)) gf->site = std::move(*v);
}

namespace {

PartFeature ToPartFeature(const kg::PartFact& fact) {
  PartFeature p;
  p.part = fact.part.ToCompact();
  p.affordance = LocalOf(fact.affordance);
  p.kind = LocalOf(fact.kind);
  p.affordance_mapped = fact.affordance_mapped;
  if (fact.material) p.material = LocalOf(*fact.material);
  p.inferred = fact.provenance.origin == kg::Origin::kInferred;
  return p;
}

}  // namespace

// Walks one object (class, parts, dense descriptors) into `set`.
StatusOr<ObjectEntry> WalkObject(const kg::TripleStore& store, const kg::Term& object,
                                 const FeatureOptions& options, FactPool& pool, ExampleSet& set) {
  ObjectEntry entry;
  ObjectFeatures of;
  of.object = object.ToCompact();
  if (auto st = FirstStatement(store, object, vocab::Node(vocab::kInstanceOf))) {
    of.object_class = LocalOf(st->object);
    entry.facts.push_back(pool.Add(*st));
  }
  if (auto st = FirstStatement(store, object, vocab::Node(vocab::kMaterialP))) {
    of.material = LocalOf(st->object);
    entry.facts.push_back(pool.Add(*st));
  }
  auto parts = kg::ObjectParts(store, object);
  if (!parts.ok()) return parts.status();
  for (const kg::PartFact& fact : *parts) {
    of.parts.push_back(ToPartFeature(fact));
    for (const kg::Statement& st : fact.evidence) entry.facts.push_back(pool.Add(st));
  }
  if (options.grasp_semantics) ReadObjectSemantics(store, object, pool, &of, &entry.facts);
  std::vector<float> dense;
  bool complete = true;
  if (options.object_descriptor) {
    auto v = VectorOf(store, object, vocab::kDescriptor, pool, &entry.facts);
    if (v) dense.insert(dense.end(), v->begin(), v->end());
    else complete = false;
  }
  if (options.object_esf) {
    auto v = VectorOf(store, object, vocab::kEsf, pool, &entry.facts);
    if (v) dense.insert(dense.end(), v->begin(), v->end());
    else complete = false;
  }
  if (complete) of.dense = std::move(dense);
  entry.index = static_cast<int>(set.objects.size());
  set.objects.push_back(std::move(of));
  return entry;
}

// FeatureOptions::grasp_descriptor_dims: keep the first N entries (a shorter vector is left
// as it is, for the model's size check to report).
void TruncateGraspDescriptor(const FeatureOptions& options, std::vector<float>* dense) {
  const size_t keep = static_cast<size_t>(std::max(0, options.grasp_descriptor_dims));
  if (keep > 0 && dense->size() > keep) {
    dense->resize(keep);
    dense->shrink_to_fit();  // a kept set holds one per grasp: 98 floats' room for 5 was 24 MB at SG14000-R x100
  }
}

StatusOr<GraspEntry> WalkGrasp(const kg::TripleStore& store, const kg::Term& grasp,
                               const FeatureOptions& options, FactPool& pool, ExampleSet& set) {
  GraspEntry entry;
  GraspFeatures gf;
  gf.grasp = grasp.ToCompact();
  if (auto idx = store.Object(grasp, vocab::Node(vocab::kGraspIndex)))
    if (idx->kind() == kg::TermKind::kInteger) entry.grasp_index = static_cast<int>(idx->integer());
  CAGE_RETURN_IF_ERROR(ReadGraspPart(store, grasp, pool, &gf, &entry.facts));
  if (options.grasp_descriptor) {
    if (auto v = VectorOf(store, grasp, vocab::kDescriptor, pool, &entry.facts)) gf.dense = std::move(*v);
    TruncateGraspDescriptor(options, &gf.dense);
  }
  if (options.grasp_semantics) ReadGraspSemantics(store, grasp, pool, &gf, &entry.facts);
  entry.index = static_cast<int>(set.grasps.size());
  set.grasps.push_back(std::move(gf));
  return entry;
}

}  // namespace cage::embeddings::feature_walk
