// An RGB-D capture folder (what `cage perceive --rgbd` reads): depth.png and color.png (a PNG
// pair that must be registered), camera_intrinsics.txt and camera_pose.txt, cut from one input
// at the separator "\n#CAGE-FILE\n" in that order (a missing or empty part is an absent file). The
// accepted frames go on through Perceive (unprojection with the intrinsics, table removal,
// ...). Invariant: every error is typed, never kInternal (a library's exception caught at
// perception's boundary); an accepted frame's images have the size they say.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string_view>

#include "cage/perception/io.h"
#include "cage/perception/pipeline.h"
#include "fuzz_perception_util.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cage;
  namespace fs = std::filesystem;
  static const char* kFiles[] = {"depth.png", "color.png", "camera_intrinsics.txt", "camera_pose.txt"};
  static constexpr std::string_view kSeparator = "\n#CAGE-FILE\n";
  const fs::path dir = fuzz::ScratchDir() / "capture";
  std::error_code ec;
  fs::remove_all(dir, ec);
  fs::create_directories(dir);
  std::string_view rest(reinterpret_cast<const char*>(data), size);
  for (const char* name : kFiles) {
    if (rest.data() == nullptr) break;
    const size_t cut = rest.find(kSeparator);
    if (cut != 0) fuzz::WriteScratch("capture/" + std::string(name), rest.substr(0, cut));  // empty: no file
    rest = cut == std::string_view::npos ? std::string_view() : rest.substr(cut + kSeparator.size());
  }
  auto frame = perception::LoadRgbdFolder(dir.string());
  fuzz::CheckError(frame.status());
  if (!frame.ok()) return 0;
  FUZZ_CHECK(frame->depth.millimetres.size() == static_cast<size_t>(frame->depth.width) * frame->depth.height, "depth size");
  FUZZ_CHECK(frame->color.empty() || (frame->color.width == frame->depth.width && frame->color.height == frame->depth.height),
             "colour and depth sizes differ");
  perception::PerceptionInput in;
  in.frame = std::move(*frame);
  const perception::PerceptionOptions options = fuzz::FuzzPerceptionOptions();
  auto object = perception::Perceive(in, options);
  fuzz::CheckError(object.status());
  if (object.ok()) {
    auto drawing = perception::DrawPerception(*object, in);
    fuzz::CheckError(drawing.status());
  }
  return 0;
}
