// Reading sensor data for the perception pipeline: RGB-D capture folders, point cloud files
// (PCD, PLY) and label images (affordance masks). Images are read with OpenCV, clouds with
// PCL; only the two small text matrices (K, camera pose) are parsed here.
//
//   auto frame = LoadRgbdFolder("../shared/datasets/real_rgbd/mug_1");
//   if (!frame.ok()) return frame.status();      // names the missing / malformed file
//   auto cloud = LoadCloudFile("object_cloud.pcd");
//
// A capture folder holds depth.png (16-bit mm), color.png (optional, BGR), camera_intrinsics.txt
// (3x3 K) and camera_pose.txt (4x4 camera-to-world, row-major). Every failure is a Status:
// kNotFound (missing file), kParseError (malformed matrix), kInvalidArgument (sizes disagree,
// wrong bit depth, empty depth), kOutOfRange (beyond CaptureLimits: an image's size is read
// from its PNG header and a cloud's point count from its PCD / PLY header, before decoding).
#pragma once

#include <cstdint>
#include <string>

#include "cage/kg/status.h"
#include "cage/perception/types.h"

namespace cage::perception {

// What perception accepts (docs/perception.md, "Limits"). Images and clouds beyond these are
// refused before they are decoded: a small compressed file can claim a huge image (a 1.7 MB
// PNG of 30000 x 30000 16-bit pixels decodes to 1.8 GB).
struct CaptureLimits {
  static constexpr int kMaxImageSide = 8192;                   // pixels, width or height
  static constexpr uint64_t kMaxImagePixels = 3840ull * 2160;  // 4K UHD: 8.3 M pixels
  static constexpr uint64_t kMaxCloudPoints = 3840ull * 2160;  // one point per pixel of the largest image
  // |x|, |y|, |z| of a cloud's point, in the cloud's unit (metres for the captures): a point
  // farther away is a sensor or file error (1e30 made an image size overflow in the pinch pass).
  static constexpr double kMaxCoordinate = 1e5;
};

// kOutOfRange naming `what` when `cloud` has more than kMaxCloudPoints points or a coordinate
// beyond kMaxCoordinate (the first such point by index and value); non-finite points are the
// caller's to drop (LoadCloudFile does).
Status CheckCloudLimits(const Cloud& cloud, const std::string& what);

StatusOr<RgbdFrame> LoadRgbdFolder(const std::string& folder);

// Reads an `rows` x `cols` matrix of whitespace-separated numbers.
StatusOr<Eigen::MatrixXd> LoadMatrixText(const std::string& path, int rows, int cols);

// A depth PNG (16-bit, millimetres).
StatusOr<DepthImage> LoadDepthImage(const std::string& path);
// A colour image as 8-bit BGR.
StatusOr<Image> LoadColorImage(const std::string& path);
// A label image (PNG) as one 8-bit channel; a colour PNG is reduced to its first channel only
// when all three channels agree, otherwise kInvalidArgument.
StatusOr<Image> LoadLabelImage(const std::string& path);
// Writes an 8-bit image (BGR or single channel) with OpenCV; the format follows the extension.
Status SaveImage(const Image& image, const std::string& path);

// A PCD or PLY cloud (x y z, optionally rgb / normals). Points with non-finite coordinates
// are dropped. kInvalidArgument if the cloud is empty; kOutOfRange beyond CaptureLimits (the
// point count from the header, before PCL reads the data).
StatusOr<Cloud> LoadCloudFile(const std::string& path);
// Writes a binary PCD (x y z rgb).
Status SaveCloudFile(const Cloud& cloud, const std::string& path);

}  // namespace cage::perception
