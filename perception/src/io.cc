// Readers for capture folders, clouds and images. PCL and OpenCV do the format work; this file
// only checks what they return and turns exceptions and empty results into Status values.
#include "cage/perception/io.h"

#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <pcl/PCLPointCloud2.h>
#include <pcl/common/io.h>
#include <pcl/conversions.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>

#include "cage/kg/input.h"
#include "cloud_format_internal.h"
#include "pcl_internal.h"

namespace cage::perception {
namespace {

namespace fs = std::filesystem;

// A regular capture file below the bound (kg::CheckInputFile), its kind named in errors.
Status RequireFile(const std::string& path, const std::string& what) {
  Status s = kg::CheckInputFile(path, kg::InputKind::kCapture);
  return s.ok() ? s : Status(s.code(), what + ": " + s.message());
}

// The image size of a PNG from its header (the IHDR chunk, which the format puts first), checked
// against CaptureLimits before anything is decoded.
Status CheckPngSize(const std::string& bytes, const std::string& path, const std::string& what) {
  // signature (8), IHDR length (4), "IHDR" (4), width (4, big-endian), height (4)
  if (bytes.size() < 24 || std::memcmp(bytes.data() + 12, "IHDR", 4) != 0)
    return ParseError(what + " has no PNG image header (IHDR) where the format puts it: " + path);
  auto be32 = [&](size_t at) {
    const auto* b = reinterpret_cast<const unsigned char*>(bytes.data() + at);
    return (uint32_t{b[0]} << 24) | (uint32_t{b[1]} << 16) | (uint32_t{b[2]} << 8) | uint32_t{b[3]};
  };
  const uint64_t width = be32(16), height = be32(20);
  if (width == 0 || height == 0) return ParseError(what + " has an empty size in its PNG header: " + path);
  if (width > CaptureLimits::kMaxImageSide || height > CaptureLimits::kMaxImageSide ||
      width * height > CaptureLimits::kMaxImagePixels)
    return OutOfRangeError(what + " is " + std::to_string(width) + "x" + std::to_string(height) +
                           " pixels, above the limit of " + std::to_string(CaptureLimits::kMaxImageSide) +
                           " per side and " + std::to_string(CaptureLimits::kMaxImagePixels) +
                           " pixels (refused before decoding): " + path);
  return Status::Ok();
}

// PNG only. OpenCV picks a decoder by the file's content, not its name: a ".png" holding a
// DICOM, JPEG 2000 or GDAL-readable file reached those parsers (a fuzzed DICOM made GDCM abort
// the process). So the bytes are read here, bounded, must start with the PNG signature, and
// are decoded from memory (OpenCV's PNG decoder claims a PNG signature before the others).
StatusOr<cv::Mat> ReadImage(const std::string& path, int flags, const std::string& what) {
  auto bytes = kg::ReadInputFile(path, kg::InputKind::kCapture);
  if (!bytes.ok()) return Status(bytes.status().code(), what + ": " + bytes.status().message());
  static constexpr unsigned char kPngSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (bytes->size() < sizeof kPngSignature || std::memcmp(bytes->data(), kPngSignature, sizeof kPngSignature) != 0)
    return ParseError(what + " is not a PNG file (CAGE reads PNG images only): " + path);
  CAGE_RETURN_IF_ERROR(CheckPngSize(*bytes, path, what));
  cv::Mat m;
  try {
    const cv::Mat raw(1, static_cast<int>(bytes->size()), CV_8UC1, bytes->data());
    m = cv::imdecode(raw, flags);
  } catch (const cv::Exception& e) {
    return ParseError(what + " could not be decoded: " + path + ": " + e.what());
  }
  if (m.empty()) return ParseError(what + " could not be decoded (a damaged PNG?): " + path);
  return m;
}

std::string Lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

}  // namespace

Status CheckCloudLimits(const Cloud& cloud, const std::string& what) {
  if (cloud.size() > CaptureLimits::kMaxCloudPoints)
    return OutOfRangeError(what + ": " + std::to_string(cloud.size()) + " points, at most " +
                           std::to_string(CaptureLimits::kMaxCloudPoints) + " allowed");
  for (size_t i = 0; i < cloud.size(); ++i) {
    const Eigen::Vector3f& p = cloud.points[i];
    if (!(p.cwiseAbs().maxCoeff() <= CaptureLimits::kMaxCoordinate) && p.allFinite()) {
      std::ostringstream s;
      s << what << ": point " << i << " (" << p.x() << " " << p.y() << " " << p.z() << ") is out of range (|coordinate| <= "
        << CaptureLimits::kMaxCoordinate << ")";
      return OutOfRangeError(s.str());
    }
  }
  return Status::Ok();
}

Cloud Cloud::Subset(const std::vector<int>& indices) const {
  Cloud out;
  out.points.reserve(indices.size());
  for (int i : indices) out.points.push_back(points[i]);
  if (has_rgb()) for (int i : indices) out.rgb.push_back(rgb[i]);
  if (has_normals()) for (int i : indices) out.normals.push_back(normals[i]);
  if (pixels.size() == points.size()) for (int i : indices) out.pixels.push_back(pixels[i]);
  return out;
}

bool CameraModel::Project(const Eigen::Vector3d& world, Eigen::Vector2d* pixel, double* depth) const {
  const Eigen::Vector3d c = camera_to_world.inverse() * world;
  if (depth) *depth = c.z();
  if (!(c.z() > 1e-9)) return false;
  const Eigen::Vector3d h = intrinsics * c;
  *pixel = Eigen::Vector2d(h.x() / h.z(), h.y() / h.z());
  return true;
}

Eigen::Vector3d CameraModel::Unproject(double u, double v, double z) const {
  const double fx = intrinsics(0, 0), fy = intrinsics(1, 1), cx = intrinsics(0, 2), cy = intrinsics(1, 2);
  const Eigen::Vector3d c((u - cx) * z / fx, (v - cy) * z / fy, z);
  return camera_to_world * c;
}

StatusOr<Eigen::MatrixXd> LoadMatrixText(const std::string& path, int rows, int cols) {
  CAGE_RETURN_IF_ERROR(RequireFile(path, "matrix file"));
  std::ifstream in(path);
  if (!in) return IoError("cannot open " + path);
  Eigen::MatrixXd m(rows, cols);
  for (int r = 0; r < rows; ++r) {
    std::string line;
    // Skip blank lines so a trailing newline or an empty first line does not matter.
    do {
      if (!std::getline(in, line)) {
        return ParseError(path + ": expected " + std::to_string(rows) + " rows of " + std::to_string(cols) +
                          " numbers, found " + std::to_string(r));
      }
    } while (line.find_first_not_of(" \t\r") == std::string::npos);
    std::istringstream ls(line);
    for (int c = 0; c < cols; ++c) {
      if (!(ls >> m(r, c))) {
        return ParseError(path + ":" + std::to_string(r + 1) + ": expected " + std::to_string(cols) + " numbers");
      }
      if (!std::isfinite(m(r, c))) return ParseError(path + ":" + std::to_string(r + 1) + ": non-finite number");
    }
  }
  return m;
}

StatusOr<DepthImage> LoadDepthImage(const std::string& path) {
  CAGE_ASSIGN_OR_RETURN(cv::Mat m, ReadImage(path, cv::IMREAD_ANYDEPTH | cv::IMREAD_GRAYSCALE, "depth image"));
  if (m.depth() != CV_16U || m.channels() != 1) {
    return InvalidArgumentError("depth image must be 16-bit single channel (millimetres): " + path);
  }
  DepthImage d;
  d.width = m.cols;
  d.height = m.rows;
  d.millimetres.resize(static_cast<size_t>(m.rows) * m.cols);
  size_t valid = 0;
  for (int v = 0; v < m.rows; ++v) {
    const uint16_t* row = m.ptr<uint16_t>(v);
    for (int u = 0; u < m.cols; ++u) {
      d.millimetres[static_cast<size_t>(v) * m.cols + u] = row[u];
      valid += row[u] != 0;
    }
  }
  if (valid == 0) return InvalidArgumentError("depth image has no valid reading (all zero): " + path);
  return d;
}

StatusOr<Image> LoadColorImage(const std::string& path) {
  CAGE_ASSIGN_OR_RETURN(cv::Mat m, ReadImage(path, cv::IMREAD_COLOR, "colour image"));
  Image img;
  img.width = m.cols;
  img.height = m.rows;
  img.channels = 3;
  img.data.resize(static_cast<size_t>(m.rows) * m.cols * 3);
  for (int v = 0; v < m.rows; ++v) std::memcpy(&img.data[static_cast<size_t>(v) * m.cols * 3], m.ptr<uint8_t>(v), m.cols * 3);
  return img;
}

StatusOr<Image> LoadLabelImage(const std::string& path) {
  CAGE_ASSIGN_OR_RETURN(cv::Mat m, ReadImage(path, cv::IMREAD_UNCHANGED, "label image"));
  if (m.depth() != CV_8U) return InvalidArgumentError("label image must be 8-bit: " + path);
  if (m.channels() != 1) {
    std::vector<cv::Mat> ch;
    cv::split(m, ch);
    for (size_t c = 1; c < std::min<size_t>(3, ch.size()); ++c) {
      if (cv::countNonZero(ch[c] != ch[0]) != 0) {
        return InvalidArgumentError("label image has colour (channels differ); write label ids as a grey PNG: " + path);
      }
    }
    m = ch[0];
  }
  Image img;
  img.width = m.cols;
  img.height = m.rows;
  img.channels = 1;
  img.data.resize(static_cast<size_t>(m.rows) * m.cols);
  for (int v = 0; v < m.rows; ++v) std::memcpy(&img.data[static_cast<size_t>(v) * m.cols], m.ptr<uint8_t>(v), m.cols);
  return img;
}

Status SaveImage(const Image& image, const std::string& path) {
  if (image.empty() || (image.channels != 1 && image.channels != 3)) return InvalidArgumentError("SaveImage: empty image");
  cv::Mat m(image.height, image.width, image.channels == 3 ? CV_8UC3 : CV_8UC1, const_cast<uint8_t*>(image.data.data()));
  try {
    if (!cv::imwrite(path, m)) return IoError("could not write image " + path);
  } catch (const cv::Exception& e) {
    return IoError("could not write image " + path + ": " + e.what());
  }
  return Status::Ok();
}

StatusOr<RgbdFrame> LoadRgbdFolder(const std::string& folder) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) return NotFoundError("RGB-D folder not found: " + folder);
  const fs::path dir(folder);
  RgbdFrame frame;
  frame.source = folder;
  CAGE_ASSIGN_OR_RETURN(frame.depth, LoadDepthImage((dir / "depth.png").string()));
  const std::string color_path = (dir / "color.png").string();
  if (fs::exists(color_path, ec)) {
    CAGE_ASSIGN_OR_RETURN(frame.color, LoadColorImage(color_path));
    if (frame.color.width != frame.depth.width || frame.color.height != frame.depth.height) {
      return InvalidArgumentError("colour image is " + std::to_string(frame.color.width) + "x" +
                                  std::to_string(frame.color.height) + " but depth is " +
                                  std::to_string(frame.depth.width) + "x" + std::to_string(frame.depth.height) +
                                  " (they must be registered): " + folder);
    }
  }
  CAGE_ASSIGN_OR_RETURN(Eigen::MatrixXd k, LoadMatrixText((dir / "camera_intrinsics.txt").string(), 3, 3));
  CAGE_ASSIGN_OR_RETURN(Eigen::MatrixXd pose, LoadMatrixText((dir / "camera_pose.txt").string(), 4, 4));
  if (k(0, 0) <= 0 || k(1, 1) <= 0 || std::abs(k(2, 2) - 1.0) > 1e-6) {
    return ParseError((dir / "camera_intrinsics.txt").string() + ": not a pinhole matrix (need fx, fy > 0, K[2][2] = 1)");
  }
  const Eigen::Matrix3d r = pose.topLeftCorner<3, 3>();
  if ((r.transpose() * r - Eigen::Matrix3d::Identity()).norm() > 1e-3 || r.determinant() < 0) {
    return ParseError((dir / "camera_pose.txt").string() + ": top-left 3x3 is not a rotation");
  }
  frame.camera.intrinsics = k;
  frame.camera.camera_to_world.linear() = r;
  frame.camera.camera_to_world.translation() = pose.topRightCorner<3, 1>();
  frame.camera.width = frame.depth.width;
  frame.camera.height = frame.depth.height;
  return frame;
}

StatusOr<Cloud> LoadCloudFile(const std::string& path) {
  const std::string ext = Lower(fs::path(path).extension().string());
  if (ext != ".pcd" && ext != ".ply") {
    CAGE_RETURN_IF_ERROR(RequireFile(path, "cloud file"));
    return InvalidArgumentError("cloud file must be .pcd or .ply: " + path);
  }
  // PCL's readers trust the file (cloud_format_internal.h): they read only what passed our
  // checks of the whole file.
  auto bytes = kg::ReadInputFile(path, kg::InputKind::kCapture);
  if (!bytes.ok()) return Status(bytes.status().code(), "cloud file: " + bytes.status().message());
  CAGE_RETURN_IF_ERROR(ext == ".pcd" ? internal::CheckPcdFile(*bytes, path) : internal::CheckPlyFile(*bytes, path));
  pcl::PCLPointCloud2 blob;
  int rc = -1;
  try {
    if (ext == ".pcd") {
      pcl::PCDReader reader;
      rc = reader.read(path, blob);
    } else {
      pcl::PLYReader reader;
      rc = reader.read(path, blob);
    }
  } catch (const std::exception& e) {
    return ParseError("could not read cloud " + path + ": " + e.what());
  }
  if (rc < 0) return ParseError("could not read cloud " + path + " (PCL reader error " + std::to_string(rc) + ")");
  if (pcl::getFieldIndex(blob, "x") < 0 || pcl::getFieldIndex(blob, "y") < 0 || pcl::getFieldIndex(blob, "z") < 0) {
    return ParseError("cloud " + path + " has no x y z fields");
  }
  const bool has_rgb = pcl::getFieldIndex(blob, "rgb") >= 0 || pcl::getFieldIndex(blob, "rgba") >= 0 ||
                       pcl::getFieldIndex(blob, "red") >= 0;
  const bool has_normals = pcl::getFieldIndex(blob, "normal_x") >= 0;
  Cloud out;
  auto keep = [](float x, float y, float z) { return std::isfinite(x) && std::isfinite(y) && std::isfinite(z); };
  try {
    if (has_rgb) {
      pcl::PointCloud<pcl::PointXYZRGB> c;
      pcl::fromPCLPointCloud2(blob, c);
      for (const auto& p : c) {
        if (!keep(p.x, p.y, p.z)) continue;
        out.points.emplace_back(p.x, p.y, p.z);
        out.rgb.push_back({p.r, p.g, p.b});
      }
    } else {
      pcl::PointCloud<pcl::PointXYZ> c;
      pcl::fromPCLPointCloud2(blob, c);
      for (const auto& p : c) {
        if (keep(p.x, p.y, p.z)) out.points.emplace_back(p.x, p.y, p.z);
      }
    }
    if (has_normals) {
      pcl::PointCloud<pcl::PointXYZ> xyz;
      pcl::PointCloud<pcl::Normal> n;
      pcl::fromPCLPointCloud2(blob, xyz);
      pcl::fromPCLPointCloud2(blob, n);
      for (size_t i = 0; i < xyz.size(); ++i) {
        if (keep(xyz[i].x, xyz[i].y, xyz[i].z)) out.normals.emplace_back(n[i].normal_x, n[i].normal_y, n[i].normal_z);
      }
      if (out.normals.size() != out.points.size()) out.normals.clear();
    }
  } catch (const std::exception& e) {
    return ParseError("could not convert cloud " + path + ": " + e.what());
  }
  if (out.empty()) return InvalidArgumentError("cloud " + path + " has no finite points");
  CAGE_RETURN_IF_ERROR(CheckCloudLimits(out, "cloud " + path));
  return out;
}

Status SaveCloudFile(const Cloud& cloud, const std::string& path) {
  pcl::PointCloud<pcl::PointXYZRGB> c;
  c.resize(cloud.size());
  for (size_t i = 0; i < cloud.size(); ++i) {
    c[i].x = cloud.points[i].x();
    c[i].y = cloud.points[i].y();
    c[i].z = cloud.points[i].z();
    if (cloud.has_rgb()) {
      c[i].r = cloud.rgb[i][0];
      c[i].g = cloud.rgb[i][1];
      c[i].b = cloud.rgb[i][2];
    }
  }
  c.width = static_cast<uint32_t>(c.size());
  c.height = 1;
  try {
    if (pcl::io::savePCDFileBinary(path, c) < 0) return IoError("could not write " + path);
  } catch (const std::exception& e) {
    return IoError("could not write " + path + ": " + e.what());
  }
  return Status::Ok();
}

}  // namespace cage::perception
