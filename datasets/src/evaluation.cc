#include "cage/datasets/evaluation.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <map>
#include <mutex>
#include <optional>
#include <random>
#include <set>
#include <thread>

#include "cage/datasets/baselines.h"
#include "cage/datasets/linear_probe.h"

namespace cage::datasets {
namespace {

using embeddings::ExampleSet;

const std::vector<std::string>& ModelMethods() {
  static const std::vector<std::string> kNames = {"wd", "wide", "deep", "no_state", "no_task", "no_pooling", "no_dense"};
  return kNames;
}
// Accepted beside them, not run by default (it keeps `cage eval --protocol all` under a minute):
// the network alone, without its class-agnostic head.
constexpr std::string_view kNetworkAlone = "no_head";

std::string ClassOf(const ExampleSet& set, const embeddings::ContextGroup& c) {
  return c.object >= 0 ? set.objects[c.object].object_class : std::string();
}

void AddContextRows(const ExampleSet& set, size_t context, std::vector<size_t>& rows) {
  const auto& c = set.contexts[context];
  rows.insert(rows.end(), c.rows.begin(), c.rows.end());
}

enum class Side { kNone, kTrain, kTest };

// Collects each context's rows on its side of the split; kNone contexts are in neither.
Split MakeSplit(const ExampleSet& set, const std::vector<Side>& side, uint64_t seed, std::string name) {
  Split s;
  s.seed = seed;
  s.name = std::move(name);
  for (size_t c = 0; c < set.contexts.size(); ++c) {
    if (side[c] == Side::kTest) {
      s.test_contexts.push_back(c);
      AddContextRows(set, c, s.test_rows);
    } else if (side[c] == Side::kTrain) {
      AddContextRows(set, c, s.train_rows);
    }
  }
  return s;
}

// The class protocol: one split per (task, held-out class) trained on that task's other classes
// (the release), or one per held-out class trained on every task of the other classes.
StatusOr<std::vector<Split>> MakeClassSplits(const ExampleSet& set, const SplitOptions& options, Protocol protocol,
                                             ClassTraining training) {
  std::set<std::string> classes, tasks;
  for (const auto& c : set.contexts) classes.insert(ClassOf(set, c)), tasks.insert(c.task);
  if (classes.size() < 2) return InvalidArgumentError("class protocol needs at least two object classes");
  const size_t n = set.contexts.size();
  std::vector<Split> splits;
  int k = 0;
  auto add = [&](const std::vector<Side>& side, std::string name, const std::string& held_out) {
    Split split = MakeSplit(set, side, SplitSeed(options.seed, protocol, k), std::move(name));
    split.held_out_class = held_out;
    if (split.train_rows.empty() || split.test_rows.empty()) return;  // nothing to train on, or to test
    ++k;
    splits.push_back(std::move(split));
  };
  if (training == ClassTraining::kAllTasks) {
    for (const std::string& held_out : classes) {
      std::vector<Side> side(n);
      for (size_t c = 0; c < n; ++c) side[c] = ClassOf(set, set.contexts[c]) == held_out ? Side::kTest : Side::kTrain;
      add(side, held_out, held_out);
    }
  } else {
    for (const std::string& task : tasks)
      for (const std::string& held_out : classes) {
        std::vector<Side> side(n, Side::kNone);
        for (size_t c = 0; c < n; ++c)
          if (set.contexts[c].task == task)
            side[c] = ClassOf(set, set.contexts[c]) == held_out ? Side::kTest : Side::kTrain;
        add(side, task + ":" + held_out, held_out);  // skipped when the task has no other class, or not this one
      }
  }
  if (splits.empty()) return InvalidArgumentError("class protocol: no task has two object classes");
  return splits;
}

size_t TestCount(size_t n, double fraction) {
  if (n <= 1) return 0;
  size_t k = static_cast<size_t>(std::llround(fraction * static_cast<double>(n)));
  return std::clamp<size_t>(k, 1, n - 1);
}

}  // namespace

const char* ProtocolName(Protocol protocol) {
  switch (protocol) {
    case Protocol::kContext: return "context";
    case Protocol::kInstance: return "instance";
    case Protocol::kClass: return "class";
    case Protocol::kClassAllTasks: return "class-all";
    case Protocol::kTrainTest: return "train-test";
  }
  return "?";
}

bool IsClassProtocol(Protocol protocol) { return protocol == Protocol::kClass || protocol == Protocol::kClassAllTasks; }

const char* ClassTrainingName(ClassTraining training) {
  return training == ClassTraining::kSameTask ? "same-task" : "all-tasks";
}

StatusOr<ClassTraining> ParseClassTraining(std::string_view text) {
  if (text == "same-task") return ClassTraining::kSameTask;
  if (text == "all-tasks") return ClassTraining::kAllTasks;
  return InvalidArgumentError("unknown class training '" + std::string(text) + "' (same-task, all-tasks)");
}

StatusOr<std::vector<Protocol>> ParseProtocols(std::string_view text) {
  if (text == "all")
    return std::vector<Protocol>{Protocol::kContext, Protocol::kInstance, Protocol::kClass, Protocol::kClassAllTasks};
  std::vector<Protocol> out;
  size_t start = 0;
  while (start <= text.size()) {
    size_t end = text.find(',', start);
    if (end == std::string_view::npos) end = text.size();
    std::string_view name = text.substr(start, end - start);
    if (name == "context") out.push_back(Protocol::kContext);
    else if (name == "instance") out.push_back(Protocol::kInstance);
    else if (name == "class") out.push_back(Protocol::kClass);
    else if (name == "class-all") out.push_back(Protocol::kClassAllTasks);
    else if (name == "train-test") out.push_back(Protocol::kTrainTest);
    else
      return InvalidArgumentError("unknown protocol '" + std::string(name) +
                                  "' (context, instance, class, class-all, train-test, all)");
    start = end + 1;
  }
  return out;
}

uint64_t SplitSeed(uint64_t seed, Protocol protocol, int split) {
  return seed + 1000 * static_cast<uint64_t>(protocol) + static_cast<uint64_t>(split);
}

StatusOr<std::vector<Split>> MakeSplits(const ExampleSet& set, Protocol protocol, const SplitOptions& options) {
  if (set.contexts.empty()) return InvalidArgumentError("no labelled contexts to split");
  if (options.test_fraction <= 0 || options.test_fraction >= 1)
    return InvalidArgumentError("test_fraction must be in (0, 1)");
  std::vector<Split> splits;
  const size_t n = set.contexts.size();
  if (protocol == Protocol::kClass) return MakeClassSplits(set, options, protocol, options.class_training);
  if (protocol == Protocol::kClassAllTasks) return MakeClassSplits(set, options, protocol, ClassTraining::kAllTasks);
  if (options.splits < 1) return InvalidArgumentError("splits must be >= 1");
  if (protocol == Protocol::kTrainTest) {
    if (options.first_test_context == 0 || options.first_test_context >= n)
      return InvalidArgumentError("train-test protocol: first_test_context must split the contexts (got " +
                                  std::to_string(options.first_test_context) + " of " + std::to_string(n) + ")");
    std::vector<Side> side(n);
    for (size_t c = 0; c < n; ++c) side[c] = c < options.first_test_context ? Side::kTrain : Side::kTest;
    for (int k = 0; k < options.splits; ++k)
      splits.push_back(MakeSplit(set, side, SplitSeed(options.seed, protocol, k), std::to_string(k)));
    return splits;
  }
  for (int k = 0; k < options.splits; ++k) {
    const uint64_t seed = SplitSeed(options.seed, protocol, k);
    std::mt19937_64 rng(seed);
    std::set<std::pair<std::string, int>> test_units;  // (task, object)
    if (protocol == Protocol::kContext) {
      std::set<std::pair<std::string, int>> units;
      for (const auto& c : set.contexts) units.insert({c.task, c.object});
      std::vector<std::pair<std::string, int>> order(units.begin(), units.end());
      std::shuffle(order.begin(), order.end(), rng);
      order.resize(TestCount(order.size(), options.test_fraction));
      test_units.insert(order.begin(), order.end());
    } else {
      std::map<std::pair<std::string, std::string>, std::set<int>> cells;  // (task, class) -> objects
      for (const auto& c : set.contexts) cells[{c.task, ClassOf(set, c)}].insert(c.object);
      for (const auto& [cell, objects] : cells) {
        std::vector<int> order(objects.begin(), objects.end());
        std::shuffle(order.begin(), order.end(), rng);
        order.resize(TestCount(order.size(), options.test_fraction));
        for (int o : order) test_units.insert({cell.first, o});
      }
    }
    std::vector<Side> side(n);
    for (size_t c = 0; c < n; ++c)
      side[c] = test_units.count({set.contexts[c].task, set.contexts[c].object}) > 0 ? Side::kTest : Side::kTrain;
    splits.push_back(MakeSplit(set, side, seed, std::to_string(k)));
  }
  return splits;
}

bool IsBaseline(std::string_view method) { return method == "lr" || method == "ft" || method == "vf" || method == "ca"; }

Status CheckMethodName(std::string_view method) {
  const auto& models = ModelMethods();
  if (IsBaseline(method) || method == kNetworkAlone || std::find(models.begin(), models.end(), method) != models.end())
    return Status::Ok();
  return InvalidArgumentError("unknown method '" + std::string(method) +
                              "' (wd, no_head, wide, deep, no_state, no_task, no_pooling, no_dense, lr, ft, vf, ca)");
}

std::vector<std::string> AllMethods() {
  std::vector<std::string> out = ModelMethods();
  for (const char* b : {"lr", "ft", "vf", "ca"}) out.push_back(b);
  return out;
}

SplitScore ScoreSplit(const ExampleSet& set, const Split& split, Protocol protocol, const Eigen::MatrixXd& p) {
  std::map<size_t, Eigen::Index> position;
  for (size_t i = 0; i < split.test_rows.size(); ++i) position[split.test_rows[i]] = static_cast<Eigen::Index>(i);
  struct Acc {
    double sum = 0;
    size_t n = 0;
    void Add(std::optional<double> v) {
      if (v) sum += *v, ++n;
    }
  };
  // Per cell (a single cell for the context protocol): map, map_neutral, negative, hit.
  std::map<std::pair<std::string, std::string>, std::array<Acc, 4>> cells;
  std::map<std::pair<std::string, std::string>, Acc> class_cells;  // (class, task) -> headline AP
  SplitScore score;
  constexpr int kBins = 10;
  std::array<double, kBins> bin_p{}, bin_pos{}, bin_n{};
  size_t positive_contexts = 0, rejected = 0, calibration_rows = 0;
  for (size_t c : split.test_contexts) {
    const auto& group = set.contexts[c];
    std::vector<double> suitable, not_suitable;
    std::vector<int> labels;
    for (size_t row : group.rows) {
      auto it = position.find(row);
      if (it == position.end()) continue;
      suitable.push_back(p(it->second, embeddings::kColSuitable));
      not_suitable.push_back(p(it->second, embeddings::kColNotSuitable));
      labels.push_back(set.examples[row].label);
    }
    std::vector<bool> pos(labels.size()), neu(labels.size()), neg(labels.size());
    for (size_t i = 0; i < labels.size(); ++i)
      pos[i] = labels[i] == 1, neu[i] = labels[i] == 0, neg[i] = labels[i] == -1;
    auto key = protocol == Protocol::kContext ? std::make_pair(std::string(), std::string())
                                              : std::make_pair(group.task, ClassOf(set, group));
    auto& acc = cells[key];
    for (size_t i = 0; i < suitable.size(); ++i) {
      const double ps = std::isfinite(suitable[i]) ? std::clamp(suitable[i], 0.0, 1.0) : 0.0;
      const int b = std::min(kBins - 1, static_cast<int>(ps * kBins));
      bin_p[b] += ps, bin_pos[b] += pos[i] ? 1.0 : 0.0, bin_n[b] += 1.0, ++calibration_rows;
    }
    if (std::find(pos.begin(), pos.end(), true) != pos.end()) {
      ++positive_contexts;
      if (std::all_of(suitable.begin(), suitable.end(), [](double v) { return !(v >= kRejectThreshold); })) ++rejected;
    }
    auto ap = AveragePrecision(suitable, pos);
    acc[0].Add(ap);
    if (ap) {
      score.context_ap.emplace_back(c, *ap);
      class_cells[{ClassOf(set, group), protocol == Protocol::kContext ? std::string() : group.task}].Add(ap);
    }
    acc[1].Add(ap ? ap : AveragePrecision(suitable, neu));
    acc[2].Add(AveragePrecision(not_suitable, neg));
    if (ap) acc[3].Add(HitAtOne(suitable, pos));
  }
  double* out[4] = {&score.map, &score.map_neutral, &score.negative_map, &score.hit_at_1};
  size_t* count[4] = {&score.contexts, &score.neutral_contexts, &score.negative_contexts, nullptr};
  for (int m = 0; m < 4; ++m) {
    double sum = 0;
    size_t n = 0;
    for (const auto& [key, acc] : cells) {
      if (acc[m].n > 0) sum += acc[m].sum / acc[m].n, ++n;
      if (count[m]) *count[m] += acc[m].n;
    }
    *out[m] = n > 0 ? sum / n : 0.0;
  }
  for (int b = 0; b < kBins; ++b)
    if (bin_n[b] > 0) score.ece += std::abs(bin_p[b] - bin_pos[b]) / static_cast<double>(calibration_rows);
  score.false_rejection = positive_contexts > 0 ? static_cast<double>(rejected) / positive_contexts : 0.0;
  // Per class, aggregated as the headline (context protocol: over contexts; else over cells).
  for (auto it = class_cells.begin(); it != class_cells.end();) {
    const std::string cls = it->first.first;
    double sum = 0;
    size_t n = 0;
    for (; it != class_cells.end() && it->first.first == cls; ++it) sum += it->second.sum / it->second.n, ++n;
    score.class_map.emplace_back(cls, sum / n);
  }
  return score;
}

namespace {

// The leave-one-class-out folds inside `split`'s training rows: each training class tested once
// (if it has a suitable grasp), trained on the other training classes. Never reads test rows.
std::vector<Split> InnerFolds(const ExampleSet& set, const Split& split, const std::vector<size_t>& row_context) {
  std::map<std::string, std::vector<size_t>> contexts_by_class;  // training contexts
  std::set<size_t> seen;
  for (size_t r : split.train_rows)
    if (seen.insert(row_context[r]).second) contexts_by_class[ClassOf(set, set.contexts[row_context[r]])].push_back(row_context[r]);
  std::vector<Split> folds;
  if (contexts_by_class.size() < 2) return folds;
  for (const auto& [cls, held] : contexts_by_class) {
    Split fold;
    fold.seed = split.seed;
    fold.name = split.name + "/" + cls;
    fold.held_out_class = cls;
    bool suitable = false;
    for (size_t c : held) {
      fold.test_contexts.push_back(c);
      AddContextRows(set, c, fold.test_rows);
      for (size_t r : set.contexts[c].rows) suitable |= set.examples[r].label == 1;
    }
    for (const auto& [other, contexts] : contexts_by_class)
      if (other != cls)
        for (size_t c : contexts) AddContextRows(set, c, fold.train_rows);
    if (suitable && !fold.train_rows.empty()) folds.push_back(std::move(fold));
  }
  return folds;
}

// The class-agnostic heads of a run's training sets, fitted once each: a head depends only on
// the training rows and its options, not on the Wide&Deep setting or ablation, so a split's
// methods (and a fold's candidates) share one. Not thread-safe: one per thread's work.
class SharedHeads {
 public:
  explicit SharedHeads(size_t slots) : heads_(slots) {}
  // The head for slot `k` (fitted on `rows` with options.head), nullptr when the options use
  // none; fitted at the first call, refitted when the head options differ from the kept one's.
  StatusOr<const embeddings::ClassAgnosticHead*> For(size_t k, const ExampleSet& set, std::span<const size_t> rows,
                                                     const embeddings::ModelOptions& options) {
    if (!options.class_agnostic_head) return static_cast<const embeddings::ClassAgnosticHead*>(nullptr);
    std::optional<embeddings::ClassAgnosticHead>& slot = heads_[k];
    if (!slot || !(slot->options() == options.head)) {
      CAGE_ASSIGN_OR_RETURN(embeddings::ClassAgnosticHead head, embeddings::ClassAgnosticHead::Fit(set, rows, options.head));
      slot = std::move(head);
    }
    return &*slot;
  }

 private:
  std::vector<std::optional<embeddings::ClassAgnosticHead>> heads_;
};

// The candidate with the best mean headline MAP over `folds` (ties: the earlier; 0 when no fold
// can be scored), each fold trained with its own seed.
StatusOr<size_t> ChooseCandidate(const ExampleSet& set, const std::vector<Split>& folds,
                                 const std::vector<ModelCandidate>& candidates) {
  size_t best = 0;
  double best_score = -1;
  SharedHeads heads(folds.size());  // one class-agnostic head per fold, for every candidate
  for (size_t k = 0; k < candidates.size(); ++k) {
    double sum = 0;
    size_t n = 0;
    for (size_t f = 0; f < folds.size(); ++f) {
      const Split& fold = folds[f];
      embeddings::ModelOptions mo = candidates[k].options;
      mo.seed = fold.seed;
      CAGE_ASSIGN_OR_RETURN(const embeddings::ClassAgnosticHead* head, heads.For(f, set, fold.train_rows, mo));
      CAGE_ASSIGN_OR_RETURN(auto model, embeddings::WideDeepModel::Train(set, fold.train_rows, mo, nullptr, {}, head));
      CAGE_ASSIGN_OR_RETURN(Eigen::MatrixXd p, model->Predict(set, fold.test_rows));
      SplitScore score = ScoreSplit(set, fold, Protocol::kClass, p);
      if (score.contexts > 0) sum += score.map, ++n;
    }
    const double mean = n > 0 ? sum / n : -1;
    if (mean > best_score + 1e-12) best_score = mean, best = k;
  }
  return best;
}

}  // namespace

const MethodResult* EvalReport::Find(Protocol protocol, std::string_view method) const {
  for (const auto& r : results)
    if (r.protocol == protocol && r.method == method) return &r;
  return nullptr;
}

StatusOr<EvalReport> RunEvaluation(const ExampleSet& model_set, const ExampleSet& baseline_set,
                                   const EvalOptions& options, const EvalProgress& progress) {
  const auto start = std::chrono::steady_clock::now();
  if (options.methods.empty()) return InvalidArgumentError("no methods to evaluate");
  if (options.protocols.empty()) return InvalidArgumentError("no protocols to evaluate");
  for (const auto& m : options.methods) CAGE_RETURN_IF_ERROR(CheckMethodName(m));
  if (model_set.size() != baseline_set.size() || model_set.contexts.size() != baseline_set.contexts.size())
    return InvalidArgumentError("model and baseline example sets differ in size");
  for (size_t r = 0; r < model_set.size(); ++r)
    if (model_set.examples[r].context != baseline_set.examples[r].context ||
        model_set.examples[r].label != baseline_set.examples[r].label ||
        model_set.examples[r].grasp != baseline_set.examples[r].grasp)
      return InvalidArgumentError("model and baseline example sets differ at row " + std::to_string(r));
  for (const auto& m : options.methods)
    if (!IsBaseline(m)) {  // a model method: its name is its ablation's (embeddings::ApplyAblation)
      embeddings::ModelOptions probe = options.model;
      CAGE_RETURN_IF_ERROR(embeddings::ApplyAblation(m, &probe));
      CAGE_RETURN_IF_ERROR(probe.Validate());
      for (const ModelCandidate& c : options.candidates) {
        probe = c.options;
        CAGE_RETURN_IF_ERROR(embeddings::ApplyAblation(m, &probe));
        Status valid = probe.Validate();
        if (!valid.ok()) return valid.WithContext("candidate " + c.name);
      }
    }
  std::vector<size_t> row_context(model_set.size(), 0);
  for (size_t c = 0; c < model_set.contexts.size(); ++c)
    for (size_t r : model_set.contexts[c].rows) row_context[r] = c;
  const bool any_model = std::any_of(options.methods.begin(), options.methods.end(),
                                     [](const std::string& m) { return !IsBaseline(m); });

  EvalReport report;
  report.options = options;
  report.examples = model_set.size();
  report.contexts = model_set.contexts.size();

  struct Item {
    Protocol protocol;
    size_t protocol_index;
    size_t split_index;
    const Split* split;
  };
  std::vector<std::vector<Split>> splits(options.protocols.size());
  std::vector<Item> items;
  for (size_t pi = 0; pi < options.protocols.size(); ++pi) {
    CAGE_ASSIGN_OR_RETURN(splits[pi], MakeSplits(model_set, options.protocols[pi], options.split));
    std::vector<uint64_t> seeds;
    std::vector<std::string> names;
    for (const Split& s : splits[pi]) seeds.push_back(s.seed), names.push_back(s.name);
    report.split_seeds.push_back({options.protocols[pi], seeds});
    report.split_names.push_back({options.protocols[pi], names});
  }
  for (size_t pi = 0; pi < options.protocols.size(); ++pi)
    for (size_t si = 0; si < splits[pi].size(); ++si) items.push_back({options.protocols[pi], pi, si, &splits[pi][si]});

  // Nested selection, one choice per (protocol, held-out class) — the splits of a class protocol
  // that test the same class pool their inner folds — or per split for other protocols. Groups
  // run in parallel; a group's choice depends only on its training rows.
  std::vector<int> choice(items.size(), -1);
  std::vector<std::string> selected(items.size());
  if (any_model && !options.candidates.empty()) {
    std::map<std::pair<size_t, std::string>, std::vector<size_t>> groups;  // (protocol, class or split) -> items
    for (size_t i = 0; i < items.size(); ++i) {
      const Protocol p = items[i].protocol;
      if (std::find(options.nested_protocols.begin(), options.nested_protocols.end(), p) == options.nested_protocols.end())
        continue;
      const std::string key = IsClassProtocol(p) ? items[i].split->held_out_class : items[i].split->name;
      groups[{items[i].protocol_index, key}].push_back(i);
    }
    std::vector<std::vector<size_t>> list;
    for (auto& [key, members] : groups) list.push_back(std::move(members));
    std::vector<Status> group_errors(list.size());
    std::atomic<size_t> next_group{0};
    auto select = [&] {
      for (size_t g = next_group++; g < list.size(); g = next_group++) {
        std::vector<Split> folds;
        for (size_t i : list[g]) {
          auto inner = InnerFolds(model_set, *items[i].split, row_context);
          for (auto& f : inner) folds.push_back(std::move(f));
        }
        auto best = ChooseCandidate(model_set, folds, options.candidates);
        if (!best.ok()) {
          group_errors[g] = best.status().WithContext(std::string(ProtocolName(items[list[g].front()].protocol)) +
                                                      " nested selection");
          continue;
        }
        for (size_t i : list[g]) choice[i] = static_cast<int>(*best), selected[i] = options.candidates[*best].name;
      }
    };
    const int group_jobs = std::max(1, std::min<int>(options.jobs, static_cast<int>(list.size())));
    std::vector<std::thread> selectors;
    for (int j = 1; j < group_jobs; ++j) selectors.emplace_back(select);
    select();
    for (auto& t : selectors) t.join();
    for (const Status& s : group_errors) CAGE_RETURN_IF_ERROR(s);
  }

  const size_t methods = options.methods.size();
  // scores[item][method]
  std::vector<std::vector<SplitScore>> scores(items.size(), std::vector<SplitScore>(methods));
  std::vector<std::vector<double>> seconds(items.size(), std::vector<double>(methods, 0.0));
  std::vector<Status> errors(items.size());
  std::atomic<size_t> next{0};
  std::mutex progress_mutex;
  size_t done = 0;
  const size_t total = items.size() * methods;

  auto work = [&] {
    for (size_t i = next++; i < items.size(); i = next++) {
      const Item& item = items[i];
      const Split& split = *item.split;
      const embeddings::ModelOptions* base =
          choice[i] >= 0 ? &options.candidates[static_cast<size_t>(choice[i])].options : &options.model;
      SharedHeads heads(1);  // this split's, for all its methods
      for (size_t m = 0; m < methods; ++m) {
        const std::string& method = options.methods[m];
        const auto t0 = std::chrono::steady_clock::now();
        StatusOr<Eigen::MatrixXd> p = Status(StatusCode::kInternal, "not run");
        if (method == "ca") {
          p = RandomBaseline(split.test_rows.size(), split.seed);
        } else if (method == "lr") {
          // The baselines' walk: the object's shape is there whatever the model reads.
          p = LinearProbeBaseline(baseline_set, split.train_rows, split.test_rows);
        } else if (method == "ft") {
          p = FrequencyTableBaseline(model_set, split.train_rows, split.test_rows);
        } else if (method == "vf") {
          p = VisualKnnBaseline(baseline_set, split.train_rows, split.test_rows, options.vf);
        } else {
          embeddings::ModelOptions mo = *base;
          Status s = embeddings::ApplyAblation(method, &mo);
          mo.seed = split.seed;
          StatusOr<const embeddings::ClassAgnosticHead*> head = s.ok() ? heads.For(0, model_set, split.train_rows, mo)
                                                                       : StatusOr<const embeddings::ClassAgnosticHead*>(s);
          if (!head.ok()) s = head.status();
          if (s.ok()) {
            auto model = embeddings::WideDeepModel::Train(model_set, split.train_rows, mo, nullptr, {}, *head);
            if (model.ok()) p = (*model)->Predict(model_set, split.test_rows);
            else p = model.status();
          } else {
            p = s;
          }
        }
        seconds[i][m] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        if (!p.ok()) {
          errors[i] = p.status().WithContext(std::string(ProtocolName(item.protocol)) + " split " +
                                             std::to_string(item.split_index) + " " + method);
          break;
        }
        scores[i][m] = ScoreSplit(model_set, split, item.protocol, *p);
        if (progress) {
          std::lock_guard<std::mutex> lock(progress_mutex);
          ++done;
          progress(done, total, std::string(ProtocolName(item.protocol)) + " " + method);
        }
      }
    }
  };
  const int jobs = std::max(1, std::min<int>(options.jobs, static_cast<int>(items.size())));
  std::vector<std::thread> threads;
  for (int j = 1; j < jobs; ++j) threads.emplace_back(work);
  work();
  for (auto& t : threads) t.join();
  for (const Status& s : errors) CAGE_RETURN_IF_ERROR(s);

  for (size_t pi = 0; pi < options.protocols.size(); ++pi) {
    const Protocol protocol = options.protocols[pi];
    std::vector<MethodResult> block;
    for (size_t m = 0; m < methods; ++m) {
      MethodResult r;
      r.method = options.methods[m];
      r.protocol = protocol;
      for (size_t i = 0; i < items.size(); ++i)
        if (items[i].protocol_index == pi) {
          r.splits.push_back(scores[i][m]);
          r.train_seconds += seconds[i][m];
          if (!IsBaseline(r.method)) r.selected.push_back(selected[i]);
        }
      if (std::all_of(r.selected.begin(), r.selected.end(), [](const std::string& x) { return x.empty(); }))
        r.selected.clear();
      std::map<std::string, std::vector<double>> per_class;
      for (const auto& s : r.splits)
        for (const auto& [cls, v] : s.class_map) per_class[cls].push_back(v);
      for (const auto& [cls, values] : per_class) r.class_map.emplace_back(cls, ComputeMeanStd(values));
      std::vector<double> a, b, c, d, e, f;
      for (const auto& s : r.splits) {
        if (s.contexts > 0) a.push_back(s.map), d.push_back(s.hit_at_1), e.push_back(s.ece), f.push_back(s.false_rejection);
        if (s.neutral_contexts > 0) b.push_back(s.map_neutral);
        if (s.negative_contexts > 0) c.push_back(s.negative_map);
      }
      r.map = ComputeMeanStd(a), r.map_neutral = ComputeMeanStd(b), r.negative_map = ComputeMeanStd(c);
      r.hit_at_1 = ComputeMeanStd(d);
      r.ece = ComputeMeanStd(e), r.false_rejection = ComputeMeanStd(f);
      block.push_back(std::move(r));
    }
    const MethodResult* best = nullptr;
    for (const auto& r : block)
      if (IsBaseline(r.method) && (!best || r.map.mean > best->map.mean)) best = &r;
    if (best) {
      report.best_baseline.push_back({protocol, best->method});
      const std::vector<SplitScore>& base_splits = best->splits;  // only vs_best_baseline changes below
      const std::string& best_name = best->method;
      for (auto& r : block) {
        if (r.method == best_name) continue;
        std::vector<double> mine, base;  // paired over the splits where both have a headline MAP
        for (size_t k = 0; k < r.splits.size(); ++k)
          if (r.splits[k].contexts > 0 && base_splits[k].contexts > 0)
            mine.push_back(r.splits[k].map), base.push_back(base_splits[k].map);
        r.vs_best_baseline = PairedTTest(mine, base);
        mine.clear(), base.clear();  // paired over every test context with a headline AP
        for (size_t k = 0; k < r.splits.size(); ++k) {
          const auto& a = r.splits[k].context_ap;
          const auto& b = base_splits[k].context_ap;
          for (size_t j = 0; j < a.size() && j < b.size(); ++j)
            if (a[j].first == b[j].first) mine.push_back(a[j].second), base.push_back(b[j].second);
        }
        r.vs_best_baseline_contexts = PairedTTest(mine, base);
      }
    }
    for (auto& r : block) report.results.push_back(std::move(r));
  }
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

StatusOr<TrainTestSet> MergeTrainTest(const ExampleSet& train, const ExampleSet& test) {
  if (train.contexts.empty()) return InvalidArgumentError("train-test: the training set has no labelled contexts");
  if (test.contexts.empty()) return InvalidArgumentError("train-test: the test set has no labelled contexts");
  const auto& a = train.options;
  const auto& b = test.options;
  if (a.grasp_descriptor != b.grasp_descriptor || a.object_descriptor != b.object_descriptor ||
      a.object_esf != b.object_esf || a.grasp_descriptor_dims != b.grasp_descriptor_dims ||
      a.grasp_semantics != b.grasp_semantics)
    return InvalidArgumentError("train-test: the two example sets were walked with different feature options");
  TrainTestSet out;
  out.set = train;
  ExampleSet& set = out.set;
  const int object_offset = static_cast<int>(set.objects.size()), grasp_offset = static_cast<int>(set.grasps.size());
  const auto fact_offset = static_cast<uint32_t>(set.facts.size());
  const size_t row_offset = set.examples.size();
  set.objects.insert(set.objects.end(), test.objects.begin(), test.objects.end());
  set.grasps.insert(set.grasps.end(), test.grasps.begin(), test.grasps.end());
  set.facts.insert(set.facts.end(), test.facts.begin(), test.facts.end());
  for (embeddings::Example e : test.examples) {
    e.context = "test/" + e.context;
    e.object += object_offset;
    e.grasp += grasp_offset;
    for (uint32_t& f : e.facts) f += fact_offset;
    set.examples.push_back(std::move(e));
  }
  out.first_test_context = set.contexts.size();
  for (embeddings::ContextGroup g : test.contexts) {
    g.context = "test/" + g.context;
    g.object += object_offset;
    for (size_t& r : g.rows) r += row_offset;
    set.contexts.push_back(std::move(g));
  }

  // What the test side uses that training never saw.
  enum Field { kClassF, kTaskF, kStateF, kAffordanceF, kMaterialF, kFields };
  const char* kNames[kFields] = {"object class", "task", "state", "part affordance", "part material"};
  auto values_of = [](const ExampleSet& s, const embeddings::ContextGroup& g) {
    std::array<std::set<std::string>, kFields> v;
    const embeddings::ObjectFeatures& o = s.objects[g.object];
    v[kClassF].insert(o.object_class);
    v[kTaskF].insert(g.task);
    if (!g.state.empty()) v[kStateF].insert(g.state);
    for (const auto& p : o.parts) {
      if (!p.affordance.empty()) v[kAffordanceF].insert(p.affordance);
      if (!p.material.empty()) v[kMaterialF].insert(p.material);
    }
    for (size_t r : g.rows) {
      const embeddings::GraspFeatures& gf = s.grasps[s.examples[r].grasp];
      if (!gf.affordance.empty()) v[kAffordanceF].insert(gf.affordance);
      if (!gf.material.empty()) v[kMaterialF].insert(gf.material);
    }
    return v;
  };
  std::array<std::set<std::string>, kFields> seen;
  for (const auto& g : train.contexts) {
    auto v = values_of(train, g);
    for (int f = 0; f < kFields; ++f) seen[f].insert(v[f].begin(), v[f].end());
  }
  std::array<std::set<std::string>, kFields> unseen;
  std::array<size_t, kFields> contexts{};
  for (const auto& g : test.contexts) {
    auto v = values_of(test, g);
    for (int f = 0; f < kFields; ++f) {
      bool any = false;
      for (const auto& x : v[f])
        if (!seen[f].count(x)) unseen[f].insert(x), any = true;
      contexts[f] += any;
    }
  }
  for (int f = 0; f < kFields; ++f)
    if (!unseen[f].empty())
      out.gaps.push_back({kNames[f], std::vector<std::string>(unseen[f].begin(), unseen[f].end()), contexts[f]});
  return out;
}

}  // namespace cage::datasets
