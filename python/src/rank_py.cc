// cage.Model, cage.train and cage.Ranker: the offline ranking of `cage rank --offline`, in this
// process. Ranking and training run without the GIL.
#include "rank_py.h"

#include <chrono>
#include <mutex>
#include <unordered_map>

#include <pybind11/stl.h>

#include "arrays.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model_registry.h"
#include "cage/embeddings/ranker.h"
#include "status_py.h"
#include "store_py.h"

namespace cage::python {

namespace py = pybind11;
using embeddings::ModelOptions;
using embeddings::Ranker;
using embeddings::WideDeepModel;

namespace {

struct RankerHandle {
  std::shared_ptr<StoreHandle> store;
  std::shared_ptr<ModelHandle> model;
  std::unique_ptr<Ranker> ranker;
};

// Model.load: the model and the version Ranker::FromModelFile names it by (the file's content
// hash and modification time), taken from a ranker over an empty graph.
std::shared_ptr<ModelHandle> LoadModel(const std::string& path) {
  auto h = std::make_shared<ModelHandle>();
  py::gil_scoped_release nogil;
  auto empty = kg::TripleStore::InMemory();
  auto ranker = Unwrap(Ranker::FromModelFile(*empty, path));
  h->model = ranker->shared_model();
  h->version = ranker->version();
  h->path = path;
  return h;
}

template <typename T>
T Cast(const py::handle& v, const char* where, const std::string& key, const char* type) {
  try {
    return v.cast<T>();
  } catch (const py::cast_error&) {
    ThrowInvalid(std::string(where) + ": " + key + " must be " + type + ", got " +
                 std::string(py::str(py::type::handle_of(v).attr("__name__"))));
  }
}

// train(**options) -> ModelOptions: the fields (SetModelOption) and the command line's
// shorthands (ablation, transfer, add_crosses) through the library's parsers.
ModelOptions OptionsFromKwargs(const py::kwargs& kw, py::object* on_epoch) {
  ModelOptions o;
  std::vector<std::string> ablations;
  std::string transfer = "off", add_crosses;
  for (auto [k, v] : kw) {
    const std::string key = py::str(k);
    if (SetModelOption(&o, key, v, "train")) continue;
    if (key == "add_crosses") add_crosses = Cast<std::string>(v, "train", key, "str");
    else if (key == "transfer") transfer = Cast<std::string>(v, "train", key, "str");
    else if (key == "ablation") {
      if (py::isinstance<py::str>(v)) ablations.push_back(v.cast<std::string>());
      else ablations = Cast<std::vector<std::string>>(v, "train", key, "a str or a list of str");
    } else if (key == "on_epoch") *on_epoch = py::reinterpret_borrow<py::object>(v);
    else throw py::type_error("train() got an unexpected keyword argument '" + key + "'");
  }
  if (transfer != "off") {
    if (transfer != "no-class" && transfer != "class-oov")
      ThrowInvalid("train: transfer must be \"off\", \"no-class\" or \"class-oov\", got \"" + transfer + "\"");
    embeddings::ApplyTransfer(&o, transfer == "no-class");
  }
  if (!add_crosses.empty()) {
    auto more = Unwrap(embeddings::ParseCrosses(add_crosses));
    o.crosses.insert(o.crosses.end(), more.begin(), more.end());
  }
  for (const auto& a : ablations) ThrowIfError(embeddings::ApplyAblation(a, &o));
  ThrowIfError(o.Validate());
  return o;
}

std::shared_ptr<ModelHandle> Train(const py::object& store_obj, const py::kwargs& kw) {
  auto store = StoreOf(store_obj, "train: store");
  py::object on_epoch = py::none();
  const ModelOptions options = OptionsFromKwargs(kw, &on_epoch);
  auto h = std::make_shared<ModelHandle>();
  embeddings::TrainSummary summary;
  {
    py::gil_scoped_release nogil;
    embeddings::ExampleSet set;
    {
      std::shared_lock lock(store->mu);
      set = Unwrap(embeddings::ExtractExamples(*store->store, options.features));
    }
    if (set.size() == 0)
      ThrowStatus(FailedPreconditionError("train: " + store->store->location() +
                                          " holds no labelled (context, grasp) pairs (cage:Label nodes)"));
    embeddings::EpochCallback callback;
    std::string callback_error;
    if (!on_epoch.is_none()) {
      callback = [&](int epoch, double loss) {
        py::gil_scoped_acquire gil;
        try {
          on_epoch(epoch, loss);
        } catch (py::error_already_set& e) {
          // Training cannot be stopped from here; the error is raised once it returns.
          if (callback_error.empty()) callback_error = e.what();
        }
      };
    }
    auto model = Unwrap(WideDeepModel::Train(set, options, &summary, callback));
    if (!callback_error.empty()) ThrowInvalid("train: on_epoch raised: " + callback_error);
    h->version = embeddings::ModelVersion::Of(*model, embeddings::UtcNow()).ToString();
    h->model = std::shared_ptr<const WideDeepModel>(std::move(model));
  }
  h->summary = std::move(summary);
  return h;
}

py::dict SummaryDict(const embeddings::TrainSummary& s) {
  py::dict d;
  d["examples"] = s.examples;
  d["parameters"] = s.parameters;
  d["epochs"] = s.epochs;
  d["epoch_loss"] = s.epoch_loss;
  d["seconds"] = s.seconds;
  return d;
}

// The rank call of a Ranker: the request checked and built with the GIL, ranked without it.
std::unique_ptr<RankResult> RankOffline(const RankerHandle& r, RankCall call) {
  embeddings::RankReply reply;
  std::vector<std::string> candidates;
  {
    py::gil_scoped_release nogil;
    std::shared_lock lock(r.store->mu);
    if (call.wants_stored) candidates = ResolveStoredGrasps(*r.store->store, &call);
    reply = Unwrap(r.ranker->Rank(call.request));
  }
  if (!call.wants_stored) {
    candidates.reserve(call.request.grasps.size());
    for (auto& g : call.request.grasps) candidates.push_back(std::move(g.id));
  }
  return std::make_unique<RankResult>(std::move(reply), std::move(candidates));
}

}  // namespace

bool SetModelOption(ModelOptions* o, const std::string& key, const py::handle& v, const char* where) {
  if (key == "epochs") o->epochs = Cast<int>(v, where, key, "int");
  else if (key == "seed") o->seed = Cast<uint64_t>(v, where, key, "a non-negative int");
  else if (key == "batch_size") o->batch_size = Cast<int>(v, where, key, "int");
  else if (key == "learning_rate") o->learning_rate = Cast<double>(v, where, key, "float");
  else if (key == "embedding_dim") o->embedding_dim = Cast<int>(v, where, key, "int");
  else if (key == "part_dim") o->part_dim = Cast<int>(v, where, key, "int");
  else if (key == "hidden") o->hidden = Cast<std::vector<int>>(v, where, key, "a list of int");
  else if (key == "dropout") o->dropout = Cast<double>(v, where, key, "float");
  else if (key == "weight_decay") o->weight_decay = Cast<double>(v, where, key, "float");
  else if (key == "oov_rate") o->oov_rate = Cast<double>(v, where, key, "float");
  else if (key == "class_oov_rate") o->class_oov_rate = Cast<double>(v, where, key, "float");
  else if (key == "min_steps") o->min_steps = Cast<int>(v, where, key, "int");
  else if (key == "grasp_semantics") o->grasp_semantics = Cast<bool>(v, where, key, "bool");
  else if (key == "site_geometry") o->site_geometry = Cast<bool>(v, where, key, "bool");
  else if (key == "no_class") o->no_class = Cast<bool>(v, where, key, "bool");
  else if (key == "pooling") {
    const std::string p = Cast<std::string>(v, where, key, "\"mean\" or \"max\"");
    if (p != "mean" && p != "max") ThrowInvalid(std::string(where) + ": pooling must be \"mean\" or \"max\", got \"" + p + "\"");
    o->pooling = p == "max" ? embeddings::Pooling::kMax : embeddings::Pooling::kMean;
  } else if (key == "grasp_descriptor") o->features.grasp_descriptor = Cast<bool>(v, where, key, "bool");
  else if (key == "object_descriptor") {
    // As `cage train --object-descriptor`: off = the network does not read it; the walk still
    // collects it (the class-agnostic head reads the object's shape from it).
    o->ignore_object_descriptor = !Cast<bool>(v, where, key, "bool");
    o->features.object_descriptor = true;
  } else if (key == "class_agnostic_head") o->class_agnostic_head = Cast<bool>(v, where, key, "bool");
  else if (key == "esf") o->features.object_esf = Cast<bool>(v, where, key, "bool");
  else if (key == "grasp_dims") o->features.grasp_descriptor_dims = Cast<int>(v, where, key, "int");
  else if (key == "crosses") o->crosses = Unwrap(embeddings::ParseCrosses(Cast<std::string>(v, where, key, "str")));
  else return false;
  return true;
}

std::vector<std::string> ResolveStoredGrasps(const kg::TripleStore& store, RankCall* call) {
  auto stored = Unwrap(embeddings::StoredGraspCandidates(store, call->request.object.id));
  std::vector<std::string> ids;
  if (call->stored_ids.empty()) {
    for (const auto& g : stored) ids.push_back(g.id);
    return ids;  // the request names no grasps: the ranker takes them all
  }
  std::unordered_map<std::string, size_t> index;
  for (size_t i = 0; i < stored.size(); ++i) index.emplace(stored[i].id, i);
  for (const std::string& id : call->stored_ids) {
    const std::string compact = embeddings::ObjectNodeOf(id).ToCompact();
    auto it = index.find(compact);
    if (it == index.end())
      ThrowStatus(NotFoundError("grasps: " + id + " is not a stored grasp of " + call->request.object.id));
    call->request.grasps.push_back(stored[it->second]);
    ids.push_back(compact);
  }
  return ids;
}

void RegisterRanking(py::module_& m) {
  py::class_<ModelHandle, std::shared_ptr<ModelHandle>>(m, "Model", R"(A trained Wide&Deep grasp scorer (docs/model.md).

    model = cage.Model.load("model.cage")     # a file written by `cage train` or Model.save
    model = cage.train(store, epochs=50)      # or trained here

Immutable: several rankers and threads may share one.)")
      .def_static("load", &LoadModel, py::arg("path"),
                  "Loads a model file. Errors: cage.NotFoundError, cage.DataLossError (truncated or corrupt),\n"
                  "cage.ParseError (not a model file), cage.FailedPreconditionError (another format version).")
      .def(
          "save",
          [](const ModelHandle& h, const std::string& path) {
            py::gil_scoped_release nogil;
            ThrowIfError(h.model->Save(path));
          },
          py::arg("path"), "Writes the model file (the format `cage train --out` writes).")
      .def_property_readonly("version", [](const ModelHandle& h) { return h.version; },
                             "\"<content hash>@<trained at>\", as replies name the model.")
      .def_property_readonly("path", [](const ModelHandle& h) { return h.path; })
      .def_property_readonly("parameter_count", [](const ModelHandle& h) { return h.model->parameter_count(); })
      .def_property_readonly("options", [](const ModelHandle& h) { return h.model->options().Summary(); },
                             "One line: embedding sizes, pooling, hidden widths, crosses, ablation.")
      .def_property_readonly(
          "summary",
          [](const ModelHandle& h) -> py::object {
            if (!h.summary) return py::none();
            return SummaryDict(*h.summary);
          },
          "For a model trained here: {examples, parameters, epochs, epoch_loss, seconds}; else None.")
      .def("in_vocabulary", [](const ModelHandle& h, const std::string& field, const std::string& value) {
        return h.model->InVocabulary(field, value);
      }, py::arg("field"), py::arg("value"),
         "True when the model saw `value` for `field` (\"task\", \"state\", \"class\", \"affordance\", \"material\", ...).")
      .def("__repr__", [](const ModelHandle& h) { return "<cage.Model " + h.version + ">"; });

  m.def("train", &Train, py::arg("store"),
        R"(Trains the Wide&Deep scorer on every labelled (context, grasp) pair of `store`, as
`cage train` does, and returns the Model (its `summary` says how training went). Runs without
the GIL. Options (keywords; defaults are embeddings::ModelOptions'): epochs, seed, batch_size,
learning_rate, embedding_dim, part_dim, hidden (list of int), dropout, pooling ("mean" | "max"),
weight_decay, oov_rate, class_oov_rate, min_steps, grasp_semantics, site_geometry,
class_agnostic_head (bool: score a class never seen with the calibrated class-agnostic head);
features: grasp_descriptor, object_descriptor (False: the network does not read it), esf (bools),
grasp_dims (int);
ablation (str or list: "wide_only", "no_state", ...), transfer ("off" | "no-class" |
"class-oov"), crosses / add_crosses (comma lists of cross names, "semantic", "none");
on_epoch (callable(epoch, loss), called with the GIL after every epoch).
Bad options raise cage.InvalidArgumentError naming the field; a store without labels
cage.FailedPreconditionError.)");

  py::class_<RankerHandle>(m, "Ranker", R"(Ranks grasp candidates for a context with a model over a store, in this process
(what `cage rank --offline` does). Thread-safe: rank and explain release the GIL, and several
threads may rank with one ranker at once.

    ranker = cage.Ranker(store, model)
    result = ranker.rank(task="pour", state="hot", object_class="mug",
                         parts=[("handle", "handle"), ("body", "contain")],
                         grasps=poses, grasp_parts=["handle", "body", ...])
    best = result.ids[result.order[0]]

The store and the model stay alive as long as the ranker.)")
      .def(py::init([](const py::object& store_obj, std::shared_ptr<ModelHandle> model) {
             auto r = std::make_unique<RankerHandle>();
             r->store = StoreOf(store_obj, "Ranker: store");
             if (!model) ThrowInvalid("Ranker: model is None");
             r->model = model;
             r->ranker = Unwrap(Ranker::FromModel(*r->store->store, model->model, model->version));
             return r;
           }),
           py::arg("store"), py::arg("model"))
      .def(
          "rank",
          [](const RankerHandle& r, const py::kwargs& kw) { return RankOffline(r, RequestFromKwargs(kw, "Ranker.rank")); },
          (std::string("rank(**request) -> RankResult\n\nRanks the grasps of a request: sorted by p(suitable), the reject "
                       "threshold applied,\ntraces built when explain=True. The GIL is released while it ranks.\n\n") +
           RankArgumentsDoc())
              .c_str())
      .def(
          "explain",
          [](const RankerHandle& r, const std::string& grasp_id, const py::kwargs& kw) {
            RankCall call = RequestFromKwargs(kw, "Ranker.explain");
            embeddings::RankedGrasp grasp;
            {
              py::gil_scoped_release nogil;
              std::shared_lock lock(r.store->mu);
              if (call.wants_stored && !call.stored_ids.empty()) ResolveStoredGrasps(*r.store->store, &call);
              grasp = Unwrap(r.ranker->Explain(call.request, grasp_id));
            }
            py::dict d = RankedGraspToDict(grasp);
            d["model_version"] = r.ranker->version();
            return d;
          },
          py::arg("grasp_id"),
          (std::string("explain(grasp_id, **request) -> dict\n\nThe full trace of one grasp of the request: {id, rank, "
                       "p_suitable, p_neutral,\np_not_suitable, position, orientation, frame, part, summary, steps, "
                       "model_version}; steps are\ndicts {kind, subject, predicate, object, weight, text}. An id the "
                       "request lacks raises\ncage.NotFoundError.\n\n") +
           RankArgumentsDoc())
              .c_str())
      .def_property_readonly("model", [](const RankerHandle& r) { return r.model; })
      .def_property_readonly("store", [](const RankerHandle& r) { return r.store; })
      .def_property_readonly("version", [](const RankerHandle& r) { return r.ranker->version(); });

  // The baseline of python/bench/rank_timing.py: the same request ranked `iterations` times by
  // Ranker::Rank in a C++ loop, in this process. Returns seconds per call.
  m.def(
      "_native_rank_seconds",
      [](const RankerHandle& r, int iterations, const py::kwargs& kw) {
        RankCall call = RequestFromKwargs(kw, "_native_rank_seconds");
        py::gil_scoped_release nogil;
        std::shared_lock lock(r.store->mu);
        if (call.wants_stored) ResolveStoredGrasps(*r.store->store, &call);
        const auto t0 = std::chrono::steady_clock::now();
        for (int i = 0; i < iterations; ++i) Unwrap(r.ranker->Rank(call.request));
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / std::max(1, iterations);
      },
      py::arg("ranker"), py::arg("iterations"));
}

}  // namespace cage::python
