// Test-only: model files with a hand-made payload (a NaN weight, a fuzzer's bytes), sealed the
// way WideDeepModel::Serialize seals one so that they reach the payload parser instead of
// stopping at the checksum. The layout (embeddings/model.h, "Save"): magic (8 bytes), format
// version (uint32), payload size (uint64), payload, checksum (uint64: cage::Fnv1a64 of the
// payload, kg/hash.h, the library's own function). Written here once for every test.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "cage/kg/hash.h"

namespace cage::embeddings::testing {

inline constexpr size_t kModelFileHead = 8 + 4 + 8;  // magic, version, payload size
inline constexpr size_t kModelFileTail = 8;          // checksum

// The payload of a model file Serialize wrote.
inline std::string_view ModelFilePayload(std::string_view file) {
  return file.substr(kModelFileHead, file.size() - kModelFileHead - kModelFileTail);
}

// A model file holding `payload`, with the magic and format version of `real_file` (one
// Serialize wrote) and a correct size and checksum.
inline std::string SealModelPayload(std::string_view real_file, std::string_view payload) {
  std::string file(real_file.substr(0, 12));
  const uint64_t size = payload.size(), checksum = Fnv1a64(payload);
  file.append(reinterpret_cast<const char*>(&size), sizeof size);
  file.append(payload);
  file.append(reinterpret_cast<const char*>(&checksum), sizeof checksum);
  return file;
}

}  // namespace cage::embeddings::testing
