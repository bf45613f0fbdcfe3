// Perception on the four real RGB-D captures (../shared/datasets/real_rgbd): table removal,
// geometric parts against handle locations measured by hand, the mask path, grasp -> part.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <random>
#include <set>
#include <unordered_map>

#include "cage/kg/vocabulary.h"
#include "cage/perception/io.h"
#include "cage/perception/pipeline.h"
#include "test_util.h"

namespace cage::perception {
namespace {

using testing::Capture;
using testing::kCaptures;

std::string Dir(const Capture& c) { return testing::RealRgbdDir() + "/" + c.name; }

// Fraction of `a`'s points within `tol` of some point of `b` (voxel hash, exact distances).
double FractionWithin(const Cloud& a, const Cloud& b, double tol) {
  auto key = [tol](const Eigen::Vector3f& p, int dx, int dy, int dz) {
    const int64_t x = static_cast<int64_t>(std::floor(p.x() / tol)) + dx;
    const int64_t y = static_cast<int64_t>(std::floor(p.y() / tol)) + dy;
    const int64_t z = static_cast<int64_t>(std::floor(p.z() / tol)) + dz;
    return (x * 73856093) ^ (y * 19349663) ^ (z * 83492791);
  };
  std::unordered_multimap<int64_t, int> grid;
  for (size_t i = 0; i < b.size(); ++i) grid.emplace(key(b.points[i], 0, 0, 0), static_cast<int>(i));
  size_t hit = 0;
  for (const auto& p : a.points) {
    bool found = false;
    for (int dx = -1; dx <= 1 && !found; ++dx)
      for (int dy = -1; dy <= 1 && !found; ++dy)
        for (int dz = -1; dz <= 1 && !found; ++dz) {
          auto [lo, hi] = grid.equal_range(key(p, dx, dy, dz));
          for (auto it = lo; it != hi && !found; ++it) found = (b.points[it->second] - p).norm() <= tol;
        }
    hit += found;
  }
  return static_cast<double>(hit) / static_cast<double>(a.size());
}

// The world point under pixel (u, v): median depth of the valid readings in a 15x15 window.
Eigen::Vector3d WorldAtPixel(const RgbdFrame& f, int u, int v) {
  std::vector<uint16_t> d;
  for (int dv = -7; dv <= 7; ++dv)
    for (int du = -7; du <= 7; ++du) {
      const uint16_t mm = f.depth.at(u + du, v + dv);
      if (mm) d.push_back(mm);
    }
  EXPECT_FALSE(d.empty()) << "no depth around pixel " << u << "," << v;
  if (d.empty()) return Eigen::Vector3d::Zero();
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  return f.camera.Unproject(u, v, d[d.size() / 2] * 1e-3);
}

const Part* FindPart(const PartSegmentation& s, const std::string& name) {
  for (const Part& p : s.parts) if (p.name == name) return &p;
  return nullptr;
}

TEST(SceneSegmentation, TableIsTheWorldZPlaneAndObjectMatchesShippedCutOut) {
  CAGE_REQUIRE_REAL_RGBD();
  for (const Capture& c : kCaptures) {
    SCOPED_TRACE(c.name);
    auto frame = LoadRgbdFolder(Dir(c));
    ASSERT_TRUE(frame.ok()) << frame.status().ToString();
    auto scene = UnprojectDepth(*frame);
    ASSERT_TRUE(scene.ok()) << scene.status().ToString();
    auto seg = SegmentScene(*scene, frame->camera.Centre());
    ASSERT_TRUE(seg.ok()) << seg.status().ToString();
    const double tilt_deg = std::acos(seg->table.normal.z()) * 180 / M_PI;
    EXPECT_LT(tilt_deg, 4.0) << "table normal " << seg->table.normal.transpose();
    EXPECT_GT(seg->plane_inliers, seg->scene_points / 2);
    auto shipped = LoadCloudFile(Dir(c) + "/object_cloud.pcd");
    ASSERT_TRUE(shipped.ok()) << shipped.status().ToString();
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (const auto& p : shipped->points) centre += p.cast<double>();
    centre /= static_cast<double>(shipped->size());
    // The plane's height under the object: within a centimetre of z = 0. (Measured: the table
    // itself is at z = +8..9 mm around the objects and tilts ~2.6 degrees in the world frame
    // of these captures, so "z = 0" holds only to that accuracy.)
    const double z_under = -(seg->table.d + seg->table.normal.head<2>().dot(centre.head<2>())) / seg->table.normal.z();
    EXPECT_LT(std::abs(z_under), 0.012) << "plane height under the object " << z_under;
    // ...and the plane sits on the table's own points there: their median height is ~0.
    std::vector<double> near;
    for (const auto& p : scene->points) {
      const double h = seg->table.SignedDistance(p.cast<double>());
      if (std::abs(h) < 0.008 && (p.cast<double>() - centre).head<2>().norm() < 0.15) near.push_back(h);
    }
    ASSERT_GT(near.size(), 1000u);
    std::nth_element(near.begin(), near.begin() + near.size() / 2, near.end());
    EXPECT_LT(std::abs(near[near.size() / 2]), 0.002);
    // Overlap with the shipped cut-out. That cut-out was made with a world z > 5 mm threshold,
    // so it keeps a rim of table (and, for spat_1, the table seen through the glass jar);
    // compare on its points more than 1 cm above the fitted table.
    Cloud shipped_above;
    for (size_t i = 0; i < shipped->size(); ++i) {
      if (seg->table.SignedDistance(shipped->points[i].cast<double>()) > 0.01) shipped_above.points.push_back(shipped->points[i]);
    }
    ASSERT_GT(shipped_above.size(), shipped->size() / 3);
    const double covered = FractionWithin(shipped_above, seg->object, 0.003);
    const double ours_in_shipped = FractionWithin(seg->object, *shipped, 0.003);
    // spat_1 is a wire whisk resting on a glass jar: the sparse wires split into several
    // clusters and lose points to outlier removal, and the jar's contents join the whisk's
    // cluster. Measured there: covered 0.76, ours in shipped 0.88; the solid objects are > 0.95.
    const bool whisk = std::string(c.name) == "spat_1";
    EXPECT_GT(covered, whisk ? 0.7 : 0.9) << "shipped cut-out points (>1 cm above the table) within 3 mm of our object";
    EXPECT_GT(ours_in_shipped, whisk ? 0.8 : 0.95) << "our object points within 3 mm of the shipped cut-out";
    std::printf("[ measured ] %s: tilt %.2f deg, plane z under object %.1f mm, table median %.2f mm, "
                "%zu/%zu shipped points above 1 cm, covered %.3f, ours in shipped %.3f\n",
                c.name, tilt_deg, z_under * 1000, near[near.size() / 2] * 1000, shipped_above.size(), shipped->size(),
                covered, ours_in_shipped);
  }
}

// Handle locations measured once by inspection: the pixel at the middle of the handle was read
// off color.png in an image viewer; the test turns it into a world point with the capture's
// own depth (median of a 15x15 window) and camera model.
struct HandleMark {
  const char* capture;
  int u, v;
};

TEST(GeometricSegmenter, MugHandleIsWhereTheHandleIs) {
  CAGE_REQUIRE_REAL_RGBD();
  const HandleMark marks[] = {{"mug_1", 487, 236}, {"mug_2", 430, 244}};
  for (const HandleMark& m : marks) {
    SCOPED_TRACE(m.capture);
    auto obj = testing::PerceiveCapture({m.capture, "mug"});
    ASSERT_TRUE(obj.ok()) << obj.status().ToString();
    const Part* handle = FindPart(obj->parts, "handle");
    const Part* body = FindPart(obj->parts, "body");
    ASSERT_NE(handle, nullptr) << "no handle part";
    ASSERT_NE(body, nullptr);
    ASSERT_NE(FindPart(obj->parts, "opening"), nullptr);
    EXPECT_GT(handle->indices.size(), 100u);
    auto frame = LoadRgbdFolder(testing::RealRgbdDir() + "/" + m.capture);
    ASSERT_TRUE(frame.ok());
    const Eigen::Vector3d mark = WorldAtPixel(*frame, m.u, m.v);
    ASSERT_EQ(obj->parts.fits.size(), 1u);
    const Eigen::Vector3d axis_point = obj->parts.fits[0].centre;
    // Horizontal direction from the body axis to the mark vs to the handle centroid.
    Eigen::Vector2d to_mark = (mark - axis_point).head<2>(), to_handle = (handle->centroid - axis_point).head<2>();
    const double angle = std::acos(to_mark.normalized().dot(to_handle.normalized())) * 180 / M_PI;
    EXPECT_LT(angle, 25.0) << "handle centroid " << handle->centroid.transpose() << " mark " << mark.transpose();
    EXPECT_LT((handle->centroid - mark).norm(), 0.03);
    EXPECT_GT(to_handle.norm(), obj->parts.fits[0].radius);  // outside the body cylinder
  }
}

TEST(GeometricSegmenter, PanHandleRunsAlongTheLongAxis) {
  CAGE_REQUIRE_REAL_RGBD();
  auto obj = testing::PerceiveCapture({"pan_1", "pan"});
  ASSERT_TRUE(obj.ok()) << obj.status().ToString();
  const Part* handle = FindPart(obj->parts, "handle");
  const Part* contain = FindPart(obj->parts, "contain");
  ASSERT_NE(handle, nullptr);
  ASSERT_NE(contain, nullptr);
  EXPECT_EQ(handle->affordance, "grasp");
  EXPECT_EQ(contain->affordance, "contain");
  EXPECT_GT(contain->indices.size(), 4 * handle->indices.size());
  // Long axis of the whole pan in the table plane (PCA).
  const ObjectFrame f = ComputeObjectFrame(obj->object, obj->table.normal);
  const Eigen::Vector2d long_axis = f.axes.col(0).head<2>().normalized();
  const Eigen::Vector2d to_handle = (handle->centroid - obj->parts.fits[0].centre).head<2>();
  EXPECT_GT(std::abs(long_axis.dot(to_handle.normalized())), 0.9);
  EXPECT_GT(to_handle.norm(), obj->parts.fits[0].radius + 0.02);
  // The handle's far end, measured in color.png (pixel 585, 187), is on the handle side.
  auto frame = LoadRgbdFolder(testing::RealRgbdDir() + "/pan_1");
  ASSERT_TRUE(frame.ok());
  const Eigen::Vector3d tip = WorldAtPixel(*frame, 585, 187);
  EXPECT_GT((tip - obj->parts.fits[0].centre).head<2>().normalized().dot(to_handle.normalized()), 0.9);
  // Every handle point lies beyond the rim circle.
  for (int i : handle->indices) {
    EXPECT_GT((obj->object.points[i].cast<double>() - obj->parts.fits[0].centre).head<2>().norm(), obj->parts.fits[0].radius);
  }
}

TEST(GeometricSegmenter, SpatulaHasABladeAndAHandle) {
  CAGE_REQUIRE_REAL_RGBD();
  auto obj = testing::PerceiveCapture({"spat_1", "spatula"});
  ASSERT_TRUE(obj.ok()) << obj.status().ToString();
  const Part* blade = FindPart(obj->parts, "blade");
  const Part* handle = FindPart(obj->parts, "handle");
  ASSERT_NE(blade, nullptr);
  ASSERT_NE(handle, nullptr);
  EXPECT_EQ(blade->affordance, "support");
  EXPECT_EQ(handle->affordance, "grasp");
  EXPECT_GT(blade->indices.size(), 500u);
  EXPECT_GT(handle->indices.size(), 200u);
  // Measured in color.png: the middle of the (metal) handle at pixel (520, 277), the middle of
  // the (wire) head at (270, 290).
  auto frame = LoadRgbdFolder(testing::RealRgbdDir() + "/spat_1");
  ASSERT_TRUE(frame.ok());
  const Eigen::Vector3d handle_mark = WorldAtPixel(*frame, 520, 277);
  const Eigen::Vector3d head_mark = WorldAtPixel(*frame, 270, 290);
  EXPECT_LT((handle->centroid - handle_mark).norm(), (blade->centroid - handle_mark).norm());
  EXPECT_LT((blade->centroid - head_mark).norm(), (handle->centroid - head_mark).norm());
}

TEST(MaskPartSource, SyntheticMaskOnARealImageLabelsTheExpectedPoints) {
  CAGE_REQUIRE_REAL_RGBD();
  auto frame = LoadRgbdFolder(Dir(kCaptures[0]));
  ASSERT_TRUE(frame.ok());
  auto scene = UnprojectDepth(*frame);
  ASSERT_TRUE(scene.ok());
  auto seg = SegmentScene(*scene, frame->camera.Centre());
  ASSERT_TRUE(seg.ok());
  const Cloud& object = seg->object;
  ASSERT_EQ(object.pixels.size(), object.size());
  // Draw on mug_1's colour image: a "grasp" (5) box over the handle, "contain" (1) over the
  // rest of the image. Boxes in pixels: u in [465, 500), v in [210, 265).
  Image mask;
  mask.width = frame->color.width;
  mask.height = frame->color.height;
  mask.channels = 1;
  mask.data.assign(static_cast<size_t>(mask.width) * mask.height, 1);
  auto in_box = [](int u, int v) { return u >= 465 && u < 500 && v >= 210 && v < 265; };
  for (int v = 0; v < mask.height; ++v)
    for (int u = 0; u < mask.width; ++u)
      if (in_box(u, v)) mask.data[static_cast<size_t>(v) * mask.width + u] = 5;
  MaskPartSource source(mask);
  SegmentationInput in;
  in.object = &object;
  in.table = seg->table;
  in.camera = &frame->camera;
  auto parts = source.Segment(in);
  ASSERT_TRUE(parts.ok()) << parts.status().ToString();
  ASSERT_EQ(parts->parts.size(), 2u);
  EXPECT_EQ(parts->source, "perception:mask");
  int grasp = -1, contain = -1;
  for (size_t k = 0; k < parts->parts.size(); ++k) {
    if (parts->parts[k].affordance == "grasp") grasp = static_cast<int>(k);
    if (parts->parts[k].affordance == "contain") contain = static_cast<int>(k);
  }
  ASSERT_GE(grasp, 0);
  ASSERT_GE(contain, 0);
  size_t expected_grasp = 0;
  for (size_t i = 0; i < object.size(); ++i) {
    const int u = object.pixels[i] % frame->depth.width, v = object.pixels[i] / frame->depth.width;
    // Each point came from one pixel; projected back, it lands on that pixel.
    const int want = in_box(u, v) ? grasp : contain;
    expected_grasp += want == grasp;
    ASSERT_EQ(parts->labels[i], want) << "point " << i << " from pixel " << u << "," << v;
  }
  EXPECT_GT(expected_grasp, 100u);  // the box does cover the handle's points
  EXPECT_EQ(parts->parts[grasp].indices.size(), expected_grasp);
  // The grasp points are the handle side of the mug: far from the body axis, towards -y.
  EXPECT_LT(parts->parts[grasp].centroid.y(), parts->parts[contain].centroid.y() - 0.02);
}

TEST(GraspToPart, EveryShippedGraspGetsAPartStablyAndNearby) {
  CAGE_REQUIRE_REAL_RGBD();
  for (const Capture& c : kCaptures) {
    SCOPED_TRACE(c.name);
    auto obj = testing::PerceiveCapture(c);
    ASSERT_TRUE(obj.ok()) << obj.status().ToString();
    auto shipped = LoadGraspsCsv(Dir(c) + "/grasps.csv");
    ASSERT_TRUE(shipped.ok());
    ASSERT_EQ(obj->grasps.size(), shipped->size());
    // The centre offset the pipeline estimated: the captures' poses sit at the gripper base.
    const double offset = obj->grasps[0].centre_offset;
    EXPECT_GT(offset, 0.08);
    EXPECT_LT(offset, 0.12);
    std::vector<double> dist;
    for (const Grasp& g : obj->grasps) {
      ASSERT_GE(g.part, 0) << "grasp " << g.index << " has no part";
      // Sane distances: a grasp centre sits on the object; the whisk's thin wires are partly
      // missing from the depth image, so a few of its grasps are a few centimetres off.
      EXPECT_LT(g.part_distance, 0.06) << "grasp " << g.index;
      dist.push_back(g.part_distance);
    }
    std::nth_element(dist.begin(), dist.begin() + dist.size() / 2, dist.end());
    EXPECT_LT(dist[dist.size() / 2], 0.008) << "median centre-to-part distance";
    // Stability: 2 mm / 1 degree pose noise moves few grasps to another part.
    std::mt19937_64 rng(42);
    std::normal_distribution<double> n(0, 1);
    std::vector<Grasp> noisy = obj->grasps;
    for (Grasp& g : noisy) {
      g.pose.translation() += 0.002 * Eigen::Vector3d(n(rng), n(rng), n(rng));
      g.pose.linear() = (Eigen::AngleAxisd(n(rng) * M_PI / 180, Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized()) *
                         g.pose.linear()).eval();
    }
    ASSERT_TRUE(AssignGraspsToParts(obj->object, obj->parts, &noisy).ok());
    int same = 0;
    for (size_t k = 0; k < noisy.size(); ++k) same += noisy[k].part == obj->grasps[k].part;
    EXPECT_GE(same, static_cast<int>(0.9 * noisy.size())) << same << " of " << noisy.size() << " kept their part";
  }
}

// The label-free grasp -> part rule v2 that SG14000-R's import can use, applied to the
// SG14000-layout descriptors perception computes for the shipped grasps, against the parts
// perception assigns the same grasps from the segmented cloud (issue 11: >= 80% on the two
// mugs and the pan). The spatula is reported, not held to it (docs/perception.md).
TEST(GraspPartRule, AgreesWithPerceivedPartsOnTheMugsAndThePan) {
  CAGE_REQUIRE_REAL_RGBD();
  for (const Capture& c : kCaptures) {
    SCOPED_TRACE(c.name);
    auto obj = testing::PerceiveCapture(c, /*descriptors=*/true);
    ASSERT_TRUE(obj.ok()) << obj.status().ToString();
    ASSERT_GT(obj->grasps.size(), 20u) << "the capture's shipped grasps";
    ASSERT_TRUE(obj->semantics.has_value());
    ASSERT_EQ(obj->semantics->grasps.size(), obj->grasps.size());
    // The layout frame's vertical column is the table normal (up).
    EXPECT_GT(obj->frame.layout_axes.col(obj->frame.layout_vertical).dot(obj->table.normal.normalized()), 0.999);
    auto agreement = CheckPartRule(*obj);
    ASSERT_TRUE(agreement.ok()) << agreement.status().ToString();
    EXPECT_GT(agreement->grasps, obj->grasps.size() * 9 / 10) << "grasps with a perceived part";
    std::cout << c.name << ": " << agreement->ToString(*obj);
    if (std::string(c.object_class) != "spatula") EXPECT_GE(agreement->fraction(), 0.8);
    // The graph gets the same facts, inferred by the rule.
    auto batch = ToGraphBatch(*obj, {.id = "perceived_test"});
    ASSERT_TRUE(batch.ok());
    size_t regions = 0;
    for (const auto& op : batch->ops())
      if (batch->predicate(op) == kg::vocab::Node(kg::vocab::kHeightRegionP)) {
        ++regions;
        EXPECT_EQ(batch->provenance(op).source, "rule:grasp-geometry-v1");
      }
    EXPECT_EQ(regions, obj->grasps.size());
  }
}

TEST(GraspSampler, AntipodalGraspsOnARealMugAreDeterministicAndOnTheObject) {
  CAGE_REQUIRE_REAL_RGBD();
  auto cloud = LoadCloudFile(Dir(kCaptures[0]) + "/object_cloud.pcd");
  ASSERT_TRUE(cloud.ok());
  auto clean = CleanObjectCloud(*cloud, Eigen::Vector3d(0.23, 0.04, 0.44), SceneOptions{});
  ASSERT_TRUE(clean.ok());
  AntipodalOptions opt;
  opt.count = 30;
  auto a = SampleAntipodalGrasps(*clean, opt);
  auto b = SampleAntipodalGrasps(*clean, opt);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  ASSERT_TRUE(b.ok());
  ASSERT_EQ(a->size(), b->size());
  EXPECT_GE(a->size(), 10u);
  for (size_t k = 0; k < a->size(); ++k) {
    EXPECT_EQ((*a)[k].centre(), (*b)[k].centre());
    EXPECT_LE((*a)[k].width, opt.max_width + 1e-9);
    const Eigen::Matrix3d r = (*a)[k].pose.linear();
    EXPECT_LT((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 1e-9);
    EXPECT_GT(r.determinant(), 0.0);
  }
}

// Issue 12: the sampler finds grasps on every real capture, the spatula (a whisk lying on a jar,
// seen from above: no antipodal pair) included — pinches across its handle and head, on both
// parts.
TEST(GraspSampler, FindsGraspsOnEveryCaptureAndPinchesTheSpatula) {
  CAGE_REQUIRE_REAL_RGBD();
  for (const Capture& c : kCaptures) {
    PerceptionInput in;
    auto frame = LoadRgbdFolder(Dir(c));
    ASSERT_TRUE(frame.ok()) << frame.status().ToString();
    in.frame = std::move(*frame);
    PerceptionOptions opt;
    opt.object_class = c.object_class;
    opt.compute_descriptors = false;
    auto obj = Perceive(in, opt);
    ASSERT_TRUE(obj.ok()) << c.name << ": " << obj.status().ToString();
    size_t pinches = 0, on_part = 0;
    std::set<int> parts;
    for (const Grasp& g : obj->grasps) {
      pinches += g.source == "perception:pinch-sampler";
      EXPECT_LE(g.width, opt.sampler.max_width + 1e-9) << c.name;
      EXPECT_GE(g.width, opt.sampler.min_width - 1e-9) << c.name;
      if (g.part >= 0) ++on_part, parts.insert(g.part);
    }
    std::cout << c.name << ": " << obj->grasps.size() << " sampled grasps (" << pinches << " pinches), on "
              << parts.size() << " parts\n";
    EXPECT_GE(obj->grasps.size(), 8u) << c.name;
    EXPECT_EQ(on_part, obj->grasps.size()) << c.name << ": every sampled grasp lies on a part";
    if (c.object_class == std::string("spatula")) {
      EXPECT_EQ(pinches, obj->grasps.size()) << "no antipodal pair on the spatula: all pinches";
      EXPECT_GE(obj->grasps.size(), 12u);
      EXPECT_EQ(parts.size(), 2u) << "grasps on the blade and on the handle";
    }
  }
}

TEST(Pipeline, CutOutCloudWithoutTableUsesZeroPlane) {
  CAGE_REQUIRE_REAL_RGBD();
  PerceptionInput in;
  auto cloud = LoadCloudFile(Dir(kCaptures[2]) + "/object_cloud.pcd");
  ASSERT_TRUE(cloud.ok());
  in.cloud = *cloud;
  PerceptionOptions opt;
  opt.object_class = "pan";
  opt.grasps_csv = Dir(kCaptures[2]) + "/grasps.csv";
  opt.compute_descriptors = false;
  auto obj = Perceive(in, opt);
  ASSERT_TRUE(obj.ok()) << obj.status().ToString();
  EXPECT_TRUE(obj->from_cut_out);
  EXPECT_NE(FindPart(obj->parts, "handle"), nullptr);
  auto shipped = LoadGraspsCsv(Dir(kCaptures[2]) + "/grasps.csv");
  ASSERT_TRUE(shipped.ok()) << shipped.status().ToString();
  ASSERT_FALSE(shipped->empty());
  ASSERT_EQ(obj->grasps.size(), shipped->size()) << "every given grasp perceived (the loop below checks them)";
  for (const Grasp& g : obj->grasps) EXPECT_GE(g.part, 0) << "grasp " << g.index << " has no part";
}

}  // namespace
}  // namespace cage::perception

