// ExampleRows (cage/embeddings/example_rows.h) and the kept chunks they share, ChunkedRows
// (example_rows_internal.h).
#include "cage/embeddings/example_rows.h"

#include <algorithm>
#include <atomic>
#include <iterator>

#include "example_rows_internal.h"

namespace cage::embeddings {

namespace {

std::atomic<size_t> chunk_rows_for_testing{0};

// `items` cut into chunks of 2^ExampleRows::kItemBits (moved).
template <class T>
std::vector<std::shared_ptr<const std::vector<T>>> InChunks(std::vector<T>& items) {
  constexpr size_t n = size_t{1} << ExampleRows::kItemBits;
  std::vector<std::shared_ptr<const std::vector<T>>> out;
  for (size_t i = 0; i < items.size(); i += n) {
    const auto first = items.begin() + static_cast<ptrdiff_t>(i);
    const auto last = items.begin() + static_cast<ptrdiff_t>(std::min(items.size(), i + n));
    out.push_back(std::make_shared<const std::vector<T>>(std::make_move_iterator(first), std::make_move_iterator(last)));
  }
  return out;
}

// Whether only the kept set holds `chunk`. Other owners appear only through Share (this thread)
// and may only go away meanwhile, so a count of 1 stays 1; the fence orders a reader's last reads,
// before its release, before the edit that follows.
template <class T>
bool Unshared(const std::shared_ptr<T>& chunk) {
  if (chunk.use_count() > 1) return false;
  std::atomic_thread_fence(std::memory_order_acquire);
  return true;
}

}  // namespace

// ---- ExampleRows -------------------------------------------------------------------------------

std::shared_ptr<const ExampleRows> ExampleRows::Of(ExampleSet set) {
  auto out = std::make_shared<ExampleRows>();
  out->options_ = set.options;
  out->object_count_ = set.objects.size();
  out->grasp_count_ = set.grasps.size();
  out->objects_ = InChunks(set.objects);
  out->grasps_ = InChunks(set.grasps);
  if (!set.examples.empty()) {
    auto chunk = std::make_shared<ExampleRowChunk>();
    chunk->rows = std::move(set.examples);
    for (Example& e : chunk->rows) e.facts = {};
    chunk->block_end.push_back(static_cast<uint32_t>(chunk->rows.size()));
    out->first_row_.push_back(chunk->rows.size());
    out->rows_.push_back(std::move(chunk));
  }
  out->MakeBuckets();
  return out;
}

void ExampleRows::MakeBuckets() {
  const size_t n = size();
  bucket_.assign((n >> kBucketBits) + 1, 0);
  size_t j = 0;
  for (size_t b = 0; b < bucket_.size(); ++b) {
    const size_t row = b << kBucketBits;
    while (j + 1 < rows_.size() && first_row_[j + 1] <= row) ++j;
    bucket_[b] = static_cast<uint32_t>(j);
  }
}

ExampleSet ExampleRows::Flatten() const {
  ExampleSet out;
  out.options = options_;
  out.examples.reserve(size());
  for (const auto& chunk : rows_) out.examples.insert(out.examples.end(), chunk->rows.begin(), chunk->rows.end());
  for (const auto& chunk : objects_) out.objects.insert(out.objects.end(), chunk->begin(), chunk->end());
  for (const auto& chunk : grasps_) out.grasps.insert(out.grasps.end(), chunk->begin(), chunk->end());
  for (size_t r = 0; r < out.examples.size(); ++r) {
    const Example& e = out.examples[r];
    if (out.contexts.empty() || out.contexts.back().context != e.context)
      out.contexts.push_back({.context = e.context, .task = e.task, .state = e.state, .object = e.object, .rows = {}});
    out.contexts.back().rows.push_back(r);
  }
  return out;
}

// ---- ChunkedRows -------------------------------------------------------------------------------

ChunkedRows::ChunkedRows() {
  const size_t testing = chunk_rows_for_testing.load();
  chunk_rows_ = testing > 0 ? testing : kChunkRows;
}

void ChunkedRows::SetChunkRowsForTesting(size_t rows) { chunk_rows_for_testing = rows; }

size_t ChunkedRows::ChunkOfBlock(size_t p) const {
  // The last chunk whose first block is at or before p (a chunk holds one block at least).
  const auto it = std::upper_bound(first_block_.begin(), first_block_.begin() + static_cast<ptrdiff_t>(chunks_.size()), p);
  return static_cast<size_t>(it - first_block_.begin()) - 1;
}

ExampleRowChunk& ChunkedRows::Edit(size_t j) {
  if (!Unshared(chunks_[j])) chunks_[j] = std::make_shared<ExampleRowChunk>(*chunks_[j]);
  return *chunks_[j];
}

void ChunkedRows::Splice(size_t p, bool exists, std::vector<Example>&& rows) {
  if (!exists && rows.empty()) return;
  // A new block after the last starts a new chunk when the last is full (a full walk appends
  // its blocks in order), the full one's spare room given back.
  if (chunks_.empty() || (!exists && p == blocks() && chunks_.back()->rows.size() >= chunk_rows_)) {
    if (!chunks_.empty() && Unshared(chunks_.back())) chunks_.back()->rows.shrink_to_fit();
    chunks_.push_back(std::make_shared<ExampleRowChunk>());
    first_row_.push_back(first_row_.back());
    first_block_.push_back(first_block_.back());
  }
  const size_t j = ChunkOfBlock(p);
  ExampleRowChunk& chunk = Edit(j);
  std::vector<Example>& kept = chunk.rows;
  std::vector<uint32_t>& ends = chunk.block_end;
  const size_t b = p - first_block_[j];
  const size_t lo = b == 0 ? 0 : ends[b - 1];
  if (!exists) ends.insert(ends.begin() + static_cast<ptrdiff_t>(b), static_cast<uint32_t>(lo));
  const size_t hi = ends[b], old_n = hi - lo, new_n = rows.size(), common = std::min(old_n, new_n);
  std::move(rows.begin(), rows.begin() + static_cast<ptrdiff_t>(common), kept.begin() + static_cast<ptrdiff_t>(lo));
  if (new_n > old_n)
    kept.insert(kept.begin() + static_cast<ptrdiff_t>(hi), std::make_move_iterator(rows.begin() + static_cast<ptrdiff_t>(common)),
                std::make_move_iterator(rows.end()));
  else if (new_n < old_n)
    kept.erase(kept.begin() + static_cast<ptrdiff_t>(lo + new_n), kept.begin() + static_cast<ptrdiff_t>(hi));
  const ptrdiff_t delta = static_cast<ptrdiff_t>(new_n) - static_cast<ptrdiff_t>(old_n);
  for (size_t k = b; k < ends.size(); ++k) ends[k] = static_cast<uint32_t>(static_cast<ptrdiff_t>(ends[k]) + delta);
  ptrdiff_t more_blocks = exists ? 0 : 1;
  if (new_n == 0) {
    ends.erase(ends.begin() + static_cast<ptrdiff_t>(b));
    --more_blocks;
  }
  // The chunks after j: a few hundred counts at SG14000-R x100, not their rows.
  for (size_t q = j + 1; q < first_row_.size(); ++q) {
    first_row_[q] = static_cast<size_t>(static_cast<ptrdiff_t>(first_row_[q]) + delta);
    first_block_[q] = static_cast<size_t>(static_cast<ptrdiff_t>(first_block_[q]) + more_blocks);
  }
  if (kept.empty()) {  // its last block removed: a chunk holds a block at least
    chunks_.erase(chunks_.begin() + static_cast<ptrdiff_t>(j));
    first_row_.erase(first_row_.begin() + static_cast<ptrdiff_t>(j));
    first_block_.erase(first_block_.begin() + static_cast<ptrdiff_t>(j));
  } else if (kept.size() > 2 * chunk_rows_ && ends.size() > 1) {  // split at the block end nearest its middle
    size_t k = static_cast<size_t>(std::lower_bound(ends.begin(), ends.end(), static_cast<uint32_t>(kept.size() / 2)) - ends.begin());
    k = std::min(k, ends.size() - 2);
    const uint32_t cut = ends[k];
    auto tail = std::make_shared<ExampleRowChunk>();
    tail->rows.assign(std::make_move_iterator(kept.begin() + cut), std::make_move_iterator(kept.end()));
    for (size_t m = k + 1; m < ends.size(); ++m) tail->block_end.push_back(ends[m] - cut);
    kept.erase(kept.begin() + cut, kept.end());
    kept.shrink_to_fit();
    ends.resize(k + 1);
    chunks_.insert(chunks_.begin() + static_cast<ptrdiff_t>(j + 1), std::move(tail));
    first_row_.insert(first_row_.begin() + static_cast<ptrdiff_t>(j + 1), first_row_[j] + cut);
    first_block_.insert(first_block_.begin() + static_cast<ptrdiff_t>(j + 1), first_block_[j] + k + 1);
  }
}

size_t ChunkedRows::BlockStart(size_t p) const {
  const size_t j = ChunkOfBlock(p);
  const size_t b = p - first_block_[j];
  return first_row_[j] + (b == 0 ? 0 : chunks_[j]->block_end[b - 1]);
}

template <class T>
int ChunkedRows::Put(std::vector<std::shared_ptr<std::vector<T>>>& chunks, size_t& count, int index, T&& value) {
  const bool append = index < 0;
  if (append) index = static_cast<int>(count++);
  const size_t hi = ExampleRows::Hi(index);
  if (hi == chunks.size()) {
    chunks.push_back(std::make_shared<std::vector<T>>());
    chunks.back()->reserve(size_t{1} << ExampleRows::kItemBits);
  }
  std::shared_ptr<std::vector<T>>& chunk = chunks[hi];
  if (!Unshared(chunk)) {  // a snapshot holds it: it keeps the old one
    auto copy = std::make_shared<std::vector<T>>();
    copy->reserve(size_t{1} << ExampleRows::kItemBits);
    copy->assign(chunk->begin(), chunk->end());
    chunk = std::move(copy);
  }
  if (append) chunk->push_back(std::move(value));
  else (*chunk)[ExampleRows::Lo(index)] = std::move(value);
  return index;
}

int ChunkedRows::PutObject(int index, ObjectFeatures&& value) { return Put(objects_, object_count_, index, std::move(value)); }
int ChunkedRows::PutGrasp(int index, GraspFeatures&& value) { return Put(grasps_, grasp_count_, index, std::move(value)); }

std::shared_ptr<const ExampleRows> ChunkedRows::Share(const FeatureOptions& options) const {
  auto out = std::make_shared<ExampleRows>();
  out->options_ = options;
  out->rows_.assign(chunks_.begin(), chunks_.end());
  out->first_row_ = first_row_;
  out->objects_.assign(objects_.begin(), objects_.end());
  out->grasps_.assign(grasps_.begin(), grasps_.end());
  out->object_count_ = object_count_;
  out->grasp_count_ = grasp_count_;
  out->MakeBuckets();
  return out;
}

void ChunkedRows::Clear() {
  const size_t rows = chunk_rows_;
  *this = ChunkedRows();
  chunk_rows_ = rows;
}

}  // namespace cage::embeddings
