#include "cage/embeddings/features.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <unordered_map>

#include "cage/kg/affordances.h"
#include "cage/kg/grasp_semantics.h"
#include "cage/kg/reasoning.h"
#include "cage/kg/vocabulary.h"

namespace cage::embeddings {
namespace {

namespace vocab = kg::vocab;

// Collects de-duplicated statements. Dense-vector literals are keyed by subject and predicate
// only, so a 640-float vector is never compared or turned into a key string.
class FactPool {
 public:
  explicit FactPool(std::vector<kg::Statement>* facts) : facts_(facts) {}

  // A statement the pool cannot hold yet, appended without building its key (a later Add of
  // the same statement would not find it).
  uint32_t AddNew(kg::Statement st) {
    facts_->push_back(std::move(st));
    return static_cast<uint32_t>(facts_->size() - 1);
  }

  uint32_t Add(const kg::Statement& st) {
    const uint64_t h = Hash(st);
    auto [first, last] = index_.equal_range(h);
    for (auto it = first; it != last; ++it)
      if (Same(st, (*facts_)[it->second])) return it->second;
    const uint32_t id = static_cast<uint32_t>(facts_->size());
    facts_->push_back(st);
    index_.emplace(h, id);
    return id;
  }

 private:
  // The identity of a term as Term::Key() has it (kind and lexical form), without building it
  // for IRIs and strings, which is what a walk's statements are made of.
  static bool Textual(const kg::Term& t) { return t.kind() == kg::TermKind::kIri || t.kind() == kg::TermKind::kString; }
  // `object`: the statement's object, where a float vector is keyed as "vec" (any vector).
  static uint64_t HashTerm(const kg::Term& t, bool object = false) {
    const uint64_t kind = static_cast<uint64_t>(t.kind()) * 0x9e3779b97f4a7c15ull;
    if (object && t.kind() == kg::TermKind::kFloatVector) return kind;
    if (Textual(t)) return kind ^ std::hash<std::string_view>{}(t.text());
    return kind ^ std::hash<std::string>{}(t.Key());
  }
  static bool SameTerm(const kg::Term& a, const kg::Term& b, bool object = false) {
    if (a.kind() != b.kind()) return false;
    if (object && a.kind() == kg::TermKind::kFloatVector) return true;
    return Textual(a) ? a.text() == b.text() : a.Key() == b.Key();
  }
  static uint64_t Hash(const kg::Statement& st) {
    uint64_t h = HashTerm(st.subject);
    h = ((h ^ (h >> 29)) * 0xbf58476d1ce4e5b9ull) ^ HashTerm(st.predicate);
    h = ((h ^ (h >> 29)) * 0xbf58476d1ce4e5b9ull) ^ HashTerm(st.object, true);
    return h;
  }
  static bool Same(const kg::Statement& a, const kg::Statement& b) {
    return SameTerm(a.subject, b.subject) && SameTerm(a.predicate, b.predicate) && SameTerm(a.object, b.object, true);
  }

  std::vector<kg::Statement>* facts_;
  std::unordered_multimap<uint64_t, uint32_t> index_;
};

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

// A request's vocabulary value as a local name ("pour" for "cage:pour"), owned.
std::string Local(std::string_view term) { return std::string(vocab::LocalName(term)); }

std::string LocalOf(const kg::Term& t) { return std::string(vocab::LocalName(t.text())); }

// vocab::Node(local) for a local name in static storage (a vocabulary constant, a
// kg::LocalName value), made once per thread: the derived grasp-site facts of a request's
// inline grasps name the same few nodes for every grasp, and building their IRIs was a seventh
// of a 50-grasp rank.
const kg::Term& StaticNode(std::string_view local) {
  thread_local std::unordered_map<const char*, kg::Term> nodes;
  auto it = nodes.find(local.data());
  if (it == nodes.end()) it = nodes.emplace(local.data(), vocab::Node(local)).first;
  return it->second;
}

// A float vector literal (s, p, vec) or nullopt; the statement is added to `facts`.
std::optional<std::vector<float>> VectorOf(const kg::TripleStore& store, const kg::Term& s,
                                           std::string_view predicate, FactPool& pool,
                                           std::vector<uint32_t>* facts) {
  auto st = FirstStatement(store, s, vocab::Node(predicate));
  if (!st || st->object.kind() != kg::TermKind::kFloatVector) return std::nullopt;
  facts->push_back(pool.Add(*st));
  return st->object.vector();
}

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

void ReadGraspSemantics(const kg::TripleStore& store, const kg::Term& grasp, FactPool& pool, GraspFeatures* gf,
                        std::vector<uint32_t>* facts) {
  gf->approach = FactValue(store, grasp, vocab::kApproachP, pool, facts);
  gf->region = FactValue(store, grasp, vocab::kHeightRegionP, pool, facts);
  gf->protrusion = FactValue(store, grasp, vocab::kProtrusionP, pool, facts);
  gf->along = FactValue(store, grasp, vocab::kAlongAxisP, pool, facts);
  if (auto v = VectorOf(store, grasp, vocab::kSiteGeometryP, pool, facts)) gf->site = std::move(*v);
}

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

struct ObjectEntry {
  int index = -1;
  std::vector<uint32_t> facts;
};
struct GraspEntry {
  int index = -1;
  int grasp_index = -1;
  std::vector<uint32_t> facts;
};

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
  if (keep > 0 && dense->size() > keep) dense->resize(keep);
}

StatusOr<GraspEntry> WalkGrasp(const kg::TripleStore& store, const kg::Term& grasp,
                               const FeatureOptions& options, FactPool& pool, ExampleSet& set) {
  GraspEntry entry;
  GraspFeatures gf;
  gf.grasp = grasp.ToCompact();
  if (auto idx = store.Object(grasp, vocab::Node(vocab::kGraspIndex)))
    if (idx->kind() == kg::TermKind::kInteger) entry.grasp_index = static_cast<int>(idx->integer());
  auto part = kg::GraspPart(store, grasp);
  if (!part.ok()) return part.status();
  if (part->has_value()) {
    const kg::PartFact& fact = **part;
    gf.part = fact.part.ToCompact();
    gf.affordance = LocalOf(fact.affordance);
    gf.kind = LocalOf(fact.kind);
    if (fact.material) gf.material = LocalOf(*fact.material);
    for (const kg::Statement& st : fact.evidence) entry.facts.push_back(pool.Add(st));
  }
  if (options.grasp_descriptor) {
    if (auto v = VectorOf(store, grasp, vocab::kDescriptor, pool, &entry.facts)) gf.dense = std::move(*v);
    TruncateGraspDescriptor(options, &gf.dense);
  }
  if (options.grasp_semantics) ReadGraspSemantics(store, grasp, pool, &gf, &entry.facts);
  entry.index = static_cast<int>(set.grasps.size());
  set.grasps.push_back(std::move(gf));
  return entry;
}

}  // namespace

StatusOr<ExampleSet> ExtractExamples(const kg::TripleStore& store, const FeatureOptions& options) {
  ExampleSet set;
  set.options = options;
  FactPool pool(&set.facts);
  const auto label_p = store.Lookup(vocab::Node(vocab::kLabelValue));
  if (!label_p) return set;

  // Every label node with its value, in node order (deterministic).
  std::vector<std::pair<kg::Term, int>> labels;
  Status bad;
  store.Match(std::nullopt, *label_p, std::nullopt, [&](const kg::EncodedTriple& t) {
    const kg::Term& value = store.term(t.o);
    if (value.kind() != kg::TermKind::kInteger || value.integer() < -1 || value.integer() > 1) {
      bad = InvalidArgumentError("label " + store.term(t.s).ToCompact() + ": value " + value.ToCompact() +
                                 " is not -1, 0 or 1");
      return false;
    }
    labels.emplace_back(store.term(t.s), static_cast<int>(value.integer()));
    return true;
  });
  CAGE_RETURN_IF_ERROR(bad);

  struct ContextEntry {
    std::string task, state;
    kg::Term object;
    ObjectEntry object_entry;
    std::vector<uint32_t> facts;
  };
  std::map<std::string, ContextEntry> contexts;  // by IRI
  std::map<std::string, ObjectEntry> objects;
  std::map<std::string, GraspEntry> grasps;
  struct Pending {
    std::string context;
    std::string grasp;
    int label;
  };
  std::vector<Pending> pending;

  const kg::Term context_p = vocab::Node(vocab::kContextP), grasp_p = vocab::Node(vocab::kGraspP);
  for (const auto& [label_node, value] : labels) {
    auto ctx = store.Object(label_node, context_p);
    auto grasp = store.Object(label_node, grasp_p);
    if (!ctx || !grasp)
      return InvalidArgumentError("label " + label_node.ToCompact() + " lacks cage:context or cage:grasp");
    auto cit = contexts.find(ctx->text());
    if (cit == contexts.end()) {
      ContextEntry ce;
      auto task = FirstStatement(store, *ctx, vocab::Node(vocab::kTaskP));
      auto object = FirstStatement(store, *ctx, vocab::Node(vocab::kObjectP));
      if (!task || !object)
        return InvalidArgumentError("context " + ctx->ToCompact() + " lacks cage:task or cage:object");
      ce.task = LocalOf(task->object);
      ce.object = object->object;
      ce.facts.push_back(pool.Add(*task));
      if (auto state = FirstStatement(store, *ctx, vocab::Node(vocab::kStateP))) {
        ce.state = LocalOf(state->object);
        ce.facts.push_back(pool.Add(*state));
      }
      ce.facts.push_back(pool.Add(*object));
      auto oit = objects.find(ce.object.text());
      if (oit == objects.end()) {
        CAGE_ASSIGN_OR_RETURN(ObjectEntry oe, WalkObject(store, ce.object, options, pool, set));
        oit = objects.emplace(ce.object.text(), std::move(oe)).first;
      }
      ce.object_entry = oit->second;
      cit = contexts.emplace(ctx->text(), std::move(ce)).first;
    }
    if (!grasps.count(grasp->text())) {
      CAGE_ASSIGN_OR_RETURN(GraspEntry ge, WalkGrasp(store, *grasp, options, pool, set));
      grasps.emplace(grasp->text(), std::move(ge));
    }
    pending.push_back({ctx->text(), grasp->text(), value});
  }

  // Sort: context IRI, then grasp index (if any), then grasp IRI; one example per pair.
  std::sort(pending.begin(), pending.end(), [&](const Pending& a, const Pending& b) {
    if (a.context != b.context) return a.context < b.context;
    const int ia = grasps.at(a.grasp).grasp_index, ib = grasps.at(b.grasp).grasp_index;
    if (ia != ib) return ia < ib;
    return a.grasp < b.grasp;
  });
  pending.erase(std::unique(pending.begin(), pending.end(),
                            [](const Pending& a, const Pending& b) {
                              return a.context == b.context && a.grasp == b.grasp;
                            }),
                pending.end());

  for (const Pending& p : pending) {
    const ContextEntry& ce = contexts.at(p.context);
    const GraspEntry& ge = grasps.at(p.grasp);
    Example e;
    e.context = kg::Term::Iri(p.context).ToCompact();
    e.label = p.label;
    e.task = ce.task;
    e.state = ce.state;
    e.object = ce.object_entry.index;
    e.grasp = ge.index;
    e.facts = ce.facts;
    e.facts.insert(e.facts.end(), ce.object_entry.facts.begin(), ce.object_entry.facts.end());
    e.facts.insert(e.facts.end(), ge.facts.begin(), ge.facts.end());
    if (set.contexts.empty() || set.contexts.back().context != e.context) {
      ContextGroup g;
      g.context = e.context;
      g.task = e.task;
      g.state = e.state;
      g.object = e.object;
      set.contexts.push_back(std::move(g));
    }
    set.contexts.back().rows.push_back(set.examples.size());
    set.examples.push_back(std::move(e));
  }
  return set;
}

kg::Term ObjectNodeOf(std::string_view id) { return vocab::NodeFromText(id); }

StatusOr<std::vector<GraspCandidate>> StoredGraspCandidates(const kg::TripleStore& store, std::string_view object_id) {
  const kg::Term object = ObjectNodeOf(object_id);
  const auto object_term = store.Lookup(object);
  if (!object_term) return NotFoundError("object " + std::string(object_id) + " is not in the graph");
  const auto grasp_of = store.Lookup(vocab::Node(vocab::kGraspOf));
  struct Stored {
    int64_t index;
    kg::TermId node;
  };
  std::vector<Stored> nodes;
  if (grasp_of) {
    const auto index_p = store.Lookup(vocab::Node(vocab::kGraspIndex));
    store.Match(std::nullopt, *grasp_of, *object_term, [&](const kg::EncodedTriple& t) {
      int64_t index = std::numeric_limits<int64_t>::max();  // without an index: after the indexed ones
      if (index_p)
        store.Match(t.s, *index_p, std::nullopt, [&](const kg::EncodedTriple& i) {
          if (store.term(i.o).kind() == kg::TermKind::kInteger) index = store.term(i.o).integer();
          return false;
        });
      nodes.push_back({index, t.s});
      return true;
    });
  }
  if (nodes.empty()) {
    return NotFoundError("object " + std::string(object_id) +
                         " has no stored grasps (no ?g cage:graspOf it): give the grasp candidates in the request");
  }
  if (nodes.size() > RequestLimits::kMaxGrasps) {
    return OutOfRangeError("object " + std::string(object_id) + " has " + std::to_string(nodes.size()) +
                           " stored grasps, at most " + std::to_string(RequestLimits::kMaxGrasps) +
                           " can be ranked in one request: give the candidates in the request");
  }
  std::sort(nodes.begin(), nodes.end(), [&](const Stored& a, const Stored& b) {
    return a.index != b.index ? a.index < b.index : store.term(a.node).text() < store.term(b.node).text();
  });
  const auto pose_p = store.Lookup(vocab::Node(vocab::kPose)), frame_p = store.Lookup(vocab::Node(vocab::kPoseFrame));
  std::vector<GraspCandidate> out(nodes.size());
  for (size_t i = 0; i < nodes.size(); ++i) {
    GraspCandidate& c = out[i];
    c.id = store.term(nodes[i].node).ToCompact();
    c.has_pose = false;
    if (pose_p)
      store.Match(nodes[i].node, *pose_p, std::nullopt, [&](const kg::EncodedTriple& t) {
        const std::vector<float>& v = store.term(t.o).vector();
        if (v.size() != 7) return false;
        double norm = 0;
        for (int k = 0; k < 4; ++k) norm += double(v[3 + k]) * v[3 + k];
        norm = std::sqrt(norm);
        if (!(norm > 0.5) || !std::isfinite(norm)) return false;  // not a rotation: no pose to execute
        // Stored as floats: each read as the decimal it was written as (0.06, not 0.0599999987),
        // the rotation renormalised in double.
        auto decimal = [](float x) {
          char buf[32];
          const auto end = std::to_chars(buf, buf + sizeof buf, x).ptr;
          double d = x;
          std::from_chars(buf, end, d);
          return d;
        };
        for (int k = 0; k < 3; ++k) c.position[k] = decimal(v[k]);
        double q[4], qn = 0;
        for (int k = 0; k < 4; ++k) {
          q[k] = decimal(v[3 + k]);
          qn += q[k] * q[k];
        }
        for (int k = 0; k < 4; ++k) c.orientation[k] = q[k] / std::sqrt(qn);
        c.has_pose = true;
        return false;
      });
    if (c.has_pose) {
      c.frame = "object";
      if (frame_p)
        store.Match(nodes[i].node, *frame_p, std::nullopt, [&](const kg::EncodedTriple& t) {
          if (store.term(t.o).kind() == kg::TermKind::kString) c.frame = store.term(t.o).text();
          return false;
        });
    }
  }
  return out;
}

StatusOr<RankRequest> InlineRankRequest(const kg::TripleStore& store, std::string_view object_id, bool inline_object) {
  RankRequest r;
  CAGE_ASSIGN_OR_RETURN(r.grasps, StoredGraspCandidates(store, object_id));
  const kg::Term object = ObjectNodeOf(object_id);
  for (GraspCandidate& c : r.grasps) {
    const kg::Term node = ObjectNodeOf(c.id);
    if (auto part = store.Object(node, vocab::Node(vocab::kOnPart))) c.part_id = part->ToCompact();
    if (auto d = store.Object(node, vocab::Node(vocab::kDescriptor)); d && d->kind() == kg::TermKind::kFloatVector)
      c.descriptor = d->vector();
    c.has_pose = true;  // an inline candidate has the pose it gives (the identity when none is stored)
  }
  if (!inline_object) {
    r.object.id = object.ToCompact();
    return r;
  }
  if (auto cls = store.Object(object, vocab::Node(vocab::kInstanceOf))) r.object.object_class = cls->ToCompact();
  if (r.object.object_class.empty()) return NotFoundError("object " + std::string(object_id) + " has no class (cage:instanceOf)");
  if (auto m = store.Object(object, vocab::Node(vocab::kMaterialP))) r.object.material = m->ToCompact();
  CAGE_ASSIGN_OR_RETURN(const std::vector<kg::PartFact> parts, kg::ObjectParts(store, object));
  for (const kg::PartFact& p : parts) {
    PartSpec spec{p.part.ToCompact(), p.affordance.ToCompact(), ""};
    // The part's own material only: an inherited one is the object's, which the request names.
    if (auto own = store.Object(p.part, vocab::Node(vocab::kMaterialP))) spec.material = own->ToCompact();
    r.object.parts.push_back(std::move(spec));
  }
  if (auto d = store.Object(object, vocab::Node(vocab::kDescriptor)); d && d->kind() == kg::TermKind::kFloatVector)
    r.object.descriptor = d->vector();
  return r;
}

namespace {

// Element `i` (at most v.size()) of a reused array, reset to a new one but for its buffers (a
// grasp's descriptors, an example's facts), which are kept for the values written next.
GraspFeatures& Recycled(std::vector<GraspFeatures>& v, size_t i) {
  if (i == v.size()) return v.emplace_back();
  GraspFeatures& g = v[i];
  std::vector<float> dense = std::move(g.dense), site = std::move(g.site);
  g = GraspFeatures();
  dense.clear();
  site.clear();
  g.dense = std::move(dense);
  g.site = std::move(site);
  return g;
}
Example& Recycled(std::vector<Example>& v, size_t i) {
  if (i == v.size()) return v.emplace_back();
  Example& e = v[i];
  std::vector<uint32_t> facts = std::move(e.facts);
  e = Example();
  facts.clear();
  e.facts = std::move(facts);
  return e;
}

}  // namespace

StatusOr<ExampleSet> ExamplesFromRequest(const kg::TripleStore& store, const RankRequest& request,
                                         const FeatureOptions& options, const ModelVocabulary& model_vocabulary) {
  ExampleSet set;
  CAGE_RETURN_IF_ERROR(ExamplesFromRequest(store, request, options, model_vocabulary, &set));
  return set;
}

Status ExamplesFromRequest(const kg::TripleStore& store, const RankRequest& request, const FeatureOptions& options,
                           const ModelVocabulary& model_vocabulary, ExampleSet* out) {
  ExampleSet& set = *out;
  // Everything but the rows' arrays starts again; their elements are rewritten one by one below
  // (Recycled) and the ones left over dropped at the end.
  set.options = options;
  set.objects.clear();
  set.contexts.clear();
  set.facts.clear();
  set.context_facts = 0;
  // Room for the context's facts and about one per grasp, so the pool's statements are not
  // moved as it grows (the reserve below grows it once more for grasps with many).
  set.facts.reserve(32 + request.grasps.size());
  FactPool pool(&set.facts);
  const kg::Provenance from_request{kg::Origin::kAsserted, "request"};
  const kg::Term request_node = kg::Term::Iri("request");
  // The request's own facts (task, state, object, inline class and parts) are new to the pool
  // and distinct from one another (ids are unique: ValidateRankRequest), so they skip its key.
  // They and the object's are every row's: set.facts[0, set.context_facts), not listed per row.
  // The node of a vocabulary value; kNotFound (with a model vocabulary to check against) when
  // neither the graph nor the model knows it.
  auto term = [&](std::string_view path, const char* field, const std::string& value) -> StatusOr<kg::Term> {
    kg::Term node = vocab::Node(value);
    if (model_vocabulary && !store.Lookup(node) && !model_vocabulary(field, value))
      return NotFoundError(std::string(path) + ": unknown " + field + " '" + value +
                           "' (neither in the graph nor in the model's vocabulary)");
    return node;
  };
  const std::string task = Local(request.task);
  const std::string state = Local(request.state);
  CAGE_ASSIGN_OR_RETURN(kg::Term task_node, term("task", "task", task));
  pool.AddNew({request_node, vocab::Node(vocab::kTaskP), std::move(task_node), from_request});
  if (!state.empty()) {
    CAGE_ASSIGN_OR_RETURN(kg::Term state_node, term("state", "state", state));
    pool.AddNew({request_node, vocab::Node(vocab::kStateP), std::move(state_node), from_request});
  }

  // The object: from the graph or inline.
  std::optional<kg::Term> object_node;
  if (!request.object.id.empty()) {
    const std::string id = request.object.id;
    kg::Term node = ObjectNodeOf(id);
    if (!store.Lookup(node)) return NotFoundError("object " + id + " is not in the graph");
    object_node = node;
    pool.AddNew({request_node, vocab::Node(vocab::kObjectP), node, from_request});
    CAGE_RETURN_IF_ERROR(WalkObject(store, node, options, pool, set).status());
  } else {
    ObjectFeatures of;
    of.object = "inline";
    of.object_class = Local(request.object.object_class);
    of.material = Local(request.object.material);
    const kg::Term inline_node = kg::Term::Iri("inline");
    if (!of.object_class.empty()) {
      CAGE_ASSIGN_OR_RETURN(kg::Term class_node, term("object.class", "class", of.object_class));
      pool.AddNew({inline_node, vocab::Node(vocab::kInstanceOf), std::move(class_node), from_request});
    }
    std::optional<kg::Term> object_material;
    if (!of.material.empty()) {
      CAGE_ASSIGN_OR_RETURN(object_material, term("object.material", "material", of.material));
    }
    for (size_t i = 0; i < request.object.parts.size(); ++i) {
      const PartSpec& ps = request.object.parts[i];
      PartFeature pf;
      pf.part = ps.id;
      pf.affordance = Local(ps.affordance);
      pf.kind = pf.affordance;
      pf.material = ps.material.empty() ? of.material : Local(ps.material);
      const std::string path = model_vocabulary ? "object.parts[" + std::to_string(i) + "]" : std::string();
      CAGE_ASSIGN_OR_RETURN(kg::Term affordance_node, term(path + ".affordance", "affordance", pf.affordance));
      std::optional<kg::Term> material_node = object_material;
      if (!ps.material.empty()) {
        CAGE_ASSIGN_OR_RETURN(material_node, term(path + ".material", "material", pf.material));
      }
      const kg::Term part_node = kg::Term::Iri(ps.id);
      pool.AddNew({inline_node, vocab::Node(vocab::kHasPart), part_node, from_request});
      // Through the graph's ontology, as a stored part's (kg::ObjectParts): "handle" -> grasp.
      kg::AffordanceResolution resolved = kg::ResolveAffordance(store, affordance_node);
      pool.AddNew({part_node, vocab::Node(vocab::kAffordanceP), std::move(affordance_node), from_request});
      for (const kg::Statement& st : resolved.evidence) pool.Add(st);
      pf.affordance = LocalOf(resolved.canonical);
      pf.affordance_mapped = resolved.mapped;
      if (material_node) {
        kg::Provenance prov = ps.material.empty() ? kg::Provenance{kg::Origin::kInferred, "rule:objectMaterial"} : from_request;
        pool.AddNew({part_node, vocab::Node(vocab::kMaterialP), std::move(*material_node), prov});
      }
      of.parts.push_back(std::move(pf));
    }
    of.dense = request.object.descriptor;
    set.objects.push_back(std::move(of));
  }
  ContextGroup group;
  group.task = task;
  group.state = state;
  group.object = 0;
  const size_t n = request.grasps.size();
  set.grasps.reserve(n);
  set.examples.reserve(n);
  group.rows.reserve(n);
  // About one fact per grasp, and six more per grasp whose grasp-site facts are derived.
  set.facts.reserve(set.facts.size() + n * (options.grasp_semantics ? 7 : 1));
  const kg::Term on_part = vocab::Node(vocab::kOnPart);
  // A candidate whose id names a grasp of the stored object inherits its part, descriptor and
  // grasp-site facts: the object's grasps, by vocab::LocalName (their local name in the cage:
  // namespace, else their full IRI).
  std::vector<std::pair<std::string_view, kg::TermId>> stored_grasps;  // sorted by name
  if (object_node) {
    const auto object_id = store.Lookup(*object_node), grasp_of = store.Lookup(vocab::Node(vocab::kGraspOf));
    if (object_id && grasp_of)
      store.Match(std::nullopt, *grasp_of, *object_id, [&](const kg::EncodedTriple& t) {
        stored_grasps.emplace_back(vocab::LocalName(store.term(t.s).text()), t.s);
        return true;
      });
    std::sort(stored_grasps.begin(), stored_grasps.end());
  }
  std::string expanded;  // a candidate id with another prefix, expanded
  std::vector<const kg::Term*> grasp_nodes(n, nullptr);
  if (!stored_grasps.empty())
    for (size_t i = 0; i < n; ++i) {
      // The node the id names (vocab::NodeFromText), by its local name; "x" and "cage:x" name
      // theirs without building the IRI.
      const std::string_view id = request.grasps[i].id;
      const std::string_view key = id.find_first_of(":<") == std::string_view::npos || id.substr(0, 5) == "cage:"
                                       ? vocab::LocalName(id)
                                       : vocab::LocalName(expanded = vocab::IriFromText(id));
      auto it = std::lower_bound(stored_grasps.begin(), stored_grasps.end(), key,
                                 [](const auto& g, std::string_view k) { return g.first < k; });
      if (it != stored_grasps.end() && it->first == key) grasp_nodes[i] = &store.term(it->second);
    }

  // Class-agnostic facts the graph does not hold: an inline object and the inline grasps get them
  // derived from their SG14000-layout descriptors, by the rule the importers use.
  std::vector<std::optional<kg::GraspSiteFacts>> derived(options.grasp_semantics ? n : 0);
  const kg::Provenance semantics_rule{kg::Origin::kInferred, "rule:" + std::string(kg::kGraspSemanticsRule)};
  if (options.grasp_semantics) {
    ObjectFeatures& of = set.objects.front();
    const bool object_known = !of.upright.empty() || !of.footprint.empty() || !of.containment.empty() || !of.size.empty();
    std::vector<kg::GraspGeometry> geometry;
    std::vector<size_t> which;
    for (size_t i = 0; i < n; ++i) {
      if (grasp_nodes[i] || request.grasps[i].descriptor.size() < 5) continue;
      auto g = kg::GraspGeometry::FromSg14000(request.grasps[i].descriptor);
      if (g.ok()) geometry.push_back(*g), which.push_back(i);
    }
    if (!object_known || !which.empty()) {
      const std::vector<float>* shape_values = &request.object.descriptor;
      std::optional<kg::Term> stored_descriptor;
      if (object_node) {
        stored_descriptor = store.Object(*object_node, vocab::Node(vocab::kDescriptor));
        if (stored_descriptor && stored_descriptor->kind() == kg::TermKind::kFloatVector)
          shape_values = &stored_descriptor->vector();
      }
      auto shape = kg::ShapeDescriptor::FromSg14000(*shape_values);
      auto semantics = shape.ok() ? kg::DeriveGraspSemantics(*shape, geometry) : StatusOr<kg::GraspSemantics>(shape.status());
      if (semantics.ok()) {
        if (!object_known) {
          const kg::ObjectShapeFacts& o = semantics->object;
          const kg::Term subject = object_node ? *object_node : kg::Term::Iri("inline");
          auto fact = [&](std::string* field, std::string_view predicate, std::string_view value) {
            *field = std::string(value);
            pool.Add({subject, vocab::Node(predicate), vocab::Node(value), semantics_rule});
          };
          fact(&of.upright, vocab::kUprightShapeP, kg::LocalName(o.upright));
          fact(&of.footprint, vocab::kFootprintP, kg::LocalName(o.footprint));
          fact(&of.containment, vocab::kContainmentP, kg::ContainmentName(o.container));
          fact(&of.size, vocab::kSizeClassP, kg::LocalName(o.size));
        }
        for (size_t k = 0; k < which.size(); ++k) derived[which[k]] = semantics->grasps[k];
      }
    }
  }
  const ObjectFeatures& object = set.objects.front();
  set.context_facts = set.facts.size();  // every context fact is pooled before any grasp's

  const size_t keep = static_cast<size_t>(std::max(0, options.grasp_descriptor_dims));  // 0 = all
  for (size_t index = 0; index < n; ++index) {
    const GraspCandidate& gc = request.grasps[index];
    // Built in place (an error returns no set, so a half-built row is never seen).
    GraspFeatures& gf = Recycled(set.grasps, index);
    gf.grasp = gc.id;
    Example& e = Recycled(set.examples, index);
    const kg::Term* grasp_node = grasp_nodes[index];
    const bool stored_grasp = grasp_node != nullptr;
    if (!gc.part_id.empty()) {
      const std::string_view wanted = vocab::LocalName(gc.part_id);
      const PartFeature* found = nullptr;
      for (const PartFeature& pf : object.parts) {
        if (pf.part == gc.part_id || vocab::LocalName(pf.part) == wanted) {
          found = &pf;
          break;
        }
      }
      if (!found) return NotFoundError("grasps[" + gc.id + "].part: object has no part " + gc.part_id);
      gf.part = found->part;
      gf.affordance = found->affordance;
      gf.kind = found->kind;
      gf.material = found->material;
      // New to the pool: its subject is this candidate's id, unique in the request.
      e.facts.push_back(pool.AddNew({kg::Term::Iri(gc.id), on_part, kg::Term::Iri(found->part), from_request}));
    } else if (stored_grasp) {
      auto part = kg::GraspPart(store, *grasp_node);
      if (part.ok() && part->has_value()) {
        const kg::PartFact& fact = **part;
        gf.part = fact.part.ToCompact();
        gf.affordance = LocalOf(fact.affordance);
        gf.kind = LocalOf(fact.kind);
        if (fact.material) gf.material = LocalOf(*fact.material);
        for (const kg::Statement& st : fact.evidence) e.facts.push_back(pool.Add(st));
      }
    }
    if (!gc.descriptor.empty()) {
      // Only the entries the model reads (FeatureOptions::grasp_descriptor_dims).
      const size_t used = keep > 0 ? std::min(keep, gc.descriptor.size()) : gc.descriptor.size();
      gf.dense.assign(gc.descriptor.begin(), gc.descriptor.begin() + static_cast<std::ptrdiff_t>(used));
    } else if (stored_grasp && options.grasp_descriptor) {
      if (auto v = VectorOf(store, *grasp_node, vocab::kDescriptor, pool, &e.facts)) gf.dense = std::move(*v);
      TruncateGraspDescriptor(options, &gf.dense);
    }
    if (options.grasp_semantics) {
      if (stored_grasp) {
        ReadGraspSemantics(store, *grasp_node, pool, &gf, &e.facts);
      } else if (derived[index]) {
        // The derived facts feed traces only: an untraced request skips their statements (five a
        // grasp, each with IRIs and a provenance to copy — more than half of an untraced
        // 50-grasp rank).
        const kg::GraspSiteFacts& f = *derived[index];
        const bool record = request.explain;
        const kg::Term subject = record ? kg::Term::Iri(gc.id) : kg::Term();
        auto fact = [&](std::string* field, std::string_view predicate, std::string_view value) {
          if (value.empty()) return;
          *field = std::string(value);
          if (record) e.facts.push_back(pool.AddNew({subject, StaticNode(predicate), StaticNode(value), semantics_rule}));
        };
        fact(&gf.approach, vocab::kApproachP, kg::LocalName(f.approach));
        fact(&gf.region, vocab::kHeightRegionP, kg::LocalName(f.region));
        fact(&gf.protrusion, vocab::kProtrusionP, kg::LocalName(f.protrusion));
        fact(&gf.along, vocab::kAlongAxisP, kg::LocalName(f.along));
        const auto site = f.SiteGeometry();
        gf.site.assign(site.begin(), site.end());
        if (record)
          e.facts.push_back(
              pool.AddNew({subject, StaticNode(vocab::kSiteGeometryP), kg::Term::FloatVector(gf.site), semantics_rule}));
      }
    }
    e.task = task;
    e.state = state;
    e.object = 0;
    e.grasp = static_cast<int>(index);
    group.rows.push_back(index);
  }
  set.grasps.resize(n);  // rows of an earlier, larger request
  set.examples.resize(n);
  set.contexts.push_back(std::move(group));
  return Status::Ok();
}

}  // namespace cage::embeddings
