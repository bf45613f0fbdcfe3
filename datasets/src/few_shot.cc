// The few-shot protocol (cage/datasets/few_shot.h): per held-out class, labels taught in every
// held-out context — asked for (embeddings::PickLabels) or drawn at random — a warm retraining, and
// the MAP of the grasps not taught.
#include "cage/datasets/few_shot.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <initializer_list>
#include <limits>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <numeric>
#include <random>
#include <set>
#include <sstream>
#include <thread>

#include "cage/embeddings/class_agnostic.h"
#include "cage/kg/hash.h"

namespace cage::datasets {

using embeddings::ExampleSet;

Status FewShotOptions::Validate() const {
  if (shots.empty()) return InvalidArgumentError("shots: empty");
  for (size_t i = 0; i < shots.size(); ++i) {
    if (shots[i] < 0 || shots[i] > 20) return InvalidArgumentError("shots: each 0 to 20");
    if (i > 0 && shots[i] <= shots[i - 1]) return InvalidArgumentError("shots: ascending, each once");
  }
  if (warm.epochs < 1 || warm.epochs > 1000) return InvalidArgumentError("warm epochs: 1 to 1000");
  if (!(warm.learning_rate > 0) || warm.learning_rate > 1) return InvalidArgumentError("warm learning rate: in (0, 1]");
  if (taught_weight < 1 || taught_weight > 1000) return InvalidArgumentError("taught weight: 1 to 1000");
  if (warm_repeats < 1 || warm_repeats > 100) return InvalidArgumentError("warm repeats: 1 to 100");
  if (jobs < 1) return InvalidArgumentError("jobs: at least 1");
  embeddings::LabelQueryOptions probe = ask;
  probe.count = 1;
  CAGE_RETURN_IF_ERROR(probe.Validate());
  return model.Validate();
}

namespace {

// The labels taught so far in each held-out context (rows of the set), per strategy.
using Taught = std::vector<std::vector<size_t>>;

// The split with only the grasps no `taught` holds as test rows.
Split Remaining(const Split& split, std::initializer_list<const Taught*> taught) {
  std::set<size_t> used;
  for (const Taught* t : taught)
    for (const auto& rows : *t) used.insert(rows.begin(), rows.end());
  Split out = split;
  out.test_rows.clear();
  for (size_t r : split.test_rows)
    if (!used.count(r)) out.test_rows.push_back(r);
  return out;
}

// One strategy at one k: what it taught and the models warm-retrained on it, one per warm
// repeat (k = 0: nothing, the model trained without the class alone).
struct Arm {
  Taught taught;
  std::map<size_t, double> weight;  // importance-weighted asking: each taught row's weight (none: 1 each)
  std::vector<std::unique_ptr<embeddings::WideDeepModel>> owned;
  std::vector<const embeddings::WideDeepModel*> models;
};

StatusOr<SplitScore> Score(const ExampleSet& set, const Split& scored, const embeddings::WideDeepModel& model) {
  CAGE_ASSIGN_OR_RETURN(Eigen::MatrixXd p, model.Predict(set, scored.test_rows));
  return ScoreSplit(set, scored, Protocol::kClassAllTasks, p);
}

// The arm's expected score over its warm repeats: MAP and each context's AP the mean over its
// models (each scored on the same grasps, so the contexts scored are the same).
StatusOr<SplitScore> Score(const ExampleSet& set, const Split& scored, const Arm& arm) {
  CAGE_ASSIGN_OR_RETURN(SplitScore mean, Score(set, scored, *arm.models[0]));
  for (size_t m = 1; m < arm.models.size(); ++m) {
    CAGE_ASSIGN_OR_RETURN(SplitScore one, Score(set, scored, *arm.models[m]));
    mean.map += one.map;
    for (size_t c = 0; c < mean.context_ap.size(); ++c) mean.context_ap[c].second += one.context_ap[c].second;
  }
  const double n = static_cast<double>(arm.models.size());
  mean.map /= n;
  for (auto& [context, ap] : mean.context_ap) ap /= n;
  return mean;
}

// The mean of the arm's models' probabilities on `rows` (what the next ask reads).
StatusOr<Eigen::MatrixXd> Predict(const ExampleSet& set, std::span<const size_t> rows, const Arm& arm) {
  CAGE_ASSIGN_OR_RETURN(Eigen::MatrixXd mean, arm.models[0]->Predict(set, rows));
  for (size_t m = 1; m < arm.models.size(); ++m) {
    CAGE_ASSIGN_OR_RETURN(Eigen::MatrixXd one, arm.models[m]->Predict(set, rows));
    mean += one;
  }
  return Eigen::MatrixXd(mean / static_cast<double>(arm.models.size()));
}

// Warm-retrains `base` on the training rows and the taught ones, options.warm_repeats times
// (repeat r seeded split seed + r: repeat 0 is the single retraining of warm_repeats = 1).
Status Teach(const ExampleSet& set, const Split& split, const embeddings::WideDeepModel& base,
             const FewShotOptions& options, Arm* arm) {
  if (std::all_of(arm->taught.begin(), arm->taught.end(), [](const auto& c) { return c.empty(); })) {
    arm->models = {&base};
    return Status::Ok();
  }
  std::vector<size_t> rows = split.train_rows;
  // Importance weights scale each row's repeats, normalised to mean 1 over the taught rows (the
  // taught mass stays the random strategy's), at least one repeat each.
  auto weight_of = [&](size_t r) {
    const auto it = arm->weight.find(r);
    return it == arm->weight.end() ? 1.0 : it->second;
  };
  double mean_weight = 1;
  if (!arm->weight.empty()) {
    double sum = 0;
    size_t n = 0;
    for (const auto& context : arm->taught)
      for (size_t r : context) sum += weight_of(r), ++n;
    mean_weight = n > 0 && sum > 0 ? sum / static_cast<double>(n) : 1.0;
  }
  for (const auto& context : arm->taught)
    for (size_t r : context) {
      int repeats = options.taught_weight;
      if (!arm->weight.empty()) {
        const double w = weight_of(r) / mean_weight;
        repeats = std::max(1, static_cast<int>(std::lround(options.taught_weight * w)));
      }
      for (int k = 0; k < repeats; ++k) rows.push_back(r);
    }
  for (int r = 0; r < options.warm_repeats; ++r) {
    embeddings::WarmStartOptions warm = options.warm;
    warm.seed = split.seed + static_cast<uint64_t>(r);
    CAGE_ASSIGN_OR_RETURN(auto model, embeddings::WideDeepModel::ContinueTraining(base, set, rows, warm));
    arm->models.push_back(model.get());
    arm->owned.push_back(std::move(model));
  }
  return Status::Ok();
}

// A seed for the asked strategy's draws (batch, importance) at one k and context, apart from the
// random strategy's (splitmix64 of the three).
uint64_t AskSeed(uint64_t split_seed, int k, size_t context) {
  return Mix64(split_seed * 0x9E3779B97F4A7C15ULL + static_cast<uint64_t>(k) * 0xBF58476D1CE4E5B9ULL + context + 1);
}

// batch, distinct: every context asked at once (PickLabelsJointly), no model read.
void AskJointly(const ExampleSet& set, const Split& split, int k, const FewShotOptions& options, Taught* taught) {
  std::vector<embeddings::AskGroup> groups(split.test_contexts.size());
  for (size_t i = 0; i < split.test_contexts.size(); ++i) {
    const std::vector<size_t>& labelled = (*taught)[i];
    groups[i].labelled = labelled;
    groups[i].count = std::max(0, k - static_cast<int>(labelled.size()));
    for (size_t r : set.contexts[split.test_contexts[i]].rows)
      if (std::find(labelled.begin(), labelled.end(), r) == labelled.end()) groups[i].candidates.push_back(r);
  }
  embeddings::LabelQueryOptions ask = options.ask;
  ask.seed = AskSeed(split.seed, k, set.contexts.size());
  const auto picks = embeddings::PickLabelsJointly(set, groups, {}, ask);
  for (size_t i = 0; i < groups.size(); ++i)
    for (const embeddings::LabelPick& pick : picks[i]) (*taught)[i].push_back(groups[i].candidates[pick.candidate]);
}

// Adds asked-for grasps to every context until it has `k` labels, from `model`'s probabilities
// (importance: their weights into `weight`).
Status Ask(const ExampleSet& set, const Split& split, const Arm& model, int k,
           const FewShotOptions& options, Taught* taught, std::map<size_t, double>* weight) {
  if (options.ask.criterion == embeddings::LabelCriterion::kBatch ||
      options.ask.criterion == embeddings::LabelCriterion::kDistinct) {
    AskJointly(set, split, k, options, taught);
    return Status::Ok();
  }
  for (size_t i = 0; i < split.test_contexts.size(); ++i) {
    std::vector<size_t>& labelled = (*taught)[i];
    const int more = k - static_cast<int>(labelled.size());
    if (more <= 0) continue;
    std::vector<size_t> candidates;
    for (size_t r : set.contexts[split.test_contexts[i]].rows)
      if (std::find(labelled.begin(), labelled.end(), r) == labelled.end()) candidates.push_back(r);
    if (candidates.empty()) continue;
    CAGE_ASSIGN_OR_RETURN(Eigen::MatrixXd p, Predict(set, candidates, model));
    embeddings::LabelQueryOptions ask = options.ask;
    ask.count = more;
    ask.seed = AskSeed(split.seed, k, split.test_contexts[i]);
    // The labels of the object's other contexts count for the distances, as `cage ask` counts them.
    std::vector<size_t> elsewhere;
    // diverse-task, likely, spread: those of the same task only, as ContextLabels::same_task.
    const embeddings::ContextGroup& here = set.contexts[split.test_contexts[i]];
    const bool same_task_only = embeddings::CountsSameTaskOnly(options.ask.criterion);
    for (size_t j = 0; j < split.test_contexts.size(); ++j)
      if (j != i && set.contexts[split.test_contexts[j]].object == here.object &&
          (!same_task_only || set.contexts[split.test_contexts[j]].task == here.task))
        elsewhere.insert(elsewhere.end(), (*taught)[j].begin(), (*taught)[j].end());
    for (const embeddings::LabelPick& pick : embeddings::PickLabels(set, candidates, p, labelled, elsewhere, ask)) {
      labelled.push_back(candidates[pick.candidate]);
      if (options.ask.criterion == embeddings::LabelCriterion::kImportance) (*weight)[candidates[pick.candidate]] = pick.weight;
    }
  }
  return Status::Ok();
}

// The first `k` rows of each context's seeded permutation.
void Draw(const ExampleSet& set, const Split& split, int k, Taught* taught) {
  for (size_t i = 0; i < split.test_contexts.size(); ++i) {
    std::vector<size_t> order = set.contexts[split.test_contexts[i]].rows;
    std::mt19937_64 rng(split.seed * 1000003ULL + split.test_contexts[i]);
    std::shuffle(order.begin(), order.end(), rng);
    order.resize(std::min<size_t>(order.size(), static_cast<size_t>(k)));
    (*taught)[i] = order;
  }
}

// The asked strategy (options.ask's criterion) from `base` (trained without the split's class):
// one arm per shots entry, each k asked from the model of the previous one.
StatusOr<std::vector<Arm>> RunAsked(const ExampleSet& set, const Split& split, const embeddings::WideDeepModel& base,
                                    const FewShotOptions& options) {
  std::vector<Arm> arms(options.shots.size());
  Taught asked(split.test_contexts.size());
  std::map<size_t, double> weight;  // importance: the asked rows' weights
  Arm untaught;
  untaught.models = {&base};
  const Arm* current = &untaught;  // the models the next ask reads
  for (size_t s = 0; s < options.shots.size(); ++s) {
    if (options.shots[s] > 0) CAGE_RETURN_IF_ERROR(Ask(set, split, *current, options.shots[s], options, &asked, &weight));
    arms[s].taught = asked;
    arms[s].weight = weight;
    CAGE_RETURN_IF_ERROR(Teach(set, split, base, options, &arms[s]));
    current = &arms[s];
  }
  return arms;
}

// The random strategy: one arm per shots entry (nested draws).
StatusOr<std::vector<Arm>> RunRandom(const ExampleSet& set, const Split& split, const embeddings::WideDeepModel& base,
                                     const FewShotOptions& options) {
  std::vector<Arm> arms(options.shots.size());
  for (size_t s = 0; s < options.shots.size(); ++s) {
    arms[s].taught.resize(split.test_contexts.size());
    Draw(set, split, options.shots[s], &arms[s].taught);
    CAGE_RETURN_IF_ERROR(Teach(set, split, base, options, &arms[s]));
  }
  return arms;
}

// Whether `model` scores `cls`'s grasps with its class-agnostic head rather than the network.
bool ScoredByHead(const embeddings::WideDeepModel& model, const std::string& cls) {
  const embeddings::ClassAgnosticHead* head = model.class_agnostic_head();
  return head != nullptr && !head->Fitted(cls);
}

// Scores both strategies per shots entry into `out`: each on the grasps it did not teach
// (unpaired) and both on the grasps neither taught (paired, with the per-context APs).
Status ScoreArms(const ExampleSet& set, const Split& split, const std::vector<Arm>& asked,
                 const std::vector<Arm>& random, FewShotClass* out) {
  for (size_t s = 0; s < asked.size(); ++s) {
    CAGE_ASSIGN_OR_RETURN(SplitScore a, Score(set, Remaining(split, {&asked[s].taught}), asked[s]));
    CAGE_ASSIGN_OR_RETURN(SplitScore r, Score(set, Remaining(split, {&random[s].taught}), random[s]));
    out->ask_map.push_back(a.map), out->ask_contexts.push_back(a.contexts);
    out->random_map.push_back(r.map), out->random_contexts.push_back(r.contexts);
    const Split common = Remaining(split, {&asked[s].taught, &random[s].taught});
    CAGE_ASSIGN_OR_RETURN(SplitScore pa, Score(set, common, asked[s]));
    CAGE_ASSIGN_OR_RETURN(SplitScore pr, Score(set, common, random[s]));
    FewShotPaired paired;
    paired.ask_map = pa.map, paired.random_map = pr.map, paired.contexts = pa.contexts;
    for (const auto& [context, ap] : pa.context_ap) paired.ask_ap.push_back(ap);
    for (const auto& [context, ap] : pr.context_ap) paired.random_ap.push_back(ap);
    paired.test = PairedTTest(paired.ask_ap, paired.random_ap);
    out->paired.push_back(std::move(paired));
    out->scored_by_head.push_back(ScoredByHead(*asked[s].models[0], split.held_out_class));
  }
  return Status::Ok();
}

// Mean over the shots with k > 0 of the paired asked-minus-random MAP: what the choice maximises.
double MeanGain(const FewShotOptions& options, const FewShotClass& scored) {
  double sum = 0;
  int n = 0;
  for (size_t k = 0; k < options.shots.size(); ++k)
    if (options.shots[k] > 0) sum += scored.paired[k].ask_map - scored.paired[k].random_map, ++n;
  return n > 0 ? sum / n : 0.0;
}

// options.choose_from: the criterion for `outer`'s class, chosen on the training classes only —
// each of them held out in turn from the others (`splits`: every class-all split), the protocol
// run per criterion, the best mean paired gain over random (over k > 0 and those classes) wins.
StatusOr<embeddings::LabelCriterion> ChooseCriterion(const ExampleSet& set, const std::vector<Split>& splits, size_t outer,
                                                     const FewShotOptions& options, FewShotClass* out) {
  std::set<size_t> outer_test(splits[outer].test_rows.begin(), splits[outer].test_rows.end());
  out->choice_scores.assign(options.choose_from.size(), 0.0);
  size_t inner_classes = 0;
  for (size_t j = 0; j < splits.size(); ++j) {
    if (j == outer) continue;
    Split inner = splits[j];  // class j held out; trained on the classes that are neither
    std::set<size_t> test(inner.test_rows.begin(), inner.test_rows.end());
    inner.train_rows.clear();
    for (size_t r : splits[outer].train_rows)
      if (!test.count(r) && !outer_test.count(r)) inner.train_rows.push_back(r);
    embeddings::ModelOptions mo = options.model;
    mo.seed = inner.seed;
    CAGE_ASSIGN_OR_RETURN(std::unique_ptr<embeddings::WideDeepModel> base,
                          embeddings::WideDeepModel::Train(set, inner.train_rows, mo));
    CAGE_ASSIGN_OR_RETURN(std::vector<Arm> random, RunRandom(set, inner, *base, options));  // shared by the criteria
    for (size_t c = 0; c < options.choose_from.size(); ++c) {
      FewShotOptions with = options;
      with.ask.criterion = options.choose_from[c];
      CAGE_ASSIGN_OR_RETURN(std::vector<Arm> asked, RunAsked(set, inner, *base, with));
      FewShotClass scored;
      CAGE_RETURN_IF_ERROR(ScoreArms(set, inner, asked, random, &scored));
      out->choice_scores[c] += MeanGain(options, scored);
    }
    ++inner_classes;
  }
  size_t best = 0;
  for (size_t c = 0; c < out->choice_scores.size(); ++c) {
    out->choice_scores[c] /= static_cast<double>(std::max<size_t>(1, inner_classes));
    if (out->choice_scores[c] > out->choice_scores[best]) best = c;
  }
  return options.choose_from[best];
}

// work(i) for i in [0, n), on up to `jobs` threads (this one included), each i once.
template <typename Work>
void ForEachSplit(size_t n, int jobs, const Work& work) {
  std::atomic<size_t> next{0};
  auto loop = [&] {
    for (size_t i = next++; i < n; i = next++) work(i);
  };
  std::vector<std::thread> threads;
  for (int j = 1; j < std::max(1, std::min<int>(jobs, static_cast<int>(n))); ++j) threads.emplace_back(loop);
  loop();
  for (auto& t : threads) t.join();
}

StatusOr<FewShotClass> RunClass(const ExampleSet& set, const std::vector<Split>& splits, size_t index,
                                const FewShotOptions& options) {
  const Split& split = splits[index];
  const auto start = std::chrono::steady_clock::now();
  FewShotClass out;
  out.held_out_class = split.held_out_class;
  out.seed = split.seed;
  out.contexts = split.test_contexts.size();
  FewShotOptions chosen = options;
  if (!options.choose_from.empty()) {
    CAGE_ASSIGN_OR_RETURN(chosen.ask.criterion, ChooseCriterion(set, splits, index, options, &out));
  }
  out.criterion = embeddings::LabelCriterionName(chosen.ask.criterion);
  embeddings::ModelOptions mo = options.model;
  mo.seed = split.seed;
  CAGE_ASSIGN_OR_RETURN(std::unique_ptr<embeddings::WideDeepModel> base,
                        embeddings::WideDeepModel::Train(set, split.train_rows, mo));
  CAGE_ASSIGN_OR_RETURN(std::vector<Arm> asked, RunAsked(set, split, *base, chosen));
  CAGE_ASSIGN_OR_RETURN(std::vector<Arm> random, RunRandom(set, split, *base, chosen));
  CAGE_RETURN_IF_ERROR(ScoreArms(set, split, asked, random, &out));
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace

StatusOr<FewShotReport> RunFewShot(const ExampleSet& set, const FewShotOptions& options, const EvalProgress& progress) {
  const auto start = std::chrono::steady_clock::now();
  CAGE_RETURN_IF_ERROR(options.Validate());
  SplitOptions split_options;
  split_options.seed = options.seed;
  CAGE_ASSIGN_OR_RETURN(std::vector<Split> splits, MakeSplits(set, Protocol::kClassAllTasks, split_options));
  FewShotReport report;
  report.options = options;
  report.classes.resize(splits.size());
  std::vector<Status> errors(splits.size());
  std::mutex progress_mu;
  size_t done = 0;
  ForEachSplit(splits.size(), options.jobs, [&](size_t i) {
    auto result = RunClass(set, splits, i, options);
    if (!result.ok()) {
      errors[i] = result.status().WithContext("few-shot, class " + splits[i].held_out_class);
      return;
    }
    report.classes[i] = std::move(result).value();
    if (progress) {
      std::lock_guard<std::mutex> lock(progress_mu);
      progress(++done, splits.size(), "few-shot " + splits[i].held_out_class);
    }
  });
  for (const Status& s : errors) CAGE_RETURN_IF_ERROR(s);
  const double classes = static_cast<double>(report.classes.size());
  for (size_t k = 0; k < options.shots.size(); ++k) {
    double a = 0, r = 0;
    FewShotPaired pooled;
    for (const FewShotClass& c : report.classes) {
      a += c.ask_map[k], r += c.random_map[k];
      const FewShotPaired& p = c.paired[k];
      pooled.ask_map += p.ask_map / classes, pooled.random_map += p.random_map / classes;
      pooled.contexts += p.contexts;
      pooled.ask_ap.insert(pooled.ask_ap.end(), p.ask_ap.begin(), p.ask_ap.end());
      pooled.random_ap.insert(pooled.random_ap.end(), p.random_ap.begin(), p.random_ap.end());
    }
    report.ask_mean.push_back(a / classes);
    report.random_mean.push_back(r / classes);
    pooled.test = PairedTTest(pooled.ask_ap, pooled.random_ap);
    report.paired_mean.push_back(std::move(pooled));
  }
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

namespace {

// RunLabelValues for one held-out class.
StatusOr<std::vector<LabelValue>> ClassLabelValues(const ExampleSet& set, const Split& split, const FewShotOptions& options,
                                                   const std::vector<embeddings::LabelCriterion>& criteria) {
  embeddings::ModelOptions mo = options.model;
  mo.seed = split.seed;
  CAGE_ASSIGN_OR_RETURN(std::unique_ptr<embeddings::WideDeepModel> base,
                        embeddings::WideDeepModel::Train(set, split.train_rows, mo));
  const bool head = ScoredByHead(*base, split.held_out_class);
  // The network's own probabilities where the head scores the class: the same training without
  // the head (the head is fitted after the network and draws nothing from its seed).
  std::unique_ptr<embeddings::WideDeepModel> network_only;
  if (head) {
    embeddings::ModelOptions without = mo;
    without.class_agnostic_head = false;
    CAGE_ASSIGN_OR_RETURN(network_only, embeddings::WideDeepModel::Train(set, split.train_rows, without));
  }
  // Each criterion's first pick per context, from the untaught model (as Ask at k = 1: nothing
  // labelled anywhere yet).
  std::vector<std::vector<std::vector<int>>> rank(split.test_contexts.size());  // [context][criterion][grasp]
  std::vector<Eigen::MatrixXd> p(split.test_contexts.size()), p_network(split.test_contexts.size());
  size_t longest = 0;
  for (size_t i = 0; i < split.test_contexts.size(); ++i) {
    const std::vector<size_t>& rows = set.contexts[split.test_contexts[i]].rows;
    longest = std::max(longest, rows.size());
    CAGE_ASSIGN_OR_RETURN(p[i], base->Predict(set, rows));
    CAGE_ASSIGN_OR_RETURN(p_network[i], (network_only ? *network_only : *base).Predict(set, rows));
    for (embeddings::LabelCriterion c : criteria) {
      embeddings::LabelQueryOptions ask = options.ask;
      ask.count = static_cast<int>(rows.size()), ask.criterion = c;
      std::vector<int>& order = rank[i].emplace_back(rows.size(), static_cast<int>(rows.size()));
      int place = 0;
      for (const embeddings::LabelPick& pick : embeddings::PickLabels(set, rows, p[i], {}, {}, ask)) order[pick.candidate] = place++;
    }
  }
  std::vector<LabelValue> out;
  for (size_t t = 0; t < longest; ++t) {
    Arm arm;
    arm.taught.resize(split.test_contexts.size());
    for (size_t i = 0; i < split.test_contexts.size(); ++i) {
      const std::vector<size_t>& rows = set.contexts[split.test_contexts[i]].rows;
      if (t < rows.size()) arm.taught[i] = {rows[t]};
    }
    CAGE_RETURN_IF_ERROR(Teach(set, split, *base, options, &arm));
    const Split scored = Remaining(split, {&arm.taught});
    CAGE_ASSIGN_OR_RETURN(SplitScore before, Score(set, scored, *base));
    CAGE_ASSIGN_OR_RETURN(SplitScore after, Score(set, scored, arm));
    const std::map<size_t, double> ap_before(before.context_ap.begin(), before.context_ap.end());
    const std::map<size_t, double> ap_after(after.context_ap.begin(), after.context_ap.end());
    const bool head_after = ScoredByHead(*arm.models[0], split.held_out_class);
    for (size_t i = 0; i < split.test_contexts.size(); ++i) {
      if (arm.taught[i].empty()) continue;
      const size_t c = split.test_contexts[i];
      LabelValue v;
      v.held_out_class = split.held_out_class;
      v.context = c, v.row = arm.taught[i][0], v.label = set.examples[v.row].label;
      v.p_suitable = p[i](static_cast<Eigen::Index>(t), embeddings::kColSuitable);
      v.p_network = p_network[i](static_cast<Eigen::Index>(t), embeddings::kColSuitable);
      v.head = head, v.head_after = head_after;
      const double nan = std::numeric_limits<double>::quiet_NaN();
      v.ap_before = ap_before.count(c) ? ap_before.at(c) : nan;
      v.ap_after = ap_after.count(c) ? ap_after.at(c) : nan;
      for (size_t k = 0; k < criteria.size(); ++k) v.rank_by.push_back(rank[i][k][t]);
      out.push_back(std::move(v));
    }
  }
  return out;
}

}  // namespace

StatusOr<std::vector<LabelValue>> RunLabelValues(const ExampleSet& set, const FewShotOptions& options,
                                                 const std::vector<embeddings::LabelCriterion>& criteria) {
  CAGE_RETURN_IF_ERROR(options.Validate());
  SplitOptions split_options;
  split_options.seed = options.seed;
  CAGE_ASSIGN_OR_RETURN(std::vector<Split> splits, MakeSplits(set, Protocol::kClassAllTasks, split_options));
  std::vector<StatusOr<std::vector<LabelValue>>> per(splits.size(), std::vector<LabelValue>{});
  ForEachSplit(splits.size(), options.jobs, [&](size_t i) { per[i] = ClassLabelValues(set, splits[i], options, criteria); });
  std::vector<LabelValue> out;
  for (size_t i = 0; i < splits.size(); ++i) {
    if (!per[i].ok()) return per[i].status().WithContext("label values, class " + splits[i].held_out_class);
    out.insert(out.end(), per[i]->begin(), per[i]->end());
  }
  return out;
}

std::string LabelValuesToJsonLines(const ExampleSet& set, const std::vector<LabelValue>& values) {
  std::string out;
  auto number = [](double x) { return std::isfinite(x) ? nlohmann::json(x) : nlohmann::json(nullptr); };
  for (const LabelValue& v : values) {
    const embeddings::ContextGroup& c = set.contexts[v.context];
    nlohmann::json j{{"class", v.held_out_class},     {"context", c.context},    {"task", c.task},
                     {"state", c.state},              {"object", c.object},      {"row", v.row},
                     {"grasp", set.grasp_of(v.row).grasp}, {"label", v.label}, {"p_suitable", v.p_suitable}, {"p_network", v.p_network},
                     {"head", v.head},                {"head_after", v.head_after}, {"ap_before", number(v.ap_before)},
                     {"ap_after", number(v.ap_after)}, {"rank_by", v.rank_by},
                     {"site", set.grasp_of(v.row).site},  {"kind", set.grasp_of(v.row).kind},
                     {"region", set.grasp_of(v.row).region}};
    out += j.dump() + "\n";
  }
  return out;
}

std::string FormatFewShotTable(const FewShotReport& report) {
  const FewShotOptions& o = report.options;
  std::ostringstream s;
  char buf[200];
  std::snprintf(buf, sizeof buf,
                "Few-shot: each class held out (all tasks), k labels taught per held-out context, asked for (%s, radius "
                "%.2f) or at random (seeded);\n",
                o.choose_from.empty() ? embeddings::LabelCriterionName(o.ask.criterion) : "chosen per class", o.ask.radius);
  s << buf;
  std::snprintf(buf, sizeof buf, "warm retraining %d epochs at lr %g, taught rows x%d, %d repeat(s) per arm; seed %llu\n",
                o.warm.epochs, o.warm.learning_rate, o.taught_weight, o.warm_repeats,
                static_cast<unsigned long long>(o.seed));
  s << buf;
  auto table = [&](const char* title, auto ask_of, auto random_of, auto contexts_of) {
    s << "\n" << title << "\nclass       | contexts";
    for (int k : o.shots) {
      std::snprintf(buf, sizeof buf, " | k=%d ask | k=%d rnd", k, k);
      s << buf;
    }
    s << "\n";
    auto row = [&](const std::string& name, const std::string& contexts, auto value_of) {
      std::snprintf(buf, sizeof buf, "%-11s | %8s", name.c_str(), contexts.c_str());
      s << buf;
      for (size_t k = 0; k < o.shots.size(); ++k) {
        const auto [ask, random] = value_of(k);
        std::snprintf(buf, sizeof buf, " | %9.4f | %9.4f", ask, random);
        s << buf;
      }
      s << "\n";
    };
    for (const FewShotClass& c : report.classes)
      row(c.held_out_class, contexts_of(c), [&](size_t k) { return std::pair{ask_of(c, k), random_of(c, k)}; });
    row("mean", "", [&](size_t k) { return std::pair{ask_of(report, k), random_of(report, k)}; });
  };
  struct Paired {
    double operator()(const FewShotClass& c, size_t k) const { return ask ? c.paired[k].ask_map : c.paired[k].random_map; }
    double operator()(const FewShotReport& r, size_t k) const {
      return ask ? r.paired_mean[k].ask_map : r.paired_mean[k].random_map;
    }
    bool ask;
  };
  struct Unpaired {
    double operator()(const FewShotClass& c, size_t k) const { return ask ? c.ask_map[k] : c.random_map[k]; }
    double operator()(const FewShotReport& r, size_t k) const { return ask ? r.ask_mean[k] : r.random_mean[k]; }
    bool ask;
  };
  auto contexts = [](const FewShotClass& c) { return std::to_string(c.contexts); };
  table("Paired: both strategies scored on the grasps NEITHER taught at that k (headline MAP)", Paired{true},
        Paired{false}, contexts);
  table("Unpaired: each strategy on the grasps IT did not teach (different grasps per strategy)", Unpaired{true},
        Unpaired{false}, contexts);
  s << "\nscored by (the asked strategy's model, per k; the random one's switches at the same k):";
  for (size_t k = 0; k < o.shots.size(); ++k) {
    int heads = 0;
    for (const FewShotClass& c : report.classes) heads += k < c.scored_by_head.size() && c.scored_by_head[k];
    std::snprintf(buf, sizeof buf, " k=%d %s", o.shots[k],
                  heads == 0 ? "network" : heads == static_cast<int>(report.classes.size()) ? "head" : "mixed");
    s << buf;
  }
  s << " (head: the class-agnostic head, the class unfamiliar)\n";
  s << "\nPaired t-test over contexts (AP asked - AP random on the grasps neither taught), per k:\n";
  auto test_row = [&](const std::string& name, const FewShotPaired& p, int k) {
    std::snprintf(buf, sizeof buf, "  %-8s k=%d: mean difference %+.4f, t %+.2f, n %zu, p %.3g\n", name.c_str(), k,
                  p.test.mean_difference, p.test.t, p.test.n, p.test.p_value);
    s << buf;
  };
  for (size_t k = 0; k < o.shots.size(); ++k) {
    if (o.shots[k] == 0) continue;
    for (const FewShotClass& c : report.classes) test_row(c.held_out_class, c.paired[k], o.shots[k]);
    test_row("all", report.paired_mean[k], o.shots[k]);
  }
  if (!o.choose_from.empty()) {
    s << "\ncriterion per held-out class, chosen on the training classes (mean paired MAP gain over random, k > 0, there):\n";
    for (const FewShotClass& c : report.classes) {
      s << "  " << c.held_out_class << ": " << c.criterion << " (";
      for (size_t k = 0; k < o.choose_from.size(); ++k) {
        std::snprintf(buf, sizeof buf, "%s%s %+.4f", k ? ", " : "", embeddings::LabelCriterionName(o.choose_from[k]),
                      c.choice_scores[k]);
        s << buf;
      }
      s << ")\n";
    }
  }
  return s.str();
}

namespace {

nlohmann::json PairedJson(const std::vector<FewShotPaired>& paired) {
  nlohmann::json out = nlohmann::json::array();
  for (const FewShotPaired& p : paired)
    out.push_back({{"ask_map", p.ask_map},
                   {"random_map", p.random_map},
                   {"contexts_scored", p.contexts},
                   {"mean_difference", p.test.mean_difference},
                   {"t", std::isfinite(p.test.t) ? nlohmann::json(p.test.t) : nlohmann::json(nullptr)},
                   {"dof", p.test.dof},
                   {"p_value", p.test.p_value}});
  return out;
}

}  // namespace

std::string FewShotToJson(const FewShotReport& report) {
  using nlohmann::json;
  const FewShotOptions& o = report.options;
  json j;
  j["protocol"] = "few-shot";
  j["shots"] = o.shots;
  j["criterion"] = embeddings::LabelCriterionName(o.ask.criterion);
  j["choose_from"] = json::array();
  for (embeddings::LabelCriterion c : o.choose_from) j["choose_from"].push_back(embeddings::LabelCriterionName(c));
  j["radius"] = o.ask.radius;
  j["warm_epochs"] = o.warm.epochs;
  j["warm_learning_rate"] = o.warm.learning_rate;
  j["taught_weight"] = o.taught_weight;
  j["warm_repeats"] = o.warm_repeats;
  j["seed"] = o.seed;
  j["classes"] = json::array();
  for (const FewShotClass& c : report.classes)
    j["classes"].push_back({{"class", c.held_out_class},
                            {"seed", c.seed},
                            {"contexts", c.contexts},
                            {"ask_map", c.ask_map},
                            {"random_map", c.random_map},
                            {"ask_contexts_scored", c.ask_contexts},
                            {"random_contexts_scored", c.random_contexts},
                            {"paired", PairedJson(c.paired)},
                            {"criterion", c.criterion},
                            {"choice_scores", c.choice_scores},
                            {"scored_by_head", c.scored_by_head},
                            {"seconds", c.seconds}});
  j["ask_mean"] = report.ask_mean;
  j["random_mean"] = report.random_mean;
  j["paired_mean"] = PairedJson(report.paired_mean);
  j["seconds"] = report.seconds;
  return j.dump(2) + "\n";
}

}  // namespace cage::datasets
