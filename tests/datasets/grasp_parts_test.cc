#include "cage/datasets/grasp_parts.h"

#include <cmath>

#include <gtest/gtest.h>

namespace cage::datasets {
namespace {

TEST(OneDimensionalKMeans, SplitsAtTheLargestGaps) {
  std::vector<double> v{0.1, 5.0, 0.2, 5.1, 9.9, 0.0, 10.0};
  auto g = OneDimensionalKMeans(v, 3);
  EXPECT_EQ(g, (std::vector<int>{0, 1, 0, 1, 2, 0, 2}));
  EXPECT_EQ(OneDimensionalKMeans(v, 1), std::vector<int>(7, 0));
}

TEST(GraspParts, OpeningObjectsPutHighOpeningAngleOnTheWorkingEnd) {
  ObjectGeometry bowl{"bowl", {"w_grasp", "contain"}, {0, 0, 0, 0, 0, 1}};
  std::vector<GraspGeometry> grasps(4);
  grasps[0].opening_angle = 0.95;
  grasps[1].opening_angle = 0.40;
  grasps[2].opening_angle = 0.97;
  grasps[3].opening_angle = 0.45;
  auto parts = AssignGraspParts(bowl, grasps);
  ASSERT_TRUE(parts.ok());
  // contain (index 1) is the working end; w_grasp (index 0) the wall.
  EXPECT_EQ(*parts, (std::vector<int>{1, 0, 1, 0}));
}

TEST(GraspParts, SpatulaBladeIsTheWideEnd) {
  ObjectGeometry spatula{"spatula", {"grasp", "support"}, {0, 0, 0, 0, 0, 0}};
  std::vector<GraspGeometry> grasps;
  // Handle along -x, thin; blade along +x, wide in y.
  for (double x : {-0.5, -0.45, -0.4}) grasps.push_back({{x, 0.0, 0.0}, 0, 0});
  for (double y : {-0.2, 0.0, 0.2}) grasps.push_back({{0.45, y, 0.0}, 0, 0});
  auto parts = AssignGraspParts(spatula, grasps);
  ASSERT_TRUE(parts.ok());
  EXPECT_EQ(*parts, (std::vector<int>{0, 0, 0, 1, 1, 1}));
  // Mirrored: the rule follows the geometry, not the axis sign.
  for (auto& g : grasps) g.relative_position[0] = -g.relative_position[0];
  auto mirrored = AssignGraspParts(spatula, grasps);
  ASSERT_TRUE(mirrored.ok());
  EXPECT_EQ(*mirrored, *parts);
}

TEST(GraspParts, NoPartsAndNonFiniteInput) {
  ObjectGeometry none{"bowl", {}, {}};
  auto parts = AssignGraspParts(none, std::vector<GraspGeometry>(3));
  ASSERT_TRUE(parts.ok());
  EXPECT_EQ(*parts, std::vector<int>(3, -1));
  ObjectGeometry one{"bowl", {"contain", "grasp"}, {}};
  std::vector<GraspGeometry> bad(2);
  bad[1].opening_angle = std::nan("");
  EXPECT_FALSE(AssignGraspParts(one, bad).ok());
}

}  // namespace
}  // namespace cage::datasets
