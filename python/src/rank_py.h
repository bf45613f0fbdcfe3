// cage::python — cage.Model, cage.train and cage.Ranker (offline ranking in this process).
#pragma once

#include <memory>
#include <string>

#include <pybind11/pybind11.h>

#include "cage/embeddings/model.h"

namespace cage::python {

struct ModelHandle {
  std::shared_ptr<const embeddings::WideDeepModel> model;
  std::string version;  // what every reply names ("<hash>@<trained at>")
  std::string path;     // the file it was loaded from ("" = trained here)
  std::optional<embeddings::TrainSummary> summary;  // when trained here
};

// Candidate ids of a RankCall for the stored grasps of its object, resolved against `store`;
// fills call.request.grasps when the call names a subset (kNotFound for an id the object lacks).
// Needs no GIL.
struct RankCall;
std::vector<std::string> ResolveStoredGrasps(const kg::TripleStore& store, RankCall* call);

void RegisterRanking(pybind11::module_& m);

}  // namespace cage::python
