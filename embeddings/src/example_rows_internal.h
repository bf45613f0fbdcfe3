// ChunkedRows: the kept rows of IncrementalExamples' chunked layout (KeptLayout::kChunked), the
// chunks ExampleRows snapshots share (cage/embeddings/example_rows.h). The rows are those of a
// flat kept set, in the same order, edited a context block at a time; a chunk a snapshot holds is
// copied before it is edited (copy on write per chunk), one no snapshot holds is edited in place.
//
// Thread safety: none. Share and the edits run on one thread (the kept set's); a snapshot may be
// released on any thread meanwhile, which only lowers a chunk's use count.
#pragma once

#include <cstddef>
#include <memory>
#include <vector>

#include "cage/embeddings/example_rows.h"
#include "cage/embeddings/features.h"

namespace cage::embeddings {

class ChunkedRows {
 public:
  ChunkedRows();
  size_t size() const { return first_row_.back(); }
  size_t blocks() const { return first_block_.back(); }
  // Block p (a context's rows, in block order) replaced by `rows` when `exists`, else a new
  // block inserted at p; no rows remove it (@pre p <= blocks(), p < blocks() when exists).
  void Splice(size_t p, bool exists, std::vector<Example>&& rows);
  // The first row of block p (@pre p < blocks()).
  size_t BlockStart(size_t p) const;
  // Object / grasp `index` replaced by `value`, or with index < 0 appended; returns its index.
  int PutObject(int index, ObjectFeatures&& value);
  int PutGrasp(int index, GraspFeatures&& value);
  size_t object_count() const { return object_count_; }
  size_t grasp_count() const { return grasp_count_; }
  // The rows as they are now, sharing every chunk.
  std::shared_ptr<const ExampleRows> Share(const FeatureOptions& options) const;
  void Clear();

  // A full walk fills a chunk to this many rows (whole blocks); an edit splits one above twice it.
  static constexpr size_t kChunkRows = 1024;
  // Tests: chunks of `rows` instead (0: kChunkRows again), for the kept sets made after it.
  static void SetChunkRowsForTesting(size_t rows);

 private:
  size_t ChunkOfBlock(size_t p) const;  // the chunk holding block p, or for p == blocks() the last
  ExampleRowChunk& Edit(size_t j);      // chunk j, copied first if a snapshot holds it
  template <class T>
  static int Put(std::vector<std::shared_ptr<std::vector<T>>>& chunks, size_t& count, int index, T&& value);

  size_t chunk_rows_;  // kChunkRows, or the tests' size
  std::vector<std::shared_ptr<ExampleRowChunk>> chunks_;
  std::vector<size_t> first_row_ = {0};    // per chunk its first row, then the row count
  std::vector<size_t> first_block_ = {0};  // per chunk its first block, then the block count
  std::vector<std::shared_ptr<std::vector<ObjectFeatures>>> objects_;
  std::vector<std::shared_ptr<std::vector<GraspFeatures>>> grasps_;
  size_t object_count_ = 0, grasp_count_ = 0;
};

}  // namespace cage::embeddings
