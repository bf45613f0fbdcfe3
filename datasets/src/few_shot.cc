// The few-shot protocol (cage/datasets/few_shot.h): per held-out class, labels taught in every
// held-out context — asked for (embeddings::PickLabels) or drawn at random — a warm retraining, and
// the MAP of the grasps not taught.
#include "cage/datasets/few_shot.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <mutex>
#include <nlohmann/json.hpp>
#include <numeric>
#include <random>
#include <set>
#include <sstream>
#include <thread>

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
  if (jobs < 1) return InvalidArgumentError("jobs: at least 1");
  embeddings::LabelQueryOptions probe = ask;
  probe.count = 1;
  CAGE_RETURN_IF_ERROR(probe.Validate());
  return model.Validate();
}

namespace {

// The labels taught so far in each held-out context (rows of the set), per strategy.
using Taught = std::vector<std::vector<size_t>>;

// The split with only the grasps not taught as test rows.
Split Remaining(const Split& split, const Taught& taught) {
  std::set<size_t> used;
  for (const auto& rows : taught) used.insert(rows.begin(), rows.end());
  Split out = split;
  out.test_rows.clear();
  for (size_t r : split.test_rows)
    if (!used.count(r)) out.test_rows.push_back(r);
  return out;
}

struct Step {
  double map = 0;
  size_t contexts = 0;
};

// Warm-retrains `base` on the training rows and the taught ones, scores the remaining grasps.
StatusOr<std::pair<Step, std::unique_ptr<embeddings::WideDeepModel>>> TeachAndScore(
    const ExampleSet& set, const Split& split, const embeddings::WideDeepModel& base, const Taught& taught,
    const FewShotOptions& options) {
  std::vector<size_t> rows = split.train_rows;
  for (const auto& context : taught)
    for (size_t r : context)
      for (int k = 0; k < options.taught_weight; ++k) rows.push_back(r);
  embeddings::WarmStartOptions warm = options.warm;
  warm.seed = split.seed;
  CAGE_ASSIGN_OR_RETURN(std::unique_ptr<embeddings::WideDeepModel> model,
                        embeddings::WideDeepModel::ContinueTraining(base, set, rows, warm));
  const Split remaining = Remaining(split, taught);
  CAGE_ASSIGN_OR_RETURN(Eigen::MatrixXd p, model->Predict(set, remaining.test_rows));
  const SplitScore score = ScoreSplit(set, remaining, Protocol::kClassAllTasks, p);
  return std::make_pair(Step{score.map, score.contexts}, std::move(model));
}

// Adds asked-for grasps to every context until it has `k` labels, from `model`'s probabilities.
Status Ask(const ExampleSet& set, const Split& split, const embeddings::WideDeepModel& model, int k,
           const FewShotOptions& options, Taught* taught) {
  for (size_t i = 0; i < split.test_contexts.size(); ++i) {
    std::vector<size_t>& labelled = (*taught)[i];
    const int more = k - static_cast<int>(labelled.size());
    if (more <= 0) continue;
    std::vector<size_t> candidates;
    for (size_t r : set.contexts[split.test_contexts[i]].rows)
      if (std::find(labelled.begin(), labelled.end(), r) == labelled.end()) candidates.push_back(r);
    if (candidates.empty()) continue;
    CAGE_ASSIGN_OR_RETURN(Eigen::MatrixXd p, model.Predict(set, candidates));
    embeddings::LabelQueryOptions ask = options.ask;
    ask.count = more;
    // The labels of the object's other contexts count for the distances, as `cage ask` counts them.
    std::vector<size_t> elsewhere;
    // diverse-task: those of the same task only, as ContextLabels::same_task.
    const embeddings::ContextGroup& here = set.contexts[split.test_contexts[i]];
    const bool same_task_only = options.ask.criterion == embeddings::LabelCriterion::kDiverseTask;
    for (size_t j = 0; j < split.test_contexts.size(); ++j)
      if (j != i && set.contexts[split.test_contexts[j]].object == here.object &&
          (!same_task_only || set.contexts[split.test_contexts[j]].task == here.task))
        elsewhere.insert(elsewhere.end(), (*taught)[j].begin(), (*taught)[j].end());
    for (const embeddings::LabelPick& pick : embeddings::PickLabels(set, candidates, p, labelled, elsewhere, ask))
      labelled.push_back(candidates[pick.candidate]);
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

// The strategies from `base` (trained without the split's class): asked (options.ask's
// criterion) and, with `with_random`, random; MAP per shots entry.
Status RunStrategies(const ExampleSet& set, const Split& split, const embeddings::WideDeepModel& base,
                     const FewShotOptions& options, bool with_random, FewShotClass* out) {
  Taught asked(split.test_contexts.size()), drawn(split.test_contexts.size());
  const embeddings::WideDeepModel* current = &base;  // the model the next ask reads
  std::unique_ptr<embeddings::WideDeepModel> last;
  for (int k : options.shots) {
    if (k == 0) {
      CAGE_ASSIGN_OR_RETURN(Eigen::MatrixXd p, base.Predict(set, split.test_rows));
      const SplitScore score = ScoreSplit(set, split, Protocol::kClassAllTasks, p);
      out->ask_map.push_back(score.map), out->random_map.push_back(score.map);
      out->ask_contexts.push_back(score.contexts), out->random_contexts.push_back(score.contexts);
      continue;
    }
    CAGE_RETURN_IF_ERROR(Ask(set, split, *current, k, options, &asked));
    CAGE_ASSIGN_OR_RETURN(auto a, TeachAndScore(set, split, base, asked, options));
    out->ask_map.push_back(a.first.map), out->ask_contexts.push_back(a.first.contexts);
    last = std::move(a.second);
    current = last.get();
    if (!with_random) continue;
    Draw(set, split, k, &drawn);
    CAGE_ASSIGN_OR_RETURN(auto r, TeachAndScore(set, split, base, drawn, options));
    out->random_map.push_back(r.first.map), out->random_contexts.push_back(r.first.contexts);
  }
  return Status::Ok();
}

// Mean asked MAP over the shots with k > 0.
double MeanAsked(const FewShotOptions& options, const std::vector<double>& ask_map) {
  double sum = 0;
  int n = 0;
  for (size_t k = 0; k < options.shots.size(); ++k)
    if (options.shots[k] > 0) sum += ask_map[k], ++n;
  return n > 0 ? sum / n : 0.0;
}

// options.choose_from: the criterion for `outer`'s class, chosen on the training classes only —
// each of them held out in turn from the others (`splits`: every class-all split), the protocol
// run per criterion, the best mean asked MAP (over k > 0 and those classes) wins.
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
    for (size_t c = 0; c < options.choose_from.size(); ++c) {
      FewShotOptions with = options;
      with.ask.criterion = options.choose_from[c];
      FewShotClass scored;
      CAGE_RETURN_IF_ERROR(RunStrategies(set, inner, *base, with, false, &scored));
      out->choice_scores[c] += MeanAsked(options, scored.ask_map);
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
  CAGE_RETURN_IF_ERROR(RunStrategies(set, split, *base, chosen, true, &out));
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
  std::atomic<size_t> next{0};
  std::mutex progress_mu;
  size_t done = 0;
  auto work = [&] {
    for (size_t i = next++; i < splits.size(); i = next++) {
      auto result = RunClass(set, splits, i, options);
      if (!result.ok()) {
        errors[i] = result.status().WithContext("few-shot, class " + splits[i].held_out_class);
        continue;
      }
      report.classes[i] = std::move(result).value();
      if (progress) {
        std::lock_guard<std::mutex> lock(progress_mu);
        progress(++done, splits.size(), "few-shot " + splits[i].held_out_class);
      }
    }
  };
  const int jobs = std::max(1, std::min<int>(options.jobs, static_cast<int>(splits.size())));
  std::vector<std::thread> threads;
  for (int j = 1; j < jobs; ++j) threads.emplace_back(work);
  work();
  for (auto& t : threads) t.join();
  for (const Status& s : errors) CAGE_RETURN_IF_ERROR(s);
  for (size_t k = 0; k < options.shots.size(); ++k) {
    double a = 0, r = 0;
    for (const FewShotClass& c : report.classes) a += c.ask_map[k], r += c.random_map[k];
    report.ask_mean.push_back(a / static_cast<double>(report.classes.size()));
    report.random_mean.push_back(r / static_cast<double>(report.classes.size()));
  }
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

std::string FormatFewShotTable(const FewShotReport& report) {
  const FewShotOptions& o = report.options;
  std::ostringstream s;
  char buf[160];
  std::snprintf(buf, sizeof buf,
                "Few-shot: each class held out (all tasks), k labels taught per held-out context, asked for (%s, radius "
                "%.2f) or at random (seeded);\n",
                o.choose_from.empty() ? embeddings::LabelCriterionName(o.ask.criterion) : "chosen per class", o.ask.radius);
  s << buf;
  std::snprintf(buf, sizeof buf,
                "warm retraining %d epochs at lr %g, taught rows x%d; MAP of the grasps not taught; seed %llu\n\n",
                o.warm.epochs, o.warm.learning_rate, o.taught_weight, static_cast<unsigned long long>(o.seed));
  s << buf;
  s << "class       | contexts";
  for (int k : o.shots) {
    std::snprintf(buf, sizeof buf, " | k=%d ask | k=%d rnd", k, k);
    s << buf;
  }
  s << "\n";
  auto row = [&](const std::string& name, const std::string& contexts, const std::vector<double>& ask,
                 const std::vector<double>& random) {
    std::snprintf(buf, sizeof buf, "%-11s | %8s", name.c_str(), contexts.c_str());
    s << buf;
    for (size_t k = 0; k < ask.size(); ++k) {
      std::snprintf(buf, sizeof buf, " | %9.4f | %9.4f", ask[k], random[k]);
      s << buf;
    }
    s << "\n";
  };
  for (const FewShotClass& c : report.classes) row(c.held_out_class, std::to_string(c.contexts), c.ask_map, c.random_map);
  row("mean", "", report.ask_mean, report.random_mean);
  if (!o.choose_from.empty()) {
    s << "\ncriterion per held-out class, chosen on the training classes (mean asked MAP over k > 0 there):\n";
    for (const FewShotClass& c : report.classes) {
      s << "  " << c.held_out_class << ": " << c.criterion << " (";
      for (size_t k = 0; k < o.choose_from.size(); ++k) {
        std::snprintf(buf, sizeof buf, "%s%s %.4f", k ? ", " : "", embeddings::LabelCriterionName(o.choose_from[k]),
                      c.choice_scores[k]);
        s << buf;
      }
      s << ")\n";
    }
  }
  return s.str();
}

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
                            {"criterion", c.criterion},
                            {"choice_scores", c.choice_scores},
                            {"seconds", c.seconds}});
  j["ask_mean"] = report.ask_mean;
  j["random_mean"] = report.random_mean;
  j["seconds"] = report.seconds;
  return j.dump(2) + "\n";
}

}  // namespace cage::datasets
