// The built-in geometric part segmenter. Everything happens in a table frame: h = height above
// the table plane, (x, y) = coordinates in the plane. Primitives are fitted with Ceres using a
// Cauchy loss so that the parts that are *not* the primitive (a mug's handle, a pan's handle, a
// tool's support clutter) are down-weighted outliers rather than bending the fit.
//
//   mug/cup:  vertical cylinder (circle in the plane) fitted to the upper body; handle = the
//             densest angular sector of points outside the cylinder; opening = the top rim band.
//   pan:      rim circle fitted to the outermost point per angular bin (iterated twice);
//             handle = points outside the circle.
//   tool:     3D axis fitted to the points; width profile along it; the wide end is the blade
//             (support), the narrow end the handle (grasp); far-off points are left unlabelled.
#include <algorithm>
#include <cmath>
#include <numeric>

#include <ceres/ceres.h>
#include <Eigen/Eigenvalues>

#include "cage/perception/parts.h"

namespace cage::perception {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::string Num(double v, int precision = 3) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", precision, v);
  return buf;
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

// The table frame: origin on the plane below the object centroid, z = plane normal.
struct TableFrame {
  Eigen::Vector3d origin, ex, ey, ez;
  Eigen::Vector3d Local(const Eigen::Vector3f& p) const {
    const Eigen::Vector3d d = p.cast<double>() - origin;
    return {d.dot(ex), d.dot(ey), d.dot(ez)};
  }
  Eigen::Vector3d World(const Eigen::Vector3d& l) const { return origin + l.x() * ex + l.y() * ey + l.z() * ez; }
};

TableFrame MakeFrame(const Cloud& cloud, const Plane& table) {
  TableFrame f;
  f.ez = table.normal.normalized();
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (const auto& p : cloud.points) c += p.cast<double>();
  c /= static_cast<double>(cloud.size());
  f.origin = c - table.SignedDistance(c) * f.ez;
  // A fixed in-plane basis: world x projected into the plane (world y if x is near the normal).
  Eigen::Vector3d ref = std::abs(f.ez.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  f.ex = (ref - ref.dot(f.ez) * f.ez).normalized();
  f.ey = f.ez.cross(f.ex);
  return f;
}

struct CircleResidual {
  CircleResidual(double x, double y) : x_(x), y_(y) {}
  template <typename T>
  bool operator()(const T* const c, const T* const r, T* residual) const {
    const T dx = T(x_) - c[0], dy = T(y_) - c[1];
    residual[0] = ceres::sqrt(dx * dx + dy * dy + T(1e-12)) - r[0];
    return true;
  }
  double x_, y_;
};

// Distance of a 3D point to the line through c with direction u (u need not be unit).
struct LineResidual {
  explicit LineResidual(const Eigen::Vector3d& p) : p_(p) {}
  template <typename T>
  bool operator()(const T* const c, const T* const u, T* residual) const {
    const T d[3] = {T(p_.x()) - c[0], T(p_.y()) - c[1], T(p_.z()) - c[2]};
    const T uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
    const T du = d[0] * u[0] + d[1] * u[1] + d[2] * u[2];
    const T dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    residual[0] = ceres::sqrt(ceres::fmax(dd - du * du / uu, T(0)) + T(1e-12));
    return true;
  }
  Eigen::Vector3d p_;
};

// Algebraic (Kasa) circle fit: x^2 + y^2 + D x + E y + F = 0 by least squares. Good enough
// as a start for Ceres even on a partial arc.
bool KasaCircle(const std::vector<Eigen::Vector2d>& pts, Eigen::Vector2d* centre, double* radius) {
  if (pts.size() < 3) return false;
  Eigen::MatrixXd a(pts.size(), 3);
  Eigen::VectorXd b(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) {
    a(i, 0) = pts[i].x();
    a(i, 1) = pts[i].y();
    a(i, 2) = 1.0;
    b(i) = -(pts[i].squaredNorm());
  }
  const Eigen::Vector3d s = a.colPivHouseholderQr().solve(b);
  *centre = Eigen::Vector2d(-s(0) / 2, -s(1) / 2);
  const double r2 = centre->squaredNorm() - s(2);
  if (!(r2 > 0) || !std::isfinite(r2)) return false;
  *radius = std::sqrt(r2);
  return true;
}

// Solves a small robust fit: dense QR, at most 100 iterations, one thread (deterministic).
ceres::Solver::Summary SolveSmall(ceres::Problem* problem) {
  ceres::Solver::Options opts;
  opts.linear_solver_type = ceres::DENSE_QR;
  opts.max_num_iterations = 100;
  opts.num_threads = 1;
  ceres::Solver::Summary summary;
  ceres::Solve(opts, problem, &summary);
  return summary;
}

// Robust circle fit with Ceres. Returns the fit (centre in the plane as x, y; z unused).
StatusOr<PrimitiveFit> FitCircle(const std::vector<Eigen::Vector2d>& pts, Eigen::Vector2d start, double start_r,
                                 double loss_scale, const std::string& what) {
  if (pts.size() < 10) return FailedPreconditionError(what + ": too few points to fit a circle (" + std::to_string(pts.size()) + ")");
  double c[2] = {start.x(), start.y()};
  double r = start_r;
  ceres::Problem problem;
  // Subsample deterministically: a few thousand residuals are plenty for three parameters.
  const size_t step = std::max<size_t>(1, pts.size() / 3000);
  for (size_t i = 0; i < pts.size(); i += step) {
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<CircleResidual, 1, 2, 1>(new CircleResidual(pts[i].x(), pts[i].y())),
                             new ceres::CauchyLoss(loss_scale), c, &r);
  }
  problem.SetParameterLowerBound(&r, 0, 1e-3);
  const ceres::Solver::Summary summary = SolveSmall(&problem);
  if (!summary.IsSolutionUsable() || !std::isfinite(r) || !std::isfinite(c[0]) || !std::isfinite(c[1])) {
    return FailedPreconditionError(what + ": circle fit did not converge: " + summary.BriefReport());
  }
  PrimitiveFit fit;
  fit.kind = "circle";
  fit.centre = Eigen::Vector3d(c[0], c[1], 0);
  fit.radius = r;
  fit.iterations = static_cast<int>(summary.iterations.size());
  double ss = 0;
  size_t n_in = 0;
  for (const auto& p : pts) {
    const double e = (p - Eigen::Vector2d(c[0], c[1])).norm() - r;
    if (std::abs(e) < 3 * loss_scale) {
      ss += e * e;
      ++n_in;
    }
  }
  fit.inlier_fraction = static_cast<double>(n_in) / static_cast<double>(pts.size());
  fit.rms = n_in ? std::sqrt(ss / n_in) : 0.0;
  return fit;
}

Part MakePart(std::string name, std::string affordance) {
  Part p;
  p.name = std::move(name);
  p.affordance = std::move(affordance);
  return p;
}

// Builds parts from per-point labels (dropping empty parts, keeping their order).
PartSegmentation Assemble(const Cloud& cloud, std::vector<Part> parts, const std::vector<int>& labels, std::string source) {
  PartSegmentation seg;
  seg.source = std::move(source);
  std::vector<int> remap(parts.size(), -1);
  for (size_t i = 0; i < labels.size(); ++i) {
    if (labels[i] >= 0) parts[labels[i]].indices.push_back(static_cast<int>(i));
  }
  for (size_t k = 0; k < parts.size(); ++k) {
    if (parts[k].indices.empty()) continue;
    remap[k] = static_cast<int>(seg.parts.size());
    seg.parts.push_back(std::move(parts[k]));
  }
  seg.labels.resize(labels.size(), -1);
  for (size_t i = 0; i < labels.size(); ++i) seg.labels[i] = labels[i] >= 0 ? remap[labels[i]] : -1;
  UpdateCentroids(cloud, &seg);
  return seg;
}

}  // namespace

void UpdateCentroids(const Cloud& cloud, PartSegmentation* seg) {
  for (Part& p : seg->parts) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (int i : p.indices) c += cloud.points[i].cast<double>();
    p.centroid = p.indices.empty() ? c : Eigen::Vector3d(c / static_cast<double>(p.indices.size()));
  }
}

std::string GeometricPartSource::FamilyOf(const std::string& object_class) {
  static const char* kMugs[] = {"mug", "cup", "teacup", "coffee_mug"};
  static const char* kPans[] = {"pan", "frying_pan", "saucepan", "skillet", "pot"};
  static const char* kTools[] = {"spatula", "turner", "whisk", "spoon", "ladle", "knife", "fork", "hammer", "scoop"};
  for (const char* c : kMugs) if (object_class == c) return "mug";
  for (const char* c : kPans) if (object_class == c) return "pan";
  for (const char* c : kTools) if (object_class == c) return "tool";
  return "";
}

StatusOr<PartSegmentation> GeometricPartSource::Segment(const SegmentationInput& input) const {
  if (input.object == nullptr || input.object->size() < 50) {
    return InvalidArgumentError("geometric segmenter: the object cloud has fewer than 50 points");
  }
  const Cloud& cloud = *input.object;
  const std::string family = FamilyOf(input.object_class);
  if (family.empty()) {
    return InvalidArgumentError("geometric segmenter: no rule for object class '" + input.object_class +
                                "' (knows mug/cup, pan/pot, spatula/turner/whisk/spoon/knife/...); "
                                "pass an affordance mask instead");
  }
  const TableFrame frame = MakeFrame(cloud, input.table);
  std::vector<Eigen::Vector3d> local(cloud.size());
  std::vector<double> heights(cloud.size());
  for (size_t i = 0; i < cloud.size(); ++i) {
    local[i] = frame.Local(cloud.points[i]);
    heights[i] = local[i].z();
  }
  const double top = Percentile(heights, 0.99);
  if (!(top > 0.005)) return FailedPreconditionError("geometric segmenter: the object is flat against the table (top " + Num(top) + " m)");
  std::vector<int> labels(cloud.size(), -1);

  if (family == "mug") {
    // 1. Body cylinder: fit a circle to the upper body (the bottom third holds the inside of the
    //    mug seen through the opening, and table leftovers).
    std::vector<Eigen::Vector2d> body_pts;
    for (const auto& l : local) {
      if (l.z() > 0.35 * top && l.z() < top) body_pts.emplace_back(l.x(), l.y());
    }
    Eigen::Vector2d c0 = Eigen::Vector2d::Zero();
    double r0 = 0.04;
    if (!KasaCircle(body_pts, &c0, &r0) || r0 > 0.2) {
      c0 = Eigen::Vector2d::Zero();
      r0 = 0.04;
    }
    CAGE_ASSIGN_OR_RETURN(PrimitiveFit fit, FitCircle(body_pts, c0, r0, options_.loss_scale, "mug body"));
    if (fit.radius < 0.015 || fit.radius > 0.15) {
      return FailedPreconditionError("mug body: fitted cylinder radius " + Num(fit.radius) + " m is implausible for a mug");
    }
    const Eigen::Vector2d c(fit.centre.x(), fit.centre.y());
    // 2. Handle: the densest angular sector of points outside the cylinder.
    constexpr int kBins = 72;
    std::vector<int> hist(kBins, 0);
    std::vector<int> outside;
    for (size_t i = 0; i < local.size(); ++i) {
      const Eigen::Vector2d d = Eigen::Vector2d(local[i].x(), local[i].y()) - c;
      const double rr = d.norm();
      if (rr > fit.radius + options_.handle_margin && rr < fit.radius + 0.07 && local[i].z() > 0.15 * top &&
          local[i].z() < 0.97 * top) {
        outside.push_back(static_cast<int>(i));
        const int b = static_cast<int>(std::floor((std::atan2(d.y(), d.x()) + kPi) / (2 * kPi) * kBins)) % kBins;
        ++hist[b];
      }
    }
    const int window = std::max(1, static_cast<int>(options_.handle_sector_deg / (360.0 / kBins)));
    int best = -1, best_count = 0;
    for (int b = 0; b < kBins; ++b) {
      int count = 0;
      for (int k = 0; k < window; ++k) count += hist[(b + k) % kBins];
      if (count > best_count) {
        best_count = count;
        best = b;
      }
    }
    PartSegmentation seg;
    std::vector<Part> parts = {MakePart("body", "body"), MakePart("opening", "opening"), MakePart("handle", "handle")};
    const bool has_handle = best_count >= options_.min_handle_points;
    double handle_angle = 0;
    if (has_handle) {
      handle_angle = (best + window / 2.0) / kBins * 2 * kPi - kPi;
      for (int i : outside) {
        const Eigen::Vector2d d = Eigen::Vector2d(local[i].x(), local[i].y()) - c;
        double da = std::atan2(d.y(), d.x()) - handle_angle;
        while (da > kPi) da -= 2 * kPi;
        while (da < -kPi) da += 2 * kPi;
        if (std::abs(da) <= options_.handle_sector_deg / 2 * kPi / 180) labels[i] = 2;
      }
    }
    for (size_t i = 0; i < local.size(); ++i) {
      if (labels[i] >= 0) continue;
      labels[i] = local[i].z() > top - options_.rim_band ? 1 : 0;
    }
    PrimitiveFit cyl = fit;
    cyl.kind = "cylinder";
    cyl.centre = frame.World(Eigen::Vector3d(c.x(), c.y(), 0));
    cyl.axis = frame.ez;
    seg = Assemble(cloud, parts, labels, Source());
    seg.fits.push_back(cyl);
    seg.notes.push_back("body cylinder r=" + Num(fit.radius) + " m, rms " + Num(fit.rms * 1000, 1) + " mm, " +
                        Num(100 * fit.inlier_fraction, 0) + "% inliers, " + std::to_string(fit.iterations) + " Ceres iterations");
    if (has_handle) {
      const Eigen::Vector3d dir = std::cos(handle_angle) * frame.ex + std::sin(handle_angle) * frame.ey;
      seg.notes.push_back("handle sector at " + Num(handle_angle * 180 / kPi, 0) + " deg (world direction " +
                          Num(dir.x(), 2) + " " + Num(dir.y(), 2) + " " + Num(dir.z(), 2) + "), " +
                          std::to_string(best_count) + " points outside the cylinder");
    } else {
      seg.notes.push_back("no handle: only " + std::to_string(best_count) +
                          " points outside the body cylinder (occluded or handle-less)");
    }
    return seg;
  }

  if (family == "pan") {
    // Rim circle: the outermost point in each angular bin around the current centre is the
    // rim; the handle's bins are a few outliers to the Cauchy loss. Two rounds so the centre
    // is no longer dragged towards the handle.
    Eigen::Vector2d c = Eigen::Vector2d::Zero();
    double r = 0.0;
    PrimitiveFit fit;
    for (int round = 0; round < 3; ++round) {
      constexpr int kBins = 90;
      std::vector<double> far(kBins, -1);
      std::vector<Eigen::Vector2d> far_pt(kBins);
      for (const auto& l : local) {
        const Eigen::Vector2d d = Eigen::Vector2d(l.x(), l.y()) - c;
        const int b = static_cast<int>(std::floor((std::atan2(d.y(), d.x()) + kPi) / (2 * kPi) * kBins)) % kBins;
        if (d.norm() > far[b]) {
          far[b] = d.norm();
          far_pt[b] = Eigen::Vector2d(l.x(), l.y());
        }
      }
      std::vector<Eigen::Vector2d> rim;
      std::vector<double> radii;
      for (int b = 0; b < kBins; ++b) {
        if (far[b] > 0) {
          rim.push_back(far_pt[b]);
          radii.push_back(far[b]);
        }
      }
      // Start from the median boundary radius: the handle bins are the long tail.
      const double r_start = round == 0 ? Percentile(radii, 0.4) : r;
      CAGE_ASSIGN_OR_RETURN(fit, FitCircle(rim, c, r_start, options_.loss_scale * 2, "pan rim"));
      c = Eigen::Vector2d(fit.centre.x(), fit.centre.y());
      r = fit.radius;
    }
    if (r < 0.04 || r > 0.4) return FailedPreconditionError("pan rim: fitted radius " + Num(r) + " m is implausible for a pan");
    for (size_t i = 0; i < local.size(); ++i) {
      const double rr = (Eigen::Vector2d(local[i].x(), local[i].y()) - c).norm();
      labels[i] = rr > r + options_.pan_handle_margin ? 1 : 0;
    }
    PartSegmentation seg = Assemble(cloud, {MakePart("contain", "contain"), MakePart("handle", "grasp")}, labels, Source());
    PrimitiveFit circ = fit;
    circ.centre = frame.World(Eigen::Vector3d(c.x(), c.y(), 0));
    circ.axis = frame.ez;
    seg.fits.push_back(circ);
    seg.notes.push_back("rim circle r=" + Num(r) + " m, rms " + Num(fit.rms * 1000, 1) + " mm over the boundary points");
    if (seg.parts.size() < 2) seg.notes.push_back("no handle: no points outside the rim circle");
    return seg;
  }

  // Tools: a robust 3D axis, then a width profile along it.
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& l : local) mean += l;
  mean /= static_cast<double>(local.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& l : local) cov += (l - mean) * (l - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov);
  double axis_c[3] = {mean.x(), mean.y(), mean.z()};
  Eigen::Vector3d u0 = es.eigenvectors().col(2);
  double axis_u[3] = {u0.x(), u0.y(), u0.z()};
  {
    ceres::Problem problem;
    const size_t step = std::max<size_t>(1, local.size() / 3000);
    for (size_t i = 0; i < local.size(); i += step) {
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<LineResidual, 1, 3, 3>(new LineResidual(local[i])),
                               new ceres::CauchyLoss(0.01), axis_c, axis_u);
    }
    // The direction's length is free (the residual normalises it); fix it with a manifold.
    problem.SetManifold(axis_u, new ceres::SphereManifold<3>());
    const ceres::Solver::Summary summary = SolveSmall(&problem);
    if (!summary.IsSolutionUsable()) return FailedPreconditionError("tool axis fit did not converge: " + summary.BriefReport());
  }
  const Eigen::Vector3d ac(axis_c[0], axis_c[1], axis_c[2]);
  const Eigen::Vector3d au = Eigen::Vector3d(axis_u[0], axis_u[1], axis_u[2]).normalized();
  std::vector<double> t(local.size()), rad(local.size());
  for (size_t i = 0; i < local.size(); ++i) {
    const Eigen::Vector3d d = local[i] - ac;
    t[i] = d.dot(au);
    rad[i] = (d - t[i] * au).norm();
  }
  // Points far from the axis are not the tool (what it rests on, a neighbour): no part.
  const double max_rad = std::max(0.05, 2.5 * Percentile(rad, 0.5));
  std::vector<double> t_in;
  for (size_t i = 0; i < local.size(); ++i) if (rad[i] <= max_rad) t_in.push_back(t[i]);
  const double t_lo = Percentile(t_in, 0.01), t_hi = Percentile(t_in, 0.99);
  if (!(t_hi - t_lo > 0.03)) return FailedPreconditionError("tool: the object is not elongated (length " + Num(t_hi - t_lo) + " m)");
  const int nb = std::max(6, options_.profile_bins);
  std::vector<std::vector<double>> bin_rad(nb);
  auto bin_of = [&](double tv) { return std::clamp(static_cast<int>((tv - t_lo) / (t_hi - t_lo) * nb), 0, nb - 1); };
  for (size_t i = 0; i < local.size(); ++i) if (rad[i] <= max_rad) bin_rad[bin_of(t[i])].push_back(rad[i]);
  std::vector<double> width(nb, 0.0);
  for (int b = 0; b < nb; ++b) width[b] = bin_rad[b].size() >= 5 ? Percentile(bin_rad[b], 0.9) : 0.0;
  const int third = nb / 3;
  double w_lo = 0, w_hi = 0;
  for (int b = 0; b < third; ++b) {
    w_lo += width[b];
    w_hi += width[nb - 1 - b];
  }
  const bool blade_at_hi = w_hi > w_lo;
  // Blade width: a high quantile of the blade-end widths; handle width: the median of the
  // handle-end widths. Split where the profile, walking from the handle end, first exceeds
  // the mean of the two.
  std::vector<double> blade_w, handle_w;
  for (int b = 0; b < third; ++b) {
    (blade_at_hi ? blade_w : handle_w).push_back(width[b]);
    (blade_at_hi ? handle_w : blade_w).push_back(width[nb - 1 - b]);
  }
  const double wb = Percentile(blade_w, 0.8), wh = Percentile(handle_w, 0.5);
  const double threshold = 0.5 * (wb + wh);
  int split = nb / 2;
  for (int k = 0; k < nb; ++k) {
    const int b = blade_at_hi ? k : nb - 1 - k;  // walk from the handle end
    if (width[b] > threshold) {
      split = b;
      break;
    }
  }
  const double t_split = t_lo + (t_hi - t_lo) * (blade_at_hi ? split : split + 1) / nb;
  for (size_t i = 0; i < local.size(); ++i) {
    if (rad[i] > max_rad) continue;
    const bool blade = blade_at_hi ? t[i] >= t_split : t[i] <= t_split;
    labels[i] = blade ? 0 : 1;
  }
  PartSegmentation seg = Assemble(cloud, {MakePart("blade", "support"), MakePart("handle", "grasp")}, labels, Source());
  PrimitiveFit line;
  line.kind = "axis";
  line.centre = frame.World(ac);
  line.axis = (au.x() * frame.ex + au.y() * frame.ey + au.z() * frame.ez).normalized();
  line.radius = max_rad;
  seg.fits.push_back(line);
  size_t unlabelled = std::count(seg.labels.begin(), seg.labels.end(), -1);
  seg.notes.push_back("tool axis length " + Num(t_hi - t_lo) + " m; blade width " + Num(wb * 1000, 0) + " mm, handle width " +
                      Num(wh * 1000, 0) + " mm; split at " + Num(t_split - t_lo) + " m from the low end; " +
                      std::to_string(unlabelled) + " points further than " + Num(max_rad) + " m from the axis left unlabelled");
  std::string profile;
  for (int b = 0; b < nb; ++b) {
    if (b) profile += ' ';
    profile += Num(width[b] * 1000, 0);
  }
  seg.notes.push_back("width profile (mm, low end first): " + profile);
  if (wb < 1.3 * wh) seg.notes.push_back("warning: blade and handle widths are similar; the split is unreliable");
  return seg;
}

}  // namespace cage::perception
