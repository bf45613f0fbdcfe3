// The few-shot protocol of `cage eval --protocol few-shot`: how fast a class the model never saw is
// learnt from a few taught labels, and whether the labels `cage ask` chooses teach more than
// labels chosen at random.
//
// For every object class (the class-all splits of evaluation.h: the class held out under every
// task, the model trained on the other classes), for k in `shots` (ascending, e.g. 0, 1, 3, 5)
// and for each strategy:
//  - "ask": in every held-out context, the grasps embeddings::PickLabels names from the model of
//    the previous k (k = 0: the model trained without the class), added to those asked before
//    until the context has k labels;
//  - "random": k grasps of the context drawn without replacement (seeded by the split's seed and
//    the context; the k = 3 draw contains the k = 1 one);
// the labels are taught — their rows added to the training rows, each `taught_weight` times — and
// the model trained without the class is warm-retrained on them (WideDeepModel::ContinueTraining,
// as `cage serve --retrain` does). Scored, with the headline MAP (evaluation.h's class-all
// aggregation: mean over the class's (task, class) cells; a context without a suitable grasp
// among the scored ones drops out):
//  - paired (the comparison): at each k, both strategies' models on the same grasps, those of
//    the held-out contexts that NEITHER strategy taught at that k; with a paired t-test over the
//    contexts of the AP difference, per class and pooled over the classes. (Not a fixed
//    evaluation half of each context: that would leave only half the grasps askable, unlike
//    `cage ask`, and half of a context's two or three suitable grasps to score.)
//  - unpaired (kept for comparison with earlier figures): each strategy on the grasps IT did not
//    teach. Those sets differ, and which grasps a strategy teaches changes the share of suitable
//    ones left (teaching a suitable grasp lowers the MAP of the rest, whatever the model learnt).
// k = 0 is the class-all protocol's number for that class (both ways). Each k also records which
// scores the class, the class-agnostic head or the network (FewShotClass::scored_by_head: on
// SG14000-R the head at k = 0, the network from k = 1 on). RunLabelValues is the diagnostic of
// what any criterion could gain: each single label's worth to the warm-retrained model.
//
//   FewShotOptions options;  options.model = EvalPresetModelOptions();
//   auto report = RunFewShot(set, options);
//   std::cout << FormatFewShotTable(*report);
//
// Deterministic: the report depends only on the data and the options (not on jobs).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "cage/datasets/evaluation.h"
#include "cage/datasets/metrics.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/label_query.h"
#include "cage/embeddings/model.h"
#include "cage/kg/status.h"

namespace cage::datasets {

struct FewShotOptions {
  std::vector<int> shots = {0, 1, 3, 5};  // labels per held-out context, ascending, 0 to 20
  embeddings::ModelOptions model;         // the model trained without the class (seed = split seed)
  embeddings::WarmStartOptions warm{.epochs = 3, .learning_rate = 3e-3};  // seed = split seed; lr: docs/results.md "Few-shot"
  int taught_weight = 20;                 // times a taught row is repeated (cage serve's default)
  // Warm retrainings per (strategy, k), seeded split seed + r: scores (MAP, each context's AP)
  // are their mean, and the next ask reads their mean probabilities. 1 = the single retraining
  // `cage serve` does. One retraining's seed moves a strategy's MAP by about ±0.01 with the
  // taught labels fixed (docs/results.md "Few-shot"), as much as the strategies differ, and the
  // per-context t-test does not see that noise (every context shares the arm's model): more
  // repeats measure the expected MAP of a retraining, the quantity the comparison is about.
  int warm_repeats = 1;
  embeddings::LabelQueryOptions ask;      // criterion and radius (count: set per step)
  // Non-empty: the criterion is chosen per held-out class among these, on the training classes
  // alone (nested: each training class held out in turn from the other training classes, the
  // protocol run with every criterion, the best mean paired gain over random, asked minus random
  // MAP over k > 0, wins; ask.criterion is then unused). The held-out class never takes part in
  // its choice.
  std::vector<embeddings::LabelCriterion> choose_from;
  uint64_t seed = 2020;                   // split seeds as class-all's (SplitSeed)
  int jobs = 2;                           // threads over the held-out classes
  // Ok, or kInvalidArgument naming the bad field.
  Status Validate() const;
};

// Both strategies at one k scored on the same grasps: those of the held-out contexts that
// NEITHER taught at that k (the paired comparison; the unpaired one scores each strategy on the
// grasps it did not teach, so the two score different grasps, and which grasps a strategy
// teaches changes the share of suitable ones left).
struct FewShotPaired {
  double ask_map = 0, random_map = 0;         // headline MAP (class-all aggregation)
  size_t contexts = 0;                        // contexts with a suitable grasp among those grasps
  std::vector<double> ask_ap, random_ap;      // their APs, context for context
  TTestResult test;                           // paired t-test of ask_ap - random_ap (over contexts)
};

// One held-out class.
struct FewShotClass {
  std::string held_out_class;
  uint64_t seed = 0;
  size_t contexts = 0;               // held-out contexts
  std::vector<double> ask_map;       // per shots entry, unpaired: each on the grasps it did not teach
  std::vector<double> random_map;    // per shots entry, unpaired
  std::vector<FewShotPaired> paired;  // per shots entry: both on the grasps neither taught
  std::vector<size_t> ask_contexts, random_contexts;  // contexts scored (with a suitable grasp left)
  std::string criterion;             // the asked strategy's (chosen, with choose_from)
  std::vector<double> choice_scores;  // choose_from: each criterion's mean paired gain over random on the training classes
  // Per shots entry: whether the asked strategy's model scored the class's grasps with its
  // class-agnostic head (the class "unfamiliar": fewer than min_class_contexts labelled contexts)
  // rather than with the network; the random strategy's models switch at the same k.
  std::vector<bool> scored_by_head;
  double seconds = 0;
};

struct FewShotReport {
  FewShotOptions options;
  std::vector<FewShotClass> classes;  // class name order
  std::vector<double> ask_mean, random_mean;  // unpaired, mean over the classes, per shots entry
  // Per shots entry: MAPs the mean over the classes' paired MAPs, APs and test pooled over
  // every class's contexts.
  std::vector<FewShotPaired> paired_mean;
  double seconds = 0;
};

// Errors: invalid options, no class to hold out (evaluation.h's MakeSplits), training's errors.
StatusOr<FewShotReport> RunFewShot(const embeddings::ExampleSet& set, const FewShotOptions& options,
                                   const EvalProgress& progress = {});

// What one label is worth at k = 1, a diagnostic of what any asking criterion could gain (and
// why one does or does not): per held-out class, for each grasp position t of the contexts, every
// held-out context is taught its t-th grasp (one label per context, as k = 1 teaches), the model
// trained without the class is warm-retrained as RunFewShot does, and each context's AP on its
// OTHER grasps is compared with the untaught model's AP on those same grasps. The mean over t of a
// context's gains is what a random label gains in expectation; the best one what an oracle could.
struct LabelValue {
  std::string held_out_class;
  size_t context = 0;        // index into ExampleSet::contexts
  size_t row = 0;            // the taught row
  int label = 0;             // its label (kg::vocab: -1, 0, 1)
  double p_suitable = 0;     // the untaught model's p(suitable): what the criteria read
  double p_network = 0;      // its network's own p(suitable) (= p_suitable where `head` is false)
  bool head = false;         // the untaught model scored the row with its class-agnostic head
  bool head_after = false;   // the retrained model scores the context's other rows with its head
  double ap_before = 0, ap_after = 0;  // headline AP on the context's other grasps (NaN: no suitable one)
  // Per criterion of `criteria`: the row's place in its order of the context's grasps, asked with
  // nothing labelled (0 = its first pick, the one it asks for at k = 1).
  std::vector<int> rank_by;
};
// Errors: as RunFewShot's.
StatusOr<std::vector<LabelValue>> RunLabelValues(const embeddings::ExampleSet& set, const FewShotOptions& options,
                                                 const std::vector<embeddings::LabelCriterion>& criteria);
// One JSON object per line, every field.
std::string LabelValuesToJsonLines(const embeddings::ExampleSet& set, const std::vector<LabelValue>& values);

// Plain-text table: per class and mean, one column per (k, strategy).
std::string FormatFewShotTable(const FewShotReport& report);
// Every number as JSON.
std::string FewShotToJson(const FewShotReport& report);

}  // namespace cage::datasets
