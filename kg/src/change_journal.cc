// The change journal (change_journal_internal.h).
#include "change_journal_internal.h"

namespace cage::kg::internal {

void ChangeJournal::Record(const IndexChange& change) {
  version_.fetch_add(1, std::memory_order_release);
  const size_t rows = change.added.size() + change.removed.size();
  if (rows == 0) return;
  if (rows > kMaxRows) {  // too big to keep: whoever was before it reads everything again
    entries_.clear();
    floor_ = version_.load(std::memory_order_relaxed);
    return;
  }
  for (const Row3& r : change.removed) entries_.push_back({version_, {r.a, r.b, r.c}, false});
  for (const Row4& r : change.added) entries_.push_back({version_, {r.a, r.b, r.c}, true});
  // Whole versions are forgotten, oldest first.
  while (entries_.size() > kMaxRows) {
    const uint64_t oldest = entries_.front().version;
    while (!entries_.empty() && entries_.front().version == oldest) entries_.pop_front();
    floor_ = oldest;
  }
}

void ChangeJournal::Forget() {
  version_.fetch_add(1, std::memory_order_release);
  entries_.clear();
  floor_ = version_.load(std::memory_order_relaxed);
}

std::optional<GraphChanges> ChangeJournal::Since(uint64_t version) const {
  const uint64_t now = version_.load(std::memory_order_relaxed);
  if (version > now || version < floor_) return std::nullopt;
  GraphChanges out;
  out.to_version = now;
  // Entries are in version order: the first one past `version` by binary search.
  size_t lo = 0, hi = entries_.size();
  while (lo < hi) {
    const size_t mid = (lo + hi) / 2;
    if (entries_[mid].version <= version) lo = mid + 1;
    else hi = mid;
  }
  for (size_t i = lo; i < entries_.size(); ++i)
    (entries_[i].added ? out.added : out.removed).push_back(entries_[i].triple);
  return out;
}

}  // namespace cage::kg::internal
