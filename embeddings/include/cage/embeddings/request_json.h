// The JSON form of rank requests and replies (rank_request.h shows it).
#pragma once

#include <string>
#include <string_view>

#include "cage/embeddings/reply.h"
#include "cage/embeddings/request.h"
#include "cage/kg/status.h"

namespace cage::embeddings {

// JSON <-> structs. Parse errors are kParseError / kInvalidArgument with the field path;
// kOutOfRange for JSON nested deeper than RequestLimits::kMaxJsonDepth (refused before parsing).
StatusOr<RankRequest> ParseRankRequestJson(std::string_view json);
std::string RankRequestToJson(const RankRequest& request);
std::string RankReplyToJson(const RankReply& reply);
StatusOr<RankReply> ParseRankReplyJson(std::string_view json);

}  // namespace cage::embeddings
