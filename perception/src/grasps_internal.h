// The two passes of the grasp sampler (grasps.h, SampleAntipodalGrasps), internal to
// cage_perception: grasps.cc runs the antipodal pass and calls the pinch pass
// (pinch_grasps.cc) for the rest; both build their grasps with SampledGrasp.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <random>
#include <string>
#include <vector>

#include "cage/perception/grasps.h"

namespace cage::perception::internal {

// A sampled grasp whose fingers close from `p` to `q`: centre between them, closing axis x = p->q,
// approach z = down along `up` made orthogonal to x (another axis when x is nearly vertical).
Grasp SampledGrasp(const Eigen::Vector3d& p, const Eigen::Vector3d& q, const Eigen::Vector3d& up, std::string source,
                   int index);
// True when `centre` is at least `min_separation` from every grasp's centre.
bool FarFromAll(const std::vector<Grasp>& grasps, const Eigen::Vector3d& centre, double min_separation);

// What the pinch pass tried, for the error when nothing was found.
struct PinchReport {
  size_t edge_points = 0, trials = 0, accepted = 0;
  size_t too_wide = 0, too_narrow = 0, not_facing = 0, too_close = 0;
  std::string ToString(const AntipodalOptions& options) const;
};

// Appends pinch grasps (across the silhouette seen along `view`, a unit vector from the camera
// towards the object) to `grasps` until options.count grasps are there or the trials run out.
void SamplePinchGrasps(const Cloud& object, const AntipodalOptions& options, const Eigen::Vector3d& up,
                       const Eigen::Vector3d& view, std::mt19937_64& rng, std::vector<Grasp>* grasps,
                       PinchReport* report);

}  // namespace cage::perception::internal
