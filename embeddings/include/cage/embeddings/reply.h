// A rank reply: the ranked grasps with their poses and explanation traces, whose strings are
// views into one shared text (TraceText); an explain reply.
#pragma once

#include <initializer_list>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "cage/embeddings/request.h"

namespace cage::embeddings {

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
  // The part the grasp lies on, as the model read it: a stored grasp's cage:onPart (compact
  // node, "cage:perceived_mug_1_part_handle"), an inline candidate's part id; "" = unknown.
  std::string part;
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

}  // namespace cage::embeddings
