#include "arrays.h"

#include <charconv>
#include <cmath>
#include <limits>
#include <string_view>
#include <type_traits>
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
  if (!a) {
    // Only on this path: NumPy's own words for why it is no array (a ragged list, ...).
    std::string why;
    try {
      py::module_::import("numpy").attr("asarray")(obj);
    } catch (py::error_already_set& e) {
      why = std::string(" (") + e.what() + ")";
    }
    ThrowInvalid(what + ": expected a NumPy array of numbers, got " + TypeName(obj) + why);
  }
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

// Where a value sits in the call, for messages: built only when there is an error.
struct Where {
  const char* method;      // "Ranker.rank"
  const char* name;        // "grasp_parts"
  long index = -1;         // [index] when >= 0
  const char* sub = "";    // ".affordance", ...
  std::string Text() const {
    std::string s = std::string(method) + ": " + name;
    if (index >= 0) s += "[" + std::to_string(index) + "]";
    return s + sub;
  }
};

std::string Str(const py::handle& obj, const Where& w) {
  if (!py::isinstance<py::str>(obj)) ThrowInvalid(w.Text() + ": expected str, got " + TypeName(obj));
  Py_ssize_t size = 0;
  const char* data = PyUnicode_AsUTF8AndSize(obj.ptr(), &size);
  if (!data) throw py::error_already_set();
  return std::string(data, static_cast<size_t>(size));
}

// A list of str of length n (None entries: "").
std::vector<std::string> StrList(const py::handle& obj, size_t n, const Where& w) {
  if (py::isinstance<py::str>(obj) || !py::isinstance<py::sequence>(obj))
    ThrowInvalid(w.Text() + ": expected a list of " + std::to_string(n) + " str, got " + TypeName(obj));
  py::sequence seq = py::reinterpret_borrow<py::sequence>(obj);
  if (static_cast<size_t>(seq.size()) != n)
    ThrowInvalid(w.Text() + ": " + std::to_string(seq.size()) + " entries for " + std::to_string(n) + " grasps");
  std::vector<std::string> out(n);
  for (size_t i = 0; i < n; ++i) {
    py::object item = seq[i];
    if (!item.is_none()) out[i] = Str(item, {w.method, w.name, static_cast<long>(i)});
  }
  return out;
}

PartSpec PartFrom(const py::handle& obj, const char* method, long i) {
  PartSpec part;
  if (py::isinstance<py::dict>(obj)) {
    py::dict d = py::reinterpret_borrow<py::dict>(obj);
    for (auto [k, v] : d) {
      const std::string key = Str(k, {method, "parts", i, " key"});
      if (key == "id") part.id = Str(v, {method, "parts", i, ".id"});
      else if (key == "affordance") part.affordance = Str(v, {method, "parts", i, ".affordance"});
      else if (key == "material") part.material = v.is_none() ? "" : Str(v, {method, "parts", i, ".material"});
      else ThrowInvalid(Where{method, "parts", i}.Text() + ": unknown key '" + key + "' (id, affordance, material)");
    }
    return part;
  }
  if (py::isinstance<py::tuple>(obj) || py::isinstance<py::list>(obj)) {
    py::sequence seq = py::reinterpret_borrow<py::sequence>(obj);
    if (seq.size() < 2 || seq.size() > 3) ThrowInvalid(Where{method, "parts", i}.Text() + ": expected (id, affordance[, material])");
    part.id = Str(seq[0], {method, "parts", i, "[0]"});
    part.affordance = Str(seq[1], {method, "parts", i, "[1]"});
    if (seq.size() == 3 && !py::object(seq[2]).is_none()) part.material = Str(seq[2], {method, "parts", i, "[2]"});
    return part;
  }
  ThrowInvalid(Where{method, "parts", i}.Text() +
               ": expected a dict {id, affordance, material} or a tuple (id, affordance[, material]), got " + TypeName(obj));
}

// The keywords of a rank request, read in one pass over the call's keywords (None = not given).
enum Key { kRequest, kTask, kState, kObject, kObjectClass, kMaterial, kParts, kObjectDescriptor, kGrasps, kGraspIds,
           kGraspParts, kDescriptors, kFrame, kTopK, kExplain, kRejectThreshold, kKeyCount };
const char* const kKeys[kKeyCount] = {"request", "task", "state", "object", "object_class", "material", "parts",
                                      "object_descriptor", "grasps", "grasp_ids", "grasp_parts", "descriptors", "frame",
                                      "top_k", "explain", "reject_threshold"};

struct Args {
  py::handle slot[kKeyCount];
  bool has(Key k) const { return slot[k].ptr() != nullptr; }
};

Args ReadArgs(const py::kwargs& kw, const char* method) {
  Args a;
  for (auto [k, v] : kw) {
    Py_ssize_t size = 0;
    const char* key = PyUnicode_AsUTF8AndSize(k.ptr(), &size);
    if (!key) throw py::error_already_set();
    const std::string_view name(key, static_cast<size_t>(size));
    int found = -1;
    for (int i = 0; i < kKeyCount && found < 0; ++i)
      if (name == kKeys[i]) found = i;
    if (found < 0) throw py::type_error(std::string(method) + "() got an unexpected keyword argument '" + std::string(name) + "'");
    if (!v.is_none()) a.slot[found] = v;
  }
  return a;
}

// A scalar keyword: a bool must be a bool (or an int), an int neither a float nor a str (which
// pybind11 would truncate or parse); anything else that does not convert is refused too.
template <typename T>
T Scalar(const py::handle& v, const char* method, const char* name, const char* type) {
  if (std::is_same_v<T, bool> ? !py::isinstance<py::bool_>(v) && !py::isinstance<py::int_>(v)
                              : std::is_integral_v<T> && (py::isinstance<py::float_>(v) || py::isinstance<py::str>(v)))
    ThrowInvalid(std::string(method) + ": " + name + " must be " + type + ", got " + TypeName(v));
  try {
    return v.cast<T>();
  } catch (const py::cast_error&) {
    ThrowInvalid(std::string(method) + ": " + name + " must be " + type + ", got " + TypeName(v));
  }
}

// The grasps of an N x 7 pose array, with their ids, parts, descriptors and frame.
void GraspsFromArray(const Args& args, const char* method, RankRequest* r) {
  const std::string where = method;
  auto poses = RealMatrix(args.slot[kGrasps], where + ": grasps", 7, "N x 7 (x y z qw qx qy qz)");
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
  if (args.has(kGraspIds)) {
    auto ids = StrList(args.slot[kGraspIds], n, {method, "grasp_ids"});
    for (size_t i = 0; i < n; ++i) r->grasps[i].id = std::move(ids[i]);
  } else {
    char id[24] = "g";
    for (size_t i = 0; i < n; ++i) {
      char* end = std::to_chars(id + 1, id + sizeof(id), i).ptr;
      r->grasps[i].id.assign(id, end);
    }
  }
  if (args.has(kGraspParts)) {
    auto parts = StrList(args.slot[kGraspParts], n, {method, "grasp_parts"});
    for (size_t i = 0; i < n; ++i) r->grasps[i].part_id = std::move(parts[i]);
  }
  if (args.has(kDescriptors)) {
    auto d = RealMatrix(args.slot[kDescriptors], where + ": descriptors", -1, "N x D");
    if (static_cast<size_t>(d.shape(0)) != n)
      ThrowInvalid(where + ": descriptors: " + std::to_string(d.shape(0)) + " rows for " + std::to_string(n) + " grasps");
    const size_t dims = static_cast<size_t>(d.shape(1));
    if (dims > 2 * embeddings::RequestLimits::kMaxDescriptor)
      ThrowStatus(OutOfRangeError(where + ": descriptors: " + std::to_string(dims) + " columns, at most " +
                                  std::to_string(embeddings::RequestLimits::kMaxDescriptor)));
    const double* q = d.data();
    for (size_t i = 0; i < n; ++i, q += dims) r->grasps[i].descriptor.assign(q, q + dims);
  }
  if (args.has(kFrame)) {
    const std::string frame = Str(args.slot[kFrame], {method, "frame"});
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

RankCall RequestFromKwargs(const py::kwargs& kw, const char* method) {
  const Args args = ReadArgs(kw, method);
  const std::string where = method;
  RankCall call;
  RankRequest& r = call.request;
  if (args.has(kRequest)) {
    for (int k = 0; k < kKeyCount; ++k)
      if (k != kRequest && k != kExplain && args.has(static_cast<Key>(k)))
        ThrowInvalid(where + ": request= is a whole request; give '" + kKeys[k] + "' inside it, not beside it");
    py::handle req = args.slot[kRequest];
    std::string text = py::isinstance<py::str>(req) ? req.cast<std::string>()
                                                    : py::module_::import("json").attr("dumps")(req).cast<std::string>();
    r = Unwrap(embeddings::ParseRankRequestJson(text));
    if (args.has(kExplain)) r.explain = Scalar<bool>(args.slot[kExplain], method, "explain", "bool");
    return call;
  }
  if (!args.has(kTask)) ThrowInvalid(where + ": task= is required (e.g. task=\"pour\")");
  r.task = Str(args.slot[kTask], {method, "task"});
  if (args.has(kState)) r.state = Str(args.slot[kState], {method, "state"});
  if (args.has(kObject)) r.object.id = Str(args.slot[kObject], {method, "object"});
  if (args.has(kObjectClass)) r.object.object_class = Str(args.slot[kObjectClass], {method, "object_class"});
  if (args.has(kMaterial)) r.object.material = Str(args.slot[kMaterial], {method, "material"});
  if (args.has(kParts)) {
    py::handle parts = args.slot[kParts];
    if (!py::isinstance<py::sequence>(parts) || py::isinstance<py::str>(parts))
      ThrowInvalid(where + ": parts: expected a list of parts, got " + TypeName(parts));
    long i = 0;
    for (py::handle p : parts) r.object.parts.push_back(PartFrom(p, method, i++));
  }
  if (args.has(kObjectDescriptor)) r.object.descriptor = FloatVector(args.slot[kObjectDescriptor], where + ": object_descriptor");
  if (!r.object.id.empty() && (!r.object.object_class.empty() || !r.object.parts.empty()))
    ThrowInvalid(where + ": object= names a stored object; object_class= and parts= describe one inline: give one of them");
  if (r.object.id.empty() && r.object.object_class.empty())
    ThrowInvalid(where + ": give object= (a stored object, e.g. \"cage:perceived_mug_1\") or object_class= and parts=");
  if (args.has(kGrasps)) {
    py::handle g = args.slot[kGrasps];
    const bool id_list = (py::isinstance<py::list>(g) || py::isinstance<py::tuple>(g)) && py::len(g) > 0 &&
                         py::isinstance<py::str>(py::object(py::reinterpret_borrow<py::sequence>(g)[0]));
    if (id_list) {
      if (r.object.id.empty()) ThrowInvalid(where + ": grasps as stored ids need object= (the object they belong to)");
      call.stored_ids = StrList(g, py::len(g), {method, "grasps"});
      call.wants_stored = true;
    } else {
      GraspsFromArray(args, method, &r);
    }
  } else {
    if (r.object.id.empty()) ThrowInvalid(where + ": grasps= is required for an inline object (an N x 7 pose array)");
    call.wants_stored = true;  // every stored grasp of the object
  }
  if (call.wants_stored && (args.has(kGraspIds) || args.has(kGraspParts) || args.has(kDescriptors)))
    ThrowInvalid(where + ": grasp_ids, grasp_parts and descriptors go with a pose array; stored grasps have their own");
  if (args.has(kTopK)) r.top_k = Scalar<int>(args.slot[kTopK], method, "top_k", "int");
  if (args.has(kExplain)) r.explain = Scalar<bool>(args.slot[kExplain], method, "explain", "bool");
  if (args.has(kRejectThreshold))
    r.reject_threshold = Scalar<double>(args.slot[kRejectThreshold], method, "reject_threshold", "float");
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
  // A reply names only the request's grasps. Most calls use the default ids "g<i>", whose
  // index is in the id; others are looked up in a table made on the first miss.
  std::unordered_map<std::string_view, int64_t> index;
  auto find = [&](const std::string& id) -> int64_t {
    if (id.size() > 1 && id[0] == 'g') {
      size_t k = 0;
      auto [end, ec] = std::from_chars(id.data() + 1, id.data() + id.size(), k);
      if (ec == std::errc() && end == id.data() + id.size() && k < ids_.size() && ids_[k] == id) return static_cast<int64_t>(k);
    }
    if (index.empty())
      for (size_t i = 0; i < ids_.size(); ++i) index.emplace(ids_[i], static_cast<int64_t>(i));
    auto it = index.find(id);
    return it == index.end() ? -1 : it->second;
  };
  for (const auto& g : reply_.grasps) {
    const int64_t i = find(g.id);
    if (i < 0) continue;  // cannot happen (see above)
    order_.push_back(i);
    double* row = &p_[static_cast<size_t>(i) * 3];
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
  d["part"] = g.part;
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
          "The ranked grasps, best first, as dicts (id, rank, probabilities, pose, frame, part, summary, steps).")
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
