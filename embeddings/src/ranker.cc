#include "cage/embeddings/ranker.h"

#include "cage/embeddings/model.h"

namespace cage::embeddings {

class Ranker::Impl {
 public:
  std::shared_ptr<const WideDeepModel> model;
};

StatusOr<std::unique_ptr<Ranker>> Ranker::FromModelFile(const kg::TripleStore& store,
                                                        const std::string& model_path) {
  return InternalError("Ranker::FromModelFile: not implemented yet");
}
StatusOr<std::unique_ptr<Ranker>> Ranker::FromModel(const kg::TripleStore& store,
                                                    std::shared_ptr<const WideDeepModel> model) {
  return InternalError("Ranker::FromModel: not implemented yet");
}
Ranker::Ranker(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Ranker::~Ranker() = default;
StatusOr<RankReply> Ranker::Rank(const RankRequest& request) const {
  return InternalError("Ranker::Rank: not implemented yet");
}
StatusOr<RankedGrasp> Ranker::Explain(const RankRequest& request, std::string_view grasp_id) const {
  return InternalError("Ranker::Explain: not implemented yet");
}
const WideDeepModel& Ranker::model() const { return *impl_->model; }

}  // namespace cage::embeddings
