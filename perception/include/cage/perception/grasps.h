// Grasp candidates for a perceived object: read given ones (grasps.csv of the real captures)
// or sample antipodal grasps on the cloud, then assign each grasp to the part of the object
// point nearest its centre (a PCL kd-tree), as the CAGE paper does.
//
//   auto grasps = LoadGraspsCsv(dir + "/grasps.csv");          // 4x4 world poses
//   auto sampled = SampleAntipodalGrasps(object, {.count = 50});
//   CAGE_RETURN_IF_ERROR(AssignGraspsToParts(object, parts, &*grasps));
//   (*grasps)[0].part;            // index into parts.parts, -1 if none
//   (*grasps)[0].part_distance;   // metres from the grasp centre to that point
//
// Gripper convention (also of the sampler): the pose's x axis is the closing direction (the
// line between the fingers), z the approach direction. The grasp centre (between the
// fingertips) is `centre_offset` metres along z from the pose origin: 0 for sampled grasps;
// for given grasps EstimateGraspCentreOffset finds it (the real captures' grasps.csv poses sit
// ~0.10 m behind the fingertips, at the gripper base, although their README calls the
// translation the grasp centre).
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "cage/kg/status.h"
#include "cage/perception/parts.h"
#include "cage/perception/types.h"

namespace cage::perception {

struct Grasp {
  int index = 0;                                       // cage:graspIndex
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();  // gripper -> world
  double width = 0.0;                                  // finger opening (sampled grasps), 0 = unknown
  double centre_offset = 0.0;                          // metres along the pose's z to the grasp centre
  std::string source;                                  // provenance: "perception:grasps-csv", ...
  int part = -1;                                       // index into PartSegmentation::parts
  double part_distance = -1.0;                         // metres to the nearest labelled point
  std::vector<float> descriptor;                       // SG14000 layout (descriptors.h), may be empty

  Eigen::Vector3d centre() const { return pose.translation() + centre_offset * pose.linear().col(2); }
  // x y z qw qx qy qz (the cage:pose floatVector layout).
  std::vector<float> PoseVector() const;
};

// A CSV with header `grasp_id,m00,...,m33` (4x4 gripper pose, row-major). Rotations are
// re-orthonormalised; a non-rigid or non-finite matrix is a kParseError naming the line.
StatusOr<std::vector<Grasp>> LoadGraspsCsv(const std::string& path);

struct AntipodalOptions {
  int count = 50;                   // grasps wanted
  double max_width = 0.085;         // gripper opening (metres)
  double min_width = 0.004;
  double friction_cone_deg = 20.0;  // max angle between a normal and the closing line
  double min_separation = 0.01;     // between accepted grasp centres (metres)
  int max_trials = 20000;
  uint64_t seed = 7;
  // Second pass (when the first found fewer than `count`): pinch grasps across the visible
  // surface, from edge to opposite edge of the object's silhouette as the camera sees it.
  bool pinch = true;
  double pinch_pixel = 0.002;       // metres per pixel of the silhouette image
};

// Grasp candidates in two passes, both deterministic for a seed.
//  1. Antipodal pairs: a random point p, a partner q along -n(p) within max_width whose normal
//     opposes; both normals inside the friction cone of the line p-q. A single view sees one
//     side of an object, so this finds pairs only where the surface turns away from the camera
//     on both sides (a mug's flanks) — none on a thin flat object (a spatula's blade: every
//     normal faces the camera).
//  2. Pinches across the visible surface (options.pinch): the object's points projected along
//     the viewing direction (from `viewpoint` to the object; straight down along -up without
//     one) into a silhouette image (pinch_pixel, small holes closed); from a random point of
//     its edge (outer contour or hole: a handle's eye) a line along the edge's inward normal to
//     where it leaves the silhouette; that exit must be an edge facing back within the friction
//     cone, the two edge points (lifted to the object's own points there) between min_width
//     and max_width apart, and the whole line over the object. The fingers close on the two
//     edges: across a spatula's blade or handle, a pan's handle, a mug's handle or body.
// Approach (both): the up direction's component orthogonal to the closing line, from above.
// Grasp::source names the pass ("perception:antipodal-sampler", "perception:pinch-sampler").
// kFailedPrecondition if the cloud has no normals, or no grasp was found — saying what each
// pass tried (trials, edge points) and why nothing passed.
StatusOr<std::vector<Grasp>> SampleAntipodalGrasps(const Cloud& object, const AntipodalOptions& options,
                                                   const Eigen::Vector3d& up = Eigen::Vector3d::UnitZ(),
                                                   const std::optional<Eigen::Vector3d>& viewpoint = std::nullopt);

// The offset along the approach axis (in [0, max_offset], 2 mm resolution) that puts the
// grasps' centres closest to the object: the one minimising the median distance from the
// shifted centres to their nearest cloud point. Returns 0 for an empty grasp list.
StatusOr<double> EstimateGraspCentreOffset(const Cloud& object, const std::vector<Grasp>& grasps,
                                           double max_offset = 0.15, double* median_distance = nullptr);

// Sets grasp.part / part_distance from the nearest *labelled* object point. Grasps further
// than max_distance from every labelled point keep part = -1. kFailedPrecondition if no
// point is labelled.
Status AssignGraspsToParts(const Cloud& object, const PartSegmentation& parts, std::vector<Grasp>* grasps,
                           double max_distance = 0.1);

}  // namespace cage::perception
