#include "arrays.h"

#include <cmath>
#include <limits>
#include <string_view>
#include <unordered_map>

#include "status_py.h"

namespace cage::python {

namespace py = pybind11;
using embeddings::GraspCandidate;
using embeddings::PartSpec;
using embeddings::RankRequest;

namespace {

std::string TypeName(const py::handle& obj) { return py::str(py::type::handle_of(obj).attr("__name__")); }

// An array of real numbers (bool, int, uint, float) or something NumPy turns into one; never
// an object or string array, which forcecast would try to parse.
py::array RealArray(const py::handle& obj, const std::string& what) {
  py::array a = py::array::ensure(obj);
  if (!a) ThrowInvalid(what + ": expected a NumPy array of numbers, got " + TypeName(obj));
  const char kind = a.dtype().kind();
  if (kind != 'f' && kind != 'i' && kind != 'u' && kind != 'b')
    ThrowInvalid(what + ": expected a real-valued array, got dtype " + std::string(py::str(a.dtype())));
  return a;
}

std::string ShapeText(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

std::string Str(const py::handle& obj, const std::string& what) {
  if (!py::isinstance<py::str>(obj)) ThrowInvalid(what + ": expected str, got " + TypeName(obj));
  return obj.cast<std::string>();
}

// A list of str of length n (None entries or None: ""), `what` naming it.
std::vector<std::string> StrList(const py::handle& obj, size_t n, const std::string& what) {
  if (py::isinstance<py::str>(obj) || !py::isinstance<py::sequence>(obj))
    ThrowInvalid(what + ": expected a list of " + std::to_string(n) + " str, got " + TypeName(obj));
  py::sequence seq = py::reinterpret_borrow<py::sequence>(obj);
  if (static_cast<size_t>(seq.size()) != n)
    ThrowInvalid(what + ": " + std::to_string(seq.size()) + " entries for " + std::to_string(n) + " grasps");
  std::vector<std::string> out(n);
  for (size_t i = 0; i < n; ++i) {
    py::handle item = seq[i];
    if (!item.is_none()) out[i] = Str(item, what + "[" + std::to_string(i) + "]");
  }
  return out;
}

PartSpec PartFrom(const py::handle& obj, const std::string& what) {
  PartSpec part;
  if (py::isinstance<py::dict>(obj)) {
    py::dict d = py::reinterpret_borrow<py::dict>(obj);
    for (auto [k, v] : d) {
      const std::string key = Str(k, what + " key");
      if (key == "id") part.id = Str(v, what + ".id");
      else if (key == "affordance") part.affordance = Str(v, what + ".affordance");
      else if (key == "material") part.material = v.is_none() ? "" : Str(v, what + ".material");
      else ThrowInvalid(what + ": unknown key '" + key + "' (id, affordance, material)");
    }
    return part;
  }
  if (py::isinstance<py::tuple>(obj) || py::isinstance<py::list>(obj)) {
    py::sequence seq = py::reinterpret_borrow<py::sequence>(obj);
    if (seq.size() < 2 || seq.size() > 3) ThrowInvalid(what + ": expected (id, affordance[, material])");
    part.id = Str(seq[0], what + "[0]");
    part.affordance = Str(seq[1], what + "[1]");
    if (seq.size() == 3 && !py::handle(seq[2]).is_none()) part.material = Str(seq[2], what + "[2]");
    return part;
  }
  ThrowInvalid(what + ": expected a dict {id, affordance, material} or a tuple (id, affordance[, material]), got " +
               TypeName(obj));
}

const char* const kKeys[] = {"request", "task", "state", "object", "object_class", "material", "parts",
                             "object_descriptor", "grasps", "grasp_ids", "grasp_parts", "descriptors", "frame",
                             "top_k", "explain", "reject_threshold"};

bool KnownKey(std::string_view key) {
  for (const char* k : kKeys)
    if (key == k) return true;
  return false;
}

// The grasps of an N x 7 pose array, with their ids, parts, descriptors and frame.
void GraspsFromArray(const py::handle& obj, const py::kwargs& kw, const std::string& where, RankRequest* r) {
  auto poses = RealMatrix(obj, where + ": grasps", 7, "N x 7 (x y z qw qx qy qz)");
  const size_t n = static_cast<size_t>(poses.shape(0));
  // Bounded here too, so that a huge array is refused before anything is allocated per grasp
  // (ValidateRankRequest refuses it with the same code and says the same).
  if (n > 2 * embeddings::RequestLimits::kMaxGrasps)
    ThrowStatus(OutOfRangeError(where + ": grasps: " + std::to_string(n) + " grasps, at most " +
                                std::to_string(embeddings::RequestLimits::kMaxGrasps)));
  r->grasps.resize(n);
  const double* p = poses.data();
  for (size_t i = 0; i < n; ++i, p += 7) {
    GraspCandidate& g = r->grasps[i];
    g.position = {p[0], p[1], p[2]};
    g.orientation = {p[3], p[4], p[5], p[6]};
  }
  if (kw.contains("grasp_ids") && !kw["grasp_ids"].is_none()) {
    auto ids = StrList(kw["grasp_ids"], n, where + ": grasp_ids");
    for (size_t i = 0; i < n; ++i) r->grasps[i].id = std::move(ids[i]);
  } else {
    for (size_t i = 0; i < n; ++i) r->grasps[i].id = "g" + std::to_string(i);
  }
  if (kw.contains("grasp_parts") && !kw["grasp_parts"].is_none()) {
    auto parts = StrList(kw["grasp_parts"], n, where + ": grasp_parts");
    for (size_t i = 0; i < n; ++i) r->grasps[i].part_id = std::move(parts[i]);
  }
  if (kw.contains("descriptors") && !kw["descriptors"].is_none()) {
    auto d = RealMatrix(kw["descriptors"], where + ": descriptors", -1, "N x D");
    if (static_cast<size_t>(d.shape(0)) != n)
      ThrowInvalid(where + ": descriptors: " + std::to_string(d.shape(0)) + " rows for " + std::to_string(n) + " grasps");
    const size_t dims = static_cast<size_t>(d.shape(1));
    if (dims > 2 * embeddings::RequestLimits::kMaxDescriptor)
      ThrowStatus(OutOfRangeError(where + ": descriptors: " + std::to_string(dims) + " columns, at most " +
                                  std::to_string(embeddings::RequestLimits::kMaxDescriptor)));
    const double* q = d.data();
    for (size_t i = 0; i < n; ++i, q += dims) r->grasps[i].descriptor.assign(q, q + dims);
  }
  if (kw.contains("frame") && !kw["frame"].is_none()) {
    const std::string frame = Str(kw["frame"], where + ": frame");
    for (auto& g : r->grasps) g.frame = frame;
  }
}

}  // namespace

py::array_t<double, py::array::c_style> RealMatrix(const py::handle& obj, const std::string& what, long cols,
                                                   const char* shape_text) {
  py::array a = RealArray(obj, what);
  if (a.ndim() != 2 || (cols >= 0 && a.shape(1) != cols))
    ThrowInvalid(what + ": expected an array of shape " + shape_text + ", got shape " + ShapeText(a));
  // No copy when the array already is C-contiguous float64.
  return py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
}

std::vector<float> FloatVector(const py::handle& obj, const std::string& what) {
  py::array a = RealArray(obj, what);
  if (a.ndim() != 1) ThrowInvalid(what + ": expected a 1-D array, got shape " + ShapeText(a));
  auto f = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(a);
  return std::vector<float>(f.data(), f.data() + f.size());
}

RankCall RequestFromKwargs(const py::kwargs& kw, const char* where_c) {
  const std::string where = where_c;
  for (auto [k, v] : kw) {
    const std::string key = py::str(k);
    if (!KnownKey(key)) throw py::type_error(where + "() got an unexpected keyword argument '" + key + "'");
  }
  RankCall call;
  RankRequest& r = call.request;
  auto has = [&](const char* key) { return kw.contains(key) && !kw[key].is_none(); };
  if (has("request")) {
    for (const char* k : kKeys)
      if (std::string_view(k) != "request" && std::string_view(k) != "explain" && has(k))
        ThrowInvalid(where + ": request= is a whole request; give '" + k + "' inside it, not beside it");
    py::object req = kw["request"];
    std::string text = py::isinstance<py::str>(req) ? req.cast<std::string>()
                                                    : py::module_::import("json").attr("dumps")(req).cast<std::string>();
    r = Unwrap(embeddings::ParseRankRequestJson(text));
    if (has("explain")) r.explain = kw["explain"].cast<bool>();
    return call;
  }
  if (!has("task")) ThrowInvalid(where + ": task= is required (e.g. task=\"pour\")");
  r.task = Str(kw["task"], where + ": task");
  if (has("state")) r.state = Str(kw["state"], where + ": state");
  if (has("object")) r.object.id = Str(kw["object"], where + ": object");
  if (has("object_class")) r.object.object_class = Str(kw["object_class"], where + ": object_class");
  if (has("material")) r.object.material = Str(kw["material"], where + ": material");
  if (has("parts")) {
    py::handle parts = kw["parts"];
    if (!py::isinstance<py::sequence>(parts) || py::isinstance<py::str>(parts))
      ThrowInvalid(where + ": parts: expected a list of parts, got " + TypeName(parts));
    size_t i = 0;
    for (py::handle p : parts) r.object.parts.push_back(PartFrom(p, where + ": parts[" + std::to_string(i++) + "]"));
  }
  if (has("object_descriptor")) r.object.descriptor = FloatVector(kw["object_descriptor"], where + ": object_descriptor");
  if (!r.object.id.empty() && (!r.object.object_class.empty() || !r.object.parts.empty()))
    ThrowInvalid(where + ": object= names a stored object; object_class= and parts= describe one inline: give one of them");
  if (r.object.id.empty() && r.object.object_class.empty())
    ThrowInvalid(where + ": give object= (a stored object, e.g. \"cage:perceived_mug_1\") or object_class= and parts=");
  if (has("grasps")) {
    py::handle g = kw["grasps"];
    const bool id_list = (py::isinstance<py::list>(g) || py::isinstance<py::tuple>(g)) &&
                         py::len(g) > 0 && py::isinstance<py::str>(py::reinterpret_borrow<py::sequence>(g)[0]);
    if (id_list) {
      if (r.object.id.empty()) ThrowInvalid(where + ": grasps as stored ids need object= (the object they belong to)");
      call.stored_ids = StrList(g, py::len(g), where + ": grasps");
      call.wants_stored = true;
    } else {
      GraspsFromArray(g, kw, where, &r);
    }
  } else {
    if (r.object.id.empty()) ThrowInvalid(where + ": grasps= is required for an inline object (an N x 7 pose array)");
    call.wants_stored = true;  // every stored grasp of the object
  }
  if (call.wants_stored && (has("grasp_ids") || has("grasp_parts") || has("descriptors")))
    ThrowInvalid(where + ": grasp_ids, grasp_parts and descriptors go with a pose array; stored grasps have their own");
  if (has("top_k")) r.top_k = kw["top_k"].cast<int>();
  if (has("explain")) r.explain = kw["explain"].cast<bool>();
  if (has("reject_threshold")) r.reject_threshold = kw["reject_threshold"].cast<double>();
  return call;
}

const char* RankArgumentsDoc() {
  return R"(Keyword arguments (all keyword-only):
    task (str, required): "pour", "handover", ... ("cage:pour" works too).
    state (str): the object's state ("hot", "filled"); "" or None = none.
    object (str): a stored object ("cage:perceived_mug_1"); or describe one inline with
    object_class (str), material (str) and
    parts (list): dicts {"id", "affordance", "material"} or tuples (id, affordance[, material]).
    object_descriptor (1-D array): dense object features (optional).
    grasps: an N x 7 array of poses, one row x y z qw qx qy qz (any real dtype; read without a
        copy when float64 and C-contiguous); or a list of stored grasp ids of `object`; or None
        with `object` = every grasp the store holds for it, in cage:graspIndex order.
    grasp_ids (list of N str): ids of the pose rows (default "g0", "g1", ...).
    grasp_parts (list of N str): the part each grasp lies on (optional).
    descriptors (N x D array): dense grasp features (optional; NaN = missing).
    frame (str): the frame the poses are in ("world", ...), carried to the result.
    top_k (int): keep the best k (0 = all). explain (bool): build traces.
    reject_threshold (float): reject the context when every p(suitable) is below (0.01).
    request (str or dict): instead of all the above, a whole request in the JSON form of
        `cage rank --request` (docs/service.md).
Mistakes (a wrong dtype or shape, a missing argument, a NaN pose) raise
cage.InvalidArgumentError naming the argument; unknown vocabulary raises cage.NotFoundError.)";
}

// ---- RankResult ---------------------------------------------------------------------------------

RankResult::RankResult(embeddings::RankReply reply, std::vector<std::string> candidates)
    : reply_(std::move(reply)), ids_(std::move(candidates)) {
  if (ids_.empty()) {
    ids_.reserve(reply_.grasps.size());
    for (const auto& g : reply_.grasps) ids_.push_back(g.id);
  }
  p_.assign(ids_.size() * 3, std::numeric_limits<double>::quiet_NaN());
  order_.reserve(reply_.grasps.size());
  std::unordered_map<std::string_view, int64_t> index;
  index.reserve(ids_.size());
  for (size_t i = 0; i < ids_.size(); ++i) index.emplace(ids_[i], static_cast<int64_t>(i));
  for (const auto& g : reply_.grasps) {
    auto it = index.find(g.id);
    if (it == index.end()) continue;  // cannot happen: a reply names only the request's grasps
    order_.push_back(it->second);
    double* row = &p_[static_cast<size_t>(it->second) * 3];
    row[0] = g.p_not_suitable;
    row[1] = g.p_neutral;
    row[2] = g.p_suitable;
  }
}

py::dict StepToDict(const embeddings::TraceStep& s) {
  py::dict d;
  d["kind"] = py::str(s.kind.data(), s.kind.size());
  d["subject"] = py::str(s.subject.data(), s.subject.size());
  d["predicate"] = py::str(s.predicate.data(), s.predicate.size());
  d["object"] = py::str(s.object.data(), s.object.size());
  d["weight"] = s.weight;
  d["text"] = py::str(s.text.data(), s.text.size());
  return d;
}

py::list StepsToList(const std::vector<embeddings::TraceStep>& steps) {
  py::list out(steps.size());
  for (size_t i = 0; i < steps.size(); ++i) out[i] = StepToDict(steps[i]);
  return out;
}

py::dict RankedGraspToDict(const embeddings::RankedGrasp& g) {
  py::dict d;
  d["id"] = g.id;
  d["rank"] = g.rank;
  d["p_suitable"] = g.p_suitable;
  d["p_neutral"] = g.p_neutral;
  d["p_not_suitable"] = g.p_not_suitable;
  if (g.has_pose) {
    d["position"] = py::make_tuple(g.position[0], g.position[1], g.position[2]);
    d["orientation"] = py::make_tuple(g.orientation[0], g.orientation[1], g.orientation[2], g.orientation[3]);
  } else {
    d["position"] = py::none();
    d["orientation"] = py::none();
  }
  d["frame"] = g.frame;
  d["summary"] = py::str(g.trace.summary.data(), g.trace.summary.size());
  d["steps"] = StepsToList(g.trace.steps);
  return d;
}

template <typename T>
py::array ReadOnlyViewT(const T* data, std::vector<py::ssize_t> shape, py::handle owner) {
  py::array a(py::dtype::of<T>(), shape, data, owner);
  py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return a;
}
py::array ReadOnlyView(const double* data, std::vector<py::ssize_t> shape, py::handle owner) {
  return ReadOnlyViewT(data, std::move(shape), owner);
}
py::array ReadOnlyView(const int64_t* data, std::vector<py::ssize_t> shape, py::handle owner) {
  return ReadOnlyViewT(data, std::move(shape), owner);
}

void RegisterRankResult(py::module_& m) {
  py::class_<RankResult>(m, "RankResult", R"(What a rank call returns.

The candidates are the grasps in the order they were given (`ids`); `p` has one row per
candidate, columns (not suitable, neutral, suitable); `order` lists candidate indices best
first, so `p[order]` is the ranking and `ids[order[0]]` the grasp to execute (unless
`rejected`). Arrays are read-only views of the result's own memory.)")
      .def_property_readonly(
          "order",
          [](py::object self) {
            const auto& r = self.cast<const RankResult&>();
            return ReadOnlyView(r.order().data(), {static_cast<py::ssize_t>(r.order().size())}, self);
          },
          "int64 array: indices into `ids`, best first (at most top_k).")
      .def_property_readonly(
          "p",
          [](py::object self) {
            const auto& r = self.cast<const RankResult&>();
            return ReadOnlyView(r.p().data(), {static_cast<py::ssize_t>(r.ids().size()), 3}, self);
          },
          "float64 array N x 3: p(not suitable), p(neutral), p(suitable) per candidate (NaN if top_k left it out).")
      .def_property_readonly("ids", [](const RankResult& r) { return r.ids(); }, "Candidate ids, in the order given.")
      .def_property_readonly("rejected", [](const RankResult& r) { return r.reply().rejected; },
                             "True when every p(suitable) is below the reject threshold: do not grasp.")
      .def_property_readonly("model_version", [](const RankResult& r) { return r.reply().model_version; },
                             "The model that answered (\"<hash>@<trained at>\").")
      .def_property_readonly("best",
                             [](const RankResult& r) -> py::object {
                               if (r.reply().rejected || r.reply().grasps.empty()) return py::none();
                               return py::str(r.reply().grasps.front().id);
                             },
                             "Id of the best grasp, or None when rejected (or nothing ranked).")
      .def_property_readonly(
          "ranked",
          [](const RankResult& r) {
            py::list out;
            for (const auto& g : r.reply().grasps) out.append(RankedGraspToDict(g));
            return out;
          },
          "The ranked grasps, best first, as dicts (id, rank, probabilities, pose, frame, summary, steps).")
      .def_property_readonly(
          "explanations",
          [](const RankResult& r) {
            py::list out;
            for (const auto& g : r.reply().grasps) {
              if (g.trace.steps.empty() && g.trace.summary.empty()) continue;
              py::dict d;
              d["id"] = g.id;
              d["summary"] = py::str(g.trace.summary.data(), g.trace.summary.size());
              d["steps"] = StepsToList(g.trace.steps);
              out.append(d);
            }
            return out;
          },
          "With explain=True: per ranked grasp (best first) {id, summary, steps}; steps are dicts\n"
          "{kind, subject, predicate, object, weight, text}. Empty without explain.")
      .def_property_readonly("context_steps", [](const RankResult& r) { return StepsToList(r.reply().context_steps); },
                             "With explain=True: the trace steps shared by every grasp (graph facts, reject rule).")
      .def("to_json", [](const RankResult& r) { return embeddings::RankReplyToJson(r.reply()); },
           "The reply as `cage rank --json` prints it.")
      .def("__len__", [](const RankResult& r) { return r.reply().grasps.size(); })
      .def("__repr__", [](const RankResult& r) {
        std::string s = "<cage.RankResult " + std::to_string(r.reply().grasps.size()) + " ranked";
        if (r.reply().rejected) s += ", rejected";
        else if (!r.reply().grasps.empty()) s += ", best " + r.reply().grasps.front().id;
        return s + ">";
      });
}

}  // namespace cage::python
