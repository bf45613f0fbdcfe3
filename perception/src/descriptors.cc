// VF baseline descriptors: ESF and RANSAC primitive resemblance on PCL, PCA with Eigen, image
// patch histograms with OpenCV. Layout and definitions: descriptors.h.
#include "cage/perception/descriptors.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <Eigen/Eigenvalues>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <pcl/common/centroid.h>
#include <pcl/common/distances.h>
#include <pcl/features/esf.h>
#include <pcl/ModelCoefficients.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/segmentation/sac_segmentation.h>

#include "pcl_internal.h"

namespace cage::perception {
namespace {

// At most `max_points` points, taken at a fixed stride (deterministic).
Cloud Thin(const Cloud& c, size_t max_points) {
  if (c.size() <= max_points) return c;
  std::vector<int> idx;
  const double step = static_cast<double>(c.size()) / static_cast<double>(max_points);
  for (size_t k = 0; k < max_points; ++k) idx.push_back(static_cast<int>(k * step));
  return c.Subset(idx);
}

// Adds `value` to a histogram of `bins` over [lo, hi] (values outside are clamped).
void Vote(std::vector<double>& hist, double value, double lo, double hi) {
  const int n = static_cast<int>(hist.size());
  int b = static_cast<int>(std::floor((value - lo) / (hi - lo) * n));
  hist[std::clamp(b, 0, n - 1)] += 1.0;
}

void Normalise(std::vector<double>& hist) {
  double s = 0;
  for (double v : hist) s += v;
  if (s > 0) for (double& v : hist) v /= s;
}

double SacInlierFraction(const Cloud& cloud, pcl::SacModel model, const DescriptorOptions& options) {
  if (cloud.size() < 20) return 0.0;
  auto xyz = internal::ToPclXyz(cloud);
  pcl::PointIndices inliers;
  pcl::ModelCoefficients coeffs;
  if (model == pcl::SACMODEL_CYLINDER) {
    if (!cloud.has_normals()) return 0.0;
    pcl::SACSegmentationFromNormals<pcl::PointXYZ, pcl::Normal> sac;
    sac.setModelType(pcl::SACMODEL_CYLINDER);
    sac.setMethodType(pcl::SAC_RANSAC);
    sac.setNormalDistanceWeight(0.1);
    sac.setDistanceThreshold(options.sac_distance);
    sac.setMaxIterations(options.sac_iterations);
    sac.setRadiusLimits(0.005, 0.25);
    sac.setInputCloud(xyz);
    sac.setInputNormals(internal::ToPclNormals(cloud));
    sac.segment(inliers, coeffs);
  } else {
    pcl::SACSegmentation<pcl::PointXYZ> sac;
    sac.setModelType(pcl::SACMODEL_SPHERE);
    sac.setMethodType(pcl::SAC_RANSAC);
    sac.setDistanceThreshold(options.sac_distance);
    sac.setMaxIterations(options.sac_iterations);
    sac.setRadiusLimits(0.01, 0.3);
    sac.setInputCloud(xyz);
    sac.segment(inliers, coeffs);
  }
  return static_cast<double>(inliers.indices.size()) / static_cast<double>(cloud.size());
}

// PCL's ESF (pcl/features/impl/esf.hpp) fits the cloud into a sphere of radius 32 and draws
// random point triples until 20000 of them span a triangle with Heron's s(s-a)(s-b)(s-c)
// > 0.001. A cloud whose points are coincident or (nearly) collinear never gets there, and the
// call never returns (found by tests/robustness). So first estimate, in the same frame and with
// our own seeded sampler, how many triples qualify, and refuse the cloud when almost none do:
// with at least 1% qualifying, PCL needs at most about 2 million draws.
Status CheckEsfCanSample(const pcl::PointCloud<pcl::PointXYZ>& xyz) {
  // The same float arithmetic as PCL's scale_points_unit_sphere: coordinates near 1e38 make the
  // distances overflow there (scale 0, every point at the origin), not only here.
  Eigen::Vector4f centroid;
  pcl::compute3DCentroid(xyz, centroid);
  pcl::PointCloud<pcl::PointXYZ> local;
  pcl::demeanPointCloud(xyz, centroid, local);
  const pcl::PointXYZ origin(0, 0, 0);
  float radius = 0;
  for (const auto& p : local) radius = std::max(radius, pcl::euclideanDistance(origin, p));
  const float scale = 1.0f / radius * 32.0f;
  if (!(radius > 0) || !std::isfinite(radius) || !(scale > 0) || !std::isfinite(scale))
    return InvalidArgumentError("ESF: the cloud's extent is zero or beyond float range; no shape to describe");
  for (auto& p : local) p.getVector3fMap() *= scale;
  const size_t n = local.size();
  constexpr int kDraws = 4000, kNeeded = kDraws / 100;
  std::mt19937_64 rng(0xE5F);
  std::uniform_int_distribution<size_t> pick(0, n - 1);
  int qualifying = 0;
  for (int k = 0; k < kDraws && qualifying < kNeeded; ++k) {
    const size_t i = pick(rng), j = pick(rng), l = pick(rng);
    if (i == j || i == l || j == l) continue;
    const Eigen::Vector3f p1 = local[i].getVector3fMap(), p2 = local[j].getVector3fMap(), p3 = local[l].getVector3fMap();
    const float a = (p2 - p1).norm(), b = (p3 - p1).norm(), c = (p2 - p3).norm(), h = (a + b + c) * 0.5f;
    if (h * (h - a) * (h - b) * (h - c) > 0.001f) ++qualifying;
  }
  if (qualifying < kNeeded)
    return InvalidArgumentError("ESF: the cloud is degenerate: " + std::to_string(qualifying) + " of " +
                                std::to_string(kDraws) +
                                " random point triples span a triangle (the points are collinear or nearly coincident)");
  return Status::Ok();
}

}  // namespace

StatusOr<std::array<float, kEsfSize>> ComputeEsf(const Cloud& object) {
  if (object.size() < 3) return InvalidArgumentError("ESF: the cloud has fewer than 3 points");
  auto xyz = internal::ToPclXyz(object);
  CAGE_RETURN_IF_ERROR(CheckEsfCanSample(*xyz));
  pcl::ESFEstimation<pcl::PointXYZ, pcl::ESFSignature640> esf;
  esf.setInputCloud(xyz);
  pcl::PointCloud<pcl::ESFSignature640> out;
  try {
    esf.compute(out);
  } catch (const std::exception& e) {
    return InternalError(std::string("ESF failed: ") + e.what());
  }
  if (out.size() != 1) return InternalError("ESF returned no signature");
  std::array<float, kEsfSize> h{};
  for (size_t k = 0; k < kEsfSize; ++k) {
    h[k] = out[0].histogram[k];
    if (!std::isfinite(h[k])) return InternalError("ESF returned a non-finite bin");
  }
  return h;
}

ObjectFrame ComputeObjectFrame(const Cloud& object, const Eigen::Vector3d& up) {
  ObjectFrame f;
  f.up = up.normalized();
  if (object.empty()) return f;
  for (const auto& p : object.points) f.centroid += p.cast<double>();
  f.centroid /= static_cast<double>(object.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : object.points) {
    const Eigen::Vector3d d = p.cast<double>() - f.centroid;
    cov += d * d.transpose();
  }
  cov /= static_cast<double>(object.size());
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  // Largest variance first; signs fixed so the result is deterministic: the long axis points
  // towards its longer tail (a handle), the last axis has a non-negative up component.
  for (int k = 0; k < 3; ++k) {
    f.axes.col(k) = es.eigenvectors().col(2 - k);
    f.eigenvalues(k) = std::max(0.0, es.eigenvalues()(2 - k));
  }
  double lo = 1e9, hi = -1e9;
  for (const auto& p : object.points) {
    const double t = (p.cast<double>() - f.centroid).dot(f.axes.col(0));
    lo = std::min(lo, t);
    hi = std::max(hi, t);
  }
  if (hi < -lo) f.axes.col(0) = -f.axes.col(0);
  if (f.axes.col(2).dot(f.up) < 0) f.axes.col(2) = -f.axes.col(2);
  f.axes.col(1) = f.axes.col(2).cross(f.axes.col(0));
  Eigen::Vector3d mn = Eigen::Vector3d::Constant(1e9), mx = Eigen::Vector3d::Constant(-1e9);
  f.top = -1e9;
  for (const auto& p : object.points) {
    const Eigen::Vector3d l = f.axes.transpose() * (p.cast<double>() - f.centroid);
    mn = mn.cwiseMin(l);
    mx = mx.cwiseMax(l);
    f.top = std::max(f.top, p.cast<double>().dot(f.up));
  }
  f.extent = mx - mn;

  // The SG14000 layout frame: up, and the principal directions of the cloud in the table plane.
  Eigen::Vector3d u1 = f.up.unitOrthogonal();
  Eigen::Vector3d u2 = f.up.cross(u1);
  Eigen::Matrix2d cov2 = Eigen::Matrix2d::Zero();
  for (const auto& p : object.points) {
    const Eigen::Vector3d d = p.cast<double>() - f.centroid;
    const Eigen::Vector2d q(d.dot(u1), d.dot(u2));
    cov2 += q * q.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es2(cov2);
  const Eigen::Vector2d major = es2.eigenvectors().col(1);
  Eigen::Vector3d h1 = (major.x() * u1 + major.y() * u2).normalized();
  // Deterministic sign: the largest component positive.
  int big = 0;
  h1.cwiseAbs().maxCoeff(&big);
  if (h1(big) < 0) h1 = -h1;
  const Eigen::Vector3d h2 = f.up.cross(h1);
  Eigen::Matrix3d frame3;
  frame3 << h1, h2, f.up;
  Eigen::Vector3d lo3 = Eigen::Vector3d::Constant(1e9), hi3 = Eigen::Vector3d::Constant(-1e9);
  for (const auto& p : object.points) {
    const Eigen::Vector3d l = frame3.transpose() * p.cast<double>();
    lo3 = lo3.cwiseMin(l);
    hi3 = hi3.cwiseMax(l);
  }
  const Eigen::Vector3d ext3 = hi3 - lo3, mid3 = (hi3 + lo3) / 2;
  int order[3] = {0, 1, 2};
  std::stable_sort(order, order + 3, [&](int a, int b) { return ext3(a) > ext3(b); });
  for (int k = 0; k < 3; ++k) {
    f.layout_axes.col(k) = frame3.col(order[k]);
    f.layout_extent(k) = ext3(order[k]);
    if (order[k] == 2) f.layout_vertical = k;
  }
  f.layout_centre = frame3 * mid3;
  return f;
}

std::vector<float> ObjectDescriptor(const Cloud& object, const ObjectFrame& frame, const PartSegmentation& parts,
                                    const std::array<float, kEsfSize>& esf, const DescriptorOptions& options) {
  std::vector<float> d;
  d.reserve(kObjectDescriptorSize);
  const Cloud thin = Thin(object, 3000);
  d.push_back(static_cast<float>(SacInlierFraction(thin, pcl::SACMODEL_SPHERE, options)));
  d.push_back(static_cast<float>(SacInlierFraction(thin, pcl::SACMODEL_CYLINDER, options)));
  const double longest = std::max(frame.layout_extent(0), 1e-12);
  d.push_back(static_cast<float>(frame.layout_extent(1) / longest));
  d.push_back(static_cast<float>(frame.layout_extent(2) / longest));
  d.push_back(static_cast<float>(frame.layout_extent.prod() * 1e6));  // m^3 -> cm^3
  bool opening = false;
  for (const Part& p : parts.parts) opening |= p.affordance == "contain" || p.affordance == "opening";
  d.push_back(opening ? 1.0f : 0.0f);
  double sum = 0;
  for (float v : esf) sum += v;
  for (float v : esf) d.push_back(sum > 0 ? static_cast<float>(v / sum) : 0.0f);
  return d;
}

std::vector<float> GraspDescriptor(const Grasp& grasp, const Cloud& object, const ObjectFrame& frame, bool has_opening,
                                   const Image* color, const CameraModel* camera, const DescriptorOptions& options) {
  std::vector<float> d;
  d.reserve(kGraspDescriptorSize);
  const Eigen::Vector3d c = grasp.centre();
  for (int k = 0; k < 3; ++k) {
    const double e = frame.layout_extent(k) > 1e-9 ? frame.layout_extent(k) : 1.0;
    d.push_back(static_cast<float>((c - frame.layout_centre).dot(frame.layout_axes.col(k)) / e));
  }
  const Eigen::Vector3d approach = grasp.pose.linear().col(2);
  d.push_back(has_opening ? static_cast<float>(approach.dot(-frame.up)) : 0.0f);
  d.push_back(has_opening ? static_cast<float>(frame.top - c.dot(frame.up)) : 0.0f);

  std::vector<double> intensity(25, 0), grad1(25, 0), grad2(25, 0), hue(15, 0);
  bool from_image = false;
  if (color != nullptr && camera != nullptr && !color->empty() && color->channels == 3) {
    Eigen::Vector2d uv;
    if (camera->Project(c, &uv)) {
      const int u = static_cast<int>(std::lround(uv.x())), v = static_cast<int>(std::lround(uv.y()));
      const int h = options.patch_half_size;
      const int u0 = std::max(0, u - h), v0 = std::max(0, v - h);
      const int u1 = std::min(color->width, u + h + 1), v1 = std::min(color->height, v + h + 1);
      if (u1 - u0 >= 3 && v1 - v0 >= 3) {
        from_image = true;
        const cv::Mat img(color->height, color->width, CV_8UC3, const_cast<uint8_t*>(color->data.data()));
        const cv::Mat patch = img(cv::Rect(u0, v0, u1 - u0, v1 - v0));
        cv::Mat grey, grey_f, gx, gy, lap, hsv;
        cv::cvtColor(patch, grey, cv::COLOR_BGR2GRAY);
        grey.convertTo(grey_f, CV_32F, 1.0 / 255.0);
        cv::Sobel(grey_f, gx, CV_32F, 1, 0, 3);
        cv::Sobel(grey_f, gy, CV_32F, 0, 1, 3);
        cv::Laplacian(grey_f, lap, CV_32F, 3);
        cv::cvtColor(patch, hsv, cv::COLOR_BGR2HSV);
        for (int y = 0; y < patch.rows; ++y) {
          for (int x = 0; x < patch.cols; ++x) {
            Vote(intensity, grey.at<uint8_t>(y, x), 0, 256);
            const float mx = gx.at<float>(y, x), my = gy.at<float>(y, x);
            Vote(grad1, std::sqrt(mx * mx + my * my), 0, 1.0);
            Vote(grad2, std::abs(lap.at<float>(y, x)), 0, 2.0);
            Vote(hue, hsv.at<cv::Vec3b>(y, x)[0], 0, 180);
          }
        }
      }
    }
  }
  if (!from_image) {
    // No image: the colours of the object points near the grasp centre stand in for the patch
    // (no spatial layout, so the gradient histograms hold everything in bin 0).
    const double r2 = options.patch_radius * options.patch_radius;
    for (size_t i = 0; i < object.size(); ++i) {
      if ((object.points[i].cast<double>() - c).squaredNorm() > r2) continue;
      const auto rgb = object.has_rgb() ? object.rgb[i] : std::array<uint8_t, 3>{128, 128, 128};
      cv::Mat px(1, 1, CV_8UC3, cv::Scalar(rgb[2], rgb[1], rgb[0])), hsv;
      cv::cvtColor(px, hsv, cv::COLOR_BGR2HSV);
      Vote(intensity, 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2], 0, 256);
      Vote(grad1, 0, 0, 1);
      Vote(grad2, 0, 0, 2);
      Vote(hue, hsv.at<cv::Vec3b>(0, 0)[0], 0, 180);
    }
  }
  for (auto* h : {&intensity, &grad1, &grad2, &hue}) {
    Normalise(*h);
    for (double v : *h) d.push_back(static_cast<float>(v));
  }
  double mean = 0, var = 0, entropy = 0;
  for (size_t k = 0; k < hue.size(); ++k) mean += (k + 1) * hue[k];
  for (size_t k = 0; k < hue.size(); ++k) {
    var += (k + 1 - mean) * (k + 1 - mean) * hue[k];
    if (hue[k] > 0) entropy -= hue[k] * std::log(hue[k]);
  }
  d.push_back(static_cast<float>(mean));
  d.push_back(static_cast<float>(var));
  d.push_back(static_cast<float>(entropy));
  return d;
}

}  // namespace cage::perception
