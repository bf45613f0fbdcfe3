// Ranker::Impl, the state of a Ranker, shared by its stages (internal to embeddings/src):
//   ranker.cc      scoring a request (the walk of its own or its stored grasps, the model's
//                  score), ordering, the unfamiliar context, the public Ranker
//   precedents.cc  the labelled examples of the store as precedents: index and search
//   rank_trace.cc  a ranked grasp's explanation trace: context facts, wide, deep, part,
//                  precedent, unfamiliar and reject steps
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/precedent_walk.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/triple_store.h"
#include "trace_writer_internal.h"

namespace cage::embeddings {

// Trace sizes. A ranked grasp of a Rank reply carries only its own steps, leaner than the
// full trace Explain returns: the context's facts go once into RankReply::context_steps, and
// alike precedents are merged into one step with their count.
constexpr size_t kMaxContextFacts = 24;
constexpr size_t kMaxGraspFacts = 8;
constexpr size_t kMaxWideSteps = 6;      // Explain
constexpr size_t kRankWideSteps = 3;     // each grasp of a Rank reply
constexpr size_t kPrecedents = 10;
constexpr size_t kPrecedentSteps = 5;
constexpr size_t kMaxSentences = 4096;       // precedent sentences a ranker keeps
constexpr size_t kMaxBestPrecedents = 256;   // (context, affordance) best-row lists a ranker keeps
constexpr size_t kReasonSteps = 8;        // Explain: the largest attribution groups
constexpr size_t kRankReasonSteps = 3;    // each grasp of a Rank reply
constexpr size_t kContrastSteps = 4;      // the groups that separate two grasps

class Ranker::Impl {
 public:
  const kg::TripleStore* store = nullptr;
  std::shared_ptr<const WideDeepModel> model;
  std::string version;  // ModelVersion::ToString(), "" = none given
  // Where the precedents come from: a walk shared with other rankers of the store (a snapshot of
  // it), or null: this ranker walks the store itself (ExtractExamples).
  std::shared_ptr<PrecedentWalk> precedent_walk;


  // The labelled examples of the store, walked once on first use (precedents).
  const ExampleRows& Precedents() const;

  // Precedent search state shared by the grasps of one request: the part of each precedent's
  // score that depends only on the context, and the result for grasps without a descriptor
  // (which then depends only on the grasp's affordance).
  struct PrecedentSearch {
    bool ready = false;
    int context[3] = {-1, -1, -1};   // the request's task, class and state as the precedents' ids
    std::vector<int> context_score;  // made on the first affordance the ranker has no best rows of
    // A search's result: the precedents' rows, and once traced (`steps` set) what a trace
    // takes from them, for the next grasp with the same result.
    struct Result {
      std::vector<size_t> rows;
      bool reusable = false;  // a result of by_affordance (the same for all its grasps)
      bool traced = false;
      int suitable = 0;
      size_t step_count = 0;
      TraceStep steps[kPrecedentSteps];
    };
    // Per grasp affordance (a view into the query set; a request has a few): the precedents of
    // the best score (context and affordance) in row order, the only ones a grasp of that
    // affordance can be given, and once found, the result of its grasps without a descriptor.
    struct ByAffordance {
      std::string_view affordance;
      std::shared_ptr<const std::vector<uint32_t>> best;  // shared with the ranker's (BestPrecedents)
      bool has_result = false;
      Result result;
    };
    std::deque<ByAffordance> by_affordance;
    struct Candidate {
      double distance;
      size_t row;
    };
    std::vector<Candidate> top;  // working memory
    Result last;                 // the last result for a grasp with a descriptor
  };

  // A stored object's grasps walked for one (object, task, state) at one commit of the store:
  // the candidates read from it (StoredGraspCandidates) and the rows the walk made of them.
  // Immutable once made, shared by the requests (and threads) that rank the same context.
  struct StoredWalk {
    uint64_t commit = 0;  // the store's commit_number() it was read at
    std::vector<GraspCandidate> candidates;
    ExampleSet set;
  };

  struct Scored {
    ExampleSet own;             // the rows of a request with its own grasps (storage reused)
    ScoredBatch batch;          // the model's forward pass, reused by the explanations
    std::vector<size_t> order;  // rows, best first
    bool rejected = false;
    // What the model never saw in training (field, value: "class", "mug"), and whether a
    // rejection was withheld because of it (the reject option never fires on unfamiliarity
    // alone: a low score there is no evidence that no grasp suits the job).
    std::vector<std::pair<std::string_view, std::string>> unfamiliar;
    bool reject_withheld = false;
    // A request for the stored grasps of its object: the walk of them (shared); otherwise
    // null and the request's own grasps are the rows' candidates.
    std::shared_ptr<const StoredWalk> walk;
    const ExampleSet& set() const { return walk ? walk->set : own; }
    bool ranks_stored() const { return walk != nullptr; }
    double p(size_t row, int column) const { return batch.probabilities()(static_cast<Eigen::Index>(row), column); }
    const GraspCandidate& candidate(const RankRequest& request, size_t row) const {
      return walk ? walk->candidates[row] : request.grasps[row];
    }
  };

  // The walk of `request`'s stored grasps (RanksStoredGrasps): kept per (object id, task,
  // state) while the store's commit number stays the same, so repeated requests for a
  // perceived object skip reading its grasps' facts again. The walk of a request that names
  // more than the object's id (inline fields, which the walk may read) is not kept.
  StatusOr<std::shared_ptr<const StoredWalk>> WalkStored(const RankRequest& request) const;

  // Ranker::Rank and Ranker::Explain of a request already validated (ValidRankRequest).
  StatusOr<RankReply> Rank(const RankRequest& request) const;
  StatusOr<RankedGrasp> Explain(const RankRequest& request, std::string_view grasp_id, std::string_view versus_id) const;

  // The one pass over a validated request (ValidRankRequest: nothing is checked again), its vocabulary checked
  // by the feature walk as it reads it, scored once. A request without grasps for a stored
  // object ranks the object's stored grasps: the same request with them as its candidates.
  // Into `out`, whose storage is reused (Rank keeps one per thread); on an error it holds
  // nothing usable.
  Status Score(const RankRequest& request, Scored* out) const;

  // The request's vocabulary the model was not trained on: task, state, class (when the model
  // reads it), each part's affordance (after the graph's ontology) and material.
  void FindUnfamiliar(Scored& s) const;

  RankedGrasp Ranked(const Scored& s, const RankRequest& request, size_t position) const;

  // "side grasp below the rim of a tall container" from the grasp-site and shape facts; "" when
  // the grasp has none.
  static std::string SitePhrase(const GraspFeatures& g, const ObjectFeatures& o);

  // A term of a fact as the trace names it (Term::ToCompact), an IRI's once per reply.
  // `last`: the previous fact's term in the same position and its text — consecutive facts
  // mostly share their predicate and provenance, often their object.
  static std::string_view TermText(const kg::Term& t, TraceWriter& w, TraceWriter::Last* last);

  static TraceStep FactStep(const kg::Statement& st, TraceWriter& w);

  // The deep step of a trace: the deep and wide parts' margins of logit(suitable).
  static TraceStep DeepStep(const ScoreBreakdown& b, TraceWriter& w);

  // The steps shared by every grasp of the request: its context facts, then the reject rule.
  std::vector<TraceStep> ContextSteps(const Scored& s, const RankRequest& request, TraceWriter& w) const;

  // One step per unfamiliar value, and the withheld rejection, in every reply that has them
  // (traced or not): "class 'mug' is unfamiliar: ...".
  void AddUnfamiliarSteps(const Scored& s, const RankRequest& request, TraceWriter& w, std::vector<TraceStep>* steps) const;

  // The reject rule as it applied, or as it was withheld for an unfamiliar context.
  static TraceStep RejectStep(const RankRequest& request, TraceWriter& w, bool withheld = false);

  // The most similar labelled grasps of the graph: same task and grasp affordance first, then
  // class and state; ties broken by descriptor distance, then by row.
  // The result lives in `search` until the next call.
  PrecedentSearch::Result& FindPrecedents(const ExampleSet& query, size_t row, PrecedentSearch* search) const;

  // The entry of `affordance_name` in search->by_affordance, made (its best precedents found)
  // the first time a request asks for it.
  PrecedentSearch::ByAffordance& ForAffordance(std::string_view affordance_name, PrecedentSearch* search) const;

  // What a trace takes from a precedent search's result: the count of suitable precedents and
  // the steps. Rank (not `full`): alike precedents (same text) become one step, "(xN)"
  // appended; the first one's context and grasp name it.
  void PrecedentSteps(PrecedentSearch::Result* found, bool full, TraceWriter& w) const;
  // A precedent row's sentence ("labelled suitable for pour (hot) on a mug, grasp on handle"),
  // written the first time a trace quotes the row and kept (the precedents do not change; at most
  // kMaxSentences kept).
  std::shared_ptr<const std::string> PrecedentSentence(size_t row) const;

  // A grasp compared with another of the same request (a contrastive explanation): the other's
  // row and the attribution of the path from its inputs to this grasp's (AttributeVersus).
  struct Versus {
    size_t row = 0;
    const Attribution* path = nullptr;
  };

  // Where the steps of a Rank trace come from (Trace fills it): [0, own_begin) its OOV steps,
  // [own_begin, tail_begin) the grasp's own (missing descriptors, site, its facts: they name the
  // grasp), [tail_begin, why_end) its why steps, [why_end, end) the wide, deep, part and
  // precedent steps, the deep one at `deep` (kNone: none); `site` its site phrase. `shareable`:
  // nothing was cut at RequestLimits::kMaxTraceSteps, the summary does not name the grasp and the
  // precedents are its affordance's (no descriptor): a grasp alike to it (TraceAlike) has the
  // same trace but for its own steps, its why steps and its deep step (SharedTrace).
  struct TraceShape {
    static constexpr size_t kNone = static_cast<size_t>(-1);
    size_t own_begin = 0, tail_begin = 0, why_end = 0, deep = kNone;
    std::string_view site;
    bool shareable = false;
  };

  // One grasp's trace from its score breakdown `b` and its attribution `a`, its strings written
  // by `w`. `full` (Explain): the context's facts and the reject rule included, every precedent
  // its own step. Otherwise (Rank): only the grasp's own steps. With `versus`: the contrast
  // steps of this grasp against that one.
  // `why`: the grasp's contrast and reason steps (WhySteps) when the caller has them already.
  // `shape` (not `full`): where its steps come from, for SharedTrace.
  ExplanationTrace Trace(const Scored& s, size_t row, const ScoreBreakdown& b, const Attribution& a,
                         const RankRequest& request, bool full, PrecedentSearch* search, TraceWriter& w,
                         const Versus* versus = nullptr, const std::vector<TraceStep>* why = nullptr,
                         TraceShape* shape = nullptr) const;
  // Whether row `row` (breakdown `b`) gets the same Rank trace as `like_row` (`like_b`), whose
  // TraceShape is shareable, but for its own steps, its why steps and its deep step: the same context and object, grasp affordance, material and site facts, no descriptor (the
  // precedents are the affordance's), and bit for bit the same breakdown as far as a trace reads
  // it but for the logits (which only the deep step reads: alike rows at different places of a
  // batch may differ in their last bits there, and not in their probabilities).
  static bool TraceAlike(const Scored& s, size_t row, const ScoreBreakdown& b, size_t like_row,
                         const ScoreBreakdown& like_b);
  // The Rank trace of `row` from `like`, the trace of a grasp TraceAlike to it (`like_b` its
  // breakdown): its steps but the grasp's own, its why steps (`why`, as Trace's) and the deep
  // step (when the logits differ), which are this row's (the same as Trace writes them).
  ExplanationTrace SharedTrace(const Scored& s, size_t row, const ScoreBreakdown& b, const ScoreBreakdown& like_b,
                               const ExplanationTrace& like, const TraceShape& shape,
                               const std::vector<TraceStep>& why, TraceWriter& w) const;
  // The grasp's own steps of a trace (they name it): its missing descriptors, (`full`: the
  // context's facts), its site step (when `site` is not empty) and its facts, each appended to `t`
  // while it has room.
  static void OwnSteps(const Scored& s, size_t row, const ScoreBreakdown& b, std::string_view site, bool full,
                       TraceWriter& w, ExplanationTrace* t);

  // An attribution group as the trace names it (attribution_trace.cc): the graph triple it
  // stands for and words a person can check ("side grasp", "the handle (grasp, ceramic): what it
  // affords", "height along the up axis 0.31").
  struct GroupText {
    std::string_view subject, predicate, object, words;
  };
  GroupText DescribeGroup(const InputAttribution& g, const ExampleSet& set, size_t row, TraceWriter& w) const;
  // SitePhrase from the grasp's walked site facts, or else from the graph's (a model that does
  // not read them walks none).
  std::string StoredSitePhrase(const GraspFeatures& grasp, const ObjectFeatures& object) const;
  // The `reason` steps: the log-odds against the baseline, then the `top` largest groups.
  void AttributionSteps(const ExampleSet& set, size_t row, const Attribution& a, size_t top, TraceWriter& w,
                        std::vector<TraceStep>* steps) const;
  // The `contrast` steps of `row` against `versus_row` from `path` (WideDeepModel::AttributeVersus
  // of the two): the difference of their log-odds, then the `top` groups that separate them
  // with their share of the difference.
  void ContrastSteps(const ExampleSet& set, size_t row, size_t versus_row, const Attribution& path, size_t top,
                     TraceWriter& w, std::vector<TraceStep>* steps) const;
  // A trace's why: ContrastSteps against `versus` (when given), then AttributionSteps (`full`:
  // kReasonSteps groups, else kRankReasonSteps).
  void WhySteps(const ExampleSet& set, size_t row, const Attribution& a, const Versus* versus, bool full, TraceWriter& w,
                std::vector<TraceStep>* steps) const;
  // Whether the words of `a`'s groups name the grasp itself (its node, its geometry or site), not
  // only its part, the context and the object: grasps with the same attribution, contrast and
  // part share their WhySteps only when this is false for both.
  static bool NamesTheGrasp(const Attribution& a, const GraspFeatures& grasp);

 private:
  mutable std::once_flag once_;
  mutable std::shared_ptr<const ExampleRows> precedents_;  // set once (once_)
  mutable std::unordered_map<std::string_view, int> context_ids_[4];  // task, class, state, grasp affordance -> id
  mutable std::vector<std::array<int, 3>> precedent_context_;        // per row: its task, class and state ids
  mutable std::vector<int> precedent_affordance_;                    // per row: its grasp affordance id (-1: none)
  // The precedents' sentences quoted so far, and each (task, class, state, grasp affordance) id
  // tuple's best rows (ForAffordance): what every traced request of the same context asks again.
  mutable std::mutex precedent_cache_mu_;
  mutable std::unordered_map<size_t, std::shared_ptr<const std::string>> sentences_;  // shared: no copy per trace
  mutable std::map<std::array<int, 4>, std::shared_ptr<const std::vector<uint32_t>>> best_precedents_;
  // WalkStored's walks by "object id\0task\0state", all of one commit of the store.
  static constexpr size_t kMaxStoredWalks = 32;
  mutable std::mutex walks_mu_;
  mutable std::unordered_map<std::string, std::shared_ptr<const StoredWalk>> walks_;
};

}  // namespace cage::embeddings
