// Visual-feature (VF) baseline descriptors for perceived objects and grasps, in the layout of
// SG14000-R so that the VF baseline and the dense-descriptor model run on new objects too.
//
// Object descriptor (kObjectDescriptorSize = 646 floats), the order of objects.csv:
//   0 spherical resemblance   inlier fraction of a RANSAC sphere fit (PCL)
//   1 cylindrical resemblance inlier fraction of a RANSAC cylinder fit (PCL, normals)
//   2..3 elongatedness        middle / longest and shortest / longest extent of the layout frame
//                             (below), as SG14000's release defines them
//   4 volume                  bounding-box volume of the layout frame in cm^3
//   5 opening                 1 if a part affords contain/opening, else 0
//   6..645 ESF                PCL's 640-bin Ensemble of Shape Functions, normalised to sum 1
//                             (SG14000's ESF rows sum to 1)
// Grasp descriptor (kGraspDescriptorSize = 98 floats), the order of grasps.csv:
//   0..2  relative position   (c - box centre) along each axis of the layout frame / the extent
//                             on it, longest axis first; along the vertical the sign is up
//   3     opening angle       cos of the angle between the approach (pose z) and -up (0 if no opening)
//   4     opening distance    height of the opening (object top) minus the grasp height, metres
//   5..29 intensity hist 25   grey values of the image patch around the projected centre
//   30..54 first-gradient 25  Sobel gradient magnitude of the patch
//   55..79 second-gradient 25 |Laplacian| of the patch
//   80..94 colour hist 15     hue of the patch
//   95..97 colour mean, variance, entropy of the 15-bin hue histogram (bin numbers 1..15,
//                             natural log) — exactly how SG14000's three values relate to its
//                             histogram
// Histograms are normalised to sum 1. Without an image (cloud input) the patch is replaced by
// the colours of the object points within patch_radius of the grasp centre.
//
// The layout frame is SG14000's: the release measured its relative positions along the robot's
// world axes (z up) sorted by the object's extent on them. Here: the table normal (up) and the
// two principal directions of the cloud projected on the table, sorted by extent, longest
// first; so entries 0..4 are the SG14000-layout geometry kg::DeriveGraspSemantics reads, with
// the vertical entry known (ObjectFrame::layout_vertical) instead of inferred.
#pragma once

#include <array>
#include <vector>

#include "cage/kg/status.h"
#include "cage/perception/grasps.h"
#include "cage/perception/parts.h"
#include "cage/perception/types.h"

namespace cage::perception {

inline constexpr size_t kEsfSize = 640;
inline constexpr size_t kObjectDescriptorSize = 646;
inline constexpr size_t kGraspDescriptorSize = 98;

// PCL's ESF estimator on the cloud, unmodified (what pcl::ESFEstimation returns).
// kInvalidArgument for a cloud PCL's sampler could not finish on (fewer than 3 points,
// coincident or collinear points, an extent beyond float range): PCL would loop forever.
StatusOr<std::array<float, kEsfSize>> ComputeEsf(const Cloud& object);

// PCA frame of an object: centroid, axes (columns, largest variance first), extents along them.
struct ObjectFrame {
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();
  Eigen::Vector3d extent = Eigen::Vector3d::Zero();
  Eigen::Vector3d eigenvalues = Eigen::Vector3d::Zero();
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  double top = 0.0;  // highest point along up (the opening plane for containers)
  // The SG14000 layout frame: columns = up and the two in-table principal directions, sorted by
  // the object's extent along them (longest first); the up column points up.
  Eigen::Matrix3d layout_axes = Eigen::Matrix3d::Identity();
  Eigen::Vector3d layout_extent = Eigen::Vector3d::Zero();
  Eigen::Vector3d layout_centre = Eigen::Vector3d::Zero();  // centre of the box in that frame
  int layout_vertical = 2;                                 // which column is up
};
ObjectFrame ComputeObjectFrame(const Cloud& object, const Eigen::Vector3d& up);

struct DescriptorOptions {
  int patch_half_size = 16;      // pixels (a 33x33 patch)
  double patch_radius = 0.015;   // metres, for cloud-only input
  double sac_distance = 0.005;   // sphere / cylinder RANSAC inlier threshold
  int sac_iterations = 300;
};

// 646 floats (see the header comment). `esf` is ComputeEsf's output.
std::vector<float> ObjectDescriptor(const Cloud& object, const ObjectFrame& frame, const PartSegmentation& parts,
                                    const std::array<float, kEsfSize>& esf, const DescriptorOptions& options = {});

// 98 floats for one grasp. `color`/`camera` may be null (cloud input).
std::vector<float> GraspDescriptor(const Grasp& grasp, const Cloud& object, const ObjectFrame& frame, bool has_opening,
                                   const Image* color, const CameraModel* camera, const DescriptorOptions& options = {});

}  // namespace cage::perception
