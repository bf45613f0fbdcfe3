// cage::embeddings::ExampleRows — the rows of a kept example set as of one update, immutable and
// shared in chunks: what IncrementalExamples::Share hands a PrecedentWalk's rankers.
//
// A snapshot of a kept set must never change, yet the kept set moves on with every label. A
// snapshot that is the whole set (an ExampleSet, copied on write) made the update after it copy
// every row: 274 MB and 150-260 ms at SG14000-R x100 after one label. Here the rows live in
// chunks — a run of whole context blocks of rows (about 1,000-2,000 rows), 256 objects, 256
// grasps — and a snapshot is the list of its chunks: the kept set and its snapshots hold the same
// chunks, and an update copies only the chunks it changes while a snapshot holds them (copy on
// write per chunk). A snapshot costs a copy of the chunk lists (about 1,000 pointers at x100), an
// update after one label a copy of one row chunk at most.
//
//   std::shared_ptr<const ExampleRows> rows = examples->Share();   // KeptLayout::kChunked
//   for (size_t r = 0; r < rows->size(); ++r) use(rows->example(r), rows->grasp_of(r));
//
// Row r is row r of ExtractExamples (the same order and features); a snapshot holds no facts and
// no context groups (Flatten makes them). Reading a row finds its chunk through a table of every
// 512th row (a step or two), then the row in it.
//
// Thread safety: immutable once made; any number of threads may read it.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include "cage/embeddings/features.h"

namespace cage::embeddings {

// A run of whole context blocks of rows (an ExampleRows chunk).
struct ExampleRowChunk {
  std::vector<Example> rows;
  std::vector<uint32_t> block_end;  // per context block of the chunk, in order: the end of its rows
};

class ExampleRows {
 public:
  // `set`'s rows, objects and grasps as one chunk each (moved; its facts and groups dropped).
  static std::shared_ptr<const ExampleRows> Of(ExampleSet set);

  size_t size() const { return first_row_.back(); }
  const FeatureOptions& options() const { return options_; }
  // @pre row < size().
  const Example& example(size_t row) const {
    const size_t j = ChunkOf(row);
    return rows_[j]->rows[row - first_row_[j]];
  }
  const ObjectFeatures& object_of(size_t row) const { return object(example(row).object); }
  const GraspFeatures& grasp_of(size_t row) const { return grasp(example(row).grasp); }
  // By index (Example::object, Example::grasp); @pre index < object_count() / grasp_count().
  const ObjectFeatures& object(int index) const { return (*objects_[Hi(index)])[Lo(index)]; }
  const GraspFeatures& grasp(int index) const { return (*grasps_[Hi(index)])[Lo(index)]; }
  size_t object_count() const { return object_count_; }
  size_t grasp_count() const { return grasp_count_; }

  // The rows as one ExampleSet (a copy, for tests and tools): the same objects and grasps at the
  // same indices, context groups made from the rows' contexts, no facts.
  ExampleSet Flatten() const;

  // The chunk holding a row, an object or a grasp (tests: what an update left shared).
  const void* row_chunk(size_t row) const { return rows_[ChunkOf(row)].get(); }
  const void* object_chunk(int index) const { return objects_[Hi(index)].get(); }
  const void* grasp_chunk(int index) const { return grasps_[Hi(index)].get(); }
  size_t row_chunks() const { return rows_.size(); }

  static constexpr int kItemBits = 8;  // objects and grasps: 256 a chunk

 private:
  friend class ChunkedRows;  // example_rows_internal.h: the kept set that makes them
  static constexpr int kBucketBits = 9;
  static size_t Hi(int index) { return static_cast<size_t>(index) >> kItemBits; }
  static size_t Lo(int index) { return static_cast<size_t>(index) & ((size_t{1} << kItemBits) - 1); }
  size_t ChunkOf(size_t row) const {
    size_t j = bucket_[row >> kBucketBits];
    while (first_row_[j + 1] <= row) ++j;
    return j;
  }
  void MakeBuckets();  // bucket_ from first_row_

  FeatureOptions options_;
  std::vector<std::shared_ptr<const ExampleRowChunk>> rows_;
  std::vector<size_t> first_row_ = {0};  // per chunk its first row, then the row count
  std::vector<uint32_t> bucket_;         // per 512 rows: the chunk holding the first of them
  std::vector<std::shared_ptr<const std::vector<ObjectFeatures>>> objects_;
  std::vector<std::shared_ptr<const std::vector<GraspFeatures>>> grasps_;
  size_t object_count_ = 0, grasp_count_ = 0;
};

}  // namespace cage::embeddings
