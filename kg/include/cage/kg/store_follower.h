// cage::kg::StoreFollower — keeps an open store current with what other processes commit
// (docs/knowledge-graph.md, "Live updates"): a thread of its own waits for a change
// (TripleStore::WaitForChange: PostgreSQL LISTEN/NOTIFY, SQLite polling the file's commit
// counter), merges it (TripleStore::Refresh: whole batches only) and tells `on_change`.
//
//   auto store = TripleStore::Open({.path = "postgresql:///lab", .read_only = true});
//   StoreFollower follower(**store, {.on_change = [](const RefreshSummary& s) { ... }});
//   ...                                 // readers hold store->LockForReading() while they read
//   follower.Stop();                    // or its destructor
//
// A wait is never longer than `wait_slice`, and every `refresh_every` the store is refreshed
// even without a wake-up (a notification lost with a broken connection is caught up then).
// A failed wait or refresh (server gone, a damaged change) is counted, reported to `on_error`
// and retried after `retry_after`; the store keeps what it had (whole commits only).
//
// Thread safety: on_change and on_error run on the follower's thread, one at a time; stats()
// may be called from any thread.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <thread>

#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"

namespace cage::kg {

struct StoreFollowerOptions {
  std::chrono::milliseconds wait_slice{200};       // the longest WaitForChange (Stop's bound)
  std::chrono::milliseconds refresh_every{2000};   // refresh even without a wake-up
  std::chrono::milliseconds retry_after{500};      // after a failed wait or refresh
  // After a Refresh that merged at least one commit (the store's read lock is not held).
  std::function<void(const RefreshSummary&)> on_change;
  std::function<void(const Status&)> on_error;
};

struct StoreFollowerStats {
  uint64_t wakeups = 0;    // WaitForChange said something may have changed
  uint64_t refreshes = 0;  // Refresh calls that merged at least one commit
  uint64_t commits = 0;    // commits merged in all
  uint64_t errors = 0;
  std::string last_error;  // empty when none
  // The error of the last wait or refresh while it lasts: empty again once the store answers
  // (what `cage serve` publishes as its store's state).
  std::string current_error;
};

class StoreFollower {
 public:
  // Starts following `store`, which must outlive the follower.
  explicit StoreFollower(TripleStore& store, StoreFollowerOptions options = {});
  ~StoreFollower();  // Stop()
  StoreFollower(const StoreFollower&) = delete;
  StoreFollower& operator=(const StoreFollower&) = delete;

  // Ends the thread (within wait_slice plus a running refresh and on_change); idempotent.
  void Stop();
  StoreFollowerStats stats() const;

 private:
  void Run();
  void Count(const Status& error);
  bool SleepFor(std::chrono::milliseconds d);  // false: stopped meanwhile

  TripleStore& store_;
  StoreFollowerOptions options_;
  mutable std::mutex mu_;
  std::condition_variable stop_cv_;
  bool stop_ = false;
  StoreFollowerStats stats_;
  std::thread thread_;
};

}  // namespace cage::kg
