// Affordance mask -> parts. A label image from a 2D detector is mapped onto the object's 3D
// points through the pinhole model (the points came from this camera, so each is visible in
// it); background points then inherit the nearest labelled point's part so that mask edges
// that miss the object's silhouette by a pixel or two do not leave holes.
#include <algorithm>
#include <cmath>
#include <set>

#include <pcl/kdtree/kdtree_flann.h>

#include "cage/perception/parts.h"
#include "pcl_internal.h"

namespace cage::perception {

std::map<int, std::string> AffordanceNetLabels() {
  return {{1, "contain"}, {2, "cut"}, {3, "display"}, {4, "engine"}, {5, "grasp"},
          {6, "hit"},     {7, "pound"}, {8, "support"}, {9, "w_grasp"}};
}

MaskPartSource::MaskPartSource(Image mask, Options options) : mask_(std::move(mask)), options_(std::move(options)) {}

StatusOr<PartSegmentation> MaskPartSource::Segment(const SegmentationInput& input) const {
  if (input.object == nullptr || input.object->empty()) return InvalidArgumentError("mask: the object cloud is empty");
  if (input.camera == nullptr) {
    return FailedPreconditionError("mask: an affordance mask needs the camera model (use an RGB-D capture folder)");
  }
  if (mask_.empty() || mask_.channels != 1) return InvalidArgumentError("mask: the label image is empty or not single-channel");
  if (input.camera->width > 0 && (mask_.width != input.camera->width || mask_.height != input.camera->height)) {
    return InvalidArgumentError("mask: label image is " + std::to_string(mask_.width) + "x" + std::to_string(mask_.height) +
                                " but the camera image is " + std::to_string(input.camera->width) + "x" +
                                std::to_string(input.camera->height));
  }
  const Cloud& cloud = *input.object;
  // Parts in the order of their first label id, one per affordance.
  std::vector<std::string> affordances;
  std::map<std::string, int> part_of;
  for (const auto& [id, aff] : options_.labels) {
    if (id != 0 && !part_of.count(aff)) {
      part_of[aff] = static_cast<int>(affordances.size());
      affordances.push_back(aff);
    }
  }
  std::vector<int> labels(cloud.size(), -1);
  std::set<int> unknown_ids;
  size_t direct = 0;
  for (size_t i = 0; i < cloud.size(); ++i) {
    Eigen::Vector2d uv;
    if (!input.camera->Project(cloud.points[i].cast<double>(), &uv)) continue;
    const int u = static_cast<int>(std::lround(uv.x())), v = static_cast<int>(std::lround(uv.y()));
    if (u < 0 || v < 0 || u >= mask_.width || v >= mask_.height) continue;
    const int id = mask_.at(u, v);
    if (id == 0) continue;
    auto it = options_.labels.find(id);
    if (it == options_.labels.end()) {
      unknown_ids.insert(id);
      continue;
    }
    labels[i] = part_of[it->second];
    ++direct;
  }
  if (direct == 0) {
    return FailedPreconditionError("mask: no object point falls on a known affordance label (" +
                                   std::to_string(cloud.size()) + " points projected)");
  }
  // Fill unlabelled points from the nearest labelled one.
  std::vector<int> labelled;
  for (size_t i = 0; i < cloud.size(); ++i) if (labels[i] >= 0) labelled.push_back(static_cast<int>(i));
  auto xyz = internal::ToPclXyz(cloud.Subset(labelled));
  pcl::KdTreeFLANN<pcl::PointXYZ> tree;
  tree.setInputCloud(xyz);
  std::vector<int> filled = labels;
  size_t n_filled = 0;
  pcl::Indices nn(1);
  std::vector<float> d2(1);
  const double max_d2 = options_.max_fill_distance * options_.max_fill_distance;
  for (size_t i = 0; i < cloud.size(); ++i) {
    if (labels[i] >= 0) continue;
    pcl::PointXYZ q(cloud.points[i].x(), cloud.points[i].y(), cloud.points[i].z());
    if (tree.nearestKSearch(q, 1, nn, d2) == 1 && d2[0] <= max_d2) {
      filled[i] = labels[labelled[nn[0]]];
      ++n_filled;
    }
  }
  PartSegmentation seg;
  seg.source = Source();
  std::vector<int> remap(affordances.size(), -1);
  for (size_t k = 0; k < affordances.size(); ++k) {
    Part p;
    p.name = affordances[k];
    p.affordance = affordances[k];
    for (size_t i = 0; i < cloud.size(); ++i) if (filled[i] == static_cast<int>(k)) p.indices.push_back(static_cast<int>(i));
    if (p.indices.empty()) continue;
    remap[k] = static_cast<int>(seg.parts.size());
    seg.parts.push_back(std::move(p));
  }
  seg.labels.assign(cloud.size(), -1);
  for (size_t i = 0; i < cloud.size(); ++i) if (filled[i] >= 0) seg.labels[i] = remap[filled[i]];
  UpdateCentroids(cloud, &seg);
  seg.notes.push_back(std::to_string(direct) + " points labelled from the mask, " + std::to_string(n_filled) +
                      " filled from their nearest labelled neighbour, " +
                      std::to_string(cloud.size() - direct - n_filled) + " left without a part");
  if (!unknown_ids.empty()) {
    std::string ids;
    for (int id : unknown_ids) {
      if (!ids.empty()) ids += ',';
      ids += std::to_string(id);
    }
    seg.notes.push_back("ignored label ids with no affordance: " + ids);
  }
  return seg;
}

}  // namespace cage::perception
