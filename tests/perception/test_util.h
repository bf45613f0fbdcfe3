// Test helpers for the perception tests: where the real captures are, and one-call loaders.
#pragma once

#include "test_data.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>

#include "cage/perception/io.h"
#include "cage/perception/pipeline.h"

namespace cage::perception::testing {

using ::cage::testing::RealRgbdDir;

// Skips (fails with CAGE_REQUIRE_DATA=1) without the real captures (test_data.h).
#define CAGE_REQUIRE_REAL_RGBD() CAGE_REQUIRE_DATA(::cage::testing::RealRgbdDir() + "/mug_1/depth.png", "the real RGB-D captures")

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
