// cage::embeddings::WideDeepModel — the semantic grasp network of CAGE.
//
// Scores a (context, grasp) example with softmax(wide + deep) over the three labels
// {not suitable, neutral, suitable}:
//   wide: a linear model over one-hot task, object class, state, grasp affordance, grasp
//         material and the configured crosses (task x grasp affordance, ...);
//   deep: learned embeddings of task, state, class, grasp affordance and grasp material; each
//         part of the object encoded as relu(W [affordance emb; material emb] + b) and pooled
//         (mean or max, order-invariant, any number of parts) into an object embedding; the
//         standardised dense descriptors; all concatenated into an MLP (relu, dropout).
// Trained with softmax cross-entropy and Adam (lr 1e-3, betas 0.9/0.999, eps 1e-8) on
// mini-batches, 150 epochs by default, fully seeded: the same data, rows and options give
// bitwise-identical weights and scores.
//
// The vocabulary and the standardisation statistics come from the training rows only. Each
// categorical feature has an out-of-vocabulary entry (index 0) with its own embedding and wide
// weight, trained by replacing features with it at rate `oov_rate`; the breakdown of a score
// lists every OOV feature so a trace can flag it.
//
//   auto set = ExtractExamples(store);
//   auto model = WideDeepModel::Train(*set, train_rows, ModelOptions{}, &summary);
//   auto p = (*model)->Predict(*set, test_rows);      // rows x 3, columns as Label
//   (*model)->Save("model.cage");
//
// Thread safety: a trained / loaded model is immutable; Predict, Score and Explain are const and
// may run concurrently.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "cage/embeddings/attribution.h"
#include "cage/embeddings/class_agnostic.h"
#include "cage/embeddings/features.h"
#include "cage/kg/status.h"

namespace cage::embeddings {

// Column order of every probability matrix.
enum LabelColumn : int { kColNotSuitable = 0, kColNeutral = 1, kColSuitable = 2 };

enum class Pooling { kMean, kMax };

// Wide crosses (pairs of categorical features).
enum class Cross {
  kTaskXGraspAffordance,
  kStateXGraspAffordance,
  kTaskXClass,
  kTaskXState,
  kTaskXGraspMaterial,
  kClassXGraspAffordance,
  // Crosses over the class-agnostic grasp-site and shape facts (kg/grasp_semantics.h): what
  // transfers to an object class the model never saw.
  kTaskXRegion,
  kTaskXApproach,
  kTaskXProtrusion,
  kTaskXAlong,
  kStateXRegion,
  kStateXApproach,
  kStateXProtrusion,
  kShapeXApproach,
  kShapeXRegion,
  kContainmentXRegion,
  kTaskXShape,
  kTaskXContainment,
  kTaskXFootprint,
  kApproachXRegion,
};
const char* CrossName(Cross cross);  // "task_x_grasp_affordance", ...
// The cross named `name` (CrossName's spelling); kInvalidArgument listing the names otherwise.
StatusOr<Cross> ParseCross(std::string_view name);
// The crosses over the class-agnostic facts that ApplyTransfer adds.
std::vector<Cross> SemanticCrosses();
// A comma list of cross names; "semantic" stands for SemanticCrosses(), "none" for no cross.
// kInvalidArgument naming an unknown name.
StatusOr<std::vector<Cross>> ParseCrosses(std::string_view list);

struct ModelOptions {
  // Features the walk collects (recorded in the model so ranking walks the same way).
  FeatureOptions features;

  // ---- Architecture ----
  int embedding_dim = 8;          // per categorical feature
  int part_dim = 16;              // part encoder output = pooled object embedding size
  std::vector<int> hidden = {32, 16};  // MLP hidden layer widths (relu)
  double dropout = 0.1;           // after every hidden layer, training only
  Pooling pooling = Pooling::kMean;
  std::vector<Cross> crosses = {Cross::kTaskXGraspAffordance, Cross::kStateXGraspAffordance,
                                Cross::kTaskXClass, Cross::kTaskXState};

  // ---- Ablations ----
  bool wide_only = false;         // no deep part
  bool deep_only = false;         // no wide part
  bool no_state = false;          // state unused (wide, crosses and deep)
  bool no_task = false;           // task unused (wide, crosses and deep)
  bool no_part_pooling = false;   // no pooled part embedding in the deep input
  bool no_dense = false;          // no dense descriptors in the deep input

  // ---- Class-agnostic semantics (kg/grasp_semantics.h) ----
  // Use the grasp-site facts (approach, height region, protrusion, position along the long
  // axis) and the object's shape facts (upright shape, footprint, containment, size) as wide
  // one-hot features, in the crosses that name them and as one-hot deep inputs.
  bool grasp_semantics = false;
  // Add the grasp's site in the object's own frame (cage:siteGeometry: height, opening angle,
  // |along|, |across|, along the long axis) to the deep input, standardised like the
  // descriptors. Unlike the SG14000 relative position, whose vertical entry depends on the
  // object's proportions, each entry means the same for every class.
  bool site_geometry = false;
  // Invariant by construction to what is arbitrary in a frame: the grasp descriptor's relative
  // position (SG14000 entries 0-2, whose horizontal signs only say where the robot stood and
  // whose order follows the extents) is not read — its standardiser scales it to 0, which the
  // model file keeps, so a loaded model reports this from its standardiser — and the grasp's
  // site in the object's own frame (site_geometry, set with it) stands in: height along the up
  // axis, |along| and |across| the footprint's long axis, along towards the wide end. Mirroring
  // an object's horizontal axes changes none of the model's inputs (test
  // Invariance.MirroringTheHorizontalAxesKeepsTheRanking).
  bool invariant_geometry = false;
  // The network does not read the object's descriptor (its standardiser scales it to 0, which
  // the model file keeps) although the walk collects it — for the class-agnostic head. With 32
  // objects its six numbers name the object, and an unseen one's drive the deep part into
  // certainty (docs/results.md).
  bool ignore_object_descriptor = false;
  // Fit a ClassAgnosticHead (class_agnostic.h) beside the network, kept in the model file, and
  // score every row whose object class none of its training rows had with it: p(suitable) is the
  // head's (calibrated leave-one-class-out), the network's p(neutral) : p(not suitable) ratio
  // shares the rest. A class the model has no data for is not a class it can memorise.
  bool class_agnostic_head = false;
  ClassAgnosticOptions head;
  // The object class unused (wide, crosses and deep): the model must do without it.
  bool no_class = false;
  // Chance that the object class is replaced by out-of-vocabulary in a training row, on top of
  // oov_rate: a class the model never saw then looks like one it was trained to expect.
  double class_oov_rate = 0.0;

  // ---- Training ----
  int epochs = 150;
  // At least this many optimiser steps: a small training set gets more epochs (epochs is then
  // raised to ceil(min_steps / batches per epoch)), so that every split is trained about as long
  // whatever its size. 0 = epochs only.
  int min_steps = 0;
  double learning_rate = 1e-3;
  double beta1 = 0.9, beta2 = 0.999, epsilon = 1e-8;  // Adam
  int batch_size = 64;
  double weight_decay = 0.0;      // L2 on weights (not biases), added to the gradient
  double oov_rate = 0.02;         // chance a categorical feature is replaced by OOV in training
  uint64_t seed = 1;

  // Ok, or kInvalidArgument naming the bad field.
  Status Validate() const;
  // One line: "emb 8, parts 16 mean, hidden 32-16, dropout 0.1, crosses ..., ablation none".
  std::string Summary() const;
};

// Sets the option named by `ablation`: "none", "wide_only", "deep_only", "no_state", "no_task",
// "no_part_pooling", "no_dense", "no_class", "no_semantics", "no_head" (no class-agnostic head:
// the network alone) (also with dashes), or the
// evaluation's method name for it ("wd" = none, "wide", "deep", "no_pooling";
// datasets/evaluation.h). kInvalidArgument for other names.
Status ApplyAblation(std::string_view ablation, ModelOptions* options);

// The model that transfers to object classes it never saw (docs/results.md): reads the
// class-agnostic grasp-site and shape facts (grasp_semantics), the grasp's site in the object's
// own frame (site_geometry) and the semantic crosses; with `without_class` the object class is
// left out (no_class), otherwise it is replaced by out-of-vocabulary in half the training rows.
void ApplyTransfer(ModelOptions* options, bool without_class = true);

struct TrainSummary {
  size_t examples = 0;            // training rows
  size_t parameters = 0;
  int epochs = 0;
  std::vector<double> epoch_loss; // mean training cross-entropy per epoch
  double seconds = 0.0;           // the network: encoding the rows once and the epochs
  double build_seconds = 0.0;     // vocabularies, crosses and standardisation, before the epochs
  double head_seconds = 0.0;      // the class-agnostic head's fit (0 without a head)
  std::string ToString() const;   // multi-line report
};

// A warm start (WideDeepModel::ContinueTraining): a few epochs from a trained model's weights.
struct WarmStartOptions {
  int epochs = 3;
  double learning_rate = 1e-3;  // Adam, with fresh moments
  uint64_t seed = 1;            // shuffling, dropout and OOV replacement
};

// Called after every epoch (1-based) with the epoch's mean loss.
using EpochCallback = std::function<void(int epoch, double loss)>;

// One wide term: a feature (or cross) active for the example and its contribution to
// logit(suitable) minus the mean of the other two logits.
// `feature` is a view into the model's table of names: valid as long as the model.
struct WideTerm {
  std::string_view feature;  // "task=pour", "task×grasp_affordance=pour×handle"
  double weight = 0.0;
  bool oov = false;     // the feature's value is out of vocabulary (OOV weight used)
};

// Effect of leaving one part out of the pooling. The names are views into the explained set's
// PartFeature strings: valid as long as the set.
struct PartEffect {
  std::string_view part, affordance, material;
  double p_suitable_without = 0.0;
  double delta = 0.0;   // p(suitable) with all parts minus without this part
};

struct ScoreBreakdown {
  Eigen::Vector3d probabilities = Eigen::Vector3d::Zero();  // LabelColumn order
  Eigen::Vector3d wide_logits = Eigen::Vector3d::Zero();
  Eigen::Vector3d deep_logits = Eigen::Vector3d::Zero();
  std::vector<WideTerm> wide_terms;  // largest |weight| first
  std::vector<PartEffect> parts;     // largest delta first (empty with no_part_pooling / wide_only)
  std::vector<std::string> oov;      // "task=unscrew", ... features not in the vocabulary
  std::vector<std::string> missing;  // "grasp descriptor", ... dense inputs replaced by the mean
  // The class is out of the vocabulary and the class-agnostic head scored the row:
  // probabilities(kColSuitable) is the head's; the network's own is network_suitable (the wide
  // terms, logits and part effects are the network's).
  bool class_agnostic = false;
  double network_suitable = 0.0;
};

// A forward pass over every row of a set, kept so that explaining some of those rows reuses the
// rows' encoding and logits instead of computing them again (WideDeepModel::Score, then
// Explain). It refers to neither the model nor the set: pass both again to Explain.
class ScoredBatch {
 public:
  ScoredBatch();
  ScoredBatch(ScoredBatch&&) noexcept;
  ScoredBatch& operator=(ScoredBatch&&) noexcept;
  ~ScoredBatch();

  // set.size() x 3 probabilities (LabelColumn order).
  const Eigen::MatrixXd& probabilities() const { return probabilities_; }

  class Impl;

 private:
  friend class WideDeepModel;
  Eigen::MatrixXd probabilities_;
  std::unique_ptr<Impl> impl_;
};

class WideDeepModel {
 public:
  // Trains on `rows` of `set` (indices into set.examples; duplicates allowed). The feature
  // options of the set are recorded in the model (options.features is overwritten by
  // set.options). Errors: invalid options, no rows, a row out of range, inconsistent dense
  // sizes -> kInvalidArgument.
  // `fitted_head`: a class-agnostic head already fitted on exactly `rows` of `set` with
  // options.head, used instead of fitting another (the evaluation shares one across the methods
  // of a split); kInvalidArgument when its options differ.
  static StatusOr<std::unique_ptr<WideDeepModel>> Train(const ExampleSet& set,
                                                        std::span<const size_t> rows,
                                                        const ModelOptions& options,
                                                        TrainSummary* summary = nullptr,
                                                        const EpochCallback& on_epoch = {},
                                                        const ClassAgnosticHead* fitted_head = nullptr);
  // Trains on every example of the set.
  static StatusOr<std::unique_ptr<WideDeepModel>> Train(const ExampleSet& set,
                                                        const ModelOptions& options,
                                                        TrainSummary* summary = nullptr,
                                                        const EpochCallback& on_epoch = {});

  // Warm start (`cage serve --retrain-*`): a copy of `from` — vocabulary, standardisation,
  // crosses, options and weights — trained further on `rows` of `set` for warm.epochs epochs
  // (fresh Adam moments, warm.learning_rate); `from` is unchanged. The vocabulary is not
  // rebuilt: a task, state or class `from` never saw stays out-of-vocabulary until a full
  // Train. `set` should be extracted with from.features(). Errors as Train (kInvalidArgument
  // for epochs < 1, a learning rate <= 0, no rows, a row out of range).
  static StatusOr<std::unique_ptr<WideDeepModel>> ContinueTraining(const WideDeepModel& from, const ExampleSet& set,
                                                                   std::span<const size_t> rows,
                                                                   const WarmStartOptions& warm,
                                                                   TrainSummary* summary = nullptr);

  // rows x 3 probabilities (LabelColumn order). Dense descriptors of the wrong size ->
  // kInvalidArgument; missing or non-finite ones are replaced by the training mean.
  StatusOr<Eigen::MatrixXd> Predict(const ExampleSet& set, std::span<const size_t> rows) const;
  StatusOr<Eigen::MatrixXd> Predict(const ExampleSet& set) const;  // all rows

  // Predict(set) that keeps what Explain reuses. Errors as Predict.
  StatusOr<ScoredBatch> Score(const ExampleSet& set) const;

  // The scores of `rows` (indices into the set) taken apart: wide terms, deep logits,
  // leave-one-part-out effects, OOV features. `scored` must be Score(set) of this model: the
  // rows' probabilities, logits and encoded inputs are read from it, and the leave-one-part-out
  // variants of all the rows go through the network as one batch. Breakdowns in `rows` order.
  // A row out of range or a `scored` of another set size -> kInvalidArgument.
  StatusOr<std::vector<ScoreBreakdown>> Explain(const ExampleSet& set, const ScoredBatch& scored,
                                                std::span<const size_t> rows,
                                                size_t max_wide_terms = 8) const;
  // The same into `out`, whose elements' storage is reused: a caller that explains often and
  // keeps one vector (per thread) allocates nothing for the breakdowns after the first call.
  // On an error `out` holds nothing usable.
  Status Explain(const ExampleSet& set, const ScoredBatch& scored, std::span<const size_t> rows,
                 size_t max_wide_terms, std::vector<ScoreBreakdown>* out) const;
  // One row, scored on its own.
  StatusOr<ScoreBreakdown> Explain(const ExampleSet& set, size_t row, size_t max_wide_terms = 8) const;

  // Exact attributions of each row's log-odds of p(suitable) to named input groups
  // (attribution.h: the groups, the baseline, the method and its guarantee), from `scored`
  // (Score(set) of this model) as Explain reads it. Into `out`, in `rows` order, its elements'
  // storage reused. Errors as Explain.
  Status Attribute(const ExampleSet& set, const ScoredBatch& scored, std::span<const size_t> rows,
                   std::vector<Attribution>* out) const;
  // Why `row` and not `versus` (rows of one object): the attribution of row's inputs against
  // versus's as the baseline, exact (attribution.h); the groups' values sum to
  // out->logit - out->baseline_logit = F(row) - F(versus), groups equal in both are left out,
  // out->versus_values[i] is group i's value in `versus`. Rows the class-agnostic head scored:
  // the differences of its terms. kInvalidArgument for a row out of range or rows of two objects.
  Status AttributeVersus(const ExampleSet& set, const ScoredBatch& scored, size_t row, size_t versus,
                         Attribution* out) const;
  // The probabilities (LabelColumn order) of `row` with the groups of `attribution` (Attribute of
  // that row) moved towards the baseline: group i's input is baseline + keep[i] x (input -
  // baseline); keep all 1 gives the row's own probabilities (in double), all 0 the baseline's.
  // kInvalidArgument when keep's size is not the number of groups, or a row out of range.
  StatusOr<Eigen::Vector3d> ProbabilitiesKeeping(const ExampleSet& set, const ScoredBatch& scored, size_t row,
                                                 const Attribution& attribution, std::span<const double> keep) const;

  // Versioned binary model file (magic, version, options, vocabulary, standardisation, weights,
  // FNV-1a checksum). Load fails with kDataLoss (truncated / corrupt / checksum), kParseError
  // (not a model file) or kFailedPrecondition (other format version), naming the file.
  Status Save(const std::string& path) const;
  static StatusOr<std::unique_ptr<WideDeepModel>> Load(const std::string& path);
  std::string Serialize() const;
  static StatusOr<std::unique_ptr<WideDeepModel>> Deserialize(std::string_view bytes);

  const ModelOptions& options() const;
  const FeatureOptions& features() const { return options().features; }
  // True when the model's vocabulary for `field` ("task", "state", "class", "affordance",
  // "material", or a semantic field: "approach", "region", "protrusion", "along", "shape",
  // "footprint", "containment", "size") contains `value` (a local name).
  bool InVocabulary(std::string_view field, std::string_view value) const;
  size_t parameter_count() const;
  // The class-agnostic head (ModelOptions::class_agnostic_head), nullptr when the model has none.
  const ClassAgnosticHead* class_agnostic_head() const;

  ~WideDeepModel();
  class Impl;

 private:
  explicit WideDeepModel(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace cage::embeddings
