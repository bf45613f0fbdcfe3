// What every backend shares: combining others' commits into one change, the change log's row
// encoding, model ids, and telling a PostgreSQL URI from a file path.
//
// Why commits are combined before merging: a reader that was away for 1,000 teach commits
// merges once (one pass over each index), not 1,000 times.
#include <xxhash.h>

#include <algorithm>
#include <chrono>
#include <cstring>

#include "store_backend_internal.h"

namespace cage::kg::internal {

IndexChange CombineChanges(const StoreIndex& index, std::vector<Term> new_terms,
                           std::vector<Provenance> new_provenances, const std::vector<LoggedCommit>& commits) {
  IndexChange out;
  out.new_terms = std::move(new_terms);
  out.new_provenances = std::move(new_provenances);
  // Every row any commit touched, with its commit's position; the last one decides.
  struct Touch {
    Row3 key;
    uint32_t order;
    uint32_t prov;
    bool present;
  };
  std::vector<Touch> touches;
  uint32_t order = 0;
  for (const LoggedCommit& c : commits) {
    for (const Row3& r : c.removed) touches.push_back({r, order, 0, false});
    for (const Row4& r : c.added) touches.push_back({{r.a, r.b, r.c}, order, r.prov, true});
    ++order;
  }
  std::sort(touches.begin(), touches.end(), [](const Touch& x, const Touch& y) {
    if (!(x.key == y.key)) return x.key < y.key;
    return x.order < y.order;
  });
  for (size_t i = 0; i < touches.size(); ++i) {
    if (i + 1 < touches.size() && touches[i + 1].key == touches[i].key) continue;  // not the last
    const Touch& t = touches[i];
    const Row4* before = index.FindSpo(t.key.a, t.key.b, t.key.c);
    if (before && (!t.present || before->prov != t.prov)) out.removed.push_back(t.key);
    if (t.present && (!before || before->prov != t.prov)) out.added.push_back({t.key.a, t.key.b, t.key.c, t.prov});
  }
  return out;
}

namespace {

void PutU32(std::string& out, uint32_t v) {
  const char b[4] = {static_cast<char>(v), static_cast<char>(v >> 8), static_cast<char>(v >> 16), static_cast<char>(v >> 24)};
  out.append(b, 4);
}

uint32_t GetU32(const char* p) {
  const auto* u = reinterpret_cast<const unsigned char*>(p);
  return static_cast<uint32_t>(u[0]) | (static_cast<uint32_t>(u[1]) << 8) | (static_cast<uint32_t>(u[2]) << 16) |
         (static_cast<uint32_t>(u[3]) << 24);
}

}  // namespace

std::string EncodeRows(const std::vector<Row4>& rows) {
  std::string out;
  out.reserve(rows.size() * 16);
  for (const Row4& r : rows) { PutU32(out, r.a); PutU32(out, r.b); PutU32(out, r.c); PutU32(out, r.prov); }
  return out;
}

std::string EncodeRows(const std::vector<Row3>& rows) {
  std::string out;
  out.reserve(rows.size() * 12);
  for (const Row3& r : rows) { PutU32(out, r.a); PutU32(out, r.b); PutU32(out, r.c); }
  return out;
}

bool DecodeRows(std::string_view bytes, std::vector<Row4>* rows) {
  if (bytes.size() % 16) return false;
  rows->clear();
  rows->reserve(bytes.size() / 16);
  for (size_t i = 0; i < bytes.size(); i += 16) {
    const char* p = bytes.data() + i;
    rows->push_back({GetU32(p), GetU32(p + 4), GetU32(p + 8), GetU32(p + 12)});
  }
  return true;
}

bool DecodeRows(std::string_view bytes, std::vector<Row3>* rows) {
  if (bytes.size() % 12) return false;
  rows->clear();
  rows->reserve(bytes.size() / 12);
  for (size_t i = 0; i < bytes.size(); i += 12) {
    const char* p = bytes.data() + i;
    rows->push_back({GetU32(p), GetU32(p + 4), GetU32(p + 8)});
  }
  return true;
}

std::string ModelId(std::string_view content) {
  const uint64_t h = XXH3_64bits(content.data(), content.size());
  static const char kHex[] = "0123456789abcdef";
  std::string out(16, '0');
  for (int i = 0; i < 16; ++i) out[static_cast<size_t>(i)] = kHex[(h >> (60 - 4 * i)) & 0xf];
  return out;
}

int64_t NowUnixMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch()).count();
}

std::string RedactLocation(std::string_view location) {
  std::string out(location);
  if (!IsPostgresUri(location)) return out;
  // userinfo = everything between "://" and the first '@' before the host's first '/'.
  const size_t start = out.find("://") + 3;
  const size_t slash = out.find('/', start);
  const size_t at = out.rfind('@', slash == std::string::npos ? out.size() : slash);
  if (at != std::string::npos && at > start) {
    const size_t colon = out.find(':', start);
    if (colon != std::string::npos && colon < at) out.replace(colon + 1, at - colon - 1, "***");
  }
  // A password given as a query parameter.
  for (size_t p = out.find("password=", start); p != std::string::npos; p = out.find("password=", p + 1)) {
    if (p > 0 && out[p - 1] != '?' && out[p - 1] != '&') continue;
    const size_t end = out.find('&', p);
    out.replace(p + 9, (end == std::string::npos ? out.size() : end) - p - 9, "***");
  }
  return out;
}

}  // namespace cage::kg::internal

namespace cage::kg {
bool IsPostgresUri(std::string_view location) {
  return location.starts_with("postgresql://") || location.starts_with("postgres://");
}
}  // namespace cage::kg
