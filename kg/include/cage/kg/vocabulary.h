// The CAGE vocabulary: IRIs of the schema (classes and predicates) in the `cage:` namespace.
//
// The schema itself — domains, ranges, literal types, cardinalities — is the Turtle file
// kg/vocab/cage.ttl shipped in the repository (see docs/knowledge-graph.md). These constants
// are the C++ names of the same IRIs; a test checks that every one is declared there.
//
// Naming of individuals (all in the cage: namespace):
//   tasks, states, affordances, materials, object classes:   cage:pour, cage:hot, cage:handle,
//                                                             cage:ceramic, cage:mug
//   data nodes are minted by their importer with a source prefix, e.g. cage:sg14000_obj_12,
//   cage:sg14000_obj_12_part_0, cage:sg14000_obj_12_grasp_5, cage:sg14000_ctx_pour_12_filled.
#pragma once

#include <string>
#include <string_view>

#include "cage/kg/term.h"

namespace cage::kg::vocab {

inline constexpr std::string_view kNamespace = "https://w3id.org/cage/ns#";
inline constexpr std::string_view kPrefix = "cage";
inline constexpr std::string_view kRdfType = "http://www.w3.org/1999/02/22-rdf-syntax-ns#type";
inline constexpr std::string_view kRdfsLabel = "http://www.w3.org/2000/01/rdf-schema#label";
inline constexpr std::string_view kXsd = "http://www.w3.org/2001/XMLSchema#";

// Full IRI of a cage: local name: Iri("hasPart") == "https://w3id.org/cage/ns#hasPart".
std::string Iri(std::string_view local_name);
// Term::Iri(Iri(local_name)).
Term Node(std::string_view local_name);
// rdf:type as a Term.
Term Type();
// Expands "cage:x", "rdf:type", "rdfs:x", "xsd:x" or "<full iri>"; other text returned as is.
std::string Expand(std::string_view prefixed_or_full);
// The one rule from text to node, for everything a user or a client names a node with: `cage
// graph` and the inspector (NODE arguments), rank requests (object and grasp ids) and teach
// (object, grasp, task, state), so that the same text names the same node everywhere:
//   "<iri>"                               -> that IRI
//   "cage:x", "rdf:x", "rdfs:x", "xsd:x"  -> expanded (Expand)
//   other text with a ':' ("ex:mug", "https://example.org/mug", "urn:x") -> that IRI, as written
//   anything else ("mug")                 -> cage:mug
// No prefixes beyond the four above are known: a Turtle file's `@prefix ex:` is not, so its
// nodes are named by their full IRI.
std::string IriFromText(std::string_view text);
// Term::Iri(IriFromText(text)).
Term NodeFromText(std::string_view text);
// The inverse for the cage: namespace: "pour" for "cage:pour", "https://w3id.org/cage/ns#pour"
// or "<https://w3id.org/cage/ns#pour>"; any other text (a bare "pour", another IRI) as is. A view
// into `term`. (Term::LocalName is the same for a Term, with other IRIs compacted.)
std::string_view LocalName(std::string_view term);

// How far apart two names are, for "did you mean" suggestions (the schema's, `cage graph`'s):
// edit distance in half steps — inserting, deleting or substituting a character costs 2,
// substituting a look-alike (the other case, l/1/I, O/0) costs 1, so "obj_l" is closest to
// "obj_1" and "haspart" to "hasPart".
size_t NameDistance(std::string_view a, std::string_view b);

// ---- Classes ----------------------------------------------------------------------------
inline constexpr std::string_view kObjectClass = "ObjectClass";
inline constexpr std::string_view kObject = "Object";
inline constexpr std::string_view kPart = "Part";
inline constexpr std::string_view kAffordance = "Affordance";
inline constexpr std::string_view kMaterial = "Material";
inline constexpr std::string_view kTask = "Task";
inline constexpr std::string_view kState = "State";
inline constexpr std::string_view kContext = "Context";
inline constexpr std::string_view kGrasp = "Grasp";
inline constexpr std::string_view kLabel = "Label";  // one labelled (context, grasp) pair
// Value classes of the class-agnostic shape and grasp-site facts (grasp_semantics.h).
inline constexpr std::string_view kUprightShape = "UprightShape";  // shape_tall | shape_squat | shape_flat
inline constexpr std::string_view kFootprint = "Footprint";        // footprint_elongated | footprint_compact
inline constexpr std::string_view kContainment = "Containment";    // hollow_container | non_container
inline constexpr std::string_view kSizeClass = "SizeClass";        // size_small | size_medium | size_large
inline constexpr std::string_view kApproach = "Approach";          // approach_above | approach_side | approach_below
inline constexpr std::string_view kHeightRegion = "HeightRegion";  // region_rim .. region_base
inline constexpr std::string_view kProtrusion = "Protrusion";      // protruding | on_main_body
inline constexpr std::string_view kAxisPosition = "AxisPosition";  // long_axis_wide_end | _middle | _narrow_end

// ---- Predicates ---------------------------------------------------------------------------
inline constexpr std::string_view kInstanceOf = "instanceOf";    // Object -> ObjectClass
inline constexpr std::string_view kSubClassOf = "subClassOf";    // ObjectClass -> ObjectClass
inline constexpr std::string_view kHasPart = "hasPart";          // Object -> Part
inline constexpr std::string_view kTypicalPart = "typicalPart";  // ObjectClass -> Part (class default)
inline constexpr std::string_view kAffordanceP = "affordance";   // Part -> Affordance (exactly one)
inline constexpr std::string_view kMaterialP = "material";       // Part|Object -> Material
inline constexpr std::string_view kTaskP = "task";               // Context -> Task (exactly one)
inline constexpr std::string_view kStateP = "state";             // Context -> State (at most one)
inline constexpr std::string_view kObjectP = "object";           // Context -> Object (exactly one)
inline constexpr std::string_view kGraspOf = "graspOf";          // Grasp -> Object (exactly one)
inline constexpr std::string_view kGraspIndex = "graspIndex";    // Grasp -> xsd:integer
inline constexpr std::string_view kOnPart = "onPart";            // Grasp -> Part (at most one)
inline constexpr std::string_view kPose = "pose";                // Grasp -> floatVector[7] x y z qw qx qy qz
inline constexpr std::string_view kPoseFrame = "poseFrame";      // Grasp -> xsd:string (frame of cage:pose)
inline constexpr std::string_view kContextP = "context";         // Label -> Context (exactly one)
inline constexpr std::string_view kGraspP = "grasp";             // Label -> Grasp (exactly one)
inline constexpr std::string_view kLabelValue = "label";         // Label -> xsd:integer in {-1,0,1}
inline constexpr std::string_view kDescriptor = "descriptor";    // Grasp|Object -> floatVector (visual base features)
inline constexpr std::string_view kEsf = "esf";                  // Object -> floatVector[640]
inline constexpr std::string_view kName = "name";                // any -> xsd:string (human name)
inline constexpr std::string_view kDescription = "description";  // any -> xsd:string
inline constexpr std::string_view kSource = "source";            // any -> xsd:string (dataset / sensor)
// Class-agnostic facts derived from geometry (grasp_semantics.h), all inferred.
inline constexpr std::string_view kUprightShapeP = "uprightShape";  // Object -> UprightShape
inline constexpr std::string_view kFootprintP = "footprint";        // Object -> Footprint
inline constexpr std::string_view kContainmentP = "containment";    // Object -> Containment
inline constexpr std::string_view kSizeClassP = "sizeClass";        // Object -> SizeClass
inline constexpr std::string_view kApproachP = "approach";          // Grasp -> Approach
inline constexpr std::string_view kHeightRegionP = "heightRegion";  // Grasp -> HeightRegion
inline constexpr std::string_view kProtrusionP = "protrusion";      // Grasp -> Protrusion
inline constexpr std::string_view kAlongAxisP = "alongAxis";        // Grasp -> AxisPosition
inline constexpr std::string_view kSiteGeometryP = "siteGeometry";  // Grasp -> floatVector[5] (object-frame site)

// Label values.
inline constexpr int kNotSuitable = -1;
inline constexpr int kNeutral = 0;
inline constexpr int kSuitable = 1;

}  // namespace cage::kg::vocab
