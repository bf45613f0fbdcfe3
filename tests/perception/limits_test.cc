// CaptureLimits (perception/io.h) and the module boundary (pipeline.h): images and clouds
// beyond the limits are refused from their headers, before decoding; a far-away point is a
// typed error, and no library exception leaves Perceive. No real data needed.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

#include "cage/perception/grasps.h"
#include "cage/perception/io.h"
#include "cage/perception/pipeline.h"
#include "test_files.h"

namespace cage::perception {
namespace {

namespace fs = std::filesystem;

fs::path TempDir(const std::string& name) { return cage::testing::TempDir("cage_perception_limits", name); }
std::string Read(const fs::path& p) { return cage::testing::ReadFile(p); }
void Write(const fs::path& p, const std::string& s) { cage::testing::WriteFile(p, s); }

// A real small PNG with the size in its header replaced (its CRC then no longer matches: a
// decoder would fail on it, so only a check of the header can give the limit's error).
std::string PngClaiming(uint32_t width, uint32_t height) {
  std::string png = Read(std::string(CAGE_SOURCE_DIR) + "/tests/fuzz/corpus/fuzz_png/depth16.png");
  EXPECT_EQ(png.substr(12, 4), "IHDR");
  for (int k = 0; k < 4; ++k) {
    png[16 + k] = static_cast<char>((width >> (24 - 8 * k)) & 0xff);
    png[20 + k] = static_cast<char>((height >> (24 - 8 * k)) & 0xff);
  }
  return png;
}

TEST(CaptureLimits, ImagesBeyondTheLimitAreRefusedFromTheirHeader) {
  const fs::path d = TempDir("png");
  const uint32_t side = CaptureLimits::kMaxImageSide;
  for (const auto& [w, h] : {std::pair<uint32_t, uint32_t>{30000, 30000}, {side + 1, 1}, {1, side + 1}, {side, side}}) {
    const fs::path p = d / "big.png";
    Write(p, PngClaiming(w, h));
    for (const Status& s : {LoadDepthImage(p.string()).status(), LoadColorImage(p.string()).status(),
                            LoadLabelImage(p.string()).status()}) {
      EXPECT_EQ(s.code(), StatusCode::kOutOfRange) << w << "x" << h << ": " << s.ToString();
      EXPECT_NE(s.message().find(std::to_string(w) + "x" + std::to_string(h) + " pixels, above the limit"), std::string::npos)
          << s.ToString();
      EXPECT_NE(s.message().find("big.png"), std::string::npos) << s.ToString();
    }
  }
  // Within the limits: the header check passes and the decoder reads the real file.
  auto ok = LoadDepthImage(std::string(CAGE_SOURCE_DIR) + "/tests/fuzz/corpus/fuzz_png/depth16.png");
  EXPECT_TRUE(ok.ok()) << ok.status().ToString();
  // A PNG without its IHDR first is damaged.
  std::string no_ihdr = PngClaiming(8, 8);
  no_ihdr.replace(12, 4, "IDAT");
  Write(d / "no_ihdr.png", no_ihdr);
  EXPECT_EQ(LoadColorImage((d / "no_ihdr.png").string()).status().code(), StatusCode::kParseError);
}

TEST(CaptureLimits, CloudsWithTooManyPointsAreRefusedFromTheirHeader) {
  const fs::path d = TempDir("count");
  const std::string n = std::to_string(CaptureLimits::kMaxCloudPoints + 1);
  // Headers only: the count is refused before the data (absent here) would be looked at.
  Write(d / "many.pcd", "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH " + n +
                            "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " + n + "\nDATA binary\n");
  Write(d / "many.ply", "ply\nformat binary_little_endian 1.0\nelement vertex " + n +
                            "\nproperty float x\nproperty float y\nproperty float z\nend_header\n");
  for (const char* f : {"many.pcd", "many.ply"}) {
    const Status s = LoadCloudFile((d / f).string()).status();
    EXPECT_EQ(s.code(), StatusCode::kOutOfRange) << f << ": " << s.ToString();
    EXPECT_NE(s.message().find(n), std::string::npos) << s.ToString();
    EXPECT_NE(s.message().find("refused before reading"), std::string::npos) << s.ToString();
  }
}

// A flat plate wider than the gripper (the antipodal pass finds nothing, the pinch pass runs)
// with one point far away.
Cloud PlateWithAFarPoint(float far) {
  Cloud c;
  for (double x = -0.15; x <= 0.15; x += 0.004)
    for (double y = -0.15; y <= 0.15; y += 0.004) {
      c.points.emplace_back(static_cast<float>(x), static_cast<float>(y), 0.003f);
      c.normals.emplace_back(0.0f, 0.0f, 1.0f);
    }
  c.points[7] = Eigen::Vector3f(far, far, far);
  return c;
}

// The probe's abort: (umax - umin) / pixel of a point at 1e30 overflowed an int, and cv::Mat
// threw on the negative size. The pass now compares before it casts.
TEST(CaptureLimits, APointAt1e30NeitherThrowsInTheGraspSamplerNorReachesIt) {
  const Cloud plate = PlateWithAFarPoint(1e30f);
  AntipodalOptions opt;
  opt.count = 10;
  StatusOr<std::vector<Grasp>> grasps = InternalError("unset");
  EXPECT_NO_THROW(grasps = SampleAntipodalGrasps(plate, opt, Eigen::Vector3d::UnitZ(), Eigen::Vector3d(0, 0, 1)));
  EXPECT_EQ(grasps.status().code(), StatusCode::kFailedPrecondition) << grasps.status().ToString();

  // Perceive refuses such a cloud before any stage, naming the point.
  PerceptionInput in;
  in.cloud = plate;
  in.source = "plate.pcd";
  PerceptionOptions po;
  po.object_class = "pan";
  StatusOr<PerceivedObject> obj = InternalError("unset");
  EXPECT_NO_THROW(obj = Perceive(in, po));
  ASSERT_FALSE(obj.ok());
  EXPECT_EQ(obj.status().code(), StatusCode::kOutOfRange) << obj.status().ToString();
  EXPECT_NE(obj.status().message().find("plate.pcd: point 7"), std::string::npos) << obj.status().ToString();
  EXPECT_NE(obj.status().message().find("out of range"), std::string::npos) << obj.status().ToString();

  // The same from a file: LoadCloudFile names the file.
  const fs::path d = TempDir("far");
  std::ostringstream pcd;
  pcd << "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\n"
         "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n0 0 0\n1e30 1e30 1e30\n0.1 0 0\n";
  Write(d / "far.pcd", pcd.str());
  const Status s = LoadCloudFile((d / "far.pcd").string()).status();
  EXPECT_EQ(s.code(), StatusCode::kOutOfRange) << s.ToString();
  EXPECT_NE(s.message().find("far.pcd: point 1"), std::string::npos) << s.ToString();
  // At the limit a point is accepted.
  std::ostringstream near;
  near << "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\n"
          "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA ascii\n0 0 0\n"
       << CaptureLimits::kMaxCoordinate << " 0 0\n";
  Write(d / "near.pcd", near.str());
  EXPECT_TRUE(LoadCloudFile((d / "near.pcd").string()).ok());
}

}  // namespace
}  // namespace cage::perception
