// `cage bench explain` — how faithful the explanations are, and what they cost.
//
// Faithfulness, ERASER-style (DeYoung et al. 2020), on the test rows of SG14000-R's
// context-aware splits, in ERASER's own form first — the probability of the predicted answer
// (suitable when p(suitable) >= 0.5, else not suitable) with the groups cited for that answer —
// then in p(suitable) (every row, and the rows called suitable). The splits are `cage eval
// --protocol context`'s (datasets::MakeSplits), each split's model trained as `cage train`
// trains (the command line's model options):
//   comprehensiveness@k: p(suitable) minus p(suitable) with the k groups the explanation ranks
//     highest (largest attribution to suitable) set to the baseline, against k random groups of
//     the same row (seeded) set to the baseline; a faithful explanation's drop is much larger;
//   sufficiency@k: p(suitable) minus p(suitable) with only those k groups kept (every other at
//     the baseline), against k random ones kept; a faithful explanation's is smaller.
// Setting a group "to the baseline" is the attribution's own baseline (attribution.h): its
// categorical value out of vocabulary, its measure at the training mean
// (WideDeepModel::ProbabilitiesKeeping).
// Cost: Attribute of one row, Ranker::Explain of one grasp with and without --versus, a traced
// and an untraced Ranker::Rank of a 50-grasp context, all in this process (medians).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <numeric>
#include <random>
#include <vector>

#include "cage/datasets/evaluation.h"
#include "cage/embeddings/attribution.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/timing.h"
#include "cli/bench_stats.h"
#include "cli/commands.h"
#include "cli/train_common.h"

namespace cage::cli {
namespace {

using embeddings::Attribution;
using embeddings::ExampleSet;
using embeddings::WideDeepModel;
using Clock = std::chrono::steady_clock;

struct BenchArgs {
  std::string data = DefaultData();
  uint64_t seed = datasets::SplitOptions{}.seed;  // `cage eval`'s
  int splits = 3;
  uint64_t random_seed = 25;  // the random groups
  int repeats = 200;
  ModelArgs model;
};

// Sums of drops over rows, per k.
struct Erasure {
  double top = 0, random = 0;  // comprehensiveness: p - p(erased)
  double keep_top = 0, keep_random = 0;  // sufficiency: p - p(only these kept)
  size_t rows = 0;
};

constexpr int kKs[] = {1, 3, 5};

double Us(Clock::time_point t0) { return std::chrono::duration<double, std::micro>(Clock::now() - t0).count(); }

int RunBench(const BenchArgs& a) {
  auto options = ToOptions(a.model);
  if (!options.ok()) return Fail("cage bench explain", options.status().ToString(), kExitUsage);
  auto store = LoadTrainingStore("", a.data, false);
  if (!store.ok()) return Fail("cage bench explain", store.status().ToString(), kExitError);
  auto set = embeddings::ExtractExamples(**store, options->features);
  if (!set.ok()) return Fail("cage bench explain", set.status().ToString(), kExitError);
  auto splits = datasets::MakeSplits(*set, datasets::Protocol::kContext, {.splits = a.splits, .seed = a.seed});
  if (!splits.ok()) return Fail("cage bench explain", splits.status().ToString(), kExitError);
  std::printf("SG14000-R: %zu labelled pairs; %d context-aware splits of `cage eval --protocol context --seed %llu`\n",
              set->size(), a.splits, static_cast<unsigned long long>(a.seed));
  std::printf("model: %s\n", options->Summary().c_str());

  Erasure all[std::size(kKs)], suitable[std::size(kKs)], predicted[std::size(kKs)];
  std::mt19937_64 rng(a.random_seed);
  std::vector<double> attribute_us, completeness;
  double worst_completeness = 0;
  size_t head_rows = 0;
  std::shared_ptr<const WideDeepModel> last_model;
  for (const datasets::Split& split : *splits) {
    embeddings::ModelOptions o = *options;
    o.seed = split.seed;
    auto model = WideDeepModel::Train(*set, split.train_rows, o);
    if (!model.ok()) return Fail("cage bench explain", model.status().ToString(), kExitError);
    auto scored = (*model)->Score(*set);
    if (!scored.ok()) return Fail("cage bench explain", scored.status().ToString(), kExitError);
    std::vector<Attribution> attributions;
    for (size_t row : split.test_rows) {
      const size_t rows[1] = {row};
      const auto t0 = Clock::now();
      if (Status s = (*model)->Attribute(*set, *scored, rows, &attributions); !s.ok())
        return Fail("cage bench explain", s.ToString(), kExitError);
      attribute_us.push_back(Us(t0));
      const Attribution& at = attributions.front();
      head_rows += at.class_agnostic;
      double sum = 0;
      for (const auto& g : at.groups) sum += g.value_attribution;
      worst_completeness = std::max(worst_completeness, std::abs(sum - (at.logit - at.baseline_logit)));
      const size_t n = at.groups.size();
      if (n == 0) continue;
      std::vector<size_t> by_value(n);
      std::iota(by_value.begin(), by_value.end(), size_t{0});
      std::stable_sort(by_value.begin(), by_value.end(), [&](size_t x, size_t y) {
        return at.groups[x].value_attribution > at.groups[y].value_attribution;
      });
      const double p = (*scored).probabilities()(static_cast<Eigen::Index>(row), embeddings::kColSuitable);
      auto p_with = [&](const std::vector<size_t>& chosen, bool keep_only) {
        std::vector<double> keep(n, keep_only ? 0.0 : 1.0);
        for (size_t g : chosen) keep[g] = keep_only ? 1.0 : 0.0;
        auto q = (*model)->ProbabilitiesKeeping(*set, *scored, row, at, keep);
        return q.ok() ? (*q)(embeddings::kColSuitable) : p;
      };
      // ERASER's own form: the probability of the predicted answer (suitable when p >= 0.5, else
      // not), the groups cited for it (largest attribution towards it) against random ones.
      const bool says_suitable = p >= 0.5;
      std::vector<size_t> for_answer = by_value;
      if (!says_suitable) std::reverse(for_answer.begin(), for_answer.end());
      for (size_t ki = 0; ki < std::size(kKs); ++ki) {
        const size_t k = std::min<size_t>(static_cast<size_t>(kKs[ki]), n);
        const std::vector<size_t> cited(for_answer.begin(), for_answer.begin() + static_cast<long>(k));
        std::vector<size_t> drawn = for_answer;
        std::shuffle(drawn.begin(), drawn.end(), rng);
        drawn.resize(k);
        const double sign = says_suitable ? 1.0 : -1.0;  // the answer's probability: p or 1 - p
        Erasure& e = predicted[ki];
        e.top += sign * (p - p_with(cited, false));
        e.random += sign * (p - p_with(drawn, false));
        e.keep_top += sign * (p - p_with(cited, true));
        e.keep_random += sign * (p - p_with(drawn, true));
        ++e.rows;
      }
      for (size_t ki = 0; ki < std::size(kKs); ++ki) {
        const size_t k = std::min<size_t>(static_cast<size_t>(kKs[ki]), n);
        const std::vector<size_t> top(by_value.begin(), by_value.begin() + static_cast<long>(k));
        std::vector<size_t> shuffled = by_value;
        std::shuffle(shuffled.begin(), shuffled.end(), rng);
        const std::vector<size_t> random(shuffled.begin(), shuffled.begin() + static_cast<long>(k));
        const double e_top = p - p_with(top, false), e_random = p - p_with(random, false);
        const double s_top = p - p_with(top, true), s_random = p - p_with(random, true);
        for (Erasure* e : {&all[ki], p >= 0.5 ? &suitable[ki] : nullptr}) {
          if (!e) continue;
          e->top += e_top;
          e->random += e_random;
          e->keep_top += s_top;
          e->keep_random += s_random;
          ++e->rows;
        }
      }
    }
    last_model = std::shared_ptr<const WideDeepModel>(std::move(*model));
  }
  std::printf("\ncompleteness: largest |sum of attributions - (F - F(baseline))| %.2e over %zu test rows (%zu scored by "
              "the class-agnostic head)\n",
              worst_completeness, attribute_us.size(), head_rows);
  auto print = [](const char* title, const Erasure* e) {
    std::printf("\n%s (%zu rows)\n  k   comprehensiveness: top-k   random-k   ratio   sufficiency: top-k   random-k\n", title,
                e[0].rows);
    for (size_t ki = 0; ki < std::size(kKs); ++ki) {
      const double n = std::max<size_t>(1, e[ki].rows);
      const double top = e[ki].top / n, random = e[ki].random / n;
      std::printf("  %d   %+.4f   %+.4f   %s   %+.4f   %+.4f\n", kKs[ki], top, random,
                  random > 0 ? (std::to_string(top / random).substr(0, 5) + "x").c_str() : "n/a",
                  e[ki].keep_top / n, e[ki].keep_random / n);
    }
  };
  print("every test row, the predicted answer (suitable if p >= 0.5, else not suitable): mean drop in its probability, "
        "groups cited for it",
        predicted);
  print("every test row: mean drop in p(suitable), groups cited for suitable", all);
  print("test rows the model calls suitable (p >= 0.5): mean drop in p(suitable)", suitable);
  auto verdict = [](const char* what, const Erasure& e) {
    const double n = std::max<size_t>(1, e.rows);
    const double top = e.top / n, random = e.random / n;
    std::printf("comprehensiveness@3, %s: top-3 %.4f vs random-3 %.4f = %s (target >= 3x) — %s\n", what, top, random,
                random > 0 ? (std::to_string(top / random).substr(0, 4) + "x").c_str() : "no ratio (random-3 <= 0)",
                random > 0 && top >= 3 * random ? "met" : "NOT met");
  };
  std::printf("\n");
  verdict("the predicted answer, every test row", predicted[1]);
  verdict("p(suitable), every test row", all[1]);
  verdict("p(suitable), rows called suitable", suitable[1]);

  // Cost, on the last split's model: a 50-grasp context of the store ranked and explained.
  auto ranker = embeddings::Ranker::FromModel(**store, last_model);
  if (!ranker.ok()) return Fail("cage bench explain", ranker.status().ToString(), kExitError);
  const embeddings::ContextGroup* ctx = nullptr;
  for (const auto& c : set->contexts)
    if (!ctx || c.rows.size() > ctx->rows.size()) ctx = &c;
  embeddings::RankRequest r;
  r.task = ctx->task;
  r.state = ctx->state;
  r.object.id = set->objects[ctx->object].object;
  for (size_t i = 0; i < ctx->rows.size() && r.grasps.size() < 50; ++i) r.grasps.push_back({.id = set->grasp_of(ctx->rows[i]).grasp});
  (*ranker)->Warm();
  auto first = (*ranker)->Rank(r);
  if (!first.ok()) return Fail("cage bench explain", first.status().ToString(), kExitError);
  const std::string best = first->grasps.front().id, worst = first->grasps.back().id;
  std::vector<double> rank_plain, rank_traced, explain_one, explain_versus;
  for (int i = 0; i < a.repeats; ++i) {
    r.explain = false;
    auto t0 = Clock::now();
    auto x = (*ranker)->Rank(r);
    rank_plain.push_back(Us(t0));
    r.explain = true;
    t0 = Clock::now();
    auto y = (*ranker)->Rank(r);
    rank_traced.push_back(Us(t0));
    t0 = Clock::now();
    auto e1 = (*ranker)->Explain(r, best);
    explain_one.push_back(Us(t0));
    t0 = Clock::now();
    auto e2 = (*ranker)->Explain(r, best, worst);
    explain_versus.push_back(Us(t0));
    if (!x.ok() || !y.ok() || !e1.ok() || !e2.ok()) return Fail("cage bench explain", "a request failed", kExitError);
  }
  std::printf("\ncost (median of %d, µs; %zu grasps of %s for %s):\n", a.repeats, r.grasps.size(), r.object.id.c_str(),
              r.task.c_str());
  std::printf("  Attribute, one row: %.1f (p99 %.1f)\n", Median(attribute_us), Percentile(attribute_us, 0.99));
  const double plain = Median(rank_plain), traced = Median(rank_traced);
  std::printf("  Ranker::Rank untraced %.1f, traced %.1f = %.2fx (target <= 2.5x)\n", plain, traced, traced / plain);
  const double versus = Median(explain_versus);
  std::printf("  Ranker::Explain one grasp %.1f, with --versus %.1f (target <= 1000) — %s\n", Median(explain_one), versus,
              versus <= 1000 ? "met" : "NOT met");
  return kExitOk;
}

}  // namespace

void RegisterExplainBench(CommandGroups& groups) {
  auto args = std::make_shared<BenchArgs>();
  CLI::App* cmd = groups.bench->add_subcommand(
      "explain", "Faithfulness of the explanations (ERASER comprehensiveness and sufficiency on SG14000-R's "
                 "context-aware test splits) and their cost");
  cmd->add_option("--data", args->data, "SG14000-R folder")->capture_default_str();
  cmd->add_option("--split-seed", args->seed, "Seed of the context protocol's splits (as cage eval --seed)")->capture_default_str();
  cmd->add_option("--splits", args->splits, "Context-aware splits evaluated")->capture_default_str()->check(CLI::Range(1, 10));
  cmd->add_option("--random-seed", args->random_seed, "Seed of the random groups")->capture_default_str();
  cmd->add_option("--repeats", args->repeats, "Timed requests of each kind")->capture_default_str()->check(CLI::Range(1, 100000));
  AddModelOptions(cmd, &args->model);
  cmd->callback([args] { ExitWith(RunBench(*args)); });
}

}  // namespace cage::cli
