// Model versions and the graph's record of them (model_registry.h).
#include "cage/embeddings/model_registry.h"

#include <xxhash.h>

#include <cstdio>
#include <ctime>

#include "cage/embeddings/model.h"

namespace cage::embeddings {

std::string UtcTimestamp(std::chrono::system_clock::time_point t) {
  const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(t.time_since_epoch()).count();
  const std::time_t seconds = static_cast<std::time_t>(ms / 1000);
  std::tm utc{};
  gmtime_r(&seconds, &utc);
  char buf[96];  // room for any int fields (no truncation warning); the text is 24 bytes
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", utc.tm_year + 1900, utc.tm_mon + 1, utc.tm_mday,
                utc.tm_hour, utc.tm_min, utc.tm_sec, static_cast<int>(ms % 1000));
  return buf;
}

std::string ContentHash(std::string_view bytes) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(XXH3_64bits(bytes.data(), bytes.size())));
  return buf;
}

std::string ModelVersion::ToString() const { return trained_at.empty() ? hash : hash + "@" + trained_at; }

ModelVersion ModelVersion::Of(const WideDeepModel& model, std::string trained_at) {
  return {ContentHash(model.Serialize()), std::move(trained_at)};
}

}  // namespace cage::embeddings
