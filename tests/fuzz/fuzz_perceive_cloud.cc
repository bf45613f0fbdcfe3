// The perception pipeline on a cloud file (what `cage perceive --cloud` runs): the reader, then
// Perceive on every accepted cloud — table removal, parts, materials, grasp sampling, ESF and
// descriptors, where OpenCV, PCL and Ceres run on the input's geometry (a point at 1e30 made
// OpenCV abort the process). CAGE_FUZZ_CLOUD_EXT (".pcd" or ".ply") picks the format.
// Invariant: every error is typed (an exception a library threw is caught by Perceive and is
// kInternal: a finding), and an accepted object has finite points and grasps.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "cage/perception/io.h"
#include "cage/perception/pipeline.h"
#include "fuzz_perception_util.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cage;
  const std::string path = fuzz::WriteScratch(std::string("perceive") + CAGE_FUZZ_CLOUD_EXT,
                                              std::string_view(reinterpret_cast<const char*>(data), size));
  auto cloud = perception::LoadCloudFile(path);
  fuzz::CheckError(cloud.status());
  if (!cloud.ok()) return 0;
  perception::PerceptionInput in;
  in.cloud = std::move(*cloud);
  in.source = path;
  const perception::PerceptionOptions options = fuzz::FuzzPerceptionOptions();
  auto object = perception::Perceive(in, options);
  fuzz::CheckError(object.status());
  if (!object.ok()) return 0;
  for (const auto& p : object->object.points) FUZZ_CHECK(p.allFinite(), "a perceived object has a non-finite point");
  for (const auto& g : object->grasps) FUZZ_CHECK(g.pose.matrix().allFinite(), "a perceived grasp has a non-finite pose");
  auto batch = perception::ToGraphBatch(*object, {.id = "fuzzed"});
  fuzz::CheckError(batch.status());
  return 0;
}
