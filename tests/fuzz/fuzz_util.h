// Helpers shared by the libFuzzer targets (tests/fuzz, built with -DCAGE_FUZZ=ON).
//
// A target's finding is a crash, a sanitizer report, a hang or an out-of-memory that libFuzzer
// reports, or a broken invariant checked here with FUZZ_CHECK (which aborts so that libFuzzer
// saves the input). Readers that only take a path get the input through a file in a private
// temporary folder.
#pragma once

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#include "cage/kg/status.h"

#define FUZZ_CHECK(cond, what)                                                         \
  do {                                                                                 \
    if (!(cond)) {                                                                     \
      std::fprintf(stderr, "FUZZ_CHECK failed at %s:%d: %s\n", __FILE__, __LINE__, what); \
      std::abort();                                                                    \
    }                                                                                  \
  } while (0)

namespace cage::fuzz {

// An error must be typed and say something. `internal` means a bug, except where a foreign
// peer's status code is passed on (an unknown code reads as internal).
inline void CheckError(const Status& status, bool internal_allowed = false) {
  if (status.ok()) return;
  FUZZ_CHECK(!status.message().empty(), "an error without a message");
  FUZZ_CHECK(internal_allowed || status.code() != StatusCode::kInternal, status.ToString().c_str());
}

// A folder of this process for input files (in /dev/shm when it exists: no disk writes).
inline const std::filesystem::path& ScratchDir() {
  static const std::filesystem::path dir = [] {
    std::error_code ec;
    std::filesystem::path base = std::filesystem::exists("/dev/shm", ec) ? std::filesystem::path("/dev/shm")
                                                                         : std::filesystem::temp_directory_path();
    std::filesystem::path d = base / ("cage_fuzz_" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

// Writes `bytes` to ScratchDir()/name and returns the path.
inline std::string WriteScratch(const std::string& name, std::string_view bytes) {
  const std::string path = (ScratchDir() / name).string();
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  return path;
}

}  // namespace cage::fuzz
