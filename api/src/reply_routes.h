// Where the server writes each reply (internal to cage_api; docs/service.md, "Reply routing").
//
// Every CAGE client reads its replies in a DDS partition of its own, "cage-reply-<role>.<client
// id, 16 hex digits>" (ReplyPartition), so DDS delivers a reply only to its requester; under DDS
// Security a role may read only the partitions "cage-reply-<role>.*" (security.cc). The server
// learns those readers from discovery (the DCPSSubscription built-in topic, on a thread of its
// own) and makes, for each, a reply writer in that partition (a route) before the client's
// first call: a client sees its reply reader matched only once its route exists. A request from
// a client without a route (a DDS program that reads the default partition, as clients did
// before) is answered by the service's writer in the default partition, keyed on the client's
// reply slot (cage.idl).
//
// Memory (issue 23 item 8): a DDS writer keeps about one serialised sample per instance it ever
// wrote (measured with Cyclone 0.10.2: reply_memory_test), so the bytes behind the replies
// already written are bounded here, not only their number: routes and default-partition slots
// are accounted the size of their last reply; past `byte_budget` (or `max_routes` routes), the
// least recently used route's writer is deleted (made again when its client calls next), and
// the default partition's writer is deleted and made again (its slots start empty). Unregistering
// instances does not give the memory back (measured), deleting the writer does.
//
// Thread safety: every method may be called from any thread.
#pragma once

#include <dds/dds.h>

#include <array>
#include <atomic>
#include <cstdint>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>

#include "cage/kg/status.h"

namespace cage::api::internal {

// The services whose replies are routed, in this order.
enum class ReplyService { kRank = 0, kExplain = 1, kQuery = 2, kTeach = 3 };
inline constexpr size_t kReplyServices = 4;

// "cage-reply-<role>.<16 hex digits>": a client's reply partition (role "any" without DDS Security).
std::string ReplyPartition(const std::string& role, uint64_t client);
// The client id a reply partition names (0 when it is not one).
uint64_t ClientOfReplyPartition(const std::string& partition);
// The pattern a role's grant names (security.cc): "cage-reply-<role>.*".
std::string ReplyPartitionPattern(const std::string& role);

struct ReplyRouteStats {
  size_t routes = 0;              // route writers now
  size_t slots = 0;               // default-partition reply slots holding a reply now
  size_t bytes = 0;               // the bytes accounted to both
  size_t routes_made = 0, routes_evicted = 0, fallback_renewals = 0;
};

class ReplyRoutes {
 public:
  struct Options {
    size_t max_routes = 1024;
    size_t byte_budget = size_t{32} << 20;
    std::string name = "cage";  // for log lines
  };
  // `reply_topics[s]`: the reply topic of service s (0 = not served: its readers are ignored);
  // `fallback[s]`: its writer in the default partition.
  static StatusOr<std::unique_ptr<ReplyRoutes>> Start(dds_entity_t participant,
                                                      std::array<dds_entity_t, kReplyServices> reply_topics,
                                                      std::array<dds_entity_t, kReplyServices> fallback,
                                                      Options options);
  ~ReplyRoutes();  // stops the discovery thread; the writers go with the participant
  ReplyRoutes(const ReplyRoutes&) = delete;
  ReplyRoutes& operator=(const ReplyRoutes&) = delete;

  // A service's topic made after Start (teach): its readers are routed from now on.
  void AddService(ReplyService s, dds_entity_t reply_topic, dds_entity_t fallback);
  // The writer for a reply of service `s` to `client` (its route, made again if it was
  // evicted; else the default partition's), accounting `bytes` to it and evicting beyond the
  // budget. *routed: whether it is the client's own route.
  dds_entity_t WriterFor(ReplyService s, uint64_t client, uint16_t slot, size_t bytes, bool* routed);
  // Service s's writer in the default partition now (RenewFallback replaces it).
  dds_entity_t Fallback(ReplyService s) const;
  // Whether `client` has a route for `s` (its reply reader in its partition was discovered).
  bool Known(ReplyService s, uint64_t client) const;
  ReplyRouteStats stats() const;

 private:
  ReplyRoutes(dds_entity_t participant, Options options) : participant_(participant), options_(std::move(options)) {}
  void Run();
  void Discover();
  // Under mu_.
  dds_entity_t MakeRoute(ReplyService s, uint64_t client, const std::string& partition);
  // Evicts routes of service `s` (the caller's thread writes them: no other thread's writer is
  // deleted under it) beyond the bounds, never `keep`.
  void Evict(int s, const void* keep);
  // Deletes and makes again service s's default-partition writer: what it kept goes with it.
  void RenewFallback(int s);

  struct Key {
    uint64_t client;
    int service;
    bool operator<(const Key& o) const { return client != o.client ? client < o.client : service < o.service; }
  };
  struct Route {
    std::string partition;
    dds_entity_t publisher = 0, writer = 0;  // 0: evicted (made again on the next reply)
    size_t bytes = 0;
    std::list<Key>::iterator lru;
    bool in_lru = false;
  };
  const dds_entity_t participant_;
  const Options options_;
  dds_entity_t builtin_ = 0, waitset_ = 0, guard_ = 0;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  mutable std::mutex mu_;
  std::array<dds_entity_t, kReplyServices> topics_{}, fallback_{};
  std::map<Key, Route> routes_;                            // every discovered reader's route
  std::array<std::list<Key>, kReplyServices> lru_;         // routes with a writer, most recent first
  std::map<std::string, Key> by_reader_;                   // reader GUID (bytes) -> its route
  std::array<std::map<uint16_t, size_t>, kReplyServices> slots_;  // default partition: bytes per slot
  std::array<size_t, kReplyServices> slot_bytes_{};
  size_t bytes_ = 0;
  ReplyRouteStats counters_;
};

}  // namespace cage::api::internal
