// The pinch pass of the grasp sampler (grasps.h): grasps across the visible surface, from an
// edge of the object's silhouette to the opposite edge. A single view sees one side of a thin
// flat object: there is no pair of opposing surface normals to close on, but its outline is
// there, and a parallel gripper closing on two opposite edges of it holds it (a spatula's blade
// or handle, a pan's handle seen from above). OpenCV does the image work: the silhouette is a
// binary image of the projected points, closed, and its contours are the edges.
#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "cage/kg/format.h"
#include "grasps_internal.h"

namespace cage::perception::internal {
namespace {

constexpr int kMargin = 3;         // pixels around the projected points
constexpr int kTangentSpan = 3;    // contour points each side for an edge's direction
constexpr int kStraightSpan = 6;   // ... and for checking that the edge runs straight there
constexpr int kMinContour = 8;     // shorter contours (specks) are not edges
constexpr int kLiftRadius = 3;     // pixels searched for an object point under an edge pixel

struct EdgePoint {
  cv::Point pixel;
  Eigen::Vector2d inward;  // unit, into the silhouette
};

}  // namespace

std::string PinchReport::ToString(const AntipodalOptions& options) const {
  return "pinch pass: " + std::to_string(edge_points) + " edge points of the silhouette, " + std::to_string(trials) +
         " tried: " + std::to_string(too_wide) + " wider than " + Fixed(options.max_width, 3) + " m, " +
         std::to_string(too_narrow) + " narrower than " + Fixed(options.min_width, 3) + " m, " +
         std::to_string(not_facing) + " without an opposite edge facing back, " + std::to_string(too_close) +
         " too close to another grasp";
}

void SamplePinchGrasps(const Cloud& object, const AntipodalOptions& options, const Eigen::Vector3d& up,
                       const Eigen::Vector3d& view, std::mt19937_64& rng, std::vector<Grasp>* grasps,
                       PinchReport* report) {
  if (object.empty() || options.pinch_pixel <= 0) return;
  // The image plane: e1 is "up" in the image (the world's up seen by the camera), e2 across.
  Eigen::Vector3d e1 = up - up.dot(view) * view;
  if (e1.norm() < 1e-3) e1 = Eigen::Vector3d::UnitX() - view.x() * view;  // looking straight down
  e1.normalize();
  const Eigen::Vector3d e2 = view.cross(e1);
  const double px = options.pinch_pixel;
  double umin = std::numeric_limits<double>::infinity(), umax = -umin, wmin = umin, wmax = -umin;
  std::vector<Eigen::Vector2d> uv(object.size());
  for (size_t i = 0; i < object.size(); ++i) {
    const Eigen::Vector3d p = object.points[i].cast<double>();
    uv[i] = {p.dot(e2), p.dot(e1)};
    umin = std::min(umin, uv[i].x()), umax = std::max(umax, uv[i].x());
    wmin = std::min(wmin, uv[i].y()), wmax = std::max(wmax, uv[i].y());
  }
  // Compared as doubles before the cast: (umax - umin) / px of a far point does not fit an int
  // (a point at 1e30 made cols negative and cv::Mat abort).
  const double ucells = (umax - umin) / px, wcells = (wmax - wmin) / px;
  if (!(ucells < 4096) || !(wcells < 4096)) return;  // an object metres across: no gripper pinches it
  const int cols = static_cast<int>(ucells) + 2 * kMargin + 1;
  const int rows = static_cast<int>(wcells) + 2 * kMargin + 1;
  auto pixel_of = [&](const Eigen::Vector2d& q) {
    return cv::Point(static_cast<int>((q.x() - umin) / px) + kMargin, static_cast<int>((wmax - q.y()) / px) + kMargin);
  };
  // Per pixel the front-most point (smallest depth along the view): what the edge lifts to.
  cv::Mat front(rows, cols, CV_32S, cv::Scalar(-1));
  std::vector<double> depth(object.size());
  for (size_t i = 0; i < object.size(); ++i) {
    depth[i] = object.points[i].cast<double>().dot(view);
    const cv::Point c = pixel_of(uv[i]);
    int& at = front.at<int>(c);
    if (at < 0 || depth[i] < depth[at]) at = static_cast<int>(i);
  }
  cv::Mat mask = front >= 0;  // CV_8U, 255 where a point projects
  // Gaps between the points (a sparse or glossy surface) are not edges.
  cv::morphologyEx(mask, mask, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(3, 3)));
  std::vector<std::vector<cv::Point>> contours;
  cv::findContours(mask.clone(), contours, cv::RETR_LIST, cv::CHAIN_APPROX_NONE);

  auto inside = [&](cv::Point c) { return c.x >= 0 && c.y >= 0 && c.x < cols && c.y < rows && mask.at<uint8_t>(c) != 0; };
  std::vector<EdgePoint> edges;
  cv::Mat edge_at(rows, cols, CV_32S, cv::Scalar(-1));
  for (const auto& contour : contours) {
    const int n = static_cast<int>(contour.size());
    if (n < kMinContour) continue;
    auto tangent = [&](int i, int span) {
      const cv::Point a = contour[(i + n - span) % n], b = contour[(i + span) % n];
      return Eigen::Vector2d(b.x - a.x, b.y - a.y);
    };
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector2d t = tangent(i, kTangentSpan), t_long = tangent(i, kStraightSpan);
      if (t.norm() < 1e-9 || t_long.norm() < 1e-9) continue;
      // A corner (the edge turns within a few pixels) gives the fingers nothing to close on.
      if (t.normalized().dot(t_long.normalized()) < std::cos(options.friction_cone_deg * 3.14159265358979 / 180.0)) continue;
      Eigen::Vector2d normal(-t.y(), t.x());
      normal.normalize();
      auto probe = [&](const Eigen::Vector2d& d) {
        return inside(cv::Point(static_cast<int>(std::lround(contour[i].x + 2 * d.x())),
                                static_cast<int>(std::lround(contour[i].y + 2 * d.y()))));
      };
      const bool plus = probe(normal), minus = probe(-normal);
      if (plus == minus) continue;  // a one-pixel sliver or a corner: no inward side
      edge_at.at<int>(contour[i]) = static_cast<int>(edges.size());
      edges.push_back({contour[i], plus ? normal : Eigen::Vector2d(-normal)});
    }
  }
  report->edge_points = edges.size();
  if (edges.empty()) return;

  // The object point under a pixel (or near it: the closing filled some pixels).
  auto lift = [&](cv::Point c, Eigen::Vector3d* out) {
    for (int r = 0; r <= kLiftRadius; ++r)
      for (int dy = -r; dy <= r; ++dy)
        for (int dx = -r; dx <= r; ++dx) {
          if (std::max(std::abs(dx), std::abs(dy)) != r) continue;
          const cv::Point q(c.x + dx, c.y + dy);
          if (q.x < 0 || q.y < 0 || q.x >= cols || q.y >= rows) continue;
          const int i = front.at<int>(q);
          if (i >= 0) {
            *out = object.points[i].cast<double>();
            return true;
          }
        }
    return false;
  };
  const double cos_cone = std::cos(options.friction_cone_deg * 3.14159265358979 / 180.0);
  const double max_steps = options.max_width / px + 2 * kLiftRadius;
  const double cone = options.friction_cone_deg * 3.14159265358979 / 180.0;
  std::uniform_int_distribution<size_t> pick(0, edges.size() - 1);
  std::uniform_real_distribution<double> tilt(-cone, cone);
  for (int trial = 0; trial < options.max_trials && static_cast<int>(grasps->size()) < options.count; ++trial) {
    ++report->trials;
    const EdgePoint& a = edges[pick(rng)];
    // Across the silhouette, within the friction cone of the edge's inward normal (a different
    // line each trial), to where it leaves the object.
    const double angle = tilt(rng);
    const Eigen::Vector2d dir(std::cos(angle) * a.inward.x() - std::sin(angle) * a.inward.y(),
                              std::sin(angle) * a.inward.x() + std::cos(angle) * a.inward.y());
    cv::Point last = a.pixel;
    bool left = false;
    for (double s = 0.5; s <= max_steps; s += 0.5) {
      const cv::Point c(static_cast<int>(std::lround(a.pixel.x + s * dir.x())),
                        static_cast<int>(std::lround(a.pixel.y + s * dir.y())));
      if (!inside(c)) {
        left = true;
        break;
      }
      last = c;
    }
    if (!left) {
      ++report->too_wide;
      continue;
    }
    // The exit must be an edge whose inward normal points back along the line.
    int b_index = -1;
    double best = std::numeric_limits<double>::infinity();
    for (int dy = -2; dy <= 2; ++dy)
      for (int dx = -2; dx <= 2; ++dx) {
        const cv::Point q(last.x + dx, last.y + dy);
        if (q.x < 0 || q.y < 0 || q.x >= cols || q.y >= rows) continue;
        const int e = edge_at.at<int>(q);
        if (e >= 0 && dx * dx + dy * dy < best) best = dx * dx + dy * dy, b_index = e;
      }
    if (b_index < 0 || edges[b_index].inward.dot(dir) > -cos_cone) {
      ++report->not_facing;
      continue;
    }
    Eigen::Vector3d p, q;
    if (!lift(a.pixel, &p) || !lift(edges[b_index].pixel, &q)) {
      ++report->not_facing;
      continue;
    }
    const double width = (q - p).norm();
    if (width > options.max_width) {
      ++report->too_wide;
      continue;
    }
    if (width < options.min_width) {
      ++report->too_narrow;
      continue;
    }
    if (!FarFromAll(*grasps, 0.5 * (p + q), options.min_separation)) {
      ++report->too_close;
      continue;
    }
    grasps->push_back(SampledGrasp(p, q, up, "perception:pinch-sampler", static_cast<int>(grasps->size())));
    ++report->accepted;
  }
}

}  // namespace cage::perception::internal
