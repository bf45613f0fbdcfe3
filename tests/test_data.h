// The data tests read from ../shared (SG14000-R, the real RGB-D captures), never copied into
// the repository.
//
// Where the data is absent a test skips, saying what it missed — unless CAGE_REQUIRE_DATA=1 is
// set (.ci/run sets it: in CI the data is always there, so a skip would hide a broken path),
// where the absence fails the test instead.
//
//   TEST(Sg14000Import, CountsMatchTheCsvFiles) {
//     CAGE_REQUIRE_DATA(cage::testing::Sg14000Dir() + "/labels.csv", "SG14000-R");
//     ...
#pragma once

#include <cstdlib>
#include <filesystem>
#include <string>

namespace cage::testing {

// ../shared beside the repository (or $CAGE_SHARED_DIR when set).
inline std::string SharedDir() {
  const char* env = std::getenv("CAGE_SHARED_DIR");
  return env && *env ? env : CAGE_SHARED_DIR;
}
inline std::string Sg14000Dir() { return SharedDir() + "/datasets/sg14000"; }
inline std::string RealRgbdDir() { return SharedDir() + "/datasets/real_rgbd"; }

// True when CAGE_REQUIRE_DATA=1: a missing data set is a failure, not a skip.
inline bool DataRequired() {
  const char* env = std::getenv("CAGE_REQUIRE_DATA");
  return env != nullptr && std::string(env) == "1";
}

}  // namespace cage::testing

// Skips the test (or fails it, with CAGE_REQUIRE_DATA=1) unless the file `path` exists. For a
// TEST body or a fixture's SetUp.
#define CAGE_REQUIRE_DATA(path, what)                                                                         \
  if (const std::string cage_data_path_ = (path); !std::filesystem::exists(cage_data_path_)) {                \
    if (::cage::testing::DataRequired())                                                                      \
      FAIL() << (what) << " not found at " << cage_data_path_ << " and CAGE_REQUIRE_DATA=1 (CI has the data)"; \
    else                                                                                                      \
      GTEST_SKIP() << (what) << " not found at " << cage_data_path_ << " (needs ../shared)";                  \
  }
