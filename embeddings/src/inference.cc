// Inference: Predict and Score (the forward pass in chunks, per-thread working memory), the
// class-agnostic head composed in for a class the model never saw; the public class's
// construction and accessors.
#include "cage/embeddings/model.h"

#include <algorithm>
#include <limits>
#include <numeric>

#include "model_internal.h"

namespace cage::embeddings {

namespace wide_deep {

// A loaded model's weights are finite, yet large ones can still overflow a forward pass (a
// fuzzed model file did): such a score is refused, never returned. `rows[i]` is the set row of
// output row i. kDataLoss: the model file is unusable.
Status RequireFiniteScores(const Mat<float>& m, std::span<const size_t> rows, const char* what) {
  if (m.allFinite()) return Status::Ok();
  Eigen::Index i = 0;
  while (i + 1 < m.rows() && m.row(i).allFinite()) ++i;
  return DataLossError(std::string("the model's weights overflow: its ") + what + " for example row " +
                       std::to_string(rows[static_cast<size_t>(i)]) + " are not finite (the model file is unusable)");
}

}  // namespace wide_deep

StatusOr<Eigen::MatrixXd> WideDeepModel::Impl::Predict(const ExampleSet& set, std::span<const size_t> rows) const {
  Eigen::MatrixXd out(static_cast<Eigen::Index>(rows.size()), 3);
  constexpr size_t kChunk = 4096;
  // Per-thread working memory: a model serving requests scores without allocating.
  thread_local EncodedBatch<float> batch;
  thread_local Network<float>::Scratch scratch;
  thread_local Mat<float> probs;
  for (size_t start = 0; start < rows.size(); start += kChunk) {
    const size_t len = std::min(kChunk, rows.size() - start);
    CAGE_RETURN_IF_ERROR(Encode(set, rows.subspan(start, len), &batch));
    net.Infer(batch, &probs, nullptr, nullptr, &scratch);
    CAGE_RETURN_IF_ERROR(RequireFiniteScores(probs, rows.subspan(start, len), "probabilities"));
    out.middleRows(static_cast<Eigen::Index>(start), static_cast<Eigen::Index>(len)) = probs.cast<double>();
    if (head)
      for (size_t i = start; i < start + len; ++i)
        if (Unfamiliar(set, rows[i])) ComposeHead(set, rows[i], out.row(static_cast<Eigen::Index>(i)));
  }
  return out;
}

WideDeepModel::WideDeepModel(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
WideDeepModel::~WideDeepModel() = default;

StatusOr<Eigen::MatrixXd> WideDeepModel::Predict(const ExampleSet& set, std::span<const size_t> rows) const {
  return impl_->Predict(set, rows);
}

StatusOr<Eigen::MatrixXd> WideDeepModel::Predict(const ExampleSet& set) const {
  std::vector<size_t> rows(set.size());
  std::iota(rows.begin(), rows.end(), size_t{0});
  return impl_->Predict(set, rows);
}

ScoredBatch::ScoredBatch() = default;
ScoredBatch::ScoredBatch(ScoredBatch&&) noexcept = default;
ScoredBatch& ScoredBatch::operator=(ScoredBatch&&) noexcept = default;
ScoredBatch::~ScoredBatch() = default;

StatusOr<ScoredBatch> WideDeepModel::Score(const ExampleSet& set) const {
  std::vector<size_t> rows(set.size());
  std::iota(rows.begin(), rows.end(), size_t{0});
  return impl_->Score(set, rows);
}

StatusOr<ScoredBatch> WideDeepModel::Impl::Score(const ExampleSet& set, std::span<const size_t> rows) const {
  ScoredBatch out;
  out.impl_ = std::make_unique<ScoredBatch::Impl>();
  ScoredBatch::Impl& b = *out.impl_;
  CAGE_RETURN_IF_ERROR(Encode(set, rows, &b.batch));
  thread_local Network<float>::Scratch scratch;
  net.Infer(b.batch, &b.probs, &b.wide_logits, &b.deep_logits, &scratch);
  CAGE_RETURN_IF_ERROR(RequireFiniteScores(b.probs, rows, "probabilities"));
  CAGE_RETURN_IF_ERROR(RequireFiniteScores(b.wide_logits, rows, "wide logits"));
  CAGE_RETURN_IF_ERROR(RequireFiniteScores(b.deep_logits, rows, "deep logits"));
  if (head) {
    b.network_suitable.assign(rows.size(), std::numeric_limits<float>::quiet_NaN());
    for (size_t i = 0; i < rows.size(); ++i)
      if (Unfamiliar(set, rows[i]))
        b.network_suitable[i] = static_cast<float>(ComposeHead(set, rows[i], b.probs.row(static_cast<Eigen::Index>(i))));
  }
  out.probabilities_ = b.probs.cast<double>();
  return out;
}

const ModelOptions& WideDeepModel::options() const { return impl_->options; }

size_t WideDeepModel::parameter_count() const { return impl_->net.ParameterCount(); }

const ClassAgnosticHead* WideDeepModel::class_agnostic_head() const { return impl_->head ? &*impl_->head : nullptr; }

}  // namespace cage::embeddings
