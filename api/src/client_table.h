// The client ids a serving thread remembers (internal to cage_api; docs/service.md,
// "Per-client state"): at most `max_clients`, least recently seen first; an id idle for longer
// than `idle`, or the least recently seen one when a new id comes to a full table, is
// forgotten. It is the server's only memory per client id (DDS keeps none: requests have no
// key, replies are keyed on one of REPLY_SLOTS slots), and it only feeds ServerStats:
// forgetting is harmless, a forgotten client that calls again is counted as new again.
//
//   if (table.Touch(rq.client, Clock::now())) ...;   // true: not remembered before
//
// Not thread-safe: the caller serialises access.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <list>
#include <unordered_map>

namespace cage::api::internal {

class ClientTable {
 public:
  using Clock = std::chrono::steady_clock;

  ClientTable(size_t max_clients, std::chrono::milliseconds idle)
      : max_clients_(max_clients == 0 ? 1 : max_clients), idle_(idle) {}

  // Notes `client` as seen at `now`; true when it was not remembered. Forgets idle ids and,
  // over the cap, the least recently seen.
  bool Touch(uint64_t client, Clock::time_point now) {
    bool fresh = false;
    auto it = index_.find(client);
    if (it == index_.end()) {
      order_.push_back({client, now, 0, 0});
      index_.emplace(client, std::prev(order_.end()));
      ++admitted_;
      fresh = true;
    } else {
      it->second->last_seen = now;
      order_.splice(order_.end(), order_, it->second);  // most recent last
    }
    while (!order_.empty() && (order_.size() > max_clients_ || now - order_.front().last_seen > idle_)) {
      index_.erase(order_.front().client);
      order_.pop_front();
    }
    return fresh;
  }

  // True when `client`'s last answered request is `request_id` and this copy was written
  // (`written`, DDS time) before that answer left.
  bool IsCopyOfAnswered(uint64_t client, uint64_t request_id, int64_t written) const {
    auto it = index_.find(client);
    return it != index_.end() && it->second->request_id == request_id && written < it->second->answered_at;
  }
  // Notes that `client`'s request `request_id` was answered at `answered_at` (DDS time); Touch.
  void Answered(uint64_t client, uint64_t request_id, int64_t answered_at, Clock::time_point now) {
    Touch(client, now);
    auto it = index_.find(client);
    if (it == index_.end()) return;  // not reached: Touch keeps the id it was given
    it->second->request_id = request_id;
    it->second->answered_at = answered_at;
  }

  size_t size() const { return index_.size(); }
  size_t admitted() const { return admitted_; }  // ids that were new when seen

 private:
  struct Entry {
    uint64_t client;
    Clock::time_point last_seen;
    uint64_t request_id = 0;  // the last answered
    int64_t answered_at = 0;  // DDS time
  };
  size_t max_clients_;
  std::chrono::milliseconds idle_;
  std::list<Entry> order_;
  std::unordered_map<uint64_t, std::list<Entry>::iterator> index_;
  size_t admitted_ = 0;
};

}  // namespace cage::api::internal
