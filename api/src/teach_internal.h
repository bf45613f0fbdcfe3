// The teach service on the wire (internal to cage_api): topic names and the conversions between
// cage_idl_TeachRequest / cage_idl_TeachReply and api::TeachRequest / api::TeachAck. Bounded
// strings are char arrays in the generated structs: copied (truncated at the bound; callers
// validate first), so these samples own nothing but the reply's status message.
#pragma once

#include <string>

#include "cage.h"
#include "cage/api/teach.h"
#include "cage/kg/status.h"

namespace cage::api::internal {

// The teach service's topics (the cage_rq_/cage_rr_ rule of dds_util.h; security.cc grants
// them to the operator role only).
inline constexpr const char* kTeachRequestTopic = "cage_rq_teach";
inline constexpr const char* kTeachReplyTopic = "cage_rr_teach";

void ToWire(uint64_t client, uint64_t request_id, const TeachRequest& request, cage_idl_TeachRequest* out);
TeachRequest FromWire(const cage_idl_TeachRequest& request);

// `status` not ok: an error reply (ack ignored). `message` keeps the status text alive.
void ToWire(uint64_t client, uint64_t request_id, const Status& status, const TeachAck& ack,
            std::string* message, cage_idl_TeachReply* out);
TeachAck FromWire(const cage_idl_TeachReply& reply);

}  // namespace cage::api::internal
