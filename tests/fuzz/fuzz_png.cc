// Perception's image readers (OpenCV's PNG decoder underneath): depth, colour and label
// images read from the same bytes. Invariant: an accepted image has the size it says.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "cage/perception/io.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cage;
  const std::string path = fuzz::WriteScratch("image.png", std::string_view(reinterpret_cast<const char*>(data), size));
  auto depth = perception::LoadDepthImage(path);
  fuzz::CheckError(depth.status());
  if (depth.ok()) {
    FUZZ_CHECK(depth->millimetres.size() == static_cast<size_t>(depth->width) * depth->height, "depth size");
  }
  auto color = perception::LoadColorImage(path);
  fuzz::CheckError(color.status());
  auto label = perception::LoadLabelImage(path);
  fuzz::CheckError(label.status());
  return 0;
}
