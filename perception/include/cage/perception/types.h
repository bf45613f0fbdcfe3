// Plain data types of the perception pipeline: camera model, RGB-D frame, point cloud, plane.
//
// They hold Eigen and std types only (no PCL, no OpenCV), so any module may include them
// cheaply; conversions to PCL clouds and OpenCV images live inside perception/src.
//
//   CameraModel cam = ...;                       // K + camera-to-world pose
//   Eigen::Vector3d p = cam.Unproject(u, v, z);  // pixel + depth (m) -> world point
//   Eigen::Vector2d uv;
//   if (cam.Project(p, &uv)) ...                 // world point -> pixel (false if behind)
//
// Conventions: metres, world frame z up with the table near z = 0 for the shipped captures;
// colours are 8-bit RGB triples; images are row-major, 8-bit BGR (OpenCV's order) or 16-bit
// depth in millimetres with 0 meaning "no reading".
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace cage::perception {

// A pinhole camera with its pose in the world.
struct CameraModel {
  Eigen::Matrix3d intrinsics = Eigen::Matrix3d::Identity();     // K: fx 0 cx; 0 fy cy; 0 0 1
  Eigen::Isometry3d camera_to_world = Eigen::Isometry3d::Identity();
  int width = 0;   // image size in pixels (0 = unknown)
  int height = 0;

  // World point -> pixel (u right, v down). False when the point is behind the camera.
  // `depth` (optional) receives the camera-frame z in metres.
  bool Project(const Eigen::Vector3d& world, Eigen::Vector2d* pixel, double* depth = nullptr) const;
  // Pixel (u, v) at camera-frame depth z (metres) -> world point.
  Eigen::Vector3d Unproject(double u, double v, double z) const;
  // Camera centre in the world.
  Eigen::Vector3d Centre() const { return camera_to_world.translation(); }
};

// An 8-bit image: BGR (channels 3) or single-channel labels / grey (channels 1).
struct Image {
  int width = 0;
  int height = 0;
  int channels = 0;
  std::vector<uint8_t> data;  // row-major, interleaved
  bool empty() const { return data.empty(); }
  uint8_t at(int u, int v, int c = 0) const { return data[(static_cast<size_t>(v) * width + u) * channels + c]; }
};

// A 16-bit depth image in millimetres; 0 = no reading.
struct DepthImage {
  int width = 0;
  int height = 0;
  std::vector<uint16_t> millimetres;
  bool empty() const { return millimetres.empty(); }
  uint16_t at(int u, int v) const { return millimetres[static_cast<size_t>(v) * width + u]; }
};

// One RGB-D capture: depth + colour (registered to the depth camera) + camera model.
struct RgbdFrame {
  DepthImage depth;
  Image color;  // may be empty
  CameraModel camera;
  std::string source;  // where it was read from (folder), for provenance
};

// A point cloud in the world frame with optional colours and normals (same length as points
// when present). `pixels` (optional) remembers the source pixel index of each point
// (v * width + u) when the cloud came from a depth image.
struct Cloud {
  std::vector<Eigen::Vector3f> points;
  std::vector<std::array<uint8_t, 3>> rgb;  // empty or size() entries
  std::vector<Eigen::Vector3f> normals;     // empty or size() entries
  std::vector<int> pixels;                  // empty or size() entries

  size_t size() const { return points.size(); }
  bool empty() const { return points.empty(); }
  bool has_rgb() const { return !rgb.empty() && rgb.size() == points.size(); }
  bool has_normals() const { return !normals.empty() && normals.size() == points.size(); }
  // The points at `indices`, with their colours / normals / pixels.
  Cloud Subset(const std::vector<int>& indices) const;
};

// A plane n . p + d = 0 with unit normal n pointing up (towards the objects).
struct Plane {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  double d = 0.0;
  double SignedDistance(const Eigen::Vector3d& p) const { return normal.dot(p) + d; }
};

}  // namespace cage::perception
