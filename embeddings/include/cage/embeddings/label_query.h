// cage::embeddings label queries — which grasps of a context an operator should label so that the
// model learns most from the fewest labels (`cage ask`, the service's ask request, the few-shot
// protocol of `cage eval`).
//
//   LabelQueryOptions ask{.count = 3};
//   auto reply = AskForLabels(store, ranker, request, ask);   // request: object id, task, state
//   for (const RankedGrasp& g : reply->grasps) ...            // most informative first
//
// The criterion (LabelCriterion):
//  - kEntropy ("entropy"): uncertainty sampling on the predictive entropy of the model's 3-way
//    softmax, H = -sum p log p (nats, at most ln 3).
//  - kSuitable ("suitable"): uncertainty about the one outcome the ranking orders by — the
//    binary entropy of p(suitable) (at most ln 2, at p = 0.5). A grasp split between neutral and
//    not suitable has a high 3-way entropy but nothing to teach the ranking.
//  - kDiverse ("diverse", the default): kSuitable's uncertainty, picked greedily so that the asked
//    grasps are not near-duplicates of each other or of grasps labelled already: each next pick
//    maximises U x (1 - e(d)) x (1 - e(d')), e(d) = exp(-d^2 / 2 r^2), d the distance from the
//    candidate's grasp site to the nearest grasp labelled in this context or picked already, d'
//    to the nearest labelled in another context of the object (the model learns where a grasp
//    sits from every task's label of it: on SG14000-R counting those at half weight made the
//    asked labels no better than random ones, docs/results.md "Few-shot"), in standard
//    deviations of the grasps' sites per entry, r = `radius`. Three uncertain grasps on three
//    parts teach the model three things, two side by side on a handle one. Equal scores (every
//    grasp labelled for another task: all 0) go to the more uncertain. Without sites (no
//    cage:siteGeometry and no grasp descriptor) e = 0 and the pick is kSuitable's.
//  - kDiverseTask ("diverse-task"): kDiverse with d' over the grasps labelled in the object's
//    contexts of the same task only (its other states): a grasp labelled under another task
//    still has its suitability for this one to teach. Callers pass those as `elsewhere`
//    (ContextLabels::same_task; AskForLabels does).
//  - kChange ("change"): expected model change. The retrained model moves its p(suitable) of a
//    grasp j towards a taught label y of grasp i as far as it transfers what it learns between
//    their sites; approximated by a kernel w(i, j) = exp(-d^2 / 2 h^2) over the standardised
//    site distance d (h: the median distance between the context's grasps, the median
//    heuristic; w(i, i) = 1), the expected change is
//        C(i) = sum_j w(i, j) r_j E_{y ~ p_i}|y - p_j| = sum_j w(i, j) r_j (p_i (1 - p_j) + (1 - p_i) p_j)
//    over the context's unlabelled grasps j (i itself included: its own uncertainty 2 p (1 - p)),
//    r_j = prod over the grasps l labelled in the context or picked already of (1 - w(j, l)):
//    what is still unknown about j. Picked greedily (each pick shrinks r around it), so a batch
//    covers distinct sites and favours uncertain grasps whose neighbours are uncertain too or
//    predicted the other way. Binary (suitable or not: what the ranking orders by). `radius` is
//    not used. Without sites: w = identity, C(i) = 2 p_i (1 - p_i), kSuitable's order.
//  - kFacts ("facts"): kSuitable's uncertainty times the share of the grasp's site facts (its
//    part's kind, approach, height region, protrusion, position along the axis) the context's
//    labels have not taught yet: U x mean over its facts f of 1 / (1 + n_f), n_f the grasps
//    labelled in the context or picked already that share f. The model's wide crosses (task x
//    region, ...) learn from a label only through the facts it carries: a label on facts not yet
//    taught changes more of them. Picked greedily (n_f counts the picks). Without facts: U.
//  - kSpread ("spread"): no model at all — coverage of the grasp sites. The first pick, with
//    nothing known, is the most typical grasp (the largest sum of e(d) to the context's other
//    candidates: many grasps sit near it); each next pick is the candidate whose site is farthest
//    from every grasp known — labelled in the context, picked already, or labelled in the
//    object's contexts of the same task (`elsewhere` as for kDiverseTask) — greedy k-centre.
//    Value: that distance (sd; 0 for a pick made with nothing known). Rationale: the model's
//    probabilities on a class it never saw are not trustworthy, so criteria built on them ask
//    where it is wrong about being unsure; random labels do well because they spread; this
//    spreads on purpose. Without sites: the candidates' order.
//  - kLikely ("likely"): kDiverseTask with p(suitable) in place of the uncertainty (ask where the
//    model expects a suitable grasp: suitable grasps are rare, and a false one at the top costs a
//    ranking most).
//  - kCover ("cover"): no model either — greedy facility location over the grasp sites. Known
//    grasps (labelled in the context, labelled in the object's contexts of the same task, picked
//    already) cover each candidate j by c_j = max e(d) over them; each pick maximises the coverage
//    it adds to the OTHER candidates, sum_j max(0, e(d_ij) - c_j) (its value), so the first pick is
//    kSpread's (the most typical grasp) and the next ones cover dense regions not yet covered
//    instead of kSpread's outliers; equal gains (nothing left to cover) go to the farthest grasp,
//    as kSpread. Rationale (docs/results.md "Few-shot", the label-value diagnostic of `cage eval
//    --protocol few-shot --ask-values`): what a single label teaches the warm-retrained model is
//    predicted by no model's probabilities on a class it never saw (correlation with the gain
//    about 0), weakly by how typical its site is (+0.09 in each of the four classes) and against
//    the farthest picks (extreme heights, -0.11).
//  - kBatch ("batch"): class-level batch selection (BADGE's k-means++ seeding, Ash et al. 2020,
//    over the grasp sites instead of gradient embeddings), seeded: the few-shot protocol asks for
//    every context of a held-out class at once (PickLabelsJointly), since the warm-retrained
//    network learns the class from all its contexts' labels together and one rule applied in each
//    context alone gives it a biased sample. Each pick is drawn among the candidates of the
//    contexts still asking with probability proportional to D^2, D the distance to the nearest
//    known grasp of the class — labelled or picked, in this context (the site distance d, sd) or
//    in another one (sqrt(d^2 + r^2), r = `radius`: the same site under another task or state is
//    a different question but not an unrelated one); candidates nothing is known about (no site,
//    or nothing known yet) first, uniformly. Value: D (0 with nothing known). In PickLabels (one
//    context, `cage ask`): `elsewhere` (every other context of the object) is the other contexts.
//  - kImportance ("importance"): importance-weighted asking (IWAL, Beygelzimer et al. 2009):
//    each pick drawn (seeded) from the candidates left with q_i = 1/2m + 1/2 s_i / sum s, s_i the
//    site density kSpread's first pick maximises (sum of e(d) to the context's other candidates),
//    m the candidates left; the pick's `weight` is (1/m) / q_i, what makes the taught sample a
//    uniform one in expectation when the learner weights each label by it (the few-shot protocol
//    scales the taught row's repeats by it, normalised to mean 1 over the taught rows; `cage
//    serve --retrain` does not weight). Value: q_i.
//  - kDistinct ("distinct"): no model, no draw — class-level coverage of (grasp, task) pairs. The
//    few-shot protocol asks for every context of the held-out class at once (PickLabelsJointly),
//    in rounds (one pick per context still asking per round, contexts in order); each pick is the
//    candidate whose grasp has the fewest labels known under its context's task in the object's
//    contexts (any state), then the fewest under any task, then the most typical site of its
//    context (kSpread's density), then the earlier. Rationale (docs/results.md "Few-shot", the
//    taught-sample composition): spread and cover teach every task of an object the same one or
//    two typical grasps (10% of its grasps at k = 1, random labels 52%); cover counting every
//    context's labels reaches 70% at k = 1 but at k = 3 re-teaches a grasp under the same task in
//    another state (24% of its labels, random 8%). In PickLabels (one context, `cage ask`):
//    `elsewhere` (every other context of the object) counts as labelled under this task, since
//    AskForLabels' rows carry the request's task. Value: the labels its grasp had under any task.
// Measured on SG14000-R (`cage eval --protocol few-shot --ask-choose ...`, docs/results.md
// "Few-shot", paired protocol: both strategies scored on the grasps neither taught): over seeds
// 2020-2024 no criterion's asked labels beat random ones at k = 1 or k = 3 (cover, with five warm
// retrainings per arm: -0.003 and -0.004 MAP, mean over the seeds), and why is measured there:
// on a class it never saw, neither the class-agnostic head the criteria read at k = 0 nor the
// network that then learns ranks a context's grasps much better than chance (within-context AUC
// 0.58 and 0.55), so no uncertainty points at the labels that teach most — those are the ones
// that surprise the network (|y - p|), which only the label itself tells. Class-level asking
// (batch, distinct) and importance weighting (importance) do not change that when the criterion
// is chosen on the training classes; distinct alone is ahead at k = 3 at every seed (+0.009 MAP),
// but it was designed from a diagnostic on the same held-out classes. The default stays diverse
// (the wire's "" means diverse).
// Grasps that already carry a label in the context itself are never asked for. Ties keep the
// candidates' order. Deterministic (batch and importance: for a given LabelQueryOptions::seed).
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "cage/embeddings/features.h"
#include "cage/embeddings/reply.h"
#include "cage/embeddings/request.h"
#include "cage/embeddings/request_validation.h"
#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"

namespace cage::embeddings {

class Ranker;

enum class LabelCriterion {
  kEntropy, kSuitable, kDiverse, kChange, kFacts, kDiverseTask, kLikely, kSpread, kCover, kBatch, kImportance,
  kDistinct
};
// "entropy", "suitable", "diverse", "change", "facts", "diverse-task", "likely", "spread", "cover",
// "batch", "importance", "distinct"
const char* LabelCriterionName(LabelCriterion criterion);
// Whether the criterion's `elsewhere` grasps are those labelled in the object's contexts of the
// same task only (ContextLabels::same_task) rather than in all its other contexts.
bool CountsSameTaskOnly(LabelCriterion criterion);
// One of those names ("" = the default, diverse); kInvalidArgument otherwise.
StatusOr<LabelCriterion> ParseLabelCriterion(std::string_view text);

struct LabelQueryOptions {
  int count = 3;                                  // grasps asked for, 1 to RequestLimits::kMaxGrasps
  LabelCriterion criterion = LabelCriterion::kDiverse;
  double radius = 1.0;                            // kDiverse: standard deviations of the grasp site
  uint64_t seed = 0;                              // kBatch, kImportance: their draws
  // Ok, or kInvalidArgument (count < 1, radius not > 0) / kOutOfRange (count above the limit).
  Status Validate() const;
};

// One grasp asked for.
struct LabelPick {
  size_t candidate = 0;   // index into the `candidates` given to PickLabels
  double score = 0.0;     // the criterion's value when it was picked
  double entropy = 0.0;   // 3-way predictive entropy, nats
  double nearest = -1.0;  // distance to the nearest picked or labelled grasp (sd); -1 = none
  double weight = 1.0;    // kImportance: the weight its label should carry when taught; 1 otherwise
};

// Predictive entropy of one row of probabilities (LabelColumn order; nats; 0 * log 0 = 0).
double PredictiveEntropy(const Eigen::Ref<const Eigen::RowVector3d>& p);
// Binary entropy of p(suitable) (nats; 0 at 0, 1 and for a non-number).
double SuitableEntropy(double p_suitable);

// The up to options.count candidates to ask for, best first. `candidates` are rows of `set` (the
// grasps that may be asked for, one context), `p` their probabilities (candidates.size() x 3,
// LabelColumn order), `labelled` rows of `set` labelled in this context and `elsewhere` rows
// labelled in the object's other contexts (kDiverse's distances only). @pre options.Validate()
// is ok, p.rows() == candidates.size().
std::vector<LabelPick> PickLabels(const ExampleSet& set, std::span<const size_t> candidates, const Eigen::MatrixXd& p,
                                  std::span<const size_t> labelled, std::span<const size_t> elsewhere,
                                  const LabelQueryOptions& options);

// One context of a joint ask (PickLabelsJointly): the rows that may be asked for, the rows
// labelled in it, how many to pick (0: none; its labels still count as known).
struct AskGroup {
  std::vector<size_t> candidates, labelled;
  int count = 0;
};
// kBatch or kDistinct over several contexts at once (a held-out class's, in the few-shot
// protocol): per group, its up to `count` picks (`candidate` indexes its candidates), in the order
// picked; `known` rows are labelled in contexts not in `groups`. kBatch's sites standardised over
// every row given. Any other criterion of `options` is taken as kBatch; radius and seed are read.
std::vector<std::vector<LabelPick>> PickLabelsJointly(const ExampleSet& set, std::span<const AskGroup> groups,
                                                      std::span<const size_t> known, const LabelQueryOptions& options);

// The grasps (compact node names, sorted) the store holds labels for: in the request's context
// (its object id, task and state) and in the object's other contexts. Empty without an object id.
struct ContextLabels {
  std::vector<std::string> here, elsewhere;
  std::vector<std::string> same_task;  // of elsewhere: labelled in the object's contexts of the request's task
};
ContextLabels LabelledGraspsOf(const kg::TripleStore& store, const RankRequest& request);

// `cage ask`: the request's candidates (its grasps, or the object's stored grasps when it names
// an object and no grasps) scored by `ranker` (Ranker::Rank: the same validation and typed errors
// — kInvalidArgument / kOutOfRange naming the field, kNotFound for an unknown object, task, state
// or vocabulary), minus the grasps already labelled in the context, picked by PickLabels. The
// reply is a RankReply: its grasps are the asked ones, best first (rank 1..), with the model's
// probabilities and poses, and each trace holds one step of kind "ask" (weight = the criterion's
// value; text: entropy, distance to the nearest, the probabilities) and its summary line; its
// context steps are the ranking's (e.g. "unfamiliar"). Fewer than `count` grasps when fewer are
// unlabelled (none: an empty list). Invalid options are kInvalidArgument / kOutOfRange.
// Reads the store: the caller holds what keeps it from changing (LockForReading) if others write.
// The request is validated once (ValidateRankRequest's errors); a server that validated it as
// it took it passes the ValidRankRequest.
StatusOr<RankReply> AskForLabels(const kg::TripleStore& store, const Ranker& ranker, const RankRequest& request,
                                 const LabelQueryOptions& options);
StatusOr<RankReply> AskForLabels(const kg::TripleStore& store, const Ranker& ranker, const ValidRankRequest& request,
                                 const LabelQueryOptions& options);

}  // namespace cage::embeddings
