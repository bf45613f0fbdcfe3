// Validation and JSON forms of the rank request/reply (see rank_request.h).
//
// JSON is read with nlohmann-json in non-throwing mode; every field is checked for its type so
// that a malformed file produces a Status naming the field path, never an exception.
#include "cage/embeddings/rank_request.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <functional>
#include <limits>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "cage/kg/input.h"

namespace cage::embeddings {

Status CheckRequestString(std::string_view value, const std::string& path, bool required) {
  if (required && value.empty()) return InvalidArgumentError(path + ": must not be empty");
  // One meaning on every path: a NUL would end the string on the wire (kg/input.h).
  CAGE_RETURN_IF_ERROR(kg::CheckText(value, path));
  if (value.size() > RequestLimits::kMaxString) {
    return OutOfRangeError(path + ": " + std::to_string(value.size()) + " bytes, at most " +
                           std::to_string(RequestLimits::kMaxString) + " allowed");
  }
  return Status::Ok();
}

namespace {

using nlohmann::json;

std::string Path(const std::string& base, const std::string& field) {
  return base.empty() ? field : base + "." + field;
}
std::string Index(const std::string& base, size_t i) { return base + "[" + std::to_string(i) + "]"; }

// Finite values beyond the bound are an error; non-finite ones are left to the caller's rule.
Status CheckMagnitude(const std::vector<float>& d, const std::string& path) {
  for (size_t i = 0; i < d.size(); ++i)
    if (std::isfinite(d[i]) && std::fabs(d[i]) > RequestLimits::kMaxDescriptorMagnitude) {
      std::ostringstream s;
      s << Index(path, i) << ": " << d[i] << " is out of range (|value| <= " << RequestLimits::kMaxDescriptorMagnitude << ")";
      return OutOfRangeError(s.str());
    }
  return Status::Ok();
}

Status CheckDescriptor(const std::vector<float>& d, const std::string& path) {
  if (d.size() > RequestLimits::kMaxDescriptor) {
    return OutOfRangeError(path + ": " + std::to_string(d.size()) + " values, at most " +
                           std::to_string(RequestLimits::kMaxDescriptor) + " allowed");
  }
  for (size_t i = 0; i < d.size(); ++i) {
    if (!std::isfinite(d[i])) return InvalidArgumentError(Index(path, i) + ": not a finite number");
  }
  return CheckMagnitude(d, path);
}

// ---- JSON reading helpers: each returns a Status naming the path ---------------------------

Status ReadString(const json& obj, const char* key, const std::string& base, bool required,
                  std::string* out) {
  auto it = obj.find(key);
  if (it == obj.end() || it->is_null()) {
    if (required) return InvalidArgumentError(Path(base, key) + ": missing");
    return Status::Ok();
  }
  if (!it->is_string()) return InvalidArgumentError(Path(base, key) + ": expected a string");
  *out = it->get<std::string>();
  return Status::Ok();
}

Status ReadNumber(const json& v, const std::string& path, double* out) {
  if (!v.is_number()) return InvalidArgumentError(path + ": expected a number");
  *out = v.get<double>();
  return Status::Ok();
}

Status ReadFloats(const json& obj, const char* key, const std::string& base, std::vector<float>* out) {
  auto it = obj.find(key);
  if (it == obj.end() || it->is_null()) return Status::Ok();
  const std::string path = Path(base, key);
  if (!it->is_array()) return InvalidArgumentError(path + ": expected an array of numbers");
  out->clear();
  out->reserve(it->size());
  for (size_t i = 0; i < it->size(); ++i) {
    double x = 0;
    CAGE_RETURN_IF_ERROR(ReadNumber((*it)[i], Index(path, i), &x));
    out->push_back(static_cast<float>(x));
  }
  return Status::Ok();
}

template <size_t N>
Status ReadFixed(const json& obj, const char* key, const std::string& base, bool required,
                 std::array<double, N>* out) {
  auto it = obj.find(key);
  const std::string path = Path(base, key);
  if (it == obj.end() || it->is_null()) {
    if (required) return InvalidArgumentError(path + ": missing");
    return Status::Ok();
  }
  if (!it->is_array() || it->size() != N) {
    return InvalidArgumentError(path + ": expected an array of " + std::to_string(N) + " numbers");
  }
  for (size_t i = 0; i < N; ++i) CAGE_RETURN_IF_ERROR(ReadNumber((*it)[i], Index(path, i), &(*out)[i]));
  return Status::Ok();
}

Status RequireObject(const json& v, const std::string& path) {
  if (!v.is_object()) return InvalidArgumentError((path.empty() ? "request" : path) + ": expected a JSON object");
  return Status::Ok();
}

// An object with only the `known` keys: a misspelt field ("reject_treshold") must not be
// ignored silently, since the request would then mean something else than was written.
Status RequireKnownKeys(const json& v, const std::string& path, std::initializer_list<std::string_view> known) {
  for (auto it = v.begin(); it != v.end(); ++it) {
    if (std::find(known.begin(), known.end(), it.key()) != known.end()) continue;
    std::string list;
    for (std::string_view k : known) list += (list.empty() ? "" : ", ") + std::string(k);
    return InvalidArgumentError(Path(path, it.key()) + ": unknown field (" + (path.empty() ? "a request" : path) +
                                " has: " + list + ")");
  }
  return Status::Ok();
}

Status ParsePart(const json& v, const std::string& path, PartSpec* part) {
  CAGE_RETURN_IF_ERROR(RequireObject(v, path));
  CAGE_RETURN_IF_ERROR(RequireKnownKeys(v, path, {"id", "affordance", "material"}));
  CAGE_RETURN_IF_ERROR(ReadString(v, "id", path, true, &part->id));
  CAGE_RETURN_IF_ERROR(ReadString(v, "affordance", path, true, &part->affordance));
  return ReadString(v, "material", path, false, &part->material);
}

Status ParseObject(const json& v, const std::string& path, ObjectSpec* object) {
  CAGE_RETURN_IF_ERROR(RequireObject(v, path));
  CAGE_RETURN_IF_ERROR(RequireKnownKeys(v, path, {"id", "class", "material", "parts", "descriptor"}));
  CAGE_RETURN_IF_ERROR(ReadString(v, "id", path, false, &object->id));
  CAGE_RETURN_IF_ERROR(ReadString(v, "class", path, false, &object->object_class));
  CAGE_RETURN_IF_ERROR(ReadString(v, "material", path, false, &object->material));
  CAGE_RETURN_IF_ERROR(ReadFloats(v, "descriptor", path, &object->descriptor));
  if (object->id.empty() && object->object_class.empty()) {
    return InvalidArgumentError(path + ": give either \"id\" (an object in the store) or \"class\" and \"parts\"");
  }
  auto parts = v.find("parts");
  if (parts != v.end() && !parts->is_null()) {
    const std::string ppath = Path(path, "parts");
    if (!parts->is_array()) return InvalidArgumentError(ppath + ": expected an array");
    for (size_t i = 0; i < parts->size(); ++i) {
      PartSpec part;
      CAGE_RETURN_IF_ERROR(ParsePart((*parts)[i], Index(ppath, i), &part));
      object->parts.push_back(std::move(part));
    }
  }
  return Status::Ok();
}

Status ParseGrasp(const json& v, const std::string& path, GraspCandidate* grasp) {
  CAGE_RETURN_IF_ERROR(RequireObject(v, path));
  CAGE_RETURN_IF_ERROR(RequireKnownKeys(v, path, {"id", "position", "orientation", "frame", "part", "descriptor"}));
  CAGE_RETURN_IF_ERROR(ReadString(v, "id", path, true, &grasp->id));
  CAGE_RETURN_IF_ERROR(ReadFixed<3>(v, "position", path, false, &grasp->position));
  CAGE_RETURN_IF_ERROR(ReadFixed<4>(v, "orientation", path, false, &grasp->orientation));
  CAGE_RETURN_IF_ERROR(ReadString(v, "frame", path, false, &grasp->frame));
  CAGE_RETURN_IF_ERROR(ReadString(v, "part", path, false, &grasp->part_id));
  return ReadFloats(v, "descriptor", path, &grasp->descriptor);
}

// The nesting depth of `text` is checked before it is parsed: nlohmann's parser and the
// duplicate-key tracking below keep a frame per open level, so a file of nested '[' would cost
// memory and time in proportion to its depth. One pass, strings skipped; JSON validity is left
// to the parser.
Status CheckNestingDepth(std::string_view text) {
  size_t depth = 0;
  bool in_string = false, escaped = false;
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      if (escaped) escaped = false;
      else if (c == '\\') escaped = true;
      else if (c == '"') in_string = false;
    } else if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > RequestLimits::kMaxJsonDepth)
        return OutOfRangeError("JSON nested deeper than " + std::to_string(RequestLimits::kMaxJsonDepth) +
                               " levels (at byte " + std::to_string(i) + "; at most " +
                               std::to_string(RequestLimits::kMaxJsonDepth) + " allowed)");
    } else if ((c == ']' || c == '}') && depth > 0) {
      --depth;
    }
  }
  return Status::Ok();
}

StatusOr<json> ParseDocument(std::string_view text) {
  CAGE_RETURN_IF_ERROR(CheckNestingDepth(text));
  // Duplicate keys: nlohmann keeps the last silently; a key written twice is an error naming
  // it with its path ("grasps[].id"). The callback sees every key in document order. A frame
  // keeps only its own key: the path is built from the frames when a duplicate is reported.
  struct Frame {
    bool array = false;
    std::set<std::string> keys;
    std::string last_key;
  };
  std::vector<Frame> frames;
  std::string duplicate;
  auto path_of_top = [&] {
    std::string path;
    for (size_t k = 0; k + 1 < frames.size(); ++k) path = frames[k].array ? path + "[]" : Path(path, frames[k].last_key);
    return path;
  };
  auto track = [&](int /*depth*/, json::parse_event_t event, json& parsed) {
    using E = json::parse_event_t;
    if (event == E::object_start || event == E::array_start) {
      frames.push_back({event == E::array_start, {}, {}});
    } else if (event == E::object_end || event == E::array_end) {
      if (!frames.empty()) frames.pop_back();
    } else if (event == E::key && !frames.empty() && duplicate.empty()) {
      Frame& f = frames.back();
      f.last_key = parsed.get<std::string>();
      if (!f.keys.insert(f.last_key).second) duplicate = Path(path_of_top(), f.last_key);
    }
    return true;
  };
  json doc = json::parse(text.begin(), text.end(), track, /*allow_exceptions=*/false);
  if (!duplicate.empty() && !doc.is_discarded()) {
    return InvalidArgumentError(duplicate + ": duplicate key (each field may appear once)");
  }
  if (doc.is_discarded()) {
    // Re-parse with exceptions only to learn where it failed (the message has the byte offset).
    try {
      json again = json::parse(text.begin(), text.end());
      (void)again;
    } catch (const json::exception& e) {
      return ParseError(std::string("not valid JSON: ") + e.what());
    }
    return ParseError("not valid JSON");
  }
  return doc;
}

json StepToJson(const TraceStep& s) {
  return json{{"kind", s.kind},     {"subject", s.subject}, {"predicate", s.predicate},
              {"object", s.object}, {"weight", s.weight},   {"text", s.text}};
}

json StepsToJson(const std::vector<TraceStep>& steps) {
  json out = json::array();
  for (const TraceStep& s : steps) out.push_back(StepToJson(s));
  return out;
}

// ReadString into `text`: `out` views the copy.
Status ReadText(const json& obj, const char* key, const std::string& base, bool required, TraceText* text,
                std::string_view* out) {
  std::string value;
  CAGE_RETURN_IF_ERROR(ReadString(obj, key, base, required, &value));
  *out = text->Add(value);
  return Status::Ok();
}

// `v` is the JSON array at `path`; its steps are appended to `out`, their strings to `text`.
Status StepsFromJson(const json& v, const std::string& path, TraceText* text, std::vector<TraceStep>* out) {
  if (!v.is_array()) return InvalidArgumentError(path + ": expected an array");
  for (size_t j = 0; j < v.size(); ++j) {
    const json& s = v[j];
    const std::string spath = Index(path, j);
    CAGE_RETURN_IF_ERROR(RequireObject(s, spath));
    TraceStep step;
    CAGE_RETURN_IF_ERROR(ReadText(s, "kind", spath, true, text, &step.kind));
    CAGE_RETURN_IF_ERROR(ReadText(s, "subject", spath, false, text, &step.subject));
    CAGE_RETURN_IF_ERROR(ReadText(s, "predicate", spath, false, text, &step.predicate));
    CAGE_RETURN_IF_ERROR(ReadText(s, "object", spath, false, text, &step.object));
    CAGE_RETURN_IF_ERROR(ReadText(s, "text", spath, false, text, &step.text));
    if (auto w = s.find("weight"); w != s.end()) {
      CAGE_RETURN_IF_ERROR(ReadNumber(*w, Path(spath, "weight"), &step.weight));
    }
    out->push_back(std::move(step));
  }
  return Status::Ok();
}

}  // namespace

namespace {

// CheckString / CheckDescriptor with the field path built only when a check fails (a request
// is validated on every call, per grasp: the paths of valid requests are never needed).
template <typename Path>
Status CheckStringAt(const std::string& value, const Path& path, bool required) {
  if ((required && value.empty()) || value.size() > RequestLimits::kMaxString || kg::FindBadText(value)) {
    return CheckRequestString(value, path(), required);
  }
  return Status::Ok();
}
template <typename Path>
Status CheckDescriptorAt(const std::vector<float>& d, const Path& path) {
  if (d.size() > RequestLimits::kMaxDescriptor) return CheckDescriptor(d, path());
  // NaN/inf = missing values, allowed; a finite value must be in range. Branch-free, so the
  // loop vectorises (|NaN| compares false both ways).
  bool out_of_range = false;
  for (float v : d) {
    const float a = std::fabs(v);
    out_of_range |= (a > RequestLimits::kMaxDescriptorMagnitude) & (a < std::numeric_limits<float>::infinity());
  }
  return out_of_range ? CheckMagnitude(d, path()) : Status::Ok();
}

// The first index whose id repeats an earlier one (size() if none): what a scan with a set of
// the ids seen so far finds, with one sort of (hash, index) pairs instead of a hash set.
template <typename T>
size_t FirstRepeatedId(const std::vector<T>& items) {
  std::vector<std::pair<size_t, size_t>> ids;  // (hash of the id, index)
  ids.reserve(items.size());
  for (size_t i = 0; i < items.size(); ++i) ids.emplace_back(std::hash<std::string_view>()(items[i].id), i);
  std::sort(ids.begin(), ids.end());
  size_t first = items.size();
  for (size_t k = 1, run = 0; k < ids.size(); ++k) {
    if (ids[k].first != ids[k - 1].first) {
      run = k;
      continue;
    }
    // Equal hashes: a repeat if an earlier index of the run has the same id.
    for (size_t j = run; j < k; ++j)
      if (items[ids[j].second].id == items[ids[k].second].id) first = std::min(first, ids[k].second);
  }
  return first;
}

}  // namespace

Status ValidateRankRequest(const RankRequest& r) {
  CAGE_RETURN_IF_ERROR(CheckRequestString(r.task, "task", true));
  CAGE_RETURN_IF_ERROR(CheckRequestString(r.state, "state", false));
  const ObjectSpec& o = r.object;
  CAGE_RETURN_IF_ERROR(CheckRequestString(o.id, "object.id", false));
  CAGE_RETURN_IF_ERROR(CheckRequestString(o.object_class, "object.class", false));
  CAGE_RETURN_IF_ERROR(CheckRequestString(o.material, "object.material", false));
  if (o.id.empty() && o.object_class.empty()) {
    return InvalidArgumentError("object: give either an id in the store or an inline class");
  }
  if (o.parts.size() > RequestLimits::kMaxParts) {
    return OutOfRangeError("object.parts: " + std::to_string(o.parts.size()) + " parts, at most " +
                           std::to_string(RequestLimits::kMaxParts) + " allowed");
  }
  CAGE_RETURN_IF_ERROR(CheckDescriptor(o.descriptor, "object.descriptor"));
  const size_t repeated_part = FirstRepeatedId(o.parts);
  for (size_t i = 0; i < o.parts.size(); ++i) {
    auto path = [&](const char* field) { return [&, field] { return Index("object.parts", i) + field; }; };
    CAGE_RETURN_IF_ERROR(CheckStringAt(o.parts[i].id, path(".id"), true));
    CAGE_RETURN_IF_ERROR(CheckStringAt(o.parts[i].affordance, path(".affordance"), true));
    CAGE_RETURN_IF_ERROR(CheckStringAt(o.parts[i].material, path(".material"), false));
    if (i == repeated_part) {
      return InvalidArgumentError(path(".id")() + ": duplicate part id '" + o.parts[i].id + "'");
    }
  }
  if (r.grasps.empty() && o.id.empty()) {
    return InvalidArgumentError("grasps: the request has no grasp candidates (only a request naming a stored object ranks its stored grasps)");
  }
  if (r.grasps.size() > RequestLimits::kMaxGrasps) {
    return OutOfRangeError("grasps: " + std::to_string(r.grasps.size()) + " candidates, at most " +
                           std::to_string(RequestLimits::kMaxGrasps) + " allowed");
  }
  const size_t repeated_grasp = FirstRepeatedId(r.grasps);
  for (size_t i = 0; i < r.grasps.size(); ++i) {
    const GraspCandidate& g = r.grasps[i];
    auto path = [&](const char* field) { return [&, field] { return Index("grasps", i) + field; }; };
    CAGE_RETURN_IF_ERROR(CheckStringAt(g.id, path(".id"), true));
    CAGE_RETURN_IF_ERROR(CheckStringAt(g.part_id, path(".part"), false));
    CAGE_RETURN_IF_ERROR(CheckStringAt(g.frame, path(".frame"), false));
    if (i == repeated_grasp) {
      return InvalidArgumentError(path(".id")() + ": duplicate grasp id '" + g.id + "'");
    }
    for (double x : g.position) {
      if (!std::isfinite(x)) return InvalidArgumentError(path(".position")() + ": not a finite number");
    }
    double norm2 = 0;
    for (double x : g.orientation) {
      if (!std::isfinite(x)) return InvalidArgumentError(path(".orientation")() + ": not a finite number");
      norm2 += x * x;
    }
    if (std::abs(std::sqrt(norm2) - 1.0) > 1e-3) {
      return InvalidArgumentError(path(".orientation")() + ": not a unit quaternion (|q| = " +
                                  std::to_string(std::sqrt(norm2)) + ")");
    }
    // An inline object names its parts here, so an unknown part can be caught now; for an
    // object in the store the ranker resolves the part against the graph.
    if (!g.part_id.empty() && o.id.empty() &&
        std::none_of(o.parts.begin(), o.parts.end(), [&](const PartSpec& p) { return p.id == g.part_id; })) {
      return NotFoundError(path(".part")() + ": the object has no part '" + g.part_id + "'");
    }
    CAGE_RETURN_IF_ERROR(CheckDescriptorAt(g.descriptor, path(".descriptor")));
  }
  if (r.top_k < 0) return InvalidArgumentError("top_k: must be >= 0 (0 = all)");
  if (!std::isfinite(r.reject_threshold) || r.reject_threshold < 0.0 || r.reject_threshold > 1.0) {
    return InvalidArgumentError("reject_threshold: must be a probability in [0, 1]");
  }
  return Status::Ok();
}

StatusOr<ValidRankRequest> ValidRankRequest::Check(RankRequest request) {
  CAGE_RETURN_IF_ERROR(ValidateRankRequest(request));
  return ValidRankRequest(std::move(request));
}

StatusOr<RankRequest> ParseRankRequestJson(std::string_view text) {
  CAGE_ASSIGN_OR_RETURN(json doc, ParseDocument(text));
  CAGE_RETURN_IF_ERROR(RequireObject(doc, ""));
  CAGE_RETURN_IF_ERROR(
      RequireKnownKeys(doc, "", {"task", "state", "object", "grasps", "top_k", "explain", "reject_threshold"}));
  RankRequest r;
  CAGE_RETURN_IF_ERROR(ReadString(doc, "task", "", true, &r.task));
  CAGE_RETURN_IF_ERROR(ReadString(doc, "state", "", false, &r.state));
  auto object = doc.find("object");
  if (object == doc.end()) return InvalidArgumentError("object: missing");
  CAGE_RETURN_IF_ERROR(ParseObject(*object, "object", &r.object));
  auto grasps = doc.find("grasps");
  // Without grasps a stored object's own are ranked (RanksStoredGrasps).
  if (grasps == doc.end() && r.object.id.empty()) {
    return InvalidArgumentError("grasps: missing (only a request naming a stored object by id may leave them out)");
  }
  if (grasps != doc.end() && !grasps->is_array()) return InvalidArgumentError("grasps: expected an array");
  for (size_t i = 0; grasps != doc.end() && i < grasps->size(); ++i) {
    GraspCandidate g;
    CAGE_RETURN_IF_ERROR(ParseGrasp((*grasps)[i], Index("grasps", i), &g));
    r.grasps.push_back(std::move(g));
  }
  if (auto it = doc.find("top_k"); it != doc.end() && !it->is_null()) {
    if (!it->is_number_integer()) return InvalidArgumentError("top_k: expected an integer");
    const int64_t k = it->get<int64_t>();
    if (k < 0 || k > static_cast<int64_t>(RequestLimits::kMaxGrasps)) {
      return OutOfRangeError("top_k: must be in [0, " + std::to_string(RequestLimits::kMaxGrasps) + "]");
    }
    r.top_k = static_cast<int>(k);
  }
  if (auto it = doc.find("explain"); it != doc.end() && !it->is_null()) {
    if (!it->is_boolean()) return InvalidArgumentError("explain: expected true or false");
    r.explain = it->get<bool>();
  }
  if (auto it = doc.find("reject_threshold"); it != doc.end() && !it->is_null()) {
    CAGE_RETURN_IF_ERROR(ReadNumber(*it, "reject_threshold", &r.reject_threshold));
  }
  return r;
}

std::string RankRequestToJson(const RankRequest& r) {
  json doc;
  doc["task"] = r.task;
  if (!r.state.empty()) doc["state"] = r.state;
  json object = json::object();
  if (!r.object.id.empty()) object["id"] = r.object.id;
  if (!r.object.object_class.empty()) object["class"] = r.object.object_class;
  if (!r.object.material.empty()) object["material"] = r.object.material;
  if (!r.object.parts.empty()) {
    json parts = json::array();
    for (const PartSpec& p : r.object.parts) {
      json part{{"id", p.id}, {"affordance", p.affordance}};
      if (!p.material.empty()) part["material"] = p.material;
      parts.push_back(std::move(part));
    }
    object["parts"] = std::move(parts);
  }
  if (!r.object.descriptor.empty()) object["descriptor"] = r.object.descriptor;
  doc["object"] = std::move(object);
  json grasps = json::array();
  for (const GraspCandidate& g : r.grasps) {
    json grasp{{"id", g.id}, {"position", g.position}, {"orientation", g.orientation}};
    if (!g.frame.empty()) grasp["frame"] = g.frame;
    if (!g.part_id.empty()) grasp["part"] = g.part_id;
    if (!g.descriptor.empty()) grasp["descriptor"] = g.descriptor;
    grasps.push_back(std::move(grasp));
  }
  if (!RanksStoredGrasps(r)) doc["grasps"] = std::move(grasps);
  doc["top_k"] = r.top_k;
  doc["explain"] = r.explain;
  doc["reject_threshold"] = r.reject_threshold;
  // Found by fuzz_wire: dump() throws on invalid UTF-8 (e.g. a foreign reply's text); replace it.
  return doc.dump(2, ' ', false, json::error_handler_t::replace);
}

std::string RankReplyToJson(const RankReply& reply) {
  json grasps = json::array();
  for (const RankedGrasp& g : reply.grasps) {
    json item{{"id", g.id},
              {"rank", g.rank},
              {"p_suitable", g.p_suitable},
              {"p_neutral", g.p_neutral},
              {"p_not_suitable", g.p_not_suitable}};
    if (!g.part.empty()) item["part"] = g.part;
    if (g.has_pose) item["pose"] = json{{"position", g.position}, {"orientation", g.orientation}, {"frame", g.frame}};
    if (!g.trace.steps.empty() || !g.trace.summary.empty()) {
      item["trace"] = json{{"summary", g.trace.summary}, {"steps", StepsToJson(g.trace.steps)}};
    }
    grasps.push_back(std::move(item));
  }
  json doc{{"rejected", reply.rejected}, {"grasps", std::move(grasps)}};
  if (!reply.model_version.empty()) doc["model_version"] = reply.model_version;
  if (!reply.context_steps.empty()) doc["context_steps"] = StepsToJson(reply.context_steps);
  return doc.dump(2, ' ', false, json::error_handler_t::replace);
}

// ---- TraceText ------------------------------------------------------------------------------

namespace {

// memcpy for the short pieces a trace is made of (a word, a number), without a library call:
// two fixed-size copies that overlap cover any length in [k, 2k].
inline void CopyPiece(char* out, const char* in, size_t n) {
  if (n >= 8 && n <= 16) {
    std::memcpy(out, in, 8);
    std::memcpy(out + n - 8, in + n - 8, 8);
  } else if (n >= 4 && n < 8) {
    std::memcpy(out, in, 4);
    std::memcpy(out + n - 4, in + n - 4, 4);
  } else if (n < 4) {
    if (n > 0) out[0] = in[0];
    if (n > 1) out[1] = in[1];
    if (n > 2) out[2] = in[2];
  } else {
    std::memcpy(out, in, n);
  }
}

}  // namespace

TraceText::TraceText(size_t capacity) {
  if (capacity > 0) {
    blocks_.push_back({std::make_unique_for_overwrite<char[]>(capacity), 0, capacity, 0});
  }
}

TraceText::~TraceText() = default;

char* TraceText::Reserve(size_t n) {
  if (blocks_.empty() || blocks_.back().capacity - blocks_.back().size < n) {
    // Doubling blocks: a trace of any length is a few allocations.
    const size_t last = blocks_.empty() ? 0 : blocks_.back().capacity;
    const size_t capacity = std::max({n, 2 * last, size_t{4096}});
    blocks_.push_back({std::make_unique_for_overwrite<char[]>(capacity), 0, capacity, size_});
  }
  Block& b = blocks_.back();
  return b.data.get() + b.size;
}

std::string_view TraceText::Add(std::string_view s) {
  if (s.empty()) return {};
  char* out = Reserve(s.size());
  std::memcpy(out, s.data(), s.size());
  blocks_.back().size += s.size();
  size_ += s.size();
  return {out, s.size()};
}

std::string_view TraceText::Cat(std::initializer_list<std::string_view> parts) {
  size_t n = 0;
  for (std::string_view p : parts) n += p.size();
  if (n == 0) return {};
  char* const out = Reserve(n);
  char* at = out;
  for (std::string_view p : parts) {
    CopyPiece(at, p.data(), p.size());
    at += p.size();
  }
  blocks_.back().size += n;
  size_ += n;
  return {out, n};
}

size_t TraceText::OffsetOf(std::string_view s) const {
  const std::less<const char*> before;  // a total order on unrelated pointers
  for (const Block& b : blocks_) {
    const char* begin = b.data.get();
    if (!before(s.data(), begin) && !before(begin + b.size, s.data() + s.size()))
      return b.base + static_cast<size_t>(s.data() - begin);
  }
  return npos;
}

StatusOr<RankReply> ParseRankReplyJson(std::string_view text) {
  CAGE_ASSIGN_OR_RETURN(json doc, ParseDocument(text));
  CAGE_RETURN_IF_ERROR(RequireObject(doc, ""));
  RankReply reply;
  auto pool = std::make_shared<TraceText>();  // every trace string of the reply
  if (auto it = doc.find("rejected"); it != doc.end()) {
    if (!it->is_boolean()) return InvalidArgumentError("rejected: expected true or false");
    reply.rejected = it->get<bool>();
  }
  auto grasps = doc.find("grasps");
  if (grasps == doc.end() || !grasps->is_array()) return InvalidArgumentError("grasps: expected an array");
  for (size_t i = 0; i < grasps->size(); ++i) {
    const json& v = (*grasps)[i];
    const std::string path = Index("grasps", i);
    CAGE_RETURN_IF_ERROR(RequireObject(v, path));
    RankedGrasp g;
    CAGE_RETURN_IF_ERROR(ReadString(v, "id", path, true, &g.id));
    CAGE_RETURN_IF_ERROR(ReadString(v, "part", path, false, &g.part));
    auto rank = v.find("rank");
    if (rank == v.end() || !rank->is_number_integer()) return InvalidArgumentError(path + ".rank: expected an integer");
    g.rank = rank->get<int>();
    const std::pair<const char*, double*> probs[] = {
        {"p_suitable", &g.p_suitable}, {"p_neutral", &g.p_neutral}, {"p_not_suitable", &g.p_not_suitable}};
    for (const auto& [key, out] : probs) {
      auto it = v.find(key);
      if (it == v.end()) return InvalidArgumentError(Path(path, key) + ": missing");
      CAGE_RETURN_IF_ERROR(ReadNumber(*it, Path(path, key), out));
    }
    if (auto pose = v.find("pose"); pose != v.end() && !pose->is_null()) {
      const std::string ppath = Path(path, "pose");
      CAGE_RETURN_IF_ERROR(RequireObject(*pose, ppath));
      CAGE_RETURN_IF_ERROR(ReadFixed<3>(*pose, "position", ppath, true, &g.position));
      CAGE_RETURN_IF_ERROR(ReadFixed<4>(*pose, "orientation", ppath, true, &g.orientation));
      CAGE_RETURN_IF_ERROR(ReadString(*pose, "frame", ppath, false, &g.frame));
      g.has_pose = true;
    }
    if (auto trace = v.find("trace"); trace != v.end() && !trace->is_null()) {
      const std::string tpath = Path(path, "trace");
      CAGE_RETURN_IF_ERROR(RequireObject(*trace, tpath));
      CAGE_RETURN_IF_ERROR(ReadText(*trace, "summary", tpath, false, pool.get(), &g.trace.summary));
      if (auto steps = trace->find("steps"); steps != trace->end()) {
        CAGE_RETURN_IF_ERROR(StepsFromJson(*steps, tpath + ".steps", pool.get(), &g.trace.steps));
      }
      g.trace.text = pool;
    }
    reply.grasps.push_back(std::move(g));
  }
  if (auto steps = doc.find("context_steps"); steps != doc.end()) {
    CAGE_RETURN_IF_ERROR(StepsFromJson(*steps, "context_steps", pool.get(), &reply.context_steps));
    reply.text = pool;
  }
  CAGE_RETURN_IF_ERROR(ReadString(doc, "model_version", "", false, &reply.model_version));
  return reply;
}

}  // namespace cage::embeddings
