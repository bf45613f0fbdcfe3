// Perception's cloud reader (PCL's PCD and PLY readers underneath) and, for an accepted
// cloud, its bounds. CAGE_FUZZ_CLOUD_EXT (".pcd" or ".ply") picks the format. Invariant: an
// accepted cloud is not empty and every point is finite.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "cage/perception/io.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cage;
  const std::string path =
      fuzz::WriteScratch(std::string("cloud") + CAGE_FUZZ_CLOUD_EXT, std::string_view(reinterpret_cast<const char*>(data), size));
  auto cloud = perception::LoadCloudFile(path);
  fuzz::CheckError(cloud.status());
  if (!cloud.ok()) return 0;
  FUZZ_CHECK(!cloud->points.empty(), "an accepted cloud is empty");
  for (const auto& p : cloud->points) FUZZ_CHECK(p.allFinite(), "an accepted cloud has a non-finite point");
  return 0;
}
