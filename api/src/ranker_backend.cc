// The production ServiceBackend: embeddings::Ranker, and kg::RunPatternOrSparql (the short pattern
// form or SPARQL) over one store.
#include "cage/api/service.h"
#include "cage/embeddings/label_query.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/query.h"
#include "cage/kg/sparql.h"
#include "cage/kg/triple_store.h"

namespace cage::api {
namespace {

class RankerBackend : public ServiceBackend {
 public:
  RankerBackend(const kg::TripleStore& store, const embeddings::Ranker& ranker) : store_(store), ranker_(ranker) {}
  StatusOr<embeddings::RankReply> Rank(const embeddings::ValidRankRequest& request) const override {
    return ranker_.Rank(request);
  }
  StatusOr<embeddings::ExplainReply> Explain(const embeddings::ValidRankRequest& request,
                                             std::string_view grasp_id) const override {
    CAGE_ASSIGN_OR_RETURN(embeddings::RankedGrasp grasp, ranker_.Explain(request, grasp_id));
    return embeddings::ExplainReply{std::move(grasp), ranker_.version()};
  }
  StatusOr<embeddings::ExplainReply> ExplainVersus(const embeddings::ValidRankRequest& request, std::string_view grasp_id,
                                                   std::string_view versus_id) const override {
    CAGE_ASSIGN_OR_RETURN(embeddings::RankedGrasp grasp, ranker_.Explain(request, grasp_id, versus_id));
    return embeddings::ExplainReply{std::move(grasp), ranker_.version()};
  }
  StatusOr<kg::QueryResult> Query(std::string_view pattern, size_t limit,
                                  const kg::QueryBudget& budget) const override {
    return kg::RunPatternOrSparql(store_, pattern, limit, budget);
  }
  StatusOr<embeddings::RankReply> Ask(const embeddings::ValidRankRequest& request,
                                      const embeddings::LabelQueryOptions& options) const override {
    return embeddings::AskForLabels(store_, ranker_, request, options);
  }

 private:
  const kg::TripleStore& store_;
  const embeddings::Ranker& ranker_;
};

}  // namespace

std::unique_ptr<ServiceBackend> MakeRankerBackend(const kg::TripleStore& store, const embeddings::Ranker& ranker) {
  return std::make_unique<RankerBackend>(store, ranker);
}

LiveRankerBackend::LiveRankerBackend(const kg::TripleStore& store, std::shared_ptr<const embeddings::Ranker> ranker)
    : store_(store), ranker_(std::move(ranker)) {}
LiveRankerBackend::~LiveRankerBackend() = default;

void LiveRankerBackend::SetRanker(std::shared_ptr<const embeddings::Ranker> ranker) {
  std::lock_guard<std::mutex> lock(mu_);
  ranker_ = std::move(ranker);
}

std::shared_ptr<const embeddings::Ranker> LiveRankerBackend::ranker() const {
  std::lock_guard<std::mutex> lock(mu_);
  return ranker_;
}

StatusOr<embeddings::RankReply> LiveRankerBackend::Rank(const embeddings::ValidRankRequest& request) const {
  const auto reading = store_.LockForReading();
  return ranker()->Rank(request);
}

StatusOr<embeddings::ExplainReply> LiveRankerBackend::Explain(const embeddings::ValidRankRequest& request,
                                                              std::string_view grasp_id) const {
  const auto reading = store_.LockForReading();
  const std::shared_ptr<const embeddings::Ranker> r = ranker();
  CAGE_ASSIGN_OR_RETURN(embeddings::RankedGrasp grasp, r->Explain(request, grasp_id));
  return embeddings::ExplainReply{std::move(grasp), r->version()};
}

StatusOr<embeddings::ExplainReply> LiveRankerBackend::ExplainVersus(const embeddings::ValidRankRequest& request,
                                                                    std::string_view grasp_id,
                                                                    std::string_view versus_id) const {
  const auto reading = store_.LockForReading();
  const std::shared_ptr<const embeddings::Ranker> r = ranker();
  CAGE_ASSIGN_OR_RETURN(embeddings::RankedGrasp grasp, r->Explain(request, grasp_id, versus_id));
  return embeddings::ExplainReply{std::move(grasp), r->version()};
}

StatusOr<embeddings::RankReply> LiveRankerBackend::Ask(const embeddings::ValidRankRequest& request,
                                                      const embeddings::LabelQueryOptions& options) const {
  const auto reading = store_.LockForReading();
  return embeddings::AskForLabels(store_, *ranker(), request, options);
}

StatusOr<kg::QueryResult> LiveRankerBackend::Query(std::string_view pattern, size_t limit,
                                                   const kg::QueryBudget& budget) const {
  const auto reading = store_.LockForReading();
  return kg::RunPatternOrSparql(store_, pattern, limit, budget);
}

}  // namespace cage::api
