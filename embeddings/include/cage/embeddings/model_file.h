// The model file's framing, written and read in one place: magic (8 bytes), format version
// (uint32), payload size (uint64), the payload (WideDeepModel's options, vocabularies and
// weights), and its checksum (uint64, cage::Fnv1a64 of the payload, kg/hash.h).
// WideDeepModel::Serialize and Deserialize frame their payload with these; a tool or test that
// makes a file from a payload of its own (a fuzzer's bytes, a NaN weight) seals it with
// SealModelFile, so its file reaches the payload parser exactly as one Serialize wrote would.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "cage/kg/status.h"

namespace cage::embeddings {

struct ModelFileFrame {
  uint32_t version = 0;      // the format version (3: without a class-agnostic head, 4: with)
  std::string_view payload;  // into the bytes given to OpenModelFile
};

// The file holding `payload` in format `version`.
std::string SealModelFile(uint32_t version, std::string_view payload);

// The frame of a model file: kParseError for a bad magic, kFailedPrecondition for a format
// version this build does not read, kDataLoss for a truncated file, trailing bytes or a
// checksum mismatch (checked in that order).
StatusOr<ModelFileFrame> OpenModelFile(std::string_view bytes);

}  // namespace cage::embeddings
