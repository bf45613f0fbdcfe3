// Scene segmentation on PCL: plane RANSAC, Euclidean clustering, statistical outlier removal,
// normals. The plane is fitted on a voxel-downsampled copy (a 640x480 frame has ~300k points;
// RANSAC cost is iterations x points) and then refined by least squares on the full-resolution
// inliers, which is what gets the plane to within a millimetre or two of the table.
#include "cage/perception/scene.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>

#include <Eigen/Eigenvalues>
#include <pcl/features/normal_3d.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/ModelCoefficients.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/extract_clusters.h>
#include <pcl/segmentation/sac_segmentation.h>

#include "pcl_internal.h"

namespace cage::perception {
namespace {

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

std::string Num(double v, int precision = 3) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", precision, v);
  return buf;
}

// Least-squares plane through the given points (smallest-eigenvalue direction).
Plane RefinePlane(const Cloud& cloud, const std::vector<int>& idx, const Plane& initial) {
  if (idx.size() < 3) return initial;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int i : idx) mean += cloud.points[i].cast<double>();
  mean /= static_cast<double>(idx.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (int i : idx) {
    const Eigen::Vector3d d = cloud.points[i].cast<double>() - mean;
    cov += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  Eigen::Vector3d n = es.eigenvectors().col(0).normalized();
  if (n.dot(initial.normal) < 0) n = -n;
  Plane p;
  p.normal = n;
  p.d = -n.dot(mean);
  return p;
}

}  // namespace

StatusOr<Cloud> UnprojectDepth(const RgbdFrame& frame, const SceneOptions& options) {
  const DepthImage& depth = frame.depth;
  if (depth.empty() || depth.width <= 0 || depth.height <= 0 ||
      depth.millimetres.size() != static_cast<size_t>(depth.width) * depth.height) {
    return InvalidArgumentError("UnprojectDepth: the depth image is empty");
  }
  const bool color = !frame.color.empty();
  if (color && (frame.color.width != depth.width || frame.color.height != depth.height || frame.color.channels != 3)) {
    return InvalidArgumentError("UnprojectDepth: colour image " + std::to_string(frame.color.width) + "x" +
                                std::to_string(frame.color.height) + " does not match depth " +
                                std::to_string(depth.width) + "x" + std::to_string(depth.height));
  }
  if (frame.camera.intrinsics(0, 0) <= 0 || frame.camera.intrinsics(1, 1) <= 0) {
    return InvalidArgumentError("UnprojectDepth: camera intrinsics have no focal length");
  }
  Cloud cloud;
  cloud.points.reserve(depth.millimetres.size());
  for (int v = 0; v < depth.height; ++v) {
    for (int u = 0; u < depth.width; ++u) {
      const uint16_t mm = depth.at(u, v);
      if (mm == 0) continue;
      const double z = mm * 1e-3;
      if (z < options.min_depth || z > options.max_depth) continue;
      cloud.points.push_back(frame.camera.Unproject(u, v, z).cast<float>());
      cloud.pixels.push_back(v * depth.width + u);
      if (color) cloud.rgb.push_back({frame.color.at(u, v, 2), frame.color.at(u, v, 1), frame.color.at(u, v, 0)});
    }
  }
  if (cloud.empty()) {
    return InvalidArgumentError("UnprojectDepth: no depth reading within [" + Num(options.min_depth, 2) + ", " +
                                Num(options.max_depth, 2) + "] m");
  }
  return cloud;
}

StatusOr<Plane> FitTablePlane(const Cloud& scene, const Eigen::Vector3d& viewpoint, const SceneOptions& options,
                              size_t* inliers_out) {
  if (scene.size() < 3) return InvalidArgumentError("FitTablePlane: the cloud has fewer than 3 points");
  auto full = internal::ToPclXyz(scene);
  pcl::PointCloud<pcl::PointXYZ>::Ptr fit_cloud = full;
  if (options.plane_voxel > 0) {
    auto down = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
    pcl::VoxelGrid<pcl::PointXYZ> grid;
    grid.setInputCloud(full);
    const float leaf = static_cast<float>(options.plane_voxel);
    grid.setLeafSize(leaf, leaf, leaf);
    grid.filter(*down);
    if (down->size() >= 3) fit_cloud = down;
  }
  pcl::SACSegmentation<pcl::PointXYZ> sac;
  sac.setOptimizeCoefficients(true);
  sac.setModelType(pcl::SACMODEL_PLANE);
  sac.setMethodType(pcl::SAC_RANSAC);
  sac.setDistanceThreshold(options.plane_distance);
  sac.setMaxIterations(options.plane_iterations);
  sac.setInputCloud(fit_cloud);
  pcl::PointIndices sac_inliers;
  pcl::ModelCoefficients coeffs;
  sac.segment(sac_inliers, coeffs);
  if (coeffs.values.size() != 4 || sac_inliers.indices.empty()) {
    return FailedPreconditionError("no table plane found: RANSAC found no plane in " + std::to_string(scene.size()) +
                                   " points");
  }
  Plane plane;
  Eigen::Vector3d n(coeffs.values[0], coeffs.values[1], coeffs.values[2]);
  const double norm = n.norm();
  if (!(norm > 0)) return FailedPreconditionError("no table plane found: degenerate RANSAC model");
  plane.normal = n / norm;
  plane.d = coeffs.values[3] / norm;
  if (plane.SignedDistance(viewpoint) < 0) {
    plane.normal = -plane.normal;
    plane.d = -plane.d;
  }
  auto collect = [&](const Plane& p) {
    std::vector<int> idx;
    for (size_t i = 0; i < scene.size(); ++i) {
      if (std::abs(p.SignedDistance(scene.points[i].cast<double>())) < options.plane_distance) idx.push_back(static_cast<int>(i));
    }
    return idx;
  };
  std::vector<int> idx = collect(plane);
  plane = RefinePlane(scene, idx, plane);
  idx = collect(plane);
  const double fraction = static_cast<double>(idx.size()) / static_cast<double>(scene.size());
  if (fraction < options.min_plane_fraction) {
    return FailedPreconditionError("no table plane found: the best plane holds " + Num(100 * fraction, 1) + "% of " +
                                   std::to_string(scene.size()) + " points (need " +
                                   Num(100 * options.min_plane_fraction, 0) + "%)");
  }
  if (options.max_below_fraction < 1.0) {
    size_t below = 0;
    for (const auto& p : scene.points) below += plane.SignedDistance(p.cast<double>()) < -2 * options.plane_distance;
    const double below_fraction = static_cast<double>(below) / static_cast<double>(scene.size());
    if (below_fraction > options.max_below_fraction) {
      return FailedPreconditionError("no table plane found: the best plane has " + Num(100 * below_fraction, 1) +
                                     "% of the points below it (a table is under everything)");
    }
  }
  if (inliers_out) *inliers_out = idx.size();
  return plane;
}

StatusOr<Cloud> CleanObjectCloud(const Cloud& object, const Eigen::Vector3d& viewpoint, const SceneOptions& options,
                                 size_t* removed) {
  if (object.size() < 10) {
    return InvalidArgumentError("object cloud has only " + std::to_string(object.size()) + " points (need 10)");
  }
  auto xyz = internal::ToPclXyz(object);
  std::vector<int> keep;
  if (options.outlier_neighbours > 0) {
    pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
    sor.setInputCloud(xyz);
    sor.setMeanK(options.outlier_neighbours);
    sor.setStddevMulThresh(options.outlier_stddev);
    pcl::Indices kept;
    sor.filter(kept);
    keep.assign(kept.begin(), kept.end());
  } else {
    keep.resize(object.size());
    std::iota(keep.begin(), keep.end(), 0);
  }
  if (removed) *removed = object.size() - keep.size();
  Cloud clean = object.Subset(keep);
  if (clean.size() < 10) return InvalidArgumentError("object cloud is empty after outlier removal");

  auto cxyz = internal::ToPclXyz(clean);
  pcl::NormalEstimation<pcl::PointXYZ, pcl::Normal> ne;
  ne.setInputCloud(cxyz);
  ne.setSearchMethod(std::make_shared<pcl::search::KdTree<pcl::PointXYZ>>());
  ne.setRadiusSearch(options.normal_radius);
  ne.setViewPoint(static_cast<float>(viewpoint.x()), static_cast<float>(viewpoint.y()), static_cast<float>(viewpoint.z()));
  pcl::PointCloud<pcl::Normal> normals;
  ne.compute(normals);
  clean.normals.resize(clean.size());
  for (size_t i = 0; i < clean.size(); ++i) {
    Eigen::Vector3f n(normals[i].normal_x, normals[i].normal_y, normals[i].normal_z);
    // Points with too few neighbours get NaN normals from PCL; use the view direction instead
    // so every later stage sees finite numbers.
    if (!n.allFinite() || n.norm() < 0.5f) n = (viewpoint.cast<float>() - clean.points[i]).normalized();
    clean.normals[i] = n;
  }
  return clean;
}

StatusOr<SceneSegmentation> SegmentScene(const Cloud& scene, const Eigen::Vector3d& viewpoint,
                                         const SceneOptions& options) {
  SceneSegmentation out;
  out.scene_points = scene.size();
  auto t0 = std::chrono::steady_clock::now();
  CAGE_ASSIGN_OR_RETURN(out.table, FitTablePlane(scene, viewpoint, options, &out.plane_inliers));
  out.timings.emplace_back("table", MsSince(t0));
  t0 = std::chrono::steady_clock::now();

  std::vector<int> above;
  for (size_t i = 0; i < scene.size(); ++i) {
    const double h = out.table.SignedDistance(scene.points[i].cast<double>());
    if (h > options.min_height && h < options.max_height) above.push_back(static_cast<int>(i));
  }
  if (above.empty()) return FailedPreconditionError("nothing above the table plane: the scene holds only the table");
  const Cloud rest = scene.Subset(above);
  auto xyz = internal::ToPclXyz(rest);
  auto tree = std::make_shared<pcl::search::KdTree<pcl::PointXYZ>>();
  tree->setInputCloud(xyz);
  pcl::EuclideanClusterExtraction<pcl::PointXYZ> ec;
  ec.setClusterTolerance(options.cluster_tolerance);
  ec.setMinClusterSize(options.min_cluster_size);
  ec.setMaxClusterSize(std::numeric_limits<int>::max());
  ec.setSearchMethod(tree);
  ec.setInputCloud(xyz);
  std::vector<pcl::PointIndices> clusters;
  ec.extract(clusters);
  if (clusters.empty()) {
    return FailedPreconditionError("no object above the table: " + std::to_string(above.size()) +
                                   " points above the plane but no cluster of at least " +
                                   std::to_string(options.min_cluster_size) + " points");
  }
  // PCL returns clusters largest first; keep that order but make ties deterministic.
  std::stable_sort(clusters.begin(), clusters.end(),
                   [](const pcl::PointIndices& a, const pcl::PointIndices& b) { return a.indices.size() > b.indices.size(); });
  for (const auto& c : clusters) out.cluster_sizes.push_back(c.indices.size());
  out.chosen_cluster = 0;
  std::vector<int> chosen(clusters[0].indices.begin(), clusters[0].indices.end());
  std::sort(chosen.begin(), chosen.end());
  out.timings.emplace_back("clusters", MsSince(t0));
  t0 = std::chrono::steady_clock::now();
  CAGE_ASSIGN_OR_RETURN(out.object, CleanObjectCloud(rest.Subset(chosen), viewpoint, options, &out.outliers_removed));
  out.timings.emplace_back("outliers+normals", MsSince(t0));
  return out;
}

}  // namespace cage::perception
