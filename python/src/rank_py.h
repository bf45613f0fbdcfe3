// cage::python — cage.Model, cage.train and cage.Ranker (offline ranking in this process).
#pragma once

#include <memory>
#include <optional>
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

// Sets the embeddings::ModelOptions field named `key` (its C++ name; the feature options as
// grasp_descriptor, object_descriptor, esf, grasp_dims; crosses as a comma list) from `value`;
// false for another name. A value of the wrong type is kInvalidArgument naming `where` and the
// field. Shared by cage.train and cage.evaluate.
bool SetModelOption(embeddings::ModelOptions* options, const std::string& key, const pybind11::handle& value,
                    const char* where);

void RegisterRanking(pybind11::module_& m);

}  // namespace cage::python
