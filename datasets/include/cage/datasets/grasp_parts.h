// Grasp-to-part assignment from geometry only, for datasets (SG14000-R) that know an object's
// parts and each grasp's position relative to the object, but not which part a grasp lies on.
//
// The rule ("sg14000-geometric-v1", kGraspPartRuleName) never sees labels: its only inputs are
// the object's class, its part affordances (or its class defaults), the object-level visual
// features and each grasp's relative position and opening features. It works per object:
//
//  1. Each part gets a rank from its affordance: the object's working end first
//     (contain, opening, display, support, pound: rank 0), then the wall (w_grasp: rank 1), then
//     the holding region (grasp, handle, body and anything else: rank 2). Parts are ordered by
//     (rank, listed order).
//  2. Each grasp gets a scalar "working-end score" e:
//     - objects with an opening (object_opening = 1: bowls, bottles, pans): e = the grasp's
//       opening angle (grasps at the opening score high, grasps on the wall or far from it low);
//     - objects without an opening (spatulas): e = the grasp's coordinate along the principal
//       axis of the object's grasp positions, oriented so that the end whose grasps spread more
//       across the axis (the wide blade rather than the thin handle) is positive.
//  3. The grasps are split into as many groups as the object has parts by optimal 1-D k-means
//     on e (exact, dynamic programming over the sorted scores; ties keep grasp order), and the
//     group with the highest scores goes to the first part, the next to the second, and so on.
//
// It is a heuristic and says so: the stored facts are Provenance{kInferred, "rule:" +
// kGraspPartRuleName}. Deterministic: the same inputs give the same assignment.
//
//   ObjectGeometry object{"bowl", {"contain", "w_grasp"}, object_descriptor};
//   auto parts = AssignGraspParts(object, grasps);   // parts[i] indexes object.part_affordances
#pragma once

#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "cage/kg/grasp_semantics.h"
#include "cage/kg/status.h"

namespace cage::datasets {

inline constexpr std::string_view kGraspPartRuleName = "sg14000-geometric-v1";

// Which grasp -> part rule an import uses: v1 (this header) or v2 (kg::AssignPartsBySite, on
// the class-agnostic grasp-site facts of kg/grasp_semantics.h).
enum class GraspPartRule { kGeometricV1, kSiteV2 };
std::string_view GraspPartRuleName(GraspPartRule rule);  // "sg14000-geometric-v1" / "grasp-site-v2"
// "v1" / "v2" or the full names; kInvalidArgument otherwise.
StatusOr<GraspPartRule> ParseGraspPartRule(std::string_view name);

struct ObjectGeometry {
  std::string object_class;
  std::vector<std::string> part_affordances;  // one per part, local names ("contain")
  // Object-level features in the SG14000 order: spherical, cylindrical, elongatedness_0,
  // elongatedness_1, volume, opening (0/1). Only `opening` is used; empty = no opening.
  std::vector<float> descriptor;
};

// The SG14000-layout grasp geometry (relative position x3, opening angle, opening distance).
using GraspGeometry = kg::GraspGeometry;

// Rank of an affordance in step 1 (0 working end, 1 wall, 2 holding region).
int AffordanceRank(std::string_view affordance);

// The part index (into object.part_affordances) of every grasp; -1 for all when the object has
// no parts. kInvalidArgument on non-finite geometry.
StatusOr<std::vector<int>> AssignGraspParts(const ObjectGeometry& object, const std::vector<GraspGeometry>& grasps);

// Optimal 1-D k-means (minimum within-group sum of squares) of `values` into at most k
// contiguous groups of the sorted values; returns the group of each value, 0 = lowest values.
std::vector<int> OneDimensionalKMeans(const std::vector<double>& values, int k);

}  // namespace cage::datasets
