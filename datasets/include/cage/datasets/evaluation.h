// Evaluation of grasp rankers on labelled contexts, reproducing the protocols of the CAGE paper
// (Liu, Daruna, Chernova, ICRA 2020) on an embeddings::ExampleSet (e.g. SG14000-R).
//
// Protocols (a context is (task, object, state); its grasps are ranked by p(suitable)):
//  - kContext ("context"): the (task, object) instances are split 70/30 at random; N seeded
//    splits. Both states of a (task, object) fall on the same side.
//  - kInstance ("instance"): for every (task, object class) cell, 30% of the class's objects
//    (rounded, at least one) are test instances for that task; N seeded splits.
//  - kClass ("class"): for every task, each object class is held out in turn. As the release's
//    code (DataReader.prepare_data_2), each (task, held-out class) is one split: it tests the
//    class's contexts of that task and trains on that task's contexts of the other classes
//    (ClassTraining::kSameTask, the default). ClassTraining::kAllTasks instead makes one split
//    per class, testing it on all tasks and training on the other classes under every task.
//    The protocol fixes the number of splits (tasks x classes, or classes).
//  - kClassAllTasks ("class-all"): the kAllTasks variant of kClass as a protocol of its own, so
//    that one run reports both variants.
//  - kTrainTest ("train-test"): train on one labelled set, test on another (a user's newly
//    labelled objects, see MergeTrainTest): SplitOptions::first_test_context separates them;
//    every split has the same sides and differs only in its seed (model, random baseline).
// Split k of a protocol uses std::mt19937_64(SplitSeed(seed, protocol, k)); the same seed is
// passed to the method (model initialisation, random baseline).
//
// Metrics per context: AP of suitable grasps ranked by p(suitable) (metrics.h; ties are one
// threshold), AP of unsuitable grasps ranked by p(not suitable) (negative AP), hit@1. Contexts
// without any suitable grasp: ContextRule::kSkip (the release's code: left out, the HEADLINE
// number) or ContextRule::kNeutralAsRelevant (the paper's text: neutral grasps count as the
// relevant ones, i.e. should rank above unsuitable ones; still skipped when there is none).
// Aggregation per split, as the release does: context protocol — mean over the split's test
// contexts; instance and class protocols — mean AP of the test contexts in each (task, class)
// cell, then mean over cells. Over splits: mean and sample std; paired two-sided t-test of
// every method against the best baseline (highest mean headline MAP among ca, ft, vf). A split
// whose test contexts have no suitable grasp at all has no headline MAP (SplitScore::contexts
// is 0, e.g. a class protocol cell such as cut:bowl): it is left out of the mean and the test.
//
//   EvalOptions options;  options.methods = {"wd", "ft", "vf", "ca"};
//   auto report = RunEvaluation(model_set, baseline_set, options);
//   std::cout << FormatReportTable(*report);
//
// Deterministic: the report depends only on the data and the options (not on jobs).
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

#include "cage/datasets/baselines.h"
#include "cage/datasets/metrics.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/kg/status.h"

namespace cage::datasets {

enum class Protocol { kContext = 0, kInstance = 1, kClass = 2, kClassAllTasks = 3, kTrainTest = 4 };
const char* ProtocolName(Protocol protocol);  // "context", "instance", "class", "class-all", "train-test"
// "context", "instance", "class", "class-all", "train-test", comma lists, or "all" (the first four).
StatusOr<std::vector<Protocol>> ParseProtocols(std::string_view text);
// True for the protocols that test object classes held out of training (kClass, kClassAllTasks).
bool IsClassProtocol(Protocol protocol);

enum class ContextRule { kSkip, kNeutralAsRelevant };

struct Split {
  std::vector<size_t> train_rows, test_rows;  // indices into ExampleSet::examples
  std::vector<size_t> test_contexts;          // indices into ExampleSet::contexts
  uint64_t seed = 0;
  std::string name;  // "3" (random splits), "pour:bowl" (class, same task), "bowl" (class, all tasks)
  std::string held_out_class;  // class protocols: the class tested
};

enum class ClassTraining { kSameTask, kAllTasks };
const char* ClassTrainingName(ClassTraining training);  // "same-task", "all-tasks"
StatusOr<ClassTraining> ParseClassTraining(std::string_view text);

struct SplitOptions {
  int splits = 10;           // ignored by kClass (the protocol fixes its splits)
  uint64_t seed = 2020;
  double test_fraction = 0.3;
  ClassTraining class_training = ClassTraining::kSameTask;  // kClass only
  // kTrainTest: contexts [0, first_test_context) train, the rest test (MergeTrainTest sets it).
  size_t first_test_context = 0;
};
uint64_t SplitSeed(uint64_t seed, Protocol protocol, int split);
StatusOr<std::vector<Split>> MakeSplits(const embeddings::ExampleSet& set, Protocol protocol,
                                        const SplitOptions& options);

// Method names: "wd" (full Wide&Deep), "no_head" (its network alone, without the class-agnostic
// head; not among the defaults), "wide" (wide only), "deep" (deep only), "no_state",
// "no_task", "no_pooling" (no part pooling), "no_dense" (no dense descriptors); baselines "ft",
// "vf", "ca".
bool IsBaseline(std::string_view method);
Status CheckMethodName(std::string_view method);
std::vector<std::string> AllMethods();

// Per-context metric values of one method on one split, aggregated as described above.
// A metric is defined only when at least one test context has one (its count > 0); an undefined
// metric reads 0 and is left out of the aggregates.
struct SplitScore {
  double map = 0;              // headline: positive MAP, ContextRule::kSkip
  double map_neutral = 0;      // positive MAP, ContextRule::kNeutralAsRelevant
  double negative_map = 0;     // unsuitable ranked by p(not suitable)
  double hit_at_1 = 0;         // over contexts with a suitable grasp
  size_t contexts = 0;         // test contexts with a headline AP (also counts hit@1)
  size_t neutral_contexts = 0;   // test contexts with a MAPn AP
  size_t negative_contexts = 0;  // test contexts with an unsuitable grasp
  // Calibration of p(suitable) as a probability of "suitable" over the split's test rows:
  // expected calibration error, 10 equal-width bins, |mean p - share suitable| weighted by the
  // bin's share of the rows.
  double ece = 0;
  // Share of the test contexts with a suitable grasp that the reject option would reject
  // (every p(suitable) below kRejectThreshold, the service's default).
  double false_rejection = 0;
  // Headline AP of every test context that has one (index into ExampleSet::contexts), in
  // split order: the pairs of the per-context paired test.
  std::vector<std::pair<size_t, double>> context_ap;
  // Headline MAP per object class of the test contexts (mean over the class's cells, aggregated
  // as `map`), classes in name order; classes without a headline AP are absent.
  std::vector<std::pair<std::string, double>> class_map;
};

// The reject threshold false rejections are counted at (RankRequest's default).
inline constexpr double kRejectThreshold = 0.01;

// Scores one split: `probabilities` has one row per split.test_rows entry (LabelColumn order).
SplitScore ScoreSplit(const embeddings::ExampleSet& set, const Split& split, Protocol protocol,
                      const Eigen::MatrixXd& probabilities);

struct MethodResult {
  std::string method;
  Protocol protocol = Protocol::kContext;
  std::vector<SplitScore> splits;
  MeanStd map, map_neutral, negative_map, hit_at_1;  // over the splits where each is defined
  MeanStd ece, false_rejection;                      // SplitScore's, over the splits with contexts
  TTestResult vs_best_baseline;  // on headline MAP, paired over splits with one; n = 0 for the best baseline itself
  // Paired over the test contexts instead (each context's AP under this method and under the
  // best baseline, every split's contexts pooled): many more pairs than splits, so it tests
  // whether a method ranks the same contexts better, not whether whole splits differ.
  TTestResult vs_best_baseline_contexts;
  // Headline MAP per object class (mean ± std over the splits that test the class).
  std::vector<std::pair<std::string, MeanStd>> class_map;
  // Nested selection (EvalOptions::candidates): the candidate chosen for each split ("" = none).
  std::vector<std::string> selected;
  double train_seconds = 0;      // summed over splits
};

// A Wide&Deep setting nested selection may choose.
struct ModelCandidate {
  std::string name;
  embeddings::ModelOptions options;
};

// The Wide&Deep options an evaluation starts from (`cage eval`'s preset, `cage.evaluate`'s):
// 24 splits x 7 Wide&Deep variants must train in well under a minute on two cores, so fewer
// epochs (30) with a larger step (0.01) and batch (128) and hidden widths 64-32, unlike the
// training defaults; the sweep behind these values is in docs/results.md.
embeddings::ModelOptions EvalPresetModelOptions();
// The settings nested selection chooses from (EvalOptions::candidates): `preset`, and `preset`
// reading the class-agnostic facts without the class ("transfer-no-class") and with the class
// replaced by out-of-vocabulary in half the rows ("transfer-class-oov"). Fixed before any
// evaluation ran; docs/results.md says why these.
std::vector<ModelCandidate> TransferCandidates(const embeddings::ModelOptions& preset);
// The dense features of the VF baseline: "grasp" (the whole grasp descriptor), "grasp+object"
// (and the object's scalars) or "all" (and its ESF); kInvalidArgument otherwise.
StatusOr<embeddings::FeatureOptions> VisualBaselineFeatures(std::string_view name);

struct EvalOptions {
  std::vector<Protocol> protocols = {Protocol::kContext, Protocol::kInstance, Protocol::kClass};
  std::vector<std::string> methods = AllMethods();
  SplitOptions split;
  int jobs = 2;                           // threads over (protocol, split) work items
  embeddings::ModelOptions model;         // Wide&Deep options; ablations are set per method
  VisualKnnOptions vf;                    // VF baseline
  // Nested selection: for every split of `nested_protocols`, each candidate is scored by
  // leave-one-class-out INSIDE the split's training rows (each training class held out in turn,
  // trained on the others, headline MAP as the class protocol aggregates it; folds without a
  // suitable grasp left out) and the best (ties: the earlier) becomes the split's Wide&Deep
  // setting; ablations apply on top of it. The splits of a class protocol that hold out the same
  // class (same-task: one per task) pool their inner folds into one choice, so the choice rests
  // on every task's folds rather than one cell's two training classes. The held-out rows are
  // never seen. Empty: `model` everywhere.
  std::vector<ModelCandidate> candidates;
  std::vector<Protocol> nested_protocols = {Protocol::kClass, Protocol::kClassAllTasks, Protocol::kTrainTest};
};

// What the test side of a train-test evaluation holds that training never saw, counted.
struct VocabularyGap {
  std::string field;                  // "object class", "task", "state", "part affordance", "part material"
  std::vector<std::string> values;    // unseen values, sorted
  size_t contexts = 0;                // test contexts that use any of them
};

struct EvalReport {
  std::vector<MethodResult> results;  // protocols x methods, in option order
  std::vector<std::pair<Protocol, std::string>> best_baseline;
  std::vector<std::pair<Protocol, std::vector<uint64_t>>> split_seeds;
  std::vector<std::pair<Protocol, std::vector<std::string>>> split_names;  // Split::name
  size_t examples = 0, contexts = 0;
  std::vector<VocabularyGap> vocabulary_gaps;  // train-test: unseen test vocabulary (MergeTrainTest)
  double seconds = 0;
  EvalOptions options;
  const MethodResult* Find(Protocol protocol, std::string_view method) const;
};

// One example set holding `train`'s contexts followed by `test`'s (objects, grasps and facts
// appended; test contexts named "test/<context>"), with `first_test_context` for
// SplitOptions and the test vocabulary the training side lacks. Both sets must use the same
// FeatureOptions (kInvalidArgument otherwise). An empty side is kInvalidArgument.
struct TrainTestSet {
  embeddings::ExampleSet set;
  size_t first_test_context = 0;
  std::vector<VocabularyGap> gaps;
};
StatusOr<TrainTestSet> MergeTrainTest(const embeddings::ExampleSet& train, const embeddings::ExampleSet& test);

// Called from worker threads (serialised by the runner) after each finished work item.
using EvalProgress = std::function<void(size_t done, size_t total, const std::string& note)>;

// `model_set` feeds the Wide&Deep variants and FT; `baseline_set` (same rows, may carry more dense
// features, e.g. the ESF) feeds VF. Both must come from the same graph (checked: same contexts
// and labels in the same order).
StatusOr<EvalReport> RunEvaluation(const embeddings::ExampleSet& model_set, const embeddings::ExampleSet& baseline_set,
                                   const EvalOptions& options, const EvalProgress& progress = {});

// Paper-like table: rows = methods, columns = protocols, "MAP ± std (p)"; then the secondary
// metrics. Plain text, fixed column widths.
std::string FormatReportTable(const EvalReport& report);
// Every number of the report (per split too) as JSON.
std::string ReportToJson(const EvalReport& report);
// Grouped bar chart: MAP per method per protocol with ± std error bars, standalone SVG.
std::string ReportToSvg(const EvalReport& report);

}  // namespace cage::datasets
