// cage::embeddings::Ranker — ranks grasp candidates for a context and explains the ranking.
//
// The one entry point the service (api/) and `cage rank --offline` use. It resolves the
// request against the knowledge graph (object by id, or inline description), extracts features
// with the graph walk, scores every grasp with the Wide&Deep model, sorts by p(suitable),
// applies the reject threshold and, when asked, builds explanation traces.
//
//   auto ranker = Ranker::FromModelFile(store, "model.cage");
//   auto reply = (*ranker)->Rank(request);
//
// Thread safety: Rank and Explain are const and may be called concurrently, as long as the
// store is not modified meanwhile. The store must outlive the ranker.
#pragma once

#include <memory>
#include <string>
#include <string_view>

#include "cage/embeddings/rank_request.h"
#include "cage/embeddings/request_validation.h"
#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"

namespace cage::embeddings {

class WideDeepModel;  // model.h
class PrecedentWalk;  // precedent_walk.h

class Ranker {
 public:
  // The model file's version (model_registry.h) is its content hash and its modification time.
  static StatusOr<std::unique_ptr<Ranker>> FromModelFile(const kg::TripleStore& store,
                                                         const std::string& model_path);
  // `version` (ModelVersion::ToString()) is what every reply names as the model that answered.
  // With `precedents` (precedent_walk.h), the precedents of explanations are a snapshot of that
  // walk, shared with the other rankers of the store, instead of a walk of the whole store.
  static StatusOr<std::unique_ptr<Ranker>> FromModel(const kg::TripleStore& store,
                                                     std::shared_ptr<const WideDeepModel> model,
                                                     std::string version = "",
                                                     std::shared_ptr<PrecedentWalk> precedents = nullptr);
  ~Ranker();

  // Ranks a validated request's grasps (resolving its vocabulary and object against the graph
  // as the walk reads them). Unknown task/state/affordance/material/object/part -> kNotFound.
  StatusOr<RankReply> Rank(const ValidRankRequest& request) const;
  // The offline entry: validates the request once (ValidateRankRequest's errors), then as above.
  StatusOr<RankReply> Rank(const RankRequest& request) const;

  // The full trace for one grasp of the request's candidates, and with `versus_id` ("" = none)
  // the contrast against another candidate: `contrast` steps naming the inputs that separate
  // the two grasps, each with its share of the difference of their log-odds of p(suitable)
  // (attribution.h). kNotFound when either id is not a candidate (an inline request's ids are
  // looked at before anything is scored).
  StatusOr<RankedGrasp> Explain(const ValidRankRequest& request, std::string_view grasp_id,
                                std::string_view versus_id = {}) const;
  // The offline entry: the request validated as Rank's, the ids as request strings
  // (CheckRequestString: "grasp_id: ...", "versus_id: ..."), then as above.
  StatusOr<RankedGrasp> Explain(const RankRequest& request, std::string_view grasp_id,
                                std::string_view versus_id = {}) const;

  const WideDeepModel& model() const;
  const std::shared_ptr<const WideDeepModel>& shared_model() const;
  // RankReply::model_version of every reply ("" when none was given).
  const std::string& version() const;
  // Walks the store's labelled grasps for the precedents of explanations now rather than on
  // the first explained request (a service warms a new ranker before it serves); with a
  // PrecedentWalk, takes its snapshot (what changed since the last one read, not everything).
  void Warm() const;

  class Impl;

 private:
  explicit Ranker(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace cage::embeddings
