#include "cage/kg/store_follower.h"

#include <utility>

namespace cage::kg {

StoreFollower::StoreFollower(TripleStore& store, StoreFollowerOptions options)
    : store_(store), options_(std::move(options)), thread_([this] { Run(); }) {}

StoreFollower::~StoreFollower() { Stop(); }

void StoreFollower::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  stop_cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

StoreFollowerStats StoreFollower::stats() const {
  std::lock_guard<std::mutex> lock(mu_);
  return stats_;
}

void StoreFollower::Count(const Status& error) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    ++stats_.errors;
    stats_.last_error = error.ToString();
    stats_.current_error = stats_.last_error;
  }
  if (options_.on_error) options_.on_error(error);
}

bool StoreFollower::SleepFor(std::chrono::milliseconds d) {
  std::unique_lock<std::mutex> lock(mu_);
  return !stop_cv_.wait_for(lock, d, [&] { return stop_; });
}

void StoreFollower::Run() {
  using Clock = std::chrono::steady_clock;
  Clock::time_point last_refresh = Clock::now();
  for (;;) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (stop_) return;
    }
    StatusOr<bool> woken = store_.WaitForChange(options_.wait_slice);
    if (!woken.ok()) {
      Count(woken.status());
      if (!SleepFor(options_.retry_after)) return;
      continue;
    }
    {
      std::lock_guard<std::mutex> lock(mu_);
      stats_.current_error.clear();  // the store answered
      if (*woken) ++stats_.wakeups;
    }
    if (!*woken && Clock::now() - last_refresh < options_.refresh_every) continue;
    last_refresh = Clock::now();
    StatusOr<RefreshSummary> merged = store_.Refresh();
    if (!merged.ok()) {
      Count(merged.status());
      if (!SleepFor(options_.retry_after)) return;
      continue;
    }
    if (merged->commits == 0 && !merged->reloaded) continue;
    {
      std::lock_guard<std::mutex> lock(mu_);
      ++stats_.refreshes;
      stats_.commits += merged->commits;
    }
    if (options_.on_change) options_.on_change(*merged);
  }
}

}  // namespace cage::kg
