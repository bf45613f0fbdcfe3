// The rank request JSON parser (what `cage rank --request` reads) and the validation both the
// client and the server run. Invariant: an accepted request prints to JSON that parses back to
// the same request.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "cage/embeddings/rank_request.h"
#include "fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace cage;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  auto request = embeddings::ParseRankRequestJson(text);
  fuzz::CheckError(request.status());
  if (!request.ok()) return 0;
  fuzz::CheckError(embeddings::ValidateRankRequest(*request));
  const std::string json = embeddings::RankRequestToJson(*request);
  auto again = embeddings::ParseRankRequestJson(json);
  FUZZ_CHECK(again.ok(), ("a printed request does not parse: " + again.status().ToString()).c_str());
  FUZZ_CHECK(embeddings::RankRequestToJson(*again) == json, "JSON round trip changed the request");
  return 0;
}
