// Seeded mutation tests of perception's file readers: PCD (ASCII and binary) and PLY clouds, the
// grasp-pose CSV, the camera matrices and label / colour PNGs. PCL and OpenCV parse most of
// these, and PCL's readers are known to crash on some malformed files. The rule is the same as
// in fuzz_test.cc: a typed error, or a result that is well-formed (finite points, consistent
// colours, rigid poses), and the accepted clouds go on through the ESF descriptor.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <sstream>

#include "cage/perception/descriptors.h"
#include "cage/perception/grasps.h"
#include "cage/perception/io.h"
#include "mutator.h"

namespace cage::perception {
namespace {

using cage::testing::Mutator;
using cage::testing::Outcomes;
using cage::testing::ReadAll;
using cage::testing::WriteAll;
namespace fs = std::filesystem;

struct TempDir {
  fs::path path = fs::temp_directory_path() / ("cage_fuzz_perception_" + std::to_string(::getpid()));
  TempDir() { fs::create_directories(path); }
  ~TempDir() { fs::remove_all(path); }
};

// A small coloured cylinder (the rim of a cup), deterministic.
Cloud Cylinder() {
  Cloud c;
  for (int i = 0; i < 240; ++i) {
    const double a = 0.2618 * i, z = 0.002 * (i % 40);
    c.points.emplace_back(static_cast<float>(0.04 * std::cos(a)), static_cast<float>(0.04 * std::sin(a)), static_cast<float>(z));
    c.rgb.push_back({static_cast<uint8_t>(i), 100, 200});
  }
  return c;
}

std::string AsciiPcd(const Cloud& c) {
  std::ostringstream s;
  s << "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH " << c.size()
    << "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " << c.size() << "\nDATA ascii\n";
  for (const auto& p : c.points) s << p.x() << " " << p.y() << " " << p.z() << "\n";
  return s.str();
}

std::string AsciiPly(const Cloud& c) {
  std::ostringstream s;
  s << "ply\nformat ascii 1.0\nelement vertex " << c.size()
    << "\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  for (const auto& p : c.points) s << p.x() << " " << p.y() << " " << p.z() << "\n";
  return s.str();
}

void ExpectWellFormed(const Cloud& c, int iteration) {
  ASSERT_FALSE(c.empty()) << "iteration " << iteration << ": an accepted cloud has points";
  for (const auto& p : c.points) ASSERT_TRUE(p.allFinite()) << "iteration " << iteration;
  EXPECT_TRUE(c.rgb.empty() || c.rgb.size() == c.size()) << "iteration " << iteration;
  EXPECT_TRUE(c.normals.empty() || c.normals.size() == c.size()) << "iteration " << iteration;
}

TEST(PerceptionFuzz, CloudFilesLoadWellFormedOrFail) {
  TempDir dir;
  const Cloud cylinder = Cylinder();
  ASSERT_TRUE(SaveCloudFile(cylinder, (dir.path / "binary.pcd").string()).ok());
  struct Seed {
    std::string name, bytes;
  };
  const std::vector<Seed> seeds = {{"a.pcd", AsciiPcd(cylinder)},
                                   {"b.pcd", ReadAll(dir.path / "binary.pcd")},
                                   {"c.ply", AsciiPly(cylinder)}};
  Mutator mutator(61, {"\nDATA binary\n", "\nDATA binary_compressed\n", "FIELDS x y z rgb normal_x\n", "SIZE 8 8 8\n",
                       "TYPE U U U\n", "COUNT 3 1 1\n", "WIDTH 99999999\n", "HEIGHT 0\n", "POINTS -1\n", " nan", " inf",
                       "element vertex 4294967295\n", "property list uchar int vertex_indices\n", "format binary_little_endian 1.0\n",
                       std::string(16, '\xff'), std::string(8, '\0')});
  Outcomes outcomes;
  for (int i = 0; i < 900; ++i) {
    const Seed& seed = seeds[static_cast<size_t>(i) % seeds.size()];
    const fs::path file = dir.path / ("m" + seed.name);
    WriteAll(file, mutator.Mutate(seed.bytes));
    auto cloud = LoadCloudFile(file.string());
    outcomes.Check(cloud.status(), i);
    if (!cloud.ok()) continue;
    ExpectWellFormed(*cloud, i);
    auto esf = ComputeEsf(*cloud);  // PCL's ESF on whatever was accepted
    if (esf.ok()) {
      for (float v : *esf) ASSERT_TRUE(std::isfinite(v)) << "iteration " << i;
    } else {
      EXPECT_FALSE(esf.status().message().empty());
    }
  }
  // 47 of 900 pass the cloud-file checks (cloud_format_internal.h), which refuse what PCL
  // half-read before: a point with a value missing or unparsable, binary data of the wrong length.
  EXPECT_GT(outcomes.accepted, 30);
  EXPECT_GT(outcomes.rejected, 50);
}

TEST(PerceptionFuzz, GraspCsvAndCameraMatricesParseOrFail) {
  TempDir dir;
  std::ostringstream csv;
  csv << "grasp_id,m00,m01,m02,m03,m10,m11,m12,m13,m20,m21,m22,m23,m30,m31,m32,m33\n";
  for (int g = 0; g < 6; ++g) csv << g << ",1,0,0," << 0.01 * g << ",0,1,0,0,0,0,1,0.05,0,0,0,1\n";
  {  // the unmutated file parses
    WriteAll(dir.path / "grasps.csv", csv.str());
    auto grasps = LoadGraspsCsv((dir.path / "grasps.csv").string());
    ASSERT_TRUE(grasps.ok()) << grasps.status().ToString();
    ASSERT_EQ(grasps->size(), 6u);
  }
  Mutator mutator(71, {",", "\n", "nan", "1e400", "-0", "0.7071", "\"", ",,", "grasp_id", "\r\n"});
  Outcomes outcomes;
  for (int i = 0; i < 1500; ++i) {
    const fs::path file = dir.path / "grasps.csv";
    WriteAll(file, mutator.Mutate(csv.str()));
    auto grasps = LoadGraspsCsv(file.string());
    outcomes.Check(grasps.status(), i);
    if (!grasps.ok()) continue;
    for (const Grasp& g : *grasps) {
      const Eigen::Matrix3d r = g.pose.linear();
      ASSERT_TRUE(r.allFinite() && g.pose.translation().allFinite()) << "iteration " << i;
      EXPECT_LT((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 1e-6) << "iteration " << i;
    }
  }
  EXPECT_GT(outcomes.accepted, 20);
  EXPECT_GT(outcomes.rejected, 200);

  const std::string k = "615.0 0 320.0\n0 615.0 240.0\n0 0 1\n";
  Mutator matrices(72, {" ", "\n", "nan", "1e400", "x", "-", "0x10"});
  Outcomes matrix_outcomes;
  for (int i = 0; i < 1000; ++i) {
    const fs::path file = dir.path / "camera_intrinsics.txt";
    WriteAll(file, matrices.Mutate(k));
    auto m = LoadMatrixText(file.string(), 3, 3);
    matrix_outcomes.Check(m.status(), i);
    if (m.ok()) {
      EXPECT_EQ(m->rows(), 3);
      EXPECT_EQ(m->cols(), 3);
    }
  }
}

TEST(PerceptionFuzz, LabelAndColourImagesDecodeOrFail) {
  TempDir dir;
  Image label{.width = 16, .height = 12, .channels = 1, .data = std::vector<uint8_t>(16 * 12)};
  for (size_t i = 0; i < label.data.size(); ++i) label.data[i] = static_cast<uint8_t>(i % 3);
  ASSERT_TRUE(SaveImage(label, (dir.path / "label.png").string()).ok());
  const std::string png = ReadAll(dir.path / "label.png");
  ASSERT_TRUE(LoadLabelImage((dir.path / "label.png").string()).ok());
  Mutator mutator(81, {std::string(4, '\xff'), std::string(4, '\0'), "IDAT", "IEND", "IHDR"});
  Outcomes outcomes;
  for (int i = 0; i < 600; ++i) {
    const fs::path file = dir.path / "m.png";
    WriteAll(file, mutator.Mutate(png));
    auto as_label = LoadLabelImage(file.string());
    auto as_colour = LoadColorImage(file.string());
    for (const StatusOr<Image>* im : {&as_label, &as_colour}) {
      outcomes.Check(im->status(), i);
      if (!im->ok()) continue;
      const Image& m = **im;
      ASSERT_EQ(m.data.size(), static_cast<size_t>(m.width) * m.height * m.channels) << "iteration " << i;
    }
  }
  EXPECT_GT(outcomes.accepted, 2);  // PNG chunks carry CRCs: few mutants still decode
  EXPECT_GT(outcomes.rejected, 100);
}

// PCL's ESF samples point triples until enough span a triangle, so on these clouds it would
// never return; ComputeEsf refuses them first (a hang here shows as the ctest timeout).
TEST(EsfGuard, DegenerateCloudsAreInvalidArgumentNotAHang) {
  Cloud same, line, huge, thin;
  for (int i = 0; i < 200; ++i) {
    same.points.emplace_back(0.1f, 0.2f, 0.3f);
    line.points.emplace_back(0.001f * i, 0.002f * i, 0.0f);
    huge.points.emplace_back(i % 2 ? 3e38f : -3e38f, 1e-3f * i, 2e38f * ((i % 3) - 1));
  }
  thin = Cylinder();
  for (auto& p : thin.points) p.z() = 0, p.y() *= 1e-6f;  // a flat sliver: far fewer than 1% good triples
  for (const Cloud* c : {&same, &huge}) {
    auto esf = ComputeEsf(*c);
    ASSERT_FALSE(esf.ok()) << (c == &same ? "coincident" : "huge");
    EXPECT_EQ(esf.status().code(), StatusCode::kInvalidArgument);
    EXPECT_NE(esf.status().message().find("ESF"), std::string::npos) << esf.status().message();
  }
  // Exactly collinear points and a flat sliver: float rounding gives PCL enough "triangles" on
  // some, not on others. Either way the call returns: refused, or a finite descriptor.
  for (const Cloud* c : {&line, &thin}) {
    auto esf = ComputeEsf(*c);
    if (esf.ok()) for (float v : *esf) EXPECT_TRUE(std::isfinite(v));
    else EXPECT_EQ(esf.status().code(), StatusCode::kInvalidArgument);
  }
  // A real shape still gets its descriptor.
  auto cylinder = ComputeEsf(Cylinder());
  ASSERT_TRUE(cylinder.ok()) << cylinder.status().ToString();
  float sum = 0;
  for (float v : *cylinder) sum += v;
  EXPECT_NEAR(sum, 1.0f, 1e-3f);
}

}  // namespace
}  // namespace cage::perception
