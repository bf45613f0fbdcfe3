// Validation of a rank request at the trust boundary (the server, the offline entry), in one
// wording for every caller.
#pragma once

#include <string>
#include <string_view>
#include <utility>

#include "cage/embeddings/request.h"
#include "cage/kg/status.h"

namespace cage::embeddings {

// One string field of a request (rank, explain or teach): kInvalidArgument when `required` and
// empty or when it is not UTF-8 without NUL (kg::CheckText), kOutOfRange beyond
// RequestLimits::kMaxString bytes; the message starts with `path`.
Status CheckRequestString(std::string_view value, const std::string& path, bool required);

// Checks bounds, finite numbers and unit quaternions (|q| within 1e-3 of 1).
// Returns kOutOfRange / kInvalidArgument naming the field ("grasps[3].orientation: ...").
// An empty grasp list is valid only with an object id (the object's stored grasps).
Status ValidateRankRequest(const RankRequest& request);

// A rank request that passed ValidateRankRequest. Only Check makes one, so a function that
// takes a ValidRankRequest (Ranker::Rank, ServiceBackend::Rank) relies on it and checks nothing
// again: the request is validated once, where it enters (the server as it takes a sample, the
// offline entry), and its errors are worded once.
class ValidRankRequest {
 public:
  // ValidateRankRequest's error, or the request (moved in: the server's own copy off the wire).
  static StatusOr<ValidRankRequest> Check(RankRequest request);
  const RankRequest& get() const { return request_; }
  const RankRequest& operator*() const { return request_; }
  const RankRequest* operator->() const { return &request_; }
  // The same request asking for another output (top_k, 0 = all; traces or not): still valid.
  ValidRankRequest WithOutput(int top_k, bool explain) const {
    ValidRankRequest out(request_);
    out.request_.top_k = top_k < 0 ? 0 : top_k;
    out.request_.explain = explain;
    return out;
  }

 private:
  explicit ValidRankRequest(RankRequest request) : request_(std::move(request)) {}
  RankRequest request_;
};

}  // namespace cage::embeddings
