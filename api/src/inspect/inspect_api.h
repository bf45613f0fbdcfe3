// The JSON the inspector's pages read (/api/...; docs/inspector.md), built from one store. Every
// fact a page shows carries its provenance ({"origin": "asserted"|"inferred", "source": ...}).
// Callers hold the store's LockForReading. Errors: kNotFound (an unknown node, with "did you
// mean"), kInvalidArgument (a bad parameter), kFailedPrecondition (no model to rank with).
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>

#include "cage/embeddings/ranker.h"
#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"

namespace cage::inspect {

// Nodes whose local name, cage:name or cage:description contains `q` (case-insensitive):
// {"query", "results": [{"id", "iri", "label", "classes"}], "truncated"}.
StatusOr<std::string> SearchJson(const kg::TripleStore& store, std::string_view q, size_t limit);

// A node's page: its classes and every statement about it and mentioning it, each with its
// provenance; for an object also its class, material, parts (affordance, material), grasps
// (index, part, site facts) and contexts (task, state, labels per value).
StatusOr<std::string> NodeJson(const kg::TripleStore& store, const std::string& node);

// The neighbourhood up to `depth` steps (IRIs only), at most `max_nodes` nodes:
// {"nodes": [{"id", "label", "class"}], "edges": [{"source", "target", "label", "inferred"}]}.
StatusOr<std::string> GraphJson(const kg::TripleStore& store, const std::string& node, int depth, size_t max_nodes);

// The store's model versions (kg::TripleStore::ListModels), the active one marked.
StatusOr<std::string> ModelsJson(const kg::TripleStore& store);

// A context's grasps ranked by a stored model version (the active one unless `model` names
// another) with their explanations, beside the labels the store holds for them. Rankers are
// built once per version and kept.
class ContextRanking {
 public:
  explicit ContextRanking(const kg::TripleStore& store) : store_(store) {}
  StatusOr<std::string> Json(const std::string& context, const std::string& model);

 private:
  StatusOr<const embeddings::Ranker*> RankerFor(const std::string& model, std::string* version);
  const kg::TripleStore& store_;
  std::mutex mu_;
  std::map<std::string, std::unique_ptr<embeddings::Ranker>> rankers_;
};

}  // namespace cage::inspect
