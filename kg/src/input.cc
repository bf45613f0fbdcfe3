// Text and file checks for everything read from outside (see input.h).
#include "cage/kg/input.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace cage::kg {

std::optional<BadText> FindBadText(std::string_view text) {
  const auto* s = reinterpret_cast<const unsigned char*>(text.data());
  const size_t n = text.size();
  for (size_t i = 0; i < n;) {
    const unsigned char c = s[i];
    if (c == 0) return BadText{i, "a NUL byte"};
    if (c < 0x80) {
      ++i;
      continue;
    }
    // Length and the allowed range of the second byte (RFC 3629 table: no overlong forms,
    // no surrogates D800-DFFF, nothing above U+10FFFF).
    size_t len = 0;
    unsigned char lo = 0x80, hi = 0xBF;
    if (c >= 0xC2 && c <= 0xDF) len = 2;
    else if (c == 0xE0) { len = 3; lo = 0xA0; }
    else if (c >= 0xE1 && c <= 0xEC) len = 3;
    else if (c == 0xED) { len = 3; hi = 0x9F; }
    else if (c >= 0xEE && c <= 0xEF) len = 3;
    else if (c == 0xF0) { len = 4; lo = 0x90; }
    else if (c >= 0xF1 && c <= 0xF3) len = 4;
    else if (c == 0xF4) { len = 4; hi = 0x8F; }
    else return BadText{i, "bytes that are not valid UTF-8"};
    if (i + len > n || s[i + 1] < lo || s[i + 1] > hi) return BadText{i, "bytes that are not valid UTF-8"};
    for (size_t k = 2; k < len; ++k)
      if (s[i + k] < 0x80 || s[i + k] > 0xBF) return BadText{i, "bytes that are not valid UTF-8"};
    i += len;
  }
  return std::nullopt;
}

Status CheckText(std::string_view text, std::string_view what) {
  const auto bad = FindBadText(text);
  if (!bad) return Status::Ok();
  return InvalidArgumentError(std::string(what) + ": contains " + bad->reason + " at byte " + std::to_string(bad->offset) +
                              " (text must be UTF-8 without NUL bytes)");
}

uint64_t MaxInputBytes(InputKind kind) {
  constexpr uint64_t kMiB = 1024 * 1024;
  switch (kind) {
    case InputKind::kRequest: return 64 * kMiB;   // 512 grasps x 1024-float descriptors as JSON: ~10 MB
    case InputKind::kModel: return 256 * kMiB;    // the SG14000 model is ~1 MB
    case InputKind::kGraph: return 4096 * kMiB;   // an RDF export of 10^7 triples
    case InputKind::kStore: return 16384 * kMiB;  // loaded into memory whole
    case InputKind::kCapture: return 512 * kMiB;  // a 1280x720 binary cloud is ~30 MB
    case InputKind::kDataset: return 1024 * kMiB; // SG14000-R's objects.csv is ~1 MB
    case InputKind::kConfig: return 1 * kMiB;
    case InputKind::kSecurity: return 1 * kMiB;  // a certificate is ~1 KB, a permissions document a few
  }
  return 0;
}

const char* InputKindName(InputKind kind) {
  switch (kind) {
    case InputKind::kRequest: return "request file";
    case InputKind::kModel: return "model file";
    case InputKind::kGraph: return "graph file";
    case InputKind::kStore: return "store file";
    case InputKind::kCapture: return "capture file";
    case InputKind::kDataset: return "dataset file";
    case InputKind::kConfig: return "DDS configuration file";
    case InputKind::kSecurity: return "DDS Security file";
  }
  return "file";
}

namespace {

// The check on an open descriptor (what is read is what was checked).
Status CheckStat(const struct stat& st, const std::string& path, InputKind kind) {
  const std::string what = std::string(InputKindName(kind)) + " " + path;
  if (S_ISDIR(st.st_mode)) return InvalidArgumentError(what + " is a directory, not a file");
  if (S_ISFIFO(st.st_mode)) return InvalidArgumentError(what + " is a FIFO (pipe), not a regular file: it is not read");
  if (S_ISSOCK(st.st_mode)) return InvalidArgumentError(what + " is a socket, not a regular file: it is not read");
  if (S_ISCHR(st.st_mode) || S_ISBLK(st.st_mode))
    return InvalidArgumentError(what + " is a device (e.g. /dev/zero), not a regular file: it is not read");
  if (!S_ISREG(st.st_mode)) return InvalidArgumentError(what + " is not a regular file: it is not read");
  const uint64_t size = static_cast<uint64_t>(st.st_size), max = MaxInputBytes(kind);
  if (size > max) {
    return OutOfRangeError(what + " is " + std::to_string(size) + " bytes, above the bound of " + std::to_string(max) +
                           " bytes for a " + InputKindName(kind) + " (docs/service.md, bounded reads): it is not read");
  }
  return Status::Ok();
}

Status StatError(const std::string& path, InputKind kind, int err) {
  const std::string what = std::string(InputKindName(kind)) + " " + path;
  if (err == ENOENT || err == ENOTDIR) return NotFoundError(what + " does not exist");
  return IoError(what + ": " + std::strerror(err));
}

}  // namespace

Status CheckInputFile(const std::string& path, InputKind kind) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return StatError(path, kind, errno);
  return CheckStat(st, path, kind);
}

StatusOr<std::string> ReadInputFile(const std::string& path, InputKind kind) {
  // O_NONBLOCK: opening a FIFO must not wait for a writer before fstat can refuse it.
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (fd < 0) return StatError(path, kind, errno);
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat st {};
  if (::fstat(fd, &st) != 0) return StatError(path, kind, errno);
  CAGE_RETURN_IF_ERROR(CheckStat(st, path, kind));
  const uint64_t max = MaxInputBytes(kind);
  std::string out;
  out.resize(static_cast<size_t>(st.st_size));
  size_t got = 0;
  while (true) {
    if (got == out.size()) {
      if (out.size() >= max + 1) break;
      out.resize(std::min<uint64_t>(max + 1, out.size() + 65536));  // the file may have grown
    }
    const ssize_t n = ::read(fd, out.data() + got, out.size() - got);
    if (n < 0) {
      if (errno == EINTR) continue;
      return IoError(std::string(InputKindName(kind)) + " " + path + ": " + std::strerror(errno));
    }
    if (n == 0) break;
    got += static_cast<size_t>(n);
  }
  if (got > max) {
    return OutOfRangeError(std::string(InputKindName(kind)) + " " + path + " grew past the bound of " +
                           std::to_string(max) + " bytes while it was read: it is not read");
  }
  out.resize(got);
  return out;
}

}  // namespace cage::kg
