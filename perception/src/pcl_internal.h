// Conversions between cage::perception::Cloud and PCL clouds. Internal: include only from
// perception/src/*.cc (PCL headers are slow to compile; public headers stay PCL-free).
#pragma once

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include "cage/perception/types.h"

namespace cage::perception::internal {

inline pcl::PointCloud<pcl::PointXYZ>::Ptr ToPclXyz(const Cloud& cloud) {
  auto out = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  out->resize(cloud.size());
  for (size_t i = 0; i < cloud.size(); ++i) {
    (*out)[i].x = cloud.points[i].x();
    (*out)[i].y = cloud.points[i].y();
    (*out)[i].z = cloud.points[i].z();
  }
  out->width = static_cast<uint32_t>(cloud.size());
  out->height = 1;
  out->is_dense = true;
  return out;
}

inline pcl::PointCloud<pcl::Normal>::Ptr ToPclNormals(const Cloud& cloud) {
  auto out = std::make_shared<pcl::PointCloud<pcl::Normal>>();
  out->resize(cloud.normals.size());
  for (size_t i = 0; i < cloud.normals.size(); ++i) {
    (*out)[i].normal_x = cloud.normals[i].x();
    (*out)[i].normal_y = cloud.normals[i].y();
    (*out)[i].normal_z = cloud.normals[i].z();
  }
  return out;
}

}  // namespace cage::perception::internal
