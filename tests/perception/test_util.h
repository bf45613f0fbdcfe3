// Test helpers for the perception tests: where the real captures are, and one-call loaders.
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "cage/perception/io.h"
#include "cage/perception/pipeline.h"

namespace cage::perception::testing {

inline std::string RealRgbdDir() {
  const char* env = std::getenv("CAGE_SHARED_DIR");
  const std::string shared = env && *env ? env : CAGE_SHARED_DIR;
  return shared + "/datasets/real_rgbd";
}

inline bool HaveRealRgbd() { return std::filesystem::exists(RealRgbdDir() + "/mug_1/depth.png"); }

#define CAGE_REQUIRE_REAL_RGBD()                                                                       \
  if (!::cage::perception::testing::HaveRealRgbd())                                                    \
  GTEST_SKIP() << "real RGB-D captures not found at " << ::cage::perception::testing::RealRgbdDir() \
               << " (needs ../shared)"

struct Capture {
  const char* name;
  const char* object_class;
};
inline const Capture kCaptures[] = {{"mug_1", "mug"}, {"mug_2", "mug"}, {"pan_1", "pan"}, {"spat_1", "spatula"}};

// The pipeline on a capture with its shipped grasps.
inline StatusOr<PerceivedObject> PerceiveCapture(const Capture& c, bool descriptors = false) {
  const std::string dir = RealRgbdDir() + "/" + c.name;
  PerceptionInput in;
  CAGE_ASSIGN_OR_RETURN(in.frame, LoadRgbdFolder(dir));
  PerceptionOptions opt;
  opt.object_class = c.object_class;
  opt.grasps_csv = dir + "/grasps.csv";
  opt.compute_descriptors = descriptors;
  return Perceive(in, opt);
}

}  // namespace cage::perception::testing
