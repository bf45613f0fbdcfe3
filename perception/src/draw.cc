// Drawings for a human check: parts as coloured overlays, grasps as markers in their part's
// colour, a legend. OpenCV does the raster work.
#include <algorithm>
#include <cmath>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "cage/kg/format.h"
#include "cage/perception/pipeline.h"
#include "library_errors_internal.h"

namespace cage::perception {

std::array<uint8_t, 3> PartColor(int k) {
  static const std::array<uint8_t, 3> kColors[] = {
      {40, 200, 40}, {0, 140, 255}, {255, 60, 200}, {0, 230, 230}, {255, 200, 0}, {180, 80, 255}, {80, 80, 255}};
  if (k < 0) return {160, 160, 160};
  return kColors[k % 7];
}

namespace {

StatusOr<Image> Draw(const PerceivedObject& o, const PerceptionInput& input, const RankingDrawing* ranking) {
  cv::Mat canvas;
  // Projection of a world point into the canvas.
  std::function<bool(const Eigen::Vector3d&, cv::Point2d*)> project;
  const bool image_view = input.frame.has_value() && o.camera.has_value();
  if (image_view) {
    const RgbdFrame& f = *input.frame;
    if (!f.color.empty()) {
      canvas = cv::Mat(f.color.height, f.color.width, CV_8UC3, const_cast<uint8_t*>(f.color.data.data())).clone();
    } else {
      canvas = cv::Mat(f.depth.height, f.depth.width, CV_8UC3, cv::Scalar(30, 30, 30));
    }
    const CameraModel cam = *o.camera;
    project = [cam](const Eigen::Vector3d& p, cv::Point2d* q) {
      Eigen::Vector2d uv;
      if (!cam.Project(p, &uv)) return false;
      *q = cv::Point2d(uv.x(), uv.y());
      return true;
    };
  } else {
    // Top-down orthographic view of the object along the table normal.
    canvas = cv::Mat(480, 640, CV_8UC3, cv::Scalar(30, 30, 30));
    const Eigen::Vector3d ez = o.table.normal.normalized();
    Eigen::Vector3d ex = (Eigen::Vector3d::UnitX() - Eigen::Vector3d::UnitX().dot(ez) * ez);
    if (ex.norm() < 1e-3) ex = Eigen::Vector3d::UnitY() - Eigen::Vector3d::UnitY().dot(ez) * ez;
    ex.normalize();
    const Eigen::Vector3d ey = ez.cross(ex);
    double x0 = 1e9, x1 = -1e9, y0 = 1e9, y1 = -1e9;
    for (const auto& p : o.object.points) {
      const double x = p.cast<double>().dot(ex), y = p.cast<double>().dot(ey);
      x0 = std::min(x0, x); x1 = std::max(x1, x); y0 = std::min(y0, y); y1 = std::max(y1, y);
    }
    const double scale = std::min(560.0 / std::max(1e-6, y1 - y0), 400.0 / std::max(1e-6, x1 - x0));
    project = [=](const Eigen::Vector3d& p, cv::Point2d* q) {
      // image right = -ey, image up = +ex (world x away from the captures' camera)
      *q = cv::Point2d(600 - (p.dot(ey) - y0) * scale, 440 - (p.dot(ex) - x0) * scale);
      return true;
    };
  }
  cv::Mat overlay = canvas.clone();
  for (size_t i = 0; i < o.object.size(); ++i) {
    cv::Point2d q;
    if (!project(o.object.points[i].cast<double>(), &q)) continue;
    const auto c = PartColor(i < o.parts.labels.size() ? o.parts.labels[i] : -1);
    const int u = static_cast<int>(std::lround(q.x)), v = static_cast<int>(std::lround(q.y));
    if (u < 0 || v < 0 || u >= overlay.cols || v >= overlay.rows) continue;
    if (image_view) {
      overlay.at<cv::Vec3b>(v, u) = cv::Vec3b(c[0], c[1], c[2]);
    } else {
      cv::circle(overlay, cv::Point(u, v), 1, cv::Scalar(c[0], c[1], c[2]), cv::FILLED);
    }
  }
  cv::addWeighted(overlay, 0.8, canvas, 0.2, 0, canvas);
  std::vector<int> per_part(o.parts.parts.size(), 0);
  for (const Grasp& g : o.grasps)
    if (g.part >= 0 && g.part < static_cast<int>(per_part.size())) ++per_part[g.part];
  // The closing line of a grasp (between the fingers) in the canvas.
  auto closing = [&](const Grasp& g, cv::Point2d* a, cv::Point2d* b) {
    const Eigen::Vector3d x = g.pose.linear().col(0) * (g.width > 0 ? g.width / 2 : 0.02);
    return project(g.centre() - x, a) && project(g.centre() + x, b);
  };
  if (ranking == nullptr) {
    for (const Grasp& g : o.grasps) {
      cv::Point2d q, a, b;
      if (!project(g.centre(), &q)) continue;
      const auto c = PartColor(g.part);
      if (closing(g, &a, &b)) cv::line(canvas, a, b, cv::Scalar(c[0], c[1], c[2]), 1, cv::LINE_AA);
      cv::circle(canvas, q, 3, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
      cv::circle(canvas, q, 2, cv::Scalar(c[0], c[1], c[2]), cv::FILLED, cv::LINE_AA);
    }
  } else {
    // Worst first, so that the best is drawn on top.
    for (auto it = ranking->marks.rbegin(); it != ranking->marks.rend(); ++it) {
      if (it->grasp < 0 || it->grasp >= static_cast<int>(o.grasps.size())) continue;
      const Grasp& g = o.grasps[it->grasp];
      cv::Point2d q, a, b;
      if (!project(g.centre(), &q)) continue;
      const bool below = ranking->rejected || it->p_suitable < ranking->reject_threshold;
      const double p = std::clamp(it->p_suitable, 0.0, 1.0);
      const cv::Scalar colour = below ? cv::Scalar(150, 150, 150) : cv::Scalar(0, 255 * p, 255 * (1 - p));  // BGR
      const bool best = it->rank == 1 && !ranking->rejected;
      if (closing(g, &a, &b)) cv::line(canvas, a, b, colour, best ? 3 : 1, cv::LINE_AA);
      if (below) {
        const cv::Point2d d(4, 4), e(4, -4);
        cv::line(canvas, q - d, q + d, colour, 2, cv::LINE_AA);
        cv::line(canvas, q - e, q + e, colour, 2, cv::LINE_AA);
      } else {
        cv::circle(canvas, q, best ? 5 : 3, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
        cv::circle(canvas, q, best ? 4 : 2, colour, cv::FILLED, cv::LINE_AA);
      }
      if (best) cv::circle(canvas, q, 11, cv::Scalar(255, 255, 255), 2, cv::LINE_AA);
      if (it->rank <= 5 && !below) {
        cv::putText(canvas, std::to_string(it->rank), q + cv::Point2d(7, -7), cv::FONT_HERSHEY_SIMPLEX, best ? 0.6 : 0.4,
                    cv::Scalar(255, 255, 255), best ? 2 : 1, cv::LINE_AA);
      }
    }
  }
  // Legend.
  int y = 20;
  const std::string title = (o.object_class.empty() ? std::string("object") : o.object_class) + ": " +
                            std::to_string(o.object.size()) + " points, " + std::to_string(o.grasps.size()) + " grasps";
  const int ranking_lines = ranking ? 2 : 0;
  cv::rectangle(canvas, cv::Rect(4, 4, ranking ? 420 : 330, 22 + 20 * static_cast<int>(o.parts.parts.size() + ranking_lines)),
                cv::Scalar(0, 0, 0), cv::FILLED);
  cv::putText(canvas, title, cv::Point(10, y), cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  for (size_t k = 0; k < o.parts.parts.size(); ++k) {
    y += 20;
    const auto c = PartColor(static_cast<int>(k));
    const Part& p = o.parts.parts[k];
    cv::circle(canvas, cv::Point(16, y - 4), 6, cv::Scalar(c[0], c[1], c[2]), cv::FILLED);
    cv::putText(canvas, p.name + " (" + p.affordance + "): " + std::to_string(p.indices.size()) + " pts, " +
                            std::to_string(per_part[k]) + " grasps",
                cv::Point(28, y), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  }
  if (ranking) {
    size_t below = 0;
    for (const GraspRankMark& m : ranking->marks) below += ranking->rejected || m.p_suitable < ranking->reject_threshold;
    y += 20;
    const std::string head =
        ranking->rejected || ranking->marks.empty()
            ? "REJECTED for " + ranking->title + ": no grasp reaches p(suitable) " + Fixed(ranking->reject_threshold, 2)
            : "ranked for " + ranking->title + ": best #1 p(suitable) " + Fixed(ranking->marks.front().p_suitable, 2);
    cv::putText(canvas, head, cv::Point(10, y), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                ranking->rejected ? cv::Scalar(80, 80, 255) : cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
    y += 20;
    cv::putText(canvas, "red..green = p(suitable) 0..1; grey x = below " + Fixed(ranking->reject_threshold, 2) + " (" +
                            std::to_string(below) + ")",
                cv::Point(10, y), cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  }
  Image out;
  out.width = canvas.cols;
  out.height = canvas.rows;
  out.channels = 3;
  out.data.assign(canvas.data, canvas.data + canvas.total() * 3);
  return out;
}

}  // namespace

StatusOr<Image> DrawPerception(const PerceivedObject& o, const PerceptionInput& input, const RankingDrawing* ranking) {
  return internal::CatchLibraryErrors("drawing " + o.input_source, [&] { return Draw(o, input, ranking); });
}

}  // namespace cage::perception
