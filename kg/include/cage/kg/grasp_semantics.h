// Class-agnostic grasp and shape semantics derived from geometry only (never from labels).
//
// What carries grasp knowledge from a known object class to a new one is not "bowl" or
// "bottle" but the object's shape and where a grasp sits on it: from above or from the side,
// at the rim or low on the body, on something that sticks out of the main body (a handle) or
// at one end of a long object. This header turns the geometry of the SG14000 layout into such
// facts, ONCE for everyone: the SG14000-R importer derives them from the recorded descriptors
// and `cage perceive` from the same descriptors computed on a real cloud.
//
// Inputs, in the SG14000 layout (see ../shared/datasets/sg14000/README.md):
//   object: elongatedness_0 = middle / longest extent, elongatedness_1 = shortest / longest
//           (extents of the object along three orthogonal axes, one of them vertical), volume
//           in cm^3, opening (1 = the object has an opening: cups, bowls, bottles, pans);
//   grasp:  relative_position[k] = (grasp - object centre) along the k-th LONGEST axis divided
//           by that axis's extent (about [-0.5, 0.5]; along the vertical axis the sign is up);
//           opening_angle = cos(approach, straight down) (0 by convention without an opening);
//           opening_distance = the grasp's height relative to a fixed level of the object (the
//           opening plane), along the vertical (0 without an opening).
//
// Which entry of relative_position is vertical is not recorded by SG14000: for an object with
// an opening, the opening distance is an affine function of the vertical coordinate, so the
// vertical entry is the one whose values are (almost) perfectly correlated with it over the
// object's grasps; otherwise the object is taken to lie flat (the shortest axis is vertical).
// Perception knows the vertical and says so (`GraspSemanticsOptions::vertical_axis`).
//
// The facts (all cage: individuals; see kg/vocab/cage.ttl and docs/knowledge-graph.md):
//   object  cage:uprightShape   shape_tall | shape_squat | shape_flat
//           cage:footprint      footprint_elongated | footprint_compact
//           cage:containment    hollow_container | non_container
//           cage:sizeClass      size_small | size_medium | size_large
//   grasp   cage:approach       approach_above | approach_side | approach_below (containers only:
//                               the opening angle is undefined without an opening)
//           cage:heightRegion   region_rim | region_upper | region_middle | region_lower | region_base
//           cage:protrusion     protruding | on_main_body   (objects with a long footprint only)
//           cage:alongAxis      long_axis_wide_end | long_axis_middle | long_axis_narrow_end
//                               (objects with a long footprint only)
//           cage:siteGeometry   floatVector[5]: GraspSiteFacts::SiteGeometry()
// Every fact is stored inferred, with the rule `rule:grasp-geometry-v1` as provenance.
//
//   auto shape = ShapeDescriptor::FromSg14000(object_descriptor);          // 6 floats
//   auto semantics = DeriveGraspSemantics(*shape, grasps);                 // SG14000 layout
//   AddGraspSemanticsFacts(*semantics, object_node, grasp_nodes, where, &batch);
//
// Deterministic and pure: the same inputs give the same facts. Thread-safe.
#pragma once

#include <array>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "cage/kg/status.h"
#include "cage/kg/term.h"
#include "cage/kg/triple_store.h"

namespace cage::kg {

inline constexpr std::string_view kGraspSemanticsRule = "grasp-geometry-v1";

// One grasp in the SG14000 layout (its first five descriptor entries).
struct GraspGeometry {
  std::array<double, 3> relative_position{0, 0, 0};
  double opening_angle = 0;
  double opening_distance = 0;
  // The first five entries of an SG14000-layout grasp descriptor; kInvalidArgument when
  // shorter or non-finite.
  static StatusOr<GraspGeometry> FromSg14000(std::span<const float> descriptor);
};

// The object-level shape scalars of the SG14000 layout (its object descriptor).
struct ShapeDescriptor {
  double elongatedness_0 = 1;  // middle / longest extent
  double elongatedness_1 = 1;  // shortest / longest extent
  double volume_cm3 = 0;
  bool opening = false;
  // From the 6 SG14000 object features (spherical, cylindrical, elongatedness_0..1, volume,
  // opening); kInvalidArgument when shorter, non-finite or out of range (ratios outside [0, 1]).
  static StatusOr<ShapeDescriptor> FromSg14000(std::span<const float> descriptor);
};

enum class UprightShape { kTall, kSquat, kFlat };
enum class Footprint { kCompact, kElongated };
enum class SizeClass { kSmall, kMedium, kLarge };
enum class Approach { kUnknown, kAbove, kSide, kBelow };
enum class HeightRegion { kRim, kUpper, kMiddle, kLower, kBase };
enum class Protrusion { kUnknown, kOnMainBody, kProtruding };
enum class AxisPosition { kUnknown, kWideEnd, kMiddle, kNarrowEnd };

// cage: local names of the values ("shape_tall", "approach_side", ...); "" for kUnknown.
std::string_view LocalName(UprightShape v);
std::string_view LocalName(Footprint v);
std::string_view LocalName(SizeClass v);
std::string_view LocalName(Approach v);
std::string_view LocalName(HeightRegion v);
std::string_view LocalName(Protrusion v);
std::string_view LocalName(AxisPosition v);
std::string_view ContainmentName(bool container);    // "hollow_container" / "non_container"
bool IsContainerName(std::string_view local_name);  // "hollow_container"

struct ObjectShapeFacts {
  int vertical_axis = 2;          // index into relative_position
  bool vertical_from_opening = false;  // true: found from the opening distance; false: assumed/given
  double vertical_extent = 1;     // extents relative to the longest (1)
  double horizontal_ratio = 1;    // shorter / longer horizontal extent
  UprightShape upright = UprightShape::kSquat;
  Footprint footprint = Footprint::kCompact;
  bool container = false;
  SizeClass size = SizeClass::kSmall;
  // The footprint's long axis is the longer horizontal entry of relative_position
  // (`long_axis`, the other is `cross_axis`), oriented by `long_axis_sign` (+1 or -1) towards
  // the end whose grasps spread more across it: the wide end (a pan's body, a spatula's blade).
  int long_axis = 0, cross_axis = 1;
  int long_axis_sign = 1;
};

struct GraspSiteFacts {
  Approach approach = Approach::kUnknown;
  HeightRegion region = HeightRegion::kMiddle;
  Protrusion protrusion = Protrusion::kUnknown;
  AxisPosition along = AxisPosition::kUnknown;
  double height = 0;        // vertical relative position (0 centre, +0.5 top)
  double along_axis = 0;    // position along the long axis, wide end positive (about [-0.5, 0.5])
  double cross_axis = 0;    // position across it (relative to the object centre; its sign is arbitrary)
  double opening_angle = 0; // as recorded (cos of the approach with straight down)
  // The grasp's place in the object's own frame, the same for every class: height, opening
  // angle, |along|, |across|, along (wide end positive). Stored as cage:siteGeometry.
  std::array<float, 5> SiteGeometry() const;
};
inline constexpr size_t kSiteGeometrySize = 5;

struct GraspSemantics {
  ObjectShapeFacts object;
  std::vector<GraspSiteFacts> grasps;  // one per input grasp, same order
};

struct GraspSemanticsOptions {
  // Vertical entry of relative_position when the caller knows it (perception); -1 = infer.
  int vertical_axis = -1;
  // Region boundaries on the vertical relative position (top is +0.5).
  double rim_above = 0.4, upper_above = 0.15, lower_below = -0.15, base_below = -0.4;
  // Approach: from above when cos(approach, down) > this, from below when < -this.
  double approach_cos = 0.5;
  // A footprint is elongated below this horizontal ratio; protrusion is decided below
  // protrusion_ratio (a mug with its handle is only mildly elongated).
  double elongated_ratio = 0.75, protrusion_ratio = 0.9;
  // A grasp protrudes when it lies beyond the main body (the wide end's extent, taken as the
  // shorter horizontal extent) by more than this fraction of the long extent.
  double protrusion_margin = 0.05;
  // |position along the long axis| at or above this is an end.
  double end_beyond = 0.3;
  // Volume classes (cm^3).
  double small_below = 1000, large_from = 3000;
  // |Pearson r| between a relative-position entry and the opening distance that identifies it
  // as vertical.
  double vertical_min_correlation = 0.9;
};

// The facts for one object and its grasps. kInvalidArgument on non-finite geometry or a bad
// vertical_axis. No grasps: only the object facts.
StatusOr<GraspSemantics> DeriveGraspSemantics(const ShapeDescriptor& shape, std::span<const GraspGeometry> grasps,
                                              const GraspSemanticsOptions& options = {});

// Writes the facts as inferred triples (rule:grasp-geometry-v1) into `batch`: the object facts
// on `object`, grasp i's on grasps[i] (@pre grasps.size() == semantics.grasps.size()), and the
// rdf:type of every value individual used.
void AddGraspSemanticsFacts(const GraspSemantics& semantics, const Term& object, std::span<const Term> grasps,
                            const SourceLocation& where, Batch* batch);

// A short phrase for a grasp's site: "side grasp in the upper region, on the main body of a tall
// container". Unknown facts are left out. Values are local names as stored (any may be "").
struct GraspSiteWords {
  std::string approach, region, protrusion, along;        // grasp facts
  std::string upright, footprint, containment, size;      // object facts
};
std::string DescribeGraspSite(const GraspSiteWords& words);

// Grasp -> part rule "grasp-site-v2" (on top of the facts above; for datasets that do not say
// which part a grasp lies on, and to check perception's parts against): a grasp that protrudes
// goes to the handle-like part (handle, grasp); a grasp at the rim, or at the wide end of an
// object without an opening, to the working end (opening, contain, then support, display,
// pound); every other grasp to the body or wall (body, w_grasp), else to the holding part
// (grasp, handle), else to the working end, else to the first part. Returns one index into
// `part_affordances` per grasp (-1 for all when there are no parts).
inline constexpr std::string_view kGraspPartRuleV2 = "grasp-site-v2";
std::vector<int> AssignPartsBySite(std::span<const std::string> part_affordances, const GraspSemantics& semantics);

}  // namespace cage::kg
