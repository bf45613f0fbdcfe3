// The checks LoadCloudFile runs before PCL reads a PCD or PLY file (perception/src/
// cloud_format.cc): every file PCL's own writers produce passes and loads the same points;
// the fuzz findings and the headers that make PCL write past its buffer (seen under valgrind)
// are parse errors naming the line and the reason.
#include <gtest/gtest.h>

#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_types.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "cage/perception/io.h"

namespace cage::perception {
namespace {

namespace fs = std::filesystem;

struct TempDir {
  fs::path path = fs::temp_directory_path() / ("cage_cloud_format_" + std::to_string(::getpid()));
  TempDir() { fs::create_directories(path); }
  ~TempDir() { fs::remove_all(path); }
  std::string Write(const std::string& name, const std::string& bytes) const {
    std::ofstream(path / name, std::ios::binary) << bytes;
    return (path / name).string();
  }
};

std::string CorpusFile(const std::string& target, const std::string& name) {
  return std::string(CAGE_SOURCE_DIR) + "/tests/fuzz/corpus/" + target + "/" + name;
}

pcl::PointCloud<pcl::PointXYZRGBNormal> Sample(uint32_t width, uint32_t height) {
  pcl::PointCloud<pcl::PointXYZRGBNormal> c;
  c.width = width;
  c.height = height;
  c.resize(static_cast<size_t>(width) * height);
  for (size_t i = 0; i < c.size(); ++i) {
    c[i].x = 0.01f * i;
    c[i].y = -0.02f * i;
    c[i].z = 0.5f + 0.001f * i;
    c[i].r = static_cast<uint8_t>(i);
    c[i].g = 100;
    c[i].b = 200;
    c[i].normal_x = 0;
    c[i].normal_y = 0;
    c[i].normal_z = 1;
  }
  return c;
}

void ExpectSample(const StatusOr<Cloud>& cloud, size_t n, const std::string& what) {
  ASSERT_TRUE(cloud.ok()) << what << ": " << cloud.status().ToString();
  ASSERT_EQ(cloud->size(), n) << what;
  EXPECT_NEAR(cloud->points[7].y(), -0.14f, 1e-6) << what;
  EXPECT_NEAR(cloud->points[n - 1].z(), 0.5f + 0.001f * (n - 1), 1e-6) << what;
  ASSERT_TRUE(cloud->has_rgb()) << what;
  EXPECT_EQ(cloud->rgb[7][0], 7) << what;
  EXPECT_EQ(cloud->rgb[7][2], 200) << what;
  ASSERT_TRUE(cloud->has_normals()) << what;
  EXPECT_FLOAT_EQ(cloud->normals[3].z(), 1.0f) << what;
}

TEST(CloudFormat, EveryFileWrittenByPclPassesAndLoadsTheSamePoints) {
  TempDir dir;
  const auto flat = Sample(24, 1), organised = Sample(6, 4);
  for (const auto* c : {&flat, &organised}) {
    const std::string tag = c->height > 1 ? "organised" : "flat";
    const std::string a = (dir.path / (tag + "_a.pcd")).string(), b = (dir.path / (tag + "_b.pcd")).string(),
                      z = (dir.path / (tag + "_z.pcd")).string();
    ASSERT_EQ(pcl::io::savePCDFileASCII(a, *c), 0);
    ASSERT_EQ(pcl::io::savePCDFileBinary(b, *c), 0);
    ASSERT_EQ(pcl::io::savePCDFileBinaryCompressed(z, *c), 0);
    for (const std::string& f : {a, b, z}) ExpectSample(LoadCloudFile(f), c->size(), f);
    pcl::PLYWriter ply;
    for (bool binary : {false, true}) {
      for (bool camera : {false, true}) {
        if (!camera && c->height > 1) continue;  // PCL adds a range_grid element: refused, tested below
        const std::string f = (dir.path / (tag + (binary ? "_bin" : "_txt") + (camera ? "_cam" : "") + ".ply")).string();
        ASSERT_EQ(ply.write(f, *c, binary, camera), 0);
        ExpectSample(LoadCloudFile(f), c->size(), f);
      }
    }
  }
  const std::string grid = (dir.path / "grid.ply").string();
  pcl::PLYWriter ply;
  ASSERT_EQ(ply.write(grid, organised, false, false), 0);
  auto refused = LoadCloudFile(grid);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.status().message().find("range_grid is not supported"), std::string::npos) << refused.status().ToString();
}

// The fuzz findings (tests/fuzz/corpus) and the crafted headers that make PCL 1.13 write or
// read past its buffer under valgrind (COUNT after POINTS; binary data starting "#\nCOUNT").
TEST(CloudFormat, FuzzFindingsAndPclOverflowsAreParseErrors) {
  const struct {
    std::string target, file, expected;
  } cases[] = {
      {"fuzz_pcd", "points_not_width_x_height.pcd", ":10: POINTS 16744512 is not WIDTH x HEIGHT (4 x 1) (PCD)"},
      {"fuzz_pcd", "count_after_points.pcd", ":9: COUNT repeated or out of order"},
      {"fuzz_pcd", "data_like_header.pcd", "the data starts like a header line (COUNT): PCL would read it as one"},
      {"fuzz_ply", "colour_without_red.ply", ":4: unknown header line 'pry' (PLY)"},
  };
  for (const auto& c : cases) {
    auto cloud = LoadCloudFile(CorpusFile(c.target, c.file));
    ASSERT_FALSE(cloud.ok()) << c.file;
    EXPECT_EQ(cloud.status().code(), StatusCode::kParseError) << c.file;
    EXPECT_NE(cloud.status().message().find(c.expected), std::string::npos) << c.file << ": " << cloud.status().ToString();
  }
}

std::string Pcd(const std::string& header_middle, const std::string& data) {
  return "# .PCD v0.7\nVERSION 0.7\n" + header_middle + data;
}
const std::string kXyz = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n";
const std::string kPly = "ply\nformat ascii 1.0\nelement vertex 2\n";
const std::string kPlyXyz = "property float x\nproperty float y\nproperty float z\n";

TEST(CloudFormat, MalformedHeadersAndDataNameTheLineAndWhy) {
  TempDir dir;
  const struct {
    const char* name;
    std::string bytes, expected;
  } cases[] = {
      {"a.pcd", Pcd(kXyz + "WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n", "1 2 3\n"), "the header says 2 POINTS, the data has 1"},
      {"b.pcd", Pcd(kXyz + "WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n", "1 2 3\n4 5\n"), ":12: point 2 has 2 values, the header says 3"},
      {"c.pcd", Pcd(kXyz + "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n", "1 2 3\n4 5 6\n"), "more data lines than the 1 POINTS"},
      {"d.pcd", Pcd(kXyz + "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n", "1 2 1e400\n"), "value '1e400' of field 'z' is not a finite number"},
      {"e.pcd", Pcd("FIELDS x y z\nSIZE 1 4 4\nTYPE F F F\n", ""), "field 'x' is TYPE F with SIZE 1"},
      {"f.pcd", Pcd("FIELDS x y z\nSIZE 4 4 4\nTYPE F F U\nWIDTH 1\nPOINTS 1\nDATA ascii\n", "1 2 3\n"), "field z must be TYPE F SIZE 4 COUNT 1"},
      {"g.pcd", Pcd(kXyz + "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n", std::string(11, '\0')), "binary data is 11 bytes, the header implies 1 x 12 = 12"},
      {"h.pcd", Pcd(kXyz + "WIDTH 1\nPOINTS 1\nDATA ascii\nSIZE 4 4 4\n", ""), "the data starts like a header line (SIZE)"},
      {"i.pcd", Pcd(kXyz + "WIDTH 1\nHEIGHT 1\nPOINTS 1\nWIDTH 1\nDATA ascii\n", "1 2 3\n"), ":10: WIDTH repeated or out of order"},
      {"j.pcd", Pcd(kXyz + "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n", "1 2 nan\n"), ""},  // nan is PCL's own: accepted
      {"k.pcd", Pcd("FIELDS x y z normal_x\nSIZE 4 4 4 4\nTYPE F F F F\nWIDTH 1\nPOINTS 1\nDATA ascii\n", "1 2 3 0\n"), "normal_x, normal_y and normal_z come together"},
      {"l.pcd", Pcd(kXyz + "WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary_compressed\n", std::string("\x04\0\0\0\x0c\0\0\0", 8) + "abcdefgh"), "binary_compressed data says 4 compressed bytes, the file holds 8"},
      {"m.pcd", Pcd(kXyz + "WIDTH 70000\nHEIGHT 70000\nPOINTS 4900000000\nDATA binary\n", ""), "POINTS must be one integer from 1 to 4294967295"},
      {"a.ply", kPly + "property float x\nproperty float y\nproperty double z\nend_header\n0 0 0\n1 1 1\n", "vertex property z must be float (float32)"},
      {"b.ply", kPly + kPlyXyz + "property uchar red\nproperty float w\nproperty uchar green\nproperty uchar blue\nend_header\n", "vertex colour must be red green blue, in this order and together"},
      {"c.ply", kPly + kPlyXyz + "end_header\n0 0 0\n1 1 1\n2 2 2\n", ":10: data after the last element"},
      {"d.ply", kPly + kPlyXyz + "end_header\n0 0 0\n1 1\n", ":9: element 'vertex' line has fewer values than its properties"},
      {"e.ply", kPly + kPlyXyz + "property uchar i\nend_header\n0 0 0 1\n1 1 1 256\n", "value '256' of 'i' is not an unsigned integer in range"},
      {"f.ply", "ply\nformat ascii 1.0\nobj_info num_cols 3\nobj_info num_rows 1\nelement vertex 2\n" + kPlyXyz + "end_header\n", "obj_info num_cols x num_rows (3 x 1) is not the vertex count 2"},
      {"g.ply", kPly + kPlyXyz + "element camera 1\nproperty int viewportx\nproperty int viewporty\nend_header\n0 0 0\n1 1 1\n5 1\n", "camera viewportx x viewporty (5 x 1) is not the vertex count 2"},
      {"h.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 1\n" + kPlyXyz + "end_header\n" + std::string(13, '\0'), "1 bytes after the last element (at byte"},
      {"i.ply", kPly + kPlyXyz + "property list uchar float w\nend_header\n", "vertex property 'w' is a list (not supported)"},
      {"j.ply", "ply\nformat ascii 1.0\nelement vertex 1\n" + kPlyXyz + "element face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n3 0 0 0\n2 0\n", ":12: element 'face' line has fewer values than its properties"},
      {"k.ply", "ply\r\nformat ascii 1.0\nelement vertex 1\n", ":2: a line without CR LF in a CR LF file"},
  };
  for (const auto& c : cases) {
    auto cloud = LoadCloudFile(dir.Write(c.name, c.bytes));
    if (c.expected.empty()) {
      EXPECT_TRUE(cloud.ok() || cloud.status().code() == StatusCode::kInvalidArgument) << c.name << ": " << cloud.status().ToString();
      continue;
    }
    ASSERT_FALSE(cloud.ok()) << c.name;
    EXPECT_EQ(cloud.status().code(), StatusCode::kParseError) << c.name;
    EXPECT_NE(cloud.status().message().find(c.expected), std::string::npos) << c.name << ": " << cloud.status().ToString();
  }
}

}  // namespace
}  // namespace cage::perception
