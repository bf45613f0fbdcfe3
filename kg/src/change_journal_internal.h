// ChangeJournal: the triples the in-memory graph gained and lost at each merge, kept for a
// bounded number of rows so that what caches a walk of the graph (the training examples, a
// ranker's stored walks) can update only what a change touched (TripleStore::ChangesSince).
//
// Every merge into the index — an Apply, another process's commits merged by Refresh, a
// CopyFrom — is one version; a reload of the whole store is a version that forgets everything
// before it (the journal cannot say what changed across it). Beyond kMaxRows the oldest
// versions are forgotten; a change bigger than that forgets everything (an import: a reader
// walks the graph again, as it would without the journal).
//
// Thread safety: none of its own; TripleStore records under its exclusive read lock and reads
// under the caller's LockForReading, like the index.
#pragma once

#include <atomic>
#include <cstdint>
#include <deque>
#include <optional>
#include <vector>

#include "cage/kg/triple_store.h"
#include "store_index_internal.h"

namespace cage::kg::internal {

class ChangeJournal {
 public:
  static constexpr size_t kMaxRows = size_t{1} << 19;

  uint64_t version() const { return version_.load(std::memory_order_acquire); }  // any thread
  // One merge of `change` (before the index takes it).
  void Record(const IndexChange& change);
  // The whole graph read again: nothing before this version can be told.
  void Forget();
  std::optional<GraphChanges> Since(uint64_t version) const;

 private:
  struct Entry {
    uint64_t version;
    EncodedTriple triple;
    bool added;
  };
  std::atomic<uint64_t> version_{0};
  uint64_t floor_ = 0;  // changes since a version >= floor_ are all here
  std::deque<Entry> entries_;
};

}  // namespace cage::kg::internal
