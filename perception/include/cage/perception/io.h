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
// wrong bit depth, empty depth).
#pragma once

#include <string>

#include "cage/kg/status.h"
#include "cage/perception/types.h"

namespace cage::perception {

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
// are dropped. kInvalidArgument if the cloud is empty.
StatusOr<Cloud> LoadCloudFile(const std::string& path);
// Writes a binary PCD (x y z rgb).
Status SaveCloudFile(const Cloud& cloud, const std::string& path);

}  // namespace cage::perception
