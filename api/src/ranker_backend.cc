// The production ServiceBackend: embeddings::Ranker and kg::RunQuery over one store.
#include "cage/api/service.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/query.h"
#include "cage/kg/triple_store.h"

namespace cage::api {
namespace {

class RankerBackend : public ServiceBackend {
 public:
  RankerBackend(const kg::TripleStore& store, const embeddings::Ranker& ranker) : store_(store), ranker_(ranker) {}
  StatusOr<embeddings::RankReply> Rank(const embeddings::RankRequest& request) const override {
    return ranker_.Rank(request);
  }
  StatusOr<embeddings::ExplainReply> Explain(const embeddings::RankRequest& request,
                                             std::string_view grasp_id) const override {
    CAGE_ASSIGN_OR_RETURN(embeddings::RankedGrasp grasp, ranker_.Explain(request, grasp_id));
    return embeddings::ExplainReply{std::move(grasp), ranker_.version()};
  }
  StatusOr<kg::QueryResult> Query(std::string_view pattern, size_t limit,
                                  const kg::QueryBudget& budget) const override {
    return kg::RunQuery(store_, pattern, limit, budget);
  }

 private:
  const kg::TripleStore& store_;
  const embeddings::Ranker& ranker_;
};

}  // namespace

std::unique_ptr<ServiceBackend> MakeRankerBackend(const kg::TripleStore& store, const embeddings::Ranker& ranker) {
  return std::make_unique<RankerBackend>(store, ranker);
}

}  // namespace cage::api
