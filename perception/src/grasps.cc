// Grasp candidates: CSV reader, antipodal sampler and grasp -> part assignment (PCL kd-tree).
#include "cage/perception/grasps.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>

#include <pcl/kdtree/kdtree_flann.h>

#include "cage/kg/format.h"
#include "cage/kg/input.h"
#include "grasps_internal.h"
#include "pcl_internal.h"

namespace cage::perception {

std::vector<float> Grasp::PoseVector() const {
  const Eigen::Quaterniond q(pose.linear());
  const Eigen::Vector3d t = pose.translation();
  return {static_cast<float>(t.x()), static_cast<float>(t.y()), static_cast<float>(t.z()), static_cast<float>(q.w()),
          static_cast<float>(q.x()), static_cast<float>(q.y()), static_cast<float>(q.z())};
}

StatusOr<std::vector<Grasp>> LoadGraspsCsv(const std::string& path) {
  CAGE_ASSIGN_OR_RETURN(const std::string text, kg::ReadInputFile(path, kg::InputKind::kCapture));
  std::istringstream in(text);
  std::string line;
  if (!std::getline(in, line)) return ParseError(path + ": empty file (expected header grasp_id,m00..m33)");
  if (line.rfind("grasp_id", 0) != 0) return ParseError(path + ":1: expected header starting with grasp_id");
  std::vector<Grasp> out;
  int line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    std::stringstream ss(line);
    std::string cell;
    std::vector<double> v;
    while (std::getline(ss, cell, ',')) {
      char* end = nullptr;
      const double x = std::strtod(cell.c_str(), &end);
      if (end == cell.c_str()) return ParseError(path + ":" + std::to_string(line_no) + ": not a number: '" + cell + "'");
      v.push_back(x);
    }
    if (v.size() != 17) {
      return ParseError(path + ":" + std::to_string(line_no) + ": expected 17 columns (grasp_id + 16), found " +
                        std::to_string(v.size()));
    }
    Eigen::Matrix4d m;
    for (int k = 0; k < 16; ++k) m(k / 4, k % 4) = v[1 + k];
    if (!m.allFinite()) return ParseError(path + ":" + std::to_string(line_no) + ": non-finite pose");
    Eigen::Matrix3d r = m.topLeftCorner<3, 3>();
    if ((r.transpose() * r - Eigen::Matrix3d::Identity()).norm() > 1e-2 || r.determinant() < 0 ||
        (m.row(3) - Eigen::RowVector4d(0, 0, 0, 1)).norm() > 1e-6) {
      return ParseError(path + ":" + std::to_string(line_no) + ": the 4x4 pose is not a rigid transform");
    }
    // Re-orthonormalise (the file has 8 decimals).
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(r, Eigen::ComputeFullU | Eigen::ComputeFullV);
    r = svd.matrixU() * svd.matrixV().transpose();
    Grasp g;
    g.index = static_cast<int>(v[0]);
    g.pose.linear() = r;
    g.pose.translation() = m.topRightCorner<3, 1>();
    g.source = "perception:grasps-csv";
    out.push_back(std::move(g));
  }
  if (out.empty()) return ParseError(path + ": no grasp rows");
  return out;
}

namespace internal {

Grasp SampledGrasp(const Eigen::Vector3d& p, const Eigen::Vector3d& q, const Eigen::Vector3d& up, std::string source,
                   int index) {
  const Eigen::Vector3d x = (q - p).normalized();
  Eigen::Vector3d ref = up.normalized();
  if (std::abs(ref.dot(x)) > 0.95) ref = std::abs(x.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d z = -(ref - ref.dot(x) * x).normalized();  // approach towards the object
  const Eigen::Vector3d y = z.cross(x);
  Grasp g;
  g.index = index;
  g.pose.linear().col(0) = x;
  g.pose.linear().col(1) = y;
  g.pose.linear().col(2) = z;
  g.pose.translation() = 0.5 * (p + q);
  g.width = (q - p).norm();
  g.source = std::move(source);
  return g;
}

bool FarFromAll(const std::vector<Grasp>& grasps, const Eigen::Vector3d& centre, double min_separation) {
  for (const Grasp& g : grasps)
    if ((g.centre() - centre).norm() < min_separation) return false;
  return true;
}

}  // namespace internal

StatusOr<std::vector<Grasp>> SampleAntipodalGrasps(const Cloud& object, const AntipodalOptions& options,
                                                   const Eigen::Vector3d& up, const std::optional<Eigen::Vector3d>& viewpoint) {
  if (!object.has_normals()) return FailedPreconditionError("antipodal sampler: the cloud has no normals");
  if (object.size() < 10) return FailedPreconditionError("antipodal sampler: the cloud has fewer than 10 points");
  if (options.count <= 0) return std::vector<Grasp>{};
  // A few thousand points are plenty to find contact pairs; a full-resolution cloud makes the
  // gripper-width ball searches return thousands of neighbours each.
  Cloud thin;
  if (object.size() > 4000) {
    std::vector<int> idx;
    const double step = static_cast<double>(object.size()) / 4000.0;
    for (int k = 0; k < 4000; ++k) idx.push_back(static_cast<int>(k * step));
    thin = object.Subset(idx);
  }
  const Cloud& cloud = object.size() > 4000 ? thin : object;
  auto xyz = internal::ToPclXyz(cloud);
  pcl::KdTreeFLANN<pcl::PointXYZ> tree;
  tree.setInputCloud(xyz);
  std::mt19937_64 rng(options.seed);
  std::uniform_int_distribution<size_t> pick(0, cloud.size() - 1);
  const double cos_cone = std::cos(options.friction_cone_deg * 3.14159265358979 / 180.0);
  std::vector<Grasp> out;
  pcl::Indices nn;
  std::vector<float> d2;
  for (int trial = 0; trial < options.max_trials && static_cast<int>(out.size()) < options.count; ++trial) {
    const size_t i = pick(rng);
    const Eigen::Vector3d p = cloud.points[i].cast<double>();
    const Eigen::Vector3d np = cloud.normals[i].cast<double>().normalized();
    // Partners along the normal line: search a ball centred half a gripper width inside.
    const Eigen::Vector3d probe = p - np * (options.max_width / 2);
    pcl::PointXYZ q0(static_cast<float>(probe.x()), static_cast<float>(probe.y()), static_cast<float>(probe.z()));
    if (tree.radiusSearch(q0, options.max_width / 2, nn, d2) <= 0) continue;
    double best = -1;
    int best_j = -1;
    for (size_t k = 0; k < nn.size(); k += std::max<size_t>(1, nn.size() / 200)) {
      const int j = nn[k];
      const Eigen::Vector3d q = cloud.points[j].cast<double>();
      const double w = (q - p).norm();
      if (w < options.min_width || w > options.max_width) continue;
      const Eigen::Vector3d l = (q - p) / w;
      const double a = std::abs(np.dot(l)), b = std::abs(cloud.normals[j].cast<double>().normalized().dot(l));
      const double score = std::min(a, b);
      if (score >= cos_cone && score > best) {
        best = score;
        best_j = j;
      }
    }
    if (best_j < 0) continue;
    const Eigen::Vector3d q = cloud.points[best_j].cast<double>();
    if (!internal::FarFromAll(out, 0.5 * (p + q), options.min_separation)) continue;
    out.push_back(internal::SampledGrasp(p, q, up, "perception:antipodal-sampler", static_cast<int>(out.size())));
  }
  internal::PinchReport pinch;
  if (options.pinch && static_cast<int>(out.size()) < options.count) {
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const auto& p : object.points) centroid += p.cast<double>();
    centroid /= static_cast<double>(object.size());
    Eigen::Vector3d view = viewpoint ? Eigen::Vector3d(centroid - *viewpoint) : Eigen::Vector3d(-up);
    if (view.norm() < 1e-9) view = -up;
    internal::SamplePinchGrasps(object, options, up, view.normalized(), rng, &out, &pinch);
  }
  if (out.empty()) {
    return FailedPreconditionError(
        "grasp sampler: no grasp found on the object's " + std::to_string(object.size()) +
        " points. antipodal pass: no antipodal pair within " + Fixed(options.max_width, 3) + " m in " +
        std::to_string(options.max_trials) +
        " trials (a single view sees one side of the object: its normals face the camera); " +
        (options.pinch ? pinch.ToString(options) : std::string("pinch pass off")) +
        ". Give grasp candidates (--grasps) or a wider gripper (max_width)");
  }
  return out;
}

StatusOr<double> EstimateGraspCentreOffset(const Cloud& object, const std::vector<Grasp>& grasps, double max_offset,
                                           double* median_distance) {
  if (grasps.empty()) return 0.0;
  if (object.empty()) return FailedPreconditionError("grasp centre offset: the cloud is empty");
  auto xyz = internal::ToPclXyz(object);
  pcl::KdTreeFLANN<pcl::PointXYZ> tree;
  tree.setInputCloud(xyz);
  pcl::Indices nn(1);
  std::vector<float> d2(1);
  double best = 0, best_median = std::numeric_limits<double>::infinity();
  for (double s = 0; s <= max_offset + 1e-9; s += 0.002) {
    std::vector<double> d;
    for (const Grasp& g : grasps) {
      const Eigen::Vector3d c = g.pose.translation() + s * g.pose.linear().col(2);
      pcl::PointXYZ q(static_cast<float>(c.x()), static_cast<float>(c.y()), static_cast<float>(c.z()));
      if (tree.nearestKSearch(q, 1, nn, d2) == 1) d.push_back(std::sqrt(d2[0]));
    }
    if (d.empty()) continue;
    std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
    if (d[d.size() / 2] < best_median - 1e-9) {
      best_median = d[d.size() / 2];
      best = s;
    }
  }
  if (median_distance) *median_distance = best_median;
  return best;
}

Status AssignGraspsToParts(const Cloud& object, const PartSegmentation& parts, std::vector<Grasp>* grasps,
                           double max_distance) {
  if (parts.labels.size() != object.size()) {
    return InvalidArgumentError("grasp assignment: " + std::to_string(parts.labels.size()) + " part labels for " +
                                std::to_string(object.size()) + " points");
  }
  std::vector<int> labelled;
  for (size_t i = 0; i < object.size(); ++i) if (parts.labels[i] >= 0) labelled.push_back(static_cast<int>(i));
  if (labelled.empty()) return FailedPreconditionError("grasp assignment: no object point belongs to a part");
  auto xyz = internal::ToPclXyz(object.Subset(labelled));
  pcl::KdTreeFLANN<pcl::PointXYZ> tree;
  tree.setInputCloud(xyz);
  pcl::Indices nn(1);
  std::vector<float> d2(1);
  for (Grasp& g : *grasps) {
    g.part = -1;
    g.part_distance = -1;
    const Eigen::Vector3d c = g.centre();
    if (!c.allFinite()) continue;
    pcl::PointXYZ q(static_cast<float>(c.x()), static_cast<float>(c.y()), static_cast<float>(c.z()));
    if (tree.nearestKSearch(q, 1, nn, d2) != 1) continue;
    const double d = std::sqrt(d2[0]);
    if (d > max_distance) continue;
    g.part = parts.labels[labelled[nn[0]]];
    g.part_distance = d;
  }
  return Status::Ok();
}

}  // namespace cage::perception
