// Graph-walk features for the Wide&Deep grasp scorer.
//
// For a (context, grasp) pair the walk reads from the knowledge graph: the context's task,
// state and object; the object's class; the object's parts with their affordance and material
// (cage:hasPart, or class defaults via cage:typicalPart, see kg::ObjectParts); the part the grasp
// lies on (cage:onPart, see kg::GraspPart) when known; and the dense visual descriptors
// (cage:descriptor on grasp and object, cage:esf on the object) selected by FeatureOptions.
// Every triple the walk used is recorded (asserted or inferred): it is the start of the
// explanation trace.
//
// ExtractExamples walks the whole graph ONCE and returns every labelled (context, grasp) pair
// as an ExampleSet. Training and evaluation then only select rows of it (a std::span of row
// indices), so a protocol with many splits pays for the walk once:
//
//   auto set = ExtractExamples(store, {});
//   std::vector<size_t> train = ...;          // rows of set->examples
//   auto model = WideDeepModel::Train(*set, train, ModelOptions{});
//
// Categorical features are kept as strings (local names such as "pour", "handle", "ceramic";
// "" = absent/unknown); the model builds its vocabulary from the rows it is trained on, so a
// value missing from those rows is genuinely out-of-vocabulary for it.
//
// Dense vectors are stored once per object and once per grasp (ObjectFeatures::dense,
// GraspFeatures::dense); examples point to them by index. A missing descriptor is an empty
// vector; non-finite values are kept as they are (the model treats them as missing).
//
// Guarantees: deterministic order (examples sorted by context node, then grasp node); no crash
// on malformed graphs (a label without context/grasp/value, a context without task or object is
// reported as an error naming the node).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "cage/embeddings/rank_request.h"
#include "cage/kg/status.h"
#include "cage/kg/term.h"
#include "cage/kg/triple_store.h"

namespace cage::embeddings {

// Which dense descriptors the walk collects (and hence the model uses).
struct FeatureOptions {
  bool grasp_descriptor = true;    // cage:descriptor on the grasp (SG14000-R: 98 base features)
  bool object_descriptor = true;   // cage:descriptor on the object (SG14000-R: 6 shape features)
  bool object_esf = false;         // cage:esf on the object (640-bin ESF); off by default (size)
  // Keep only the first N entries of every grasp descriptor (stored or given in a request);
  // 0 keeps them all. In the SG14000 layout the first 5 are the grasp's geometry (relative
  // position x3, opening angle, opening distance), the other 93 image-patch histograms. The
  // default keeps the geometry: on SG14000-R the histograms only add noise to the semantic
  // model (context-aware MAP 0.85 with all 98, 0.92 with the first 5; docs/results.md).
  int grasp_descriptor_dims = 5;
  // Read the class-agnostic grasp-site and shape facts (kg/grasp_semantics.h: cage:approach,
  // cage:heightRegion, cage:protrusion, cage:alongAxis on grasps; cage:uprightShape,
  // cage:footprint, cage:containment, cage:sizeClass on objects). A request's inline grasps
  // (and a stored object's grasps without them) get them derived from their SG14000-layout
  // descriptors by the same rule, marked inferred. A trained model records whether it reads
  // them (WideDeepModel::features()), so ranking walks them only for such a model.
  bool grasp_semantics = true;
  friend bool operator==(const FeatureOptions&, const FeatureOptions&) = default;
};

// One part of an object as the model sees it.
struct PartFeature {
  std::string part;        // part node (compact, "cage:...") or the request's part id
  // What the part affords, local name ("" = unknown): its affordance read through the graph's
  // affordance ontology (kg/affordances.h: a perceived "handle" arrives as "grasp").
  std::string affordance;
  std::string kind;        // the affordance as stored or requested ("handle"); == affordance when basic
  bool affordance_mapped = false;  // the graph's ontology maps it (false: used as it is, reported)
  std::string material;    // local name, "" = unknown (own material, else the object's)
  bool inferred = false;   // from class defaults (rule:typicalPart)
};

// Everything per object (shared by all the object's examples).
struct ObjectFeatures {
  std::string object;        // object node (compact) or "inline"
  std::string object_class;  // local name, "" = unknown
  std::string material;      // object-level material, "" = unknown
  std::vector<PartFeature> parts;
  // Concatenation of the selected object descriptors (descriptor, then esf). Empty = missing.
  std::vector<float> dense;
  // Shape facts (local names, "" = unknown): uprightShape, footprint, containment, sizeClass.
  std::string upright, footprint, containment, size;
};

// Everything per grasp candidate.
struct GraspFeatures {
  std::string grasp;             // grasp node (compact) or the request's candidate id
  std::string part;              // the part it lies on ("" = unknown)
  std::string affordance;        // that part's affordance, through the ontology ("" = unknown)
  std::string kind;              // that part's affordance as stored ("handle")
  std::string material;          // that part's material ("" = unknown)
  std::vector<float> dense;      // grasp descriptor, empty = missing
  // Grasp-site facts (local names, "" = unknown): approach, heightRegion, protrusion, alongAxis.
  std::string approach, region, protrusion, along;
  // cage:siteGeometry (kg::GraspSiteFacts::SiteGeometry), empty = unknown.
  std::vector<float> site;
};

// One (context, grasp) pair.
struct Example {
  std::string context;  // context node (compact); "" for examples built from a request
  int label = 0;        // kg::vocab::kNotSuitable (-1), kNeutral (0), kSuitable (1)
  std::string task;     // local name
  std::string state;    // local name, "" = no state
  int object = -1;      // index into ExampleSet::objects
  int grasp = -1;       // index into ExampleSet::grasps
  // Indices into ExampleSet::facts, in walk order. ExamplesFromRequest lists only the grasp's
  // own facts here: the context's, facts[0, context_facts), hold for every row.
  std::vector<uint32_t> facts;
};

// The examples of one context (for ranking and per-context metrics).
struct ContextGroup {
  std::string context;
  std::string task, state;
  int object = -1;
  std::vector<size_t> rows;  // indices into ExampleSet::examples, grasp order
};

struct ExampleSet {
  FeatureOptions options;
  std::vector<Example> examples;
  std::vector<ObjectFeatures> objects;
  std::vector<GraspFeatures> grasps;
  std::vector<ContextGroup> contexts;
  // The graph facts used by the walk, de-duplicated (dense-vector literals included once).
  std::vector<kg::Statement> facts;
  // ExamplesFromRequest: facts[0, context_facts) describe the request's context (task, state,
  // object and its parts) and hold for every row; the grasps' own facts follow (a grasp fact
  // that is also a context fact keeps its index below context_facts). 0 for ExtractExamples.
  size_t context_facts = 0;

  size_t size() const { return examples.size(); }
  // Convenience accessors (@pre row < size()).
  const ObjectFeatures& object_of(size_t row) const { return objects[examples[row].object]; }
  const GraspFeatures& grasp_of(size_t row) const { return grasps[examples[row].grasp]; }
};

// Walks the graph once and returns every labelled (context, grasp) pair (cage:Label nodes with
// cage:context, cage:grasp, cage:label). An empty graph gives an empty set (not an error).
StatusOr<ExampleSet> ExtractExamples(const kg::TripleStore& store, const FeatureOptions& options = {});

// Whether a model knows a vocabulary value the graph lacks: `field` is "task", "state",
// "class", "affordance" or "material", `value` a local name (WideDeepModel::InVocabulary).
using ModelVocabulary = std::function<bool(std::string_view field, std::string_view value)>;

// The node a request's object id names: kg::vocab::NodeFromText, the one rule from text to node
// (a bare "x" is cage:x; "<iri>", cage:/rdf:/rdfs:/xsd: names and other IRIs as written).
kg::Term ObjectNodeOf(std::string_view object_id);

// The grasps the store holds for the object `object_id` names (`?g cage:graspOf <object>`), as
// request candidates in cage:graspIndex order (then node order): id = the node's compact form
// ("cage:perceived_mug_1_grasp_3"), pose = its cage:pose (has_pose false without one), frame =
// its cage:poseFrame ("object" when the pose names no frame), no part or descriptor (the walk
// inherits the stored ones, ExamplesFromRequest). kNotFound for an object the graph does not
// hold or one without grasps; kOutOfRange above RequestLimits::kMaxGrasps.
// With `nodes`, also each candidate's grasp node, in the same order (the walk of a stored
// object's grasps reads them by node, not by their names again).
StatusOr<std::vector<GraspCandidate>> StoredGraspCandidates(const kg::TripleStore& store, std::string_view object_id,
                                                            std::vector<kg::TermId>* nodes = nullptr);

// The request for `object_id`'s stored grasps written out inline: StoredGraspCandidates plus each
// grasp's stored part (cage:onPart, as the part's compact node) and descriptor; with
// `inline_object` the object too — class, material, parts (kg::ObjectParts: id = the part's
// compact node, affordance, own material) and cage:descriptor — instead of its id, so that a
// service whose graph lacks the object can rank it (cage perceive --rank --domain). Task, state
// and the other fields are the caller's. Errors as StoredGraspCandidates.
StatusOr<RankRequest> InlineRankRequest(const kg::TripleStore& store, std::string_view object_id, bool inline_object);

// The features of the request's grasp candidates, one example per candidate in request order
// (label 0). The object is resolved from the store (request.object.id) or taken inline; a grasp
// candidate whose id names a grasp node of the store inherits its onPart and descriptor when the
// request gives none. Unknown object / part id -> kNotFound; a descriptor in the request is
// used as is (size checks are the model's).
// With `model_vocabulary`, the walk also checks the request's vocabulary as it reads it: a
// task, state, inline class, material or part affordance that is neither a node of the graph
// nor known to the model -> kNotFound naming the field ("object.parts[1].affordance: unknown
// affordance 'x' (neither in the graph nor in the model's vocabulary)"). Without it the values
// are taken as they are (out of vocabulary for the model).
// The grasp-site facts derived for inline grasps (FeatureOptions::grasp_semantics) are listed in
// the rows' facts only when request.explain: they feed traces and nothing else.
// @pre ValidateRankRequest(request) is ok (bounds, finite numbers, unique ids).
StatusOr<ExampleSet> ExamplesFromRequest(const kg::TripleStore& store, const RankRequest& request,
                                         const FeatureOptions& options = {},
                                         const ModelVocabulary& model_vocabulary = {});
// The same into `out`, whose storage is reused: a caller that ranks often and keeps one set (per
// thread) writes the rows into the arrays and descriptor buffers of the last request instead
// of allocating them again. On an error `out` holds nothing usable.
Status ExamplesFromRequest(const kg::TripleStore& store, const RankRequest& request, const FeatureOptions& options,
                           const ModelVocabulary& model_vocabulary, ExampleSet* out);

}  // namespace cage::embeddings
