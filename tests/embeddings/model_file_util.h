// Test-only: model files with a hand-made payload (a NaN weight, a fuzzer's bytes), sealed by
// the library's own writer (cage/embeddings/model_file.h, the framing WideDeepModel::Serialize
// uses) so that they reach the payload parser instead of stopping at the checksum.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "cage/embeddings/model_file.h"

namespace cage::embeddings::testing {

// The payload of a model file Serialize wrote ("" if it is not one).
inline std::string_view ModelFilePayload(std::string_view file) {
  auto frame = OpenModelFile(file);
  return frame.ok() ? frame->payload : std::string_view();
}

// A model file holding `payload`, in the format version of `real_file` (one Serialize wrote).
inline std::string SealModelPayload(std::string_view real_file, std::string_view payload) {
  auto frame = OpenModelFile(real_file);
  return SealModelFile(frame.ok() ? frame->version : 0, payload);
}

}  // namespace cage::embeddings::testing
