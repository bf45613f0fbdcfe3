// Scene -> object: unproject a depth image into a world-frame cloud, remove the supporting
// table with RANSAC plane fitting, cluster what is left (Euclidean clustering), pick the object,
// remove statistical outliers and estimate normals. All geometry runs on PCL.
//
//   auto scene = UnprojectDepth(frame);                  // world-frame cloud with colours
//   auto seg = SegmentScene(*scene, SceneOptions{});     // table plane + object cloud
//   if (!seg.ok()) ...                                   // e.g. "no table plane found"
//   const Cloud& object = seg->object;                   // with normals, outliers removed
//
// Guarantees: deterministic for a given input and seed; every failure (empty cloud, no plane,
// no cluster left) is a Status with a message saying which stage failed and with what numbers.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "cage/kg/status.h"
#include "cage/perception/types.h"

namespace cage::perception {

struct SceneOptions {
  // Depth readings outside [min_depth, max_depth] metres are ignored.
  double min_depth = 0.1;
  double max_depth = 1.5;
  // RANSAC plane fit (on a voxel-downsampled copy, then inliers are taken at full resolution).
  double plane_voxel = 0.005;           // metres; 0 = fit on all points
  double plane_distance = 0.008;        // inlier threshold, metres
  int plane_iterations = 500;
  // The plane must hold at least this fraction of the points to count as a table.
  double min_plane_fraction = 0.25;
  // ...and at most this fraction of the points may lie below it (more than 2 x plane_distance):
  // a table is under everything. 1 = no check (scenes: the floor may be in view); cloud input
  // uses 0.02 so that a pan's flat bottom in a cut-out cloud is not taken for the table.
  double max_below_fraction = 1.0;
  // Points closer to the plane than this (or below it) belong to the table.
  double min_height = 0.006;
  // Only points within this height above the table are clustered (ignores overhanging stuff).
  double max_height = 0.5;
  // Euclidean clustering.
  double cluster_tolerance = 0.01;  // metres
  int min_cluster_size = 300;
  // Statistical outlier removal on the chosen object.
  int outlier_neighbours = 20;
  double outlier_stddev = 2.0;
  // Normal estimation radius (metres); normals are oriented towards the camera / up.
  double normal_radius = 0.01;
  uint64_t seed = 1;
};

// What SegmentScene found.
struct SceneSegmentation {
  Plane table;                        // fitted table plane, normal up
  size_t scene_points = 0;
  size_t plane_inliers = 0;
  std::vector<size_t> cluster_sizes;  // all clusters, largest first
  size_t chosen_cluster = 0;          // index into cluster_sizes
  size_t outliers_removed = 0;
  Cloud object;                       // the object's points, with normals
  // Wall-clock time of the sub-stages: "table", "clusters", "outliers+normals" (milliseconds).
  std::vector<std::pair<std::string, double>> timings;
};

// Depth image -> world-frame cloud (colours and source pixels attached). kInvalidArgument
// when the frame has no valid depth in range or sizes disagree.
StatusOr<Cloud> UnprojectDepth(const RgbdFrame& frame, const SceneOptions& options = {});

// Fits the table plane (normal oriented towards `viewpoint`, i.e. up for a camera looking
// down). kFailedPrecondition "no table plane" if the best plane holds fewer than
// min_plane_fraction of the points.
StatusOr<Plane> FitTablePlane(const Cloud& scene, const Eigen::Vector3d& viewpoint, const SceneOptions& options,
                              size_t* inliers = nullptr);

// Table removal + clustering + the largest cluster + outlier removal + normals.
StatusOr<SceneSegmentation> SegmentScene(const Cloud& scene, const Eigen::Vector3d& viewpoint,
                                         const SceneOptions& options = {});

// Outlier removal and normals for a cloud that already holds just the object (a cut-out
// PCD/PLY). Normals are oriented towards `viewpoint`.
StatusOr<Cloud> CleanObjectCloud(const Cloud& object, const Eigen::Vector3d& viewpoint, const SceneOptions& options,
                                 size_t* removed = nullptr);

}  // namespace cage::perception
