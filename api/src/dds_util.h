// Small RAII helpers over the Cyclone DDS C API (internal to cage_api).
#pragma once

#include <dds/dds.h>

#include <memory>
#include <string>

#include "cage/api/config.h"
#include "cage/kg/status.h"

namespace cage::api::internal {

// Owns one DDS entity handle; dds_delete on destruction (which deletes its children too).
class Entity {
 public:
  Entity() = default;
  explicit Entity(dds_entity_t handle) : handle_(handle) {}
  ~Entity() { Reset(); }
  Entity(Entity&& other) noexcept : handle_(other.handle_) { other.handle_ = 0; }
  Entity& operator=(Entity&& other) noexcept {
    if (this != &other) {
      Reset();
      handle_ = other.handle_;
      other.handle_ = 0;
    }
    return *this;
  }
  Entity(const Entity&) = delete;
  Entity& operator=(const Entity&) = delete;

  dds_entity_t get() const { return handle_; }
  void Reset() {
    if (handle_ > 0) dds_delete(handle_);
    handle_ = 0;
  }

 private:
  dds_entity_t handle_ = 0;
};

// Owns a dds_qos_t.
struct QosDeleter {
  void operator()(dds_qos_t* q) const { dds_delete_qos(q); }
};
using Qos = std::unique_ptr<dds_qos_t, QosDeleter>;

// "what: <dds_strretcode>" as kUnavailable (DDS failures mean the service cannot be reached);
// DDS_RETCODE_NOT_ALLOWED_BY_SECURITY (the permissions do not grant this topic) as
// kPermissionDenied.
Status DdsError(const std::string& what, dds_return_t rc);

// A DDS domain configured with explicit XML, shared by every participant of this process in
// that domain and deleted with the last one.
class DomainRef;

// A participant in `options.domain` (with its domain configuration, if any).
// With options.security, CheckSecurity first (its typed errors, naming the file), then the
// participant with Cyclone's dds.sec.* properties; Cyclone's own refusal is kPermissionDenied
// with the plugins' log lines. kFailedPrecondition when this process already has participants
// in the domain with other credentials (or without, or with, security): Cyclone 0.10.2 gives
// every secured participant of a process and domain the first one's permissions.
class DomainSecurityClaim;
class Participant {
 public:
  Participant() = default;  // none (deletes nothing)
  static StatusOr<Participant> Create(const DdsOptions& options);
  dds_entity_t get() const { return participant_.get(); }

 private:
  // Declared first: destroyed after the participant.
  std::shared_ptr<DomainRef> domain_;
  std::shared_ptr<DomainSecurityClaim> security_;
  Entity participant_;
};

// QoS of every CAGE reader and writer: RELIABLE (max blocking 1 s), VOLATILE, KEEP_LAST
// `depth`, liveliness AUTOMATIC with a 500 ms lease.
Qos ServiceQos(int depth);
// Requests have no key: the server's request readers hold at most kRequestQueue requests not
// yet taken (a client has one call in flight; beyond the queue, the oldest are dropped).
inline constexpr int kRequestQueue = 256;
inline constexpr int kRequestDepth = 64;  // at a client's request writer
inline constexpr int kReplyDepth = 8;     // per client, at the client

// The set-up both ends of a service share (server.cc, client.cc); every error names the call
// and the topic.
// The request and reply topics of one service.
struct ServiceTopics {
  dds_entity_t request = 0, reply = 0;
};
StatusOr<ServiceTopics> CreateServiceTopics(dds_entity_t participant, const dds_topic_descriptor_t* request_desc,
                                            const char* request_name, const dds_topic_descriptor_t* reply_desc,
                                            const char* reply_name);
// A reader / writer of `topic` (named `name`) with ServiceQos(depth).
StatusOr<dds_entity_t> CreateServiceReader(dds_entity_t participant, dds_entity_t topic, const char* name, int depth);
StatusOr<dds_entity_t> CreateServiceWriter(dds_entity_t participant, dds_entity_t topic, const char* name, int depth);
// A read condition on `reader` (any sample state), attached to `waitset` as `attach`.
Status AttachReadCondition(dds_entity_t waitset, dds_entity_t reader, dds_attach_t attach);

// Topic names (rq/ = requests, rr/ = replies, as in ROS 2 services): cage_rq_<service> and
// cage_rr_<service>. The permissions documents (security.cc) are made from the same prefixes.
inline constexpr const char* kRequestTopicPrefix = "cage_rq_";
inline constexpr const char* kReplyTopicPrefix = "cage_rr_";
inline constexpr const char* kRankRequestTopic = "cage_rq_rank";
inline constexpr const char* kRankReplyTopic = "cage_rr_rank";
inline constexpr const char* kExplainRequestTopic = "cage_rq_explain";
inline constexpr const char* kExplainReplyTopic = "cage_rr_explain";
inline constexpr const char* kQueryRequestTopic = "cage_rq_graph_query";
inline constexpr const char* kQueryReplyTopic = "cage_rr_graph_query";
// A client's reply partition, "cage-reply-<role>.<client id>": reply_routes.h.
// The partition of the requests for one replica (replicas.h): "cage-replica-<replica name>".
// A replica's request readers are in it and in the default partition (requests for any
// replica, or written before the client's writer in the partition was matched).
inline constexpr const char* kReplicaPartitionPrefix = "cage-replica-";
inline constexpr const char* kReplicaPartitionPattern = "cage-replica-*";

}  // namespace cage::api::internal
