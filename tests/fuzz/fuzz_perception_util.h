// What the perception fuzz targets (fuzz_perceive_cloud.cc, fuzz_rgbd.cc) run Perceive with.
#pragma once

#include "cage/perception/pipeline.h"

namespace cage::fuzz {

// A mug of ceramic, and a few grasps from a few hundred trials: the sampler's search (about 1 s
// for a real capture with the defaults, 10 s and more under the sanitizers) would make every
// input a timeout.
inline perception::PerceptionOptions FuzzPerceptionOptions() {
  perception::PerceptionOptions options;
  options.object_class = "mug";
  options.materials = *perception::ParseMaterialLabels("ceramic");
  options.sampler.count = 6;
  options.sampler.max_trials = 300;
  return options;
}

}  // namespace cage::fuzz
