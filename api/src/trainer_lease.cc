// The trainer lease (cage/api/trainer_lease.h): a session-level advisory lock on a connection of its
// own, tried and checked every `poll`. libpqxx exceptions stay in here: a failed try or check is a
// lease not held, logged once per change.
#include "cage/api/trainer_lease.h"

#include <spdlog/spdlog.h>

#include <pqxx/pqxx>

namespace cage::api {

namespace {
constexpr const char* kTryLock = "SELECT pg_try_advisory_lock(hashtext('cage-trainer-lease'))";
}  // namespace

TrainerLease::TrainerLease(std::string store_path, OnChange on_change, std::chrono::milliseconds poll)
    : path_(std::move(store_path)),
      on_change_(std::move(on_change)),
      poll_(poll),
      shared_(path_.rfind("postgresql://", 0) == 0 || path_.rfind("postgres://", 0) == 0) {
  if (!shared_) {
    held_ = true;
    if (on_change_) on_change_(true);
    return;
  }
  thread_ = std::thread([this] { Run(); });
}

TrainerLease::~TrainerLease() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void TrainerLease::Run() {
  std::unique_ptr<pqxx::connection> session;
  std::string last_error;
  std::unique_lock<std::mutex> lock(mu_);
  while (!stop_) {
    lock.unlock();
    bool held = held_;
    try {
      if (!session) session = std::make_unique<pqxx::connection>(path_);
      pqxx::nontransaction tx(*session);
      if (held) tx.exec("SELECT 1");  // the session (and with it the lock) still alive
      else held = tx.exec(kTryLock)[0][0].as<bool>();
      last_error.clear();
    } catch (const std::exception& e) {
      session.reset();  // a new session next time; the old one's lock is gone with it
      held = false;
      if (last_error != e.what()) {
        last_error = e.what();
        spdlog::warn("trainer lease: {}", last_error);
      }
    }
    if (held != held_) {
      held_ = held;
      if (on_change_) on_change_(held);
    }
    lock.lock();
    cv_.wait_for(lock, poll_, [this] { return stop_; });
  }
  lock.unlock();
  if (held_ && on_change_) on_change_(false);
  held_ = false;
  session.reset();  // ends the session: the lease is free for the next replica at once
}

}  // namespace cage::api
