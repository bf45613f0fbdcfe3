#include "cage/datasets/evaluation.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <map>
#include <mutex>
#include <random>
#include <set>
#include <thread>

#include "cage/datasets/baselines.h"

namespace cage::datasets {
namespace {

using embeddings::ExampleSet;

const std::vector<std::string>& ModelMethods() {
  static const std::vector<std::string> kNames = {"wd", "wide", "deep", "no_state", "no_task", "no_pooling", "no_dense"};
  return kNames;
}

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
StatusOr<std::vector<Split>> MakeClassSplits(const ExampleSet& set, const SplitOptions& options) {
  std::set<std::string> classes, tasks;
  for (const auto& c : set.contexts) classes.insert(ClassOf(set, c)), tasks.insert(c.task);
  if (classes.size() < 2) return InvalidArgumentError("class protocol needs at least two object classes");
  const size_t n = set.contexts.size();
  std::vector<Split> splits;
  int k = 0;
  auto add = [&](const std::vector<Side>& side, std::string name) {
    Split split = MakeSplit(set, side, SplitSeed(options.seed, Protocol::kClass, k), std::move(name));
    if (split.train_rows.empty() || split.test_rows.empty()) return;  // nothing to train on, or to test
    ++k;
    splits.push_back(std::move(split));
  };
  if (options.class_training == ClassTraining::kAllTasks) {
    for (const std::string& held_out : classes) {
      std::vector<Side> side(n);
      for (size_t c = 0; c < n; ++c) side[c] = ClassOf(set, set.contexts[c]) == held_out ? Side::kTest : Side::kTrain;
      add(side, held_out);
    }
  } else {
    for (const std::string& task : tasks)
      for (const std::string& held_out : classes) {
        std::vector<Side> side(n, Side::kNone);
        for (size_t c = 0; c < n; ++c)
          if (set.contexts[c].task == task)
            side[c] = ClassOf(set, set.contexts[c]) == held_out ? Side::kTest : Side::kTrain;
        add(side, task + ":" + held_out);  // skipped when the task has no other class, or not this one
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
  }
  return "?";
}

const char* ClassTrainingName(ClassTraining training) {
  return training == ClassTraining::kSameTask ? "same-task" : "all-tasks";
}

StatusOr<ClassTraining> ParseClassTraining(std::string_view text) {
  if (text == "same-task") return ClassTraining::kSameTask;
  if (text == "all-tasks") return ClassTraining::kAllTasks;
  return InvalidArgumentError("unknown class training '" + std::string(text) + "' (same-task, all-tasks)");
}

StatusOr<std::vector<Protocol>> ParseProtocols(std::string_view text) {
  if (text == "all") return std::vector<Protocol>{Protocol::kContext, Protocol::kInstance, Protocol::kClass};
  std::vector<Protocol> out;
  size_t start = 0;
  while (start <= text.size()) {
    size_t end = text.find(',', start);
    if (end == std::string_view::npos) end = text.size();
    std::string_view name = text.substr(start, end - start);
    if (name == "context") out.push_back(Protocol::kContext);
    else if (name == "instance") out.push_back(Protocol::kInstance);
    else if (name == "class") out.push_back(Protocol::kClass);
    else return InvalidArgumentError("unknown protocol '" + std::string(name) + "' (context, instance, class, all)");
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
  if (protocol == Protocol::kClass) return MakeClassSplits(set, options);
  if (options.splits < 1) return InvalidArgumentError("splits must be >= 1");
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

bool IsBaseline(std::string_view method) { return method == "ft" || method == "vf" || method == "ca"; }

Status CheckMethodName(std::string_view method) {
  const auto& models = ModelMethods();
  if (IsBaseline(method) || std::find(models.begin(), models.end(), method) != models.end()) return Status::Ok();
  return InvalidArgumentError("unknown method '" + std::string(method) +
                              "' (wd, wide, deep, no_state, no_task, no_pooling, no_dense, ft, vf, ca)");
}

std::vector<std::string> AllMethods() {
  std::vector<std::string> out = ModelMethods();
  for (const char* b : {"ft", "vf", "ca"}) out.push_back(b);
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
  SplitScore score;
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
    auto ap = AveragePrecision(suitable, pos);
    acc[0].Add(ap);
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
  return score;
}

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
    }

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
      for (size_t m = 0; m < methods; ++m) {
        const std::string& method = options.methods[m];
        const auto t0 = std::chrono::steady_clock::now();
        StatusOr<Eigen::MatrixXd> p = Status(StatusCode::kInternal, "not run");
        if (method == "ca") {
          p = RandomBaseline(split.test_rows.size(), split.seed);
        } else if (method == "ft") {
          p = FrequencyTableBaseline(model_set, split.train_rows, split.test_rows);
        } else if (method == "vf") {
          p = VisualKnnBaseline(baseline_set, split.train_rows, split.test_rows, options.vf);
        } else {
          embeddings::ModelOptions mo = options.model;
          Status s = embeddings::ApplyAblation(method, &mo);
          mo.seed = split.seed;
          if (s.ok()) {
            auto model = embeddings::WideDeepModel::Train(model_set, split.train_rows, mo);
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
        if (items[i].protocol_index == pi) r.splits.push_back(scores[i][m]), r.train_seconds += seconds[i][m];
      std::vector<double> a, b, c, d;
      for (const auto& s : r.splits) {
        if (s.contexts > 0) a.push_back(s.map), d.push_back(s.hit_at_1);
        if (s.neutral_contexts > 0) b.push_back(s.map_neutral);
        if (s.negative_contexts > 0) c.push_back(s.negative_map);
      }
      r.map = ComputeMeanStd(a), r.map_neutral = ComputeMeanStd(b), r.negative_map = ComputeMeanStd(c);
      r.hit_at_1 = ComputeMeanStd(d);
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
      }
    }
    for (auto& r : block) report.results.push_back(std::move(r));
  }
  report.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return report;
}

}  // namespace cage::datasets
