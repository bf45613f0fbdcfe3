// One trainer per fleet (docs/service.md, "One trainer per fleet"): of the `cage serve` replicas of
// one PostgreSQL store, exactly one retrains — the one holding the store's trainer lease — and the
// others serve the store's active model version as the trainer activates it.
//
//   TrainerLease lease(store.path(), [&](bool held) { held ? StartRetrainer() : StopRetrainer(); });
//
// The lease is a session-level PostgreSQL advisory lock (pg_try_advisory_lock on
// hashtext('cage-trainer-lease'), scoped to the store's database) taken on a connection of the
// lease's own: PostgreSQL releases it when that session ends, so a trainer that dies (kill -9
// included) or loses its connection hands it over — another replica's next try (every `poll`)
// takes it. The holder checks its session every `poll` too; when the connection fails it calls
// on_change(false) and tries again on a new one. On any other store (SQLite, a Turtle file in
// memory) the lease is held from the start: one process serves it (several processes over one
// SQLite file would each train).
//
// on_change runs on the lease's thread (the constructor's call for a store that is not PostgreSQL),
// once per change, never concurrently. The destructor stops the thread and ends the session
// (releasing the lease) after on_change's last call returned.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

namespace cage::api {

class TrainerLease {
 public:
  using OnChange = std::function<void(bool held)>;
  TrainerLease(std::string store_path, OnChange on_change,
               std::chrono::milliseconds poll = std::chrono::milliseconds(500));
  ~TrainerLease();
  TrainerLease(const TrainerLease&) = delete;
  TrainerLease& operator=(const TrainerLease&) = delete;

  bool held() const { return held_; }
  // True when the lease lives in a database (PostgreSQL); false: held trivially.
  bool shared() const { return shared_; }

 private:
  void Run();
  const std::string path_;
  const OnChange on_change_;
  const std::chrono::milliseconds poll_;
  const bool shared_;
  std::atomic<bool> held_{false};
  std::mutex mu_;
  std::condition_variable cv_;
  bool stop_ = false;
  std::thread thread_;
};

}  // namespace cage::api
