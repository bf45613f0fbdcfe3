// What security_test.cc and security_pki_test.cc share: the binaries they run, a temporary folder
// per test, a demo PKI, a role's credentials, a JSON profile of six files, secured loopback DDS
// options.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "cage/api/client.h"
#include "cage/api/security.h"
#include "test_util.h"

namespace cage::api::security_testing {

namespace fs = std::filesystem;

inline const std::string kPeer = std::string(CAGE_BINARY_DIR) + "/tests/security_peer";
inline const std::string kCage = std::string(CAGE_BINARY_DIR) + "/bin/cage";

// A fresh folder for this test's PKIs, removed at the end.
class TempDir {
 public:
  TempDir() {
    path_ = fs::temp_directory_path() /
            ("cage_security_test_" + std::to_string(getpid()) + "_" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  std::string operator/(const std::string& name) const { return (path_ / name).string(); }

 private:
  fs::path path_;
};

inline DemoPkiSummary MakePki(const std::string& dir, DemoPkiOptions options = {}) {
  options.dir = dir;
  auto made = MakeDemoPki(options);
  EXPECT_TRUE(made.ok()) << made.status().ToString();
  return made.ok() ? *made : DemoPkiSummary{};
}

inline SecurityOptions Role(const std::string& dir, const std::string& role) {
  auto s = ResolveSecurity(dir, role);
  EXPECT_TRUE(s.ok()) << s.status().ToString();
  return s.ok() ? *s : SecurityOptions{};
}

// A JSON profile of six files (for mixed sets: one role's certificate with another's documents).
inline std::string Profile(const std::string& path, const SecurityOptions& s) {
  std::ofstream(path) << nlohmann::json{{"identity_ca", s.identity_ca},
                                        {"identity_certificate", s.identity_certificate},
                                        {"private_key", s.private_key},
                                        {"permissions_ca", s.permissions_ca},
                                        {"governance", s.governance},
                                        {"permissions", s.permissions}}
                             .dump();
  return path;
}

inline DdsOptions Secured(int domain, const SecurityOptions& s) {
  DdsOptions dds = testing::Loopback(domain);
  dds.security = s;
  return dds;
}

}  // namespace cage::api::security_testing
