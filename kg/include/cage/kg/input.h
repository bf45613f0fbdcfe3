// What CAGE accepts from outside, in one place: text and files.
//
// Text. A string from a request, a query pattern or a request file must be valid UTF-8 without
// NUL bytes. A NUL cannot travel in a DDS string (it would end it: "handover\0junk" would be
// ranked as "handover" over DDS but refused offline), and bytes that are not UTF-8 have no one
// meaning; so both are refused, with the same typed error on every path.
//
//   if (auto bad = FindBadText(task)) ...;          // offset and reason, or nullopt
//   CAGE_RETURN_IF_ERROR(CheckText(task, "task"));   // kInvalidArgument naming the field
//
// Files. Every file CAGE reads from outside (requests, models, graphs, stores, captures,
// datasets) is opened only if it is a regular file (not a directory, FIFO, socket or device
// such as /dev/zero) of at most the documented size for its kind (docs/service.md, "Bounded
// reads"). ReadInputFile reads it whole (never past the bound, so a file that grows while it
// is read is still refused); CheckInputFile only checks, for readers that open the path
// themselves (PCL, OpenCV, SQLite).
//
//   auto text = ReadInputFile(path, InputKind::kRequest);   // kNotFound / kInvalidArgument /
//                                                          // kOutOfRange / kIoError, naming
//                                                          // the file and why
// Thread safety: all functions are pure or only read the file system.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "cage/kg/status.h"

namespace cage::kg {

// ---- Text ---------------------------------------------------------------------------------

struct BadText {
  size_t offset = 0;     // byte offset of the first bad byte
  const char* reason = "";  // "a NUL byte" / "bytes that are not valid UTF-8"
};
// The first NUL byte or invalid UTF-8 sequence (overlong forms, surrogates and code points
// above U+10FFFF included), or nullopt when `text` is clean.
std::optional<BadText> FindBadText(std::string_view text);
// kInvalidArgument "<what>: contains a NUL byte at byte 8 (text must be UTF-8 without NUL)".
Status CheckText(std::string_view text, std::string_view what);

// ---- Files --------------------------------------------------------------------------------

enum class InputKind : uint8_t {
  kRequest,  // rank request JSON
  kModel,    // model file (cage train)
  kGraph,    // RDF: .ttl / .nt
  kStore,    // SQLite store
  kCapture,  // perception: clouds, images, grasp CSVs, camera matrices
  kDataset,  // SG14000-R CSVs
  kConfig,   // Cyclone DDS XML
  kSecurity, // DDS Security: certificates, keys, governance and permissions documents, profiles
};
// The largest file of each kind CAGE reads (bytes); see docs/service.md.
uint64_t MaxInputBytes(InputKind kind);
// "request file", "model file", ...
const char* InputKindName(InputKind kind);

// Ok when `path` is a regular file of at most MaxInputBytes(kind) (symlinks followed).
// kNotFound: missing; kInvalidArgument: a directory, FIFO, socket or device; kOutOfRange: too
// large (says the size and the bound); kIoError: cannot be examined.
Status CheckInputFile(const std::string& path, InputKind kind);
// CheckInputFile, then the whole file (kIoError if it cannot be read; kOutOfRange if it grew
// past the bound meanwhile).
StatusOr<std::string> ReadInputFile(const std::string& path, InputKind kind);

}  // namespace cage::kg
