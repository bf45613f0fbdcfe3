// The rank request/reply model shared by the offline ranker (`cage rank --offline`) and the DDS
// service (api/idl/cage.idl mirrors these structs field for field). Plain data, except that
// explanation traces are views into one shared text (TraceText below): a trace travels over
// the wire as it is, its text as one pool.
//
// JSON form of a request (the file `cage rank --request REQ.json` reads):
//   {
//     "task": "pour", "state": "hot",              // state optional ("" = none)
//     "object": {"id": "cage:sg14000_obj_12"}       // an object in the store, or inline:
//     "object": {"class": "mug", "material": "ceramic",
//                "parts": [{"id": "body", "affordance": "contain", "material": "ceramic"},
//                          {"id": "handle", "affordance": "handle"}],
//                "descriptor": [...]},              // optional dense object features
//     "grasps": [{"id": "g0", "position": [x, y, z], "orientation": [qw, qx, qy, qz],
//                 "frame": "world",                 // optional: the frame of the pose
//                 "part": "handle",                 // optional
//                 "descriptor": [...]}],            // optional dense grasp features
//                                                   // omitted or [] with an object id: the
//                                                   // object's stored grasps (see below)
//     "top_k": 5,                                   // 0 = all
//     "explain": true,
//     "reject_threshold": 0.01
//   }
// Vocabulary terms may be written as "pour" or "cage:pour".
//
// Ranking what the graph holds: a request that names a stored object and gives no grasps
// ranks every grasp the store holds for it (`?g cage:graspOf <object>`, in cage:graspIndex
// order), each with its stored part (cage:onPart), descriptor and pose (cage:pose in the frame
// cage:poseFrame names); the candidates are named by their node ("cage:perceived_mug_1_grasp_3")
// and rank exactly as the same grasps would inline (StoredGraspCandidates in features.h reads
// them; the Ranker ranks them as the request's candidates).
// Every ranked grasp carries its pose, so that a robot can execute the one it picks.
#pragma once

#include <array>
#include <initializer_list>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "cage/kg/status.h"

namespace cage::embeddings {

// Hard bounds on a request, shared with the DDS IDL (api/idl/cage.idl) and checked by
// ValidateRankRequest. Exceeding one is an error reply, never a dropped sample.
struct RequestLimits {
  static constexpr size_t kMaxGrasps = 512;
  static constexpr size_t kMaxParts = 32;
  static constexpr size_t kMaxDescriptor = 1024;  // floats per descriptor
  static constexpr float kMaxDescriptorMagnitude = 1e9f;  // |finite value|; NaN/inf in a grasp descriptor = missing
  static constexpr size_t kMaxString = 256;       // bytes per id / vocabulary term
  static constexpr size_t kMaxTraceSteps = 64;    // per ranked grasp
  // Nesting of '[' and '{' in request / reply JSON (a request needs 4, a reply 6): deeper
  // input is refused before it is parsed.
  static constexpr size_t kMaxJsonDepth = 16;
};

struct PartSpec {
  std::string id;          // unique within the object
  std::string affordance;  // e.g. "handle"
  std::string material;    // optional ("" = unknown; the object's material is used)
};

struct ObjectSpec {
  std::string id;  // an object node in the store ("cage:..." or local name); empty = inline
  // Inline description (ignored when `id` is set):
  std::string object_class;
  std::string material;  // optional object-level material
  std::vector<PartSpec> parts;
  std::vector<float> descriptor;  // optional dense object features
};

struct GraspCandidate {
  std::string id;
  std::array<double, 3> position{0, 0, 0};
  std::array<double, 4> orientation{1, 0, 0, 0};  // unit quaternion w, x, y, z
  // The frame position and orientation are in ("world", "object", a robot's frame id); "" =
  // not named (the frame the caller's poses are in). Carried to the ranked grasp unchanged.
  std::string frame;
  // False only for a stored grasp without a cage:pose (e.g. SG14000-R's): it has no pose to
  // execute (position and orientation are then the identity, frame "").
  bool has_pose = true;
  std::string part_id;              // optional: the part the grasp lies on
  std::vector<float> descriptor;    // optional dense grasp features
};

struct RankRequest {
  std::string task;
  std::string state;  // "" = no state
  ObjectSpec object;
  std::vector<GraspCandidate> grasps;
  int top_k = 0;  // 0 = all
  bool explain = false;
  double reject_threshold = 0.01;  // reject the context when every p(suitable) is below
};

// The text of explanation traces, held once: an append-only arena whose bytes never move once
// written, so a TraceStep's fields can be views into it. A traced reply of 50 grasps is about a
// thousand strings: building them here, sending them (the wire's text pool is this arena's
// bytes) and reading them back (one copy of the pool) costs a few allocations, not one each.
//
//   auto text = std::make_shared<TraceText>();
//   TraceStep step{"wide", text->Add(feature), "suitable vs others", "", w, text->Cat({a, b})};
//   trace.steps.push_back(step);
//   trace.text = text;                       // the trace keeps its text alive
//
// Views into a TraceText stay valid as long as the TraceText does (it is neither copied nor
// moved: share it through a shared_ptr). Not thread-safe to add to; const access is.
class TraceText {
 public:
  // `capacity`: the bytes of the first block (more blocks are added as needed).
  explicit TraceText(size_t capacity = 0);
  TraceText(const TraceText&) = delete;
  TraceText& operator=(const TraceText&) = delete;
  ~TraceText();

  // Copies `s` in and returns the copy ("" gives an empty view).
  std::string_view Add(std::string_view s);
  // The concatenation of `parts`, written in place.
  std::string_view Cat(std::initializer_list<std::string_view> parts);

  // The bytes written, in order: the blocks as if they were one buffer.
  size_t size() const { return size_; }
  size_t blocks() const { return blocks_.size(); }
  std::string_view block(size_t i) const { return {blocks_[i].data.get(), blocks_[i].size}; }
  // Where `s` lies in that buffer, or npos when `s` is not inside this text.
  size_t OffsetOf(std::string_view s) const;
  static constexpr size_t npos = static_cast<size_t>(-1);

 private:
  char* Reserve(size_t n);  // room for n more bytes in the last block
  struct Block {
    std::unique_ptr<char[]> data;
    size_t size = 0, capacity = 0, base = 0;  // base: offset of the block's first byte
  };
  std::vector<Block> blocks_;
  size_t size_ = 0;
};

// A string of a trace: a view into a TraceText or static storage (a literal), never into a
// temporary — it cannot be made from a std::string rvalue, so `{"fact", "cage:" + name, ...}`
// does not compile instead of dangling (write text->Add("cage:" + name)). Compares, prints and
// converts as the std::string_view it is.
class TraceView : public std::string_view {
 public:
  using std::string_view::string_view;
  constexpr TraceView() = default;
  constexpr TraceView(std::string_view v) : std::string_view(v) {}
  // A string the caller keeps alive as long as the view (e.g. one that outlives the reply).
  TraceView(const std::string& s) : std::string_view(s) {}
  TraceView(std::string&&) = delete;
};

// One step of an explanation trace. Its strings are views: into the TraceText that the trace
// (ExplanationTrace::text) or the reply (RankReply::text) holds, or into static storage
// (literals). Whoever fills a step must keep what the views point into alive the same way.
struct TraceStep {
  // "fact" (a graph triple used), "wide" (a wide term), "deep" (deep contribution), "part"
  // (leave-one-part-out effect), "precedent" (a labelled grasp), "oov" (unknown vocabulary),
  // "reject" (threshold applied, or withheld), "unfamiliar" (a task, state, class, part affordance
  // or material the model never saw: in every reply's context steps, traced or not), "site" (where the grasp sits in class-agnostic terms, from the
  // grasp-site and shape facts: "side grasp below the rim of a tall container").
  TraceView kind;
  TraceView subject, predicate, object;
  double weight = 0.0;
  TraceView text;
};

struct ExplanationTrace {
  std::vector<TraceStep> steps;
  TraceView summary;  // one readable line
  // What the steps' and the summary's views point into (often shared with the other traces
  // of the reply); null when they are all literals or empty. Copies of the trace share it.
  std::shared_ptr<const TraceText> text;
};

struct RankedGrasp {
  std::string id;
  int rank = 0;  // 1 = best
  double p_suitable = 0, p_neutral = 0, p_not_suitable = 0;
  ExplanationTrace trace;  // empty unless explain
  // The candidate's pose, as the request gave it or as the store holds it (GraspCandidate).
  bool has_pose = false;
  std::array<double, 3> position{0, 0, 0};
  std::array<double, 4> orientation{1, 0, 0, 0};  // w, x, y, z
  std::string frame;
};

struct RankReply {
  bool rejected = false;
  // With explain: the steps that hold for every grasp of the request, sent once instead of in
  // each grasp's trace — the graph facts about the task, state and object (class, parts,
  // affordances, materials) and the reject rule when it applied. Each grasp's trace then holds
  // only its own steps (its part fact, wide terms, deep share, part effects, precedents).
  // Ranker::Explain returns one grasp's full trace (context steps included) instead.
  std::vector<TraceStep> context_steps;
  // What context_steps' views point into (the grasps' traces hold it too, each in its own
  // ExplanationTrace::text); null without traces.
  std::shared_ptr<const TraceText> text;
  std::vector<RankedGrasp> grasps;  // best first, at most top_k
  // The model that answered: "<content hash>@<training time>" (embeddings::ModelVersion's
  // string form, model_registry.h); "" when the ranker was given no version.
  std::string model_version;
};

// What an explain request is answered with: one grasp's full trace and the model that gave it.
struct ExplainReply {
  RankedGrasp grasp;
  std::string model_version;  // as RankReply::model_version
};

// One string field of a request (rank, explain or teach): kInvalidArgument when `required` and
// empty or when it is not UTF-8 without NUL (kg::CheckText), kOutOfRange beyond
// RequestLimits::kMaxString bytes; the message starts with `path`.
Status CheckRequestString(std::string_view value, const std::string& path, bool required);

// Checks bounds, finite numbers and unit quaternions (|q| within 1e-3 of 1).
// Returns kOutOfRange / kInvalidArgument naming the field ("grasps[3].orientation: ...").
// An empty grasp list is valid only with an object id (the object's stored grasps).
Status ValidateRankRequest(const RankRequest& request);

// True when the request asks for the stored grasps of its object (an object id, no grasps).
inline bool RanksStoredGrasps(const RankRequest& request) {
  return request.grasps.empty() && !request.object.id.empty();
}

// JSON <-> structs. Parse errors are kParseError / kInvalidArgument with the field path;
// kOutOfRange for JSON nested deeper than RequestLimits::kMaxJsonDepth (refused before parsing).
StatusOr<RankRequest> ParseRankRequestJson(std::string_view json);
std::string RankRequestToJson(const RankRequest& request);
std::string RankReplyToJson(const RankReply& reply);
StatusOr<RankReply> ParseRankReplyJson(std::string_view json);

}  // namespace cage::embeddings
