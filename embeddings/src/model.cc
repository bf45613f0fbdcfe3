#include "cage/embeddings/model.h"

namespace cage::embeddings {

class WideDeepModel::Impl {
 public:
  ModelOptions options;
};

const char* CrossName(Cross cross) { return "cross"; }
Status ModelOptions::Validate() const { return Status::Ok(); }
std::string ModelOptions::Summary() const { return ""; }
Status ApplyAblation(std::string_view ablation, ModelOptions* options) {
  return InternalError("ApplyAblation: not implemented yet");
}
std::string TrainSummary::ToString() const { return ""; }

WideDeepModel::WideDeepModel(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
WideDeepModel::~WideDeepModel() = default;

StatusOr<std::unique_ptr<WideDeepModel>> WideDeepModel::Train(const ExampleSet& set,
                                                              std::span<const size_t> rows,
                                                              const ModelOptions& options,
                                                              TrainSummary* summary,
                                                              const EpochCallback& on_epoch) {
  return InternalError("WideDeepModel::Train: not implemented yet");
}
StatusOr<std::unique_ptr<WideDeepModel>> WideDeepModel::Train(const ExampleSet& set,
                                                              const ModelOptions& options,
                                                              TrainSummary* summary,
                                                              const EpochCallback& on_epoch) {
  return InternalError("WideDeepModel::Train: not implemented yet");
}
StatusOr<Eigen::MatrixXd> WideDeepModel::Predict(const ExampleSet& set, std::span<const size_t> rows) const {
  return InternalError("WideDeepModel::Predict: not implemented yet");
}
StatusOr<Eigen::MatrixXd> WideDeepModel::Predict(const ExampleSet& set) const {
  return InternalError("WideDeepModel::Predict: not implemented yet");
}
StatusOr<ScoreBreakdown> WideDeepModel::Explain(const ExampleSet& set, size_t row, size_t max_wide_terms) const {
  return InternalError("WideDeepModel::Explain: not implemented yet");
}
Status WideDeepModel::Save(const std::string& path) const { return InternalError("not implemented yet"); }
StatusOr<std::unique_ptr<WideDeepModel>> WideDeepModel::Load(const std::string& path) {
  return InternalError("WideDeepModel::Load: not implemented yet");
}
std::string WideDeepModel::Serialize() const { return ""; }
StatusOr<std::unique_ptr<WideDeepModel>> WideDeepModel::Deserialize(std::string_view bytes) {
  return InternalError("WideDeepModel::Deserialize: not implemented yet");
}
const ModelOptions& WideDeepModel::options() const { return impl_->options; }
bool WideDeepModel::InVocabulary(std::string_view field, std::string_view value) const { return false; }
size_t WideDeepModel::parameter_count() const { return 0; }

}  // namespace cage::embeddings
