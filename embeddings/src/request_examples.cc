// A rank request's walk (ExamplesFromRequest): its context, object and grasps read into
// example rows, the graph's facts about them joined in, and the grasp-site semantics derived
// for inline grasps.
#include "cage/embeddings/features.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <map>
#include <optional>
#include <span>

#include "cage/kg/affordances.h"
#include "cage/kg/reasoning.h"

#include "features_internal.h"

namespace cage::embeddings {

namespace {

// A request's vocabulary value as a local name ("pour" for "cage:pour"), owned.
std::string Local(std::string_view term) { return std::string(vocab::LocalName(term)); }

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

}  // namespace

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
  return feature_walk::ExamplesFromRequest(store, request, options, model_vocabulary, {}, out);
}

namespace feature_walk {

Status ExamplesFromRequest(const kg::TripleStore& store, const RankRequest& request, const FeatureOptions& options,
                           const ModelVocabulary& model_vocabulary, std::span<const kg::TermId> stored_nodes,
                           ExampleSet* out) {
  if (!stored_nodes.empty() && (stored_nodes.size() != request.grasps.size() || request.object.id.empty()))
    return InternalError("ExamplesFromRequest: stored grasp nodes given for a request that is not their object's");
  ExampleSet& set = *out;
  // Everything but the rows' arrays starts again; their elements are rewritten one by one below
  // (Recycled) and the ones left over dropped at the end.
  set.options = options;
  set.objects.clear();
  set.contexts.clear();
  set.context_facts = 0;
  // Room for the context's facts and about one per grasp, so the pool's statements are not
  // moved as it grows (the reserve below grows it once more for grasps with many).
  set.facts.reserve(32 + request.grasps.size());
  FactPool pool(&set.facts, /*recycle=*/true);  // set.facts: the earlier walk's, overwritten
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
  set.facts.reserve(pool.size() + n * (options.grasp_semantics ? 7 : 1));
  const kg::Term on_part = vocab::Node(vocab::kOnPart);
  // A candidate whose id names a grasp of the stored object inherits its part, descriptor and
  // grasp-site facts: the object's grasps, by vocab::LocalName (their local name in the cage:
  // namespace, else their full IRI).
  std::vector<std::pair<std::string_view, kg::TermId>> stored_grasps;  // sorted by name
  std::vector<const kg::Term*> grasp_nodes(n, nullptr);
  for (size_t i = 0; i < stored_nodes.size(); ++i) grasp_nodes[i] = &store.term(stored_nodes[i]);
  if (object_node && stored_nodes.empty()) {
    const auto object_id = store.Lookup(*object_node), grasp_of = store.Lookup(vocab::Node(vocab::kGraspOf));
    if (object_id && grasp_of)
      store.Match(std::nullopt, *grasp_of, *object_id, [&](const kg::EncodedTriple& t) {
        stored_grasps.emplace_back(vocab::LocalName(store.term(t.s).text()), t.s);
        return true;
      });
    std::sort(stored_grasps.begin(), stored_grasps.end());
  }
  std::string expanded;  // a candidate id with another prefix, expanded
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
  set.context_facts = pool.size();  // every context fact is pooled before any grasp's

  const size_t keep = static_cast<size_t>(std::max(0, options.grasp_descriptor_dims));  // 0 = all
  // The object's parts as nodes, made once (every candidate's cage:onPart names one).
  std::vector<kg::Term> part_terms;
  part_terms.reserve(object.parts.size());
  for (const PartFeature& pf : object.parts) part_terms.push_back(kg::Term::Iri(pf.part));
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
      e.facts.push_back(pool.AddNew(kg::Term::Iri(gc.id), on_part, part_terms[static_cast<size_t>(found - object.parts.data())],
                                    from_request));
    } else if (stored_grasp) {
      CAGE_RETURN_IF_ERROR(ReadGraspPart(store, *grasp_node, pool, &gf, &e.facts));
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
          if (record) e.facts.push_back(pool.AddNew(subject, StaticNode(predicate), StaticNode(value), semantics_rule));
        };
        fact(&gf.approach, vocab::kApproachP, kg::LocalName(f.approach));
        fact(&gf.region, vocab::kHeightRegionP, kg::LocalName(f.region));
        fact(&gf.protrusion, vocab::kProtrusionP, kg::LocalName(f.protrusion));
        fact(&gf.along, vocab::kAlongAxisP, kg::LocalName(f.along));
        const auto site = f.SiteGeometry();
        gf.site.assign(site.begin(), site.end());
        if (record)
          e.facts.push_back(
              pool.AddNew(subject, StaticNode(vocab::kSiteGeometryP), kg::Term::FloatVector(gf.site), semantics_rule));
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

}  // namespace feature_walk


}  // namespace cage::embeddings
