// cage.evaluate: the paper's evaluation protocols on the labels of a store or an SG14000-layout
// folder (datasets/evaluation.h), returning what `cage eval --json` writes, as a dict.
#include <mutex>

#include <pybind11/stl.h>

#include "cage/datasets/evaluation.h"
#include "cage/datasets/grasp_parts.h"
#include "cage/datasets/sg14000.h"
#include "rank_py.h"
#include "status_py.h"
#include "store_py.h"

namespace cage::python {

namespace py = pybind11;

namespace {

py::object Evaluate(const py::object& store_obj, const std::string& data, const std::string& protocol,
                    const std::optional<std::vector<std::string>>& methods, int splits, uint64_t seed, int jobs,
                    const std::string& class_train, const std::string& select, const std::string& part_rule,
                    const std::string& vf_features, const py::kwargs& model_kw) {
  if (store_obj.is_none() == data.empty()) ThrowInvalid("evaluate: give store= (a cage.Store) or data= (an SG14000-layout folder)");
  if (splits < 1) ThrowInvalid("evaluate: splits must be >= 1");
  if (jobs < 1) ThrowInvalid("evaluate: jobs must be >= 1");
  if (select != "nested" && select != "preset") ThrowInvalid("evaluate: select must be \"nested\" or \"preset\"");
  datasets::EvalOptions options;
  options.protocols = Unwrap(datasets::ParseProtocols(protocol));
  if (methods) {
    for (const auto& m : *methods) ThrowIfError(datasets::CheckMethodName(m));
    options.methods = *methods;
  }
  options.split.splits = splits;
  options.split.seed = seed;
  options.split.class_training = Unwrap(datasets::ParseClassTraining(class_train));
  options.jobs = jobs;
  options.model = datasets::EvalPresetModelOptions();
  // Overrides of the preset, by ModelOptions field name (as cage.train takes them).
  for (auto [k, v] : model_kw) {
    const std::string key = py::str(k);
    if (!SetModelOption(&options.model, key, v, "evaluate"))
      throw py::type_error("evaluate() got an unexpected keyword argument '" + key + "'");
  }
  ThrowIfError(options.model.Validate());
  if (select == "nested") options.candidates = datasets::TransferCandidates(options.model);
  const embeddings::FeatureOptions vf = Unwrap(datasets::VisualBaselineFeatures(vf_features));
  const datasets::GraspPartRule rule = Unwrap(datasets::ParseGraspPartRule(part_rule));
  std::shared_ptr<StoreHandle> store;
  if (!store_obj.is_none()) store = StoreOf(store_obj, "evaluate: store");

  std::string json;
  {
    py::gil_scoped_release nogil;
    embeddings::ExampleSet model_set, baseline_set;
    auto extract = [&](const kg::TripleStore& s) {
      model_set = Unwrap(embeddings::ExtractExamples(s, options.model.features));
      baseline_set = Unwrap(embeddings::ExtractExamples(s, vf));
    };
    if (store) {
      std::shared_lock lock(store->mu);
      extract(*store->store);
    } else {
      auto graph = kg::TripleStore::InMemory();
      auto imported = datasets::ImportSg14000(*graph, {.dir = data, .assign_grasp_parts = true, .grasp_part_rule = rule});
      if (!imported.ok()) ThrowStatus(imported.status().WithContext("importing " + data));
      extract(*graph);
    }
    if (model_set.size() == 0) ThrowStatus(FailedPreconditionError("evaluate: the graph has no labelled grasps (cage:Label)"));
    json = datasets::ReportToJson(Unwrap(datasets::RunEvaluation(model_set, baseline_set, options)));
  }
  return py::module_::import("json").attr("loads")(json);
}

}  // namespace

void RegisterEvaluate(py::module_& m) {
  m.def("evaluate", &Evaluate, py::kw_only(), py::arg("store") = py::none(), py::arg("data") = "",
        py::arg("protocol") = "all", py::arg("methods") = py::none(), py::arg("splits") = 10, py::arg("seed") = 2020,
        py::arg("jobs") = 2, py::arg("class_train") = "same-task", py::arg("select") = "nested",
        py::arg("part_rule") = "v1", py::arg("vf_features") = "all",
        R"(Evaluates Wide&Deep, its ablations and the baselines (FT, VF, CA) on the labelled
contexts of store= (a cage.Store) or data= (an SG14000-layout folder, imported in memory with
the grasp -> part rule part_rule), as `cage eval` does, and returns the report `cage eval --json`
writes, as a dict (per protocol and method: MAP ± std, per split, t-tests; docs/results.md).
protocol: "context", "instance", "class", "class-all" or "all" (a comma list allowed);
methods: e.g. ["wd", "ft", "vf"] (default all); splits, seed, jobs (threads), class_train
("same-task" | "all-tasks"), select ("nested" | "preset"), vf_features ("grasp" |
"grasp+object" | "all"). Further keywords override the Wide&Deep preset (epochs 30, batch_size
128, learning_rate 0.01, hidden [64, 32]), by the names cage.train takes for ModelOptions'
fields (epochs, min_steps, learning_rate, dropout, grasp_dims, object_descriptor,
grasp_semantics, site_geometry, no_class, crosses, ...). Runs without the GIL.)");
}

}  // namespace cage::python
