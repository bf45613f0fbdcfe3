// ESF: our wrapper returns exactly what PCL's estimator returns, and the descriptors built on
// it are finite and in the SG14000-R layout for every grasp of every real capture.
#include <gtest/gtest.h>

#include <ctime>

#include <pcl/features/esf.h>
#include <pcl/point_types.h>

#include "cage/perception/descriptors.h"
#include "test_util.h"

namespace cage::perception {
namespace {

using testing::kCaptures;

TEST(Esf, MatchesPclsOwnEstimatorBinForBin) {
  CAGE_REQUIRE_REAL_RGBD();
  auto cloud = LoadCloudFile(testing::RealRgbdDir() + "/mug_1/object_cloud.pcd");
  ASSERT_TRUE(cloud.ok()) << cloud.status().ToString();
  pcl::PointCloud<pcl::PointXYZ>::Ptr xyz(new pcl::PointCloud<pcl::PointXYZ>);
  for (const auto& p : cloud->points) xyz->push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
  // PCL seeds ESF's sampler with srand(time(nullptr)) (pcl/features/impl/esf.hpp), so two
  // calls agree bin for bin exactly when they run within the same wall-clock second. Retry
  // the pair if a second boundary fell between them.
  bool compared = false;
  for (int attempt = 0; attempt < 5 && !compared; ++attempt) {
    const std::time_t t0 = std::time(nullptr);
    auto ours = ComputeEsf(*cloud);
    pcl::ESFEstimation<pcl::PointXYZ, pcl::ESFSignature640> esf;
    esf.setInputCloud(xyz);
    pcl::PointCloud<pcl::ESFSignature640> theirs;
    esf.compute(theirs);
    if (std::time(nullptr) != t0) continue;
    compared = true;
    ASSERT_TRUE(ours.ok()) << ours.status().ToString();
    ASSERT_EQ(theirs.size(), 1u);
    double sum = 0;
    for (size_t k = 0; k < kEsfSize; ++k) {
      EXPECT_EQ((*ours)[k], theirs[0].histogram[k]) << "bin " << k;
      sum += (*ours)[k];
    }
    EXPECT_GT(sum, 0.0);
  }
  EXPECT_TRUE(compared) << "every attempt straddled a second boundary";
}

TEST(Descriptors, FiniteAndInSg14000LayoutForAllRealGrasps) {
  CAGE_REQUIRE_REAL_RGBD();
  for (const auto& c : kCaptures) {
    SCOPED_TRACE(c.name);
    auto obj = testing::PerceiveCapture(c, /*descriptors=*/true);
    ASSERT_TRUE(obj.ok()) << obj.status().ToString();
    ASSERT_EQ(obj->object_descriptor.size(), kObjectDescriptorSize);
    double esf_sum = 0;
    for (size_t k = 0; k < kObjectDescriptorSize; ++k) {
      ASSERT_TRUE(std::isfinite(obj->object_descriptor[k])) << "object feature " << k;
      if (k >= 6) esf_sum += obj->object_descriptor[k];
    }
    EXPECT_NEAR(esf_sum, 1.0, 1e-3);  // SG14000's ESF rows sum to 1
    EXPECT_GE(obj->object_descriptor[0], 0.0f);
    EXPECT_LE(obj->object_descriptor[1], 1.0f);
    ASSERT_FALSE(obj->grasps.empty());
    for (const Grasp& g : obj->grasps) {
      ASSERT_EQ(g.descriptor.size(), kGraspDescriptorSize) << "grasp " << g.index;
      for (size_t k = 0; k < kGraspDescriptorSize; ++k) ASSERT_TRUE(std::isfinite(g.descriptor[k])) << "grasp " << g.index << " feature " << k;
      // Each histogram sums to 1 (the grasp projects into the image on these captures).
      for (size_t start : {5u, 30u, 55u}) {
        double s = 0;
        for (size_t k = start; k < start + 25; ++k) s += g.descriptor[k];
        EXPECT_NEAR(s, 1.0, 1e-4) << "grasp " << g.index << " histogram at " << start;
      }
      double hue = 0, mean = 0;
      for (size_t k = 0; k < 15; ++k) {
        hue += g.descriptor[80 + k];
        mean += (k + 1) * g.descriptor[80 + k];
      }
      EXPECT_NEAR(hue, 1.0, 1e-4);
      EXPECT_NEAR(g.descriptor[95], mean, 1e-3);  // colour mean = mean hue bin number (1..15)
      // Relative position: the grasp centres lie around the object, within a couple of extents.
      for (int k = 0; k < 3; ++k) EXPECT_LT(std::abs(g.descriptor[k]), 3.0f);
    }
  }
}

}  // namespace
}  // namespace cage::perception
