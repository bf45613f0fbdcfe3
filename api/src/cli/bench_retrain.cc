// `cage bench retrain` — bounded against full retraining on SG14000-R with labels arriving in
// batches (docs/service.md, "Bounded retraining"). On each context-aware split of `cage eval`
// (datasets::MakeSplits, the evaluation's preset model options): a model trained on a share of
// the split's training contexts; the other training contexts' labels then arrive in --batches
// batches, and after each one the two ways the retrainer can learn them are applied, each from
// its own previous model:
//   full:    the warm start of `cage serve --retrain-*` — --epochs over every label seen so far;
//   bounded: `--retrain-bounded` — the batch's rows (each --epochs times, as often as a full
//            pass shows them) and a seeded sample of the labels seen before
//            (api::BoundedTrainingRows), --bounded-steps batches in all, one pass; every
//            --full-every-th retraining a full one (0: never).
// Test MAP (datasets::ScoreSplit, the split's test contexts) after the last batch, per split and
// averaged, and the time of a retraining, with a model trained from scratch on every training
// label as the reference.
#include <algorithm>
#include <cstdlib>
#include <chrono>
#include <cstdio>
#include <numeric>
#include <random>
#include <vector>

#include "cage/api/retrainer.h"
#include "cage/datasets/evaluation.h"
#include "cage/embeddings/class_agnostic.h"
#include "cage/embeddings/model.h"
#include "cage/kg/timing.h"
#include "cli/bench_stats.h"
#include "cli/commands.h"
#include "cli/train_common.h"

namespace cage::cli {
namespace {

using Clock = std::chrono::steady_clock;

struct RetrainBenchOptions {
  std::string data = DefaultData();
  int splits = 3;
  uint64_t seed = datasets::SplitOptions{}.seed;
  double initial = 0.5;  // share of the training contexts the first model is trained on
  int batches = 5;
  int epochs = 3;        // the full warm start's (RetrainOptions::epochs)
  int bounded_steps = 150;
  int full_every = 0;
  double learning_rate = 1e-3;
};

int Failed(const std::string& what, const Status& s) { return Fail("cage bench retrain: " + what, s, kExitError); }

int RunBench(const RetrainBenchOptions& o) {
  auto store = LoadTrainingStore("", o.data, /*grasp_parts=*/true);
  if (!store.ok()) return Failed("store", store.status());
  const embeddings::ModelOptions preset = datasets::EvalPresetModelOptions();
  auto set = embeddings::ExtractExamples(**store, preset.features);
  if (!set.ok()) return Failed("examples", set.status());
  auto splits = datasets::MakeSplits(*set, datasets::Protocol::kContext, {.splits = o.splits, .seed = o.seed});
  if (!splits.ok()) return Failed("splits", splits.status());
  std::printf("cage bench retrain: SG14000-R, %zu labels; %d context-aware splits (seed %llu); first model on %.0f%% of a "
              "split's training contexts, the rest in %d batches\n"
              "  full: %d epochs over every label seen, lr %g; bounded: the batch + a replayed sample, %d steps, one pass, a "
              "full one every %d (0 = never)\n",
              set->size(), o.splits, static_cast<unsigned long long>(o.seed), 100 * o.initial, o.batches, o.epochs,
              o.learning_rate, o.bounded_steps, o.full_every);
  std::vector<double> map_full, map_bounded, map_scratch, full_ms, bounded_ms;
  for (const datasets::Split& split : *splits) {
    // The split's training contexts, in a seeded order.
    std::vector<size_t> contexts;
    {
      std::vector<char> is_train(set->size(), 0);
      for (size_t r : split.train_rows) is_train[r] = 1;
      for (size_t c = 0; c < set->contexts.size(); ++c)
        if (!set->contexts[c].rows.empty() && is_train[set->contexts[c].rows.front()]) contexts.push_back(c);
    }
    std::mt19937_64 rng(split.seed);
    std::shuffle(contexts.begin(), contexts.end(), rng);
    const size_t first = static_cast<size_t>(o.initial * static_cast<double>(contexts.size()));
    std::vector<size_t> seen;
    for (size_t i = 0; i < first; ++i)
      for (size_t r : set->contexts[contexts[i]].rows) seen.push_back(r);
    embeddings::ModelOptions options = preset;
    options.seed = split.seed;
    auto base = embeddings::WideDeepModel::Train(*set, seen, options);
    if (!base.ok()) return Failed("the first model", base.status());
    auto scratch = embeddings::WideDeepModel::Train(*set, split.train_rows, options);
    if (!scratch.ok()) return Failed("the reference model", scratch.status());
    std::unique_ptr<embeddings::WideDeepModel> full, bounded;
    const embeddings::WideDeepModel* full_from = base->get();
    const embeddings::WideDeepModel* bounded_from = base->get();
    const size_t per_batch = (contexts.size() - first + static_cast<size_t>(o.batches) - 1) / static_cast<size_t>(o.batches);
    int since_full = 0;
    for (int b = 0; b < o.batches; ++b) {
      std::vector<size_t> batch;
      for (size_t i = first + static_cast<size_t>(b) * per_batch; i < std::min(contexts.size(), first + (b + 1) * per_batch); ++i)
        for (size_t r : set->contexts[contexts[i]].rows) batch.push_back(r);
      const std::vector<size_t> before = seen;
      seen.insert(seen.end(), batch.begin(), batch.end());
      const uint64_t seed = split.seed + static_cast<uint64_t>(b) + 1;
      auto t = Clock::now();
      auto f = embeddings::WideDeepModel::ContinueTraining(*full_from, *set, seen,
                                                            {.epochs = o.epochs, .learning_rate = o.learning_rate, .seed = seed});
      if (!f.ok()) return Failed("full retraining", f.status());
      full_ms.push_back(SecondsSince(t) * 1e3);
      full = std::move(f).value();
      full_from = full.get();
      t = Clock::now();
      StatusOr<std::unique_ptr<embeddings::WideDeepModel>> g = InternalError("not trained");
      if (o.full_every > 0 && ++since_full >= o.full_every) {
        since_full = 0;
        g = embeddings::WideDeepModel::ContinueTraining(*bounded_from, *set, seen,
                                                         {.epochs = o.epochs, .learning_rate = o.learning_rate, .seed = seed});
      } else {
        const std::vector<size_t> rows =
            api::BoundedTrainingRows(batch, 0, before, o.bounded_steps, bounded_from->options().batch_size, seed,
                                     [&](size_t) { return o.epochs; });  // each new row as often as a full pass shows it
        g = embeddings::WideDeepModel::ContinueTraining(*bounded_from, *set, rows,
                                                         {.epochs = 1, .learning_rate = o.learning_rate, .seed = seed});
      }
      if (!g.ok()) return Failed("bounded retraining", g.status());
      if (std::getenv("CAGE_BENCH_HEAD_TIMES")) {  // where a retraining's time goes: the head's refit alone
        const auto th = Clock::now();
        (void)embeddings::ClassAgnosticHead::Fit(*set, seen, options.head);
        const double full_head = SecondsSince(th) * 1e3;
        const auto tb = Clock::now();
        (void)embeddings::ClassAgnosticHead::Fit(
            *set, api::BoundedTrainingRows(batch, 0, before, o.bounded_steps, 128, seed, [&](size_t) { return o.epochs; }), options.head);
        std::printf("    head refit: on the full rows %.0f ms, on the bounded rows %.0f ms\n", full_head, SecondsSince(tb) * 1e3);
      }
      bounded_ms.push_back(SecondsSince(t) * 1e3);
      bounded = std::move(g).value();
      bounded_from = bounded.get();
    }
    auto score = [&](const embeddings::WideDeepModel& m) -> StatusOr<double> {
      CAGE_ASSIGN_OR_RETURN(Eigen::MatrixXd p, m.Predict(*set, split.test_rows));
      return datasets::ScoreSplit(*set, split, datasets::Protocol::kContext, p).map;
    };
    auto mf = score(*full), mb = score(*bounded), ms = score(**scratch);
    if (!mf.ok() || !mb.ok() || !ms.ok()) return Failed("scoring", !mf.ok() ? mf.status() : !mb.ok() ? mb.status() : ms.status());
    map_full.push_back(*mf);
    map_bounded.push_back(*mb);
    map_scratch.push_back(*ms);
    std::printf("  split %s: test MAP full %.4f, bounded %.4f (bounded - full %+.4f); from scratch on every label %.4f\n",
                split.name.c_str(), *mf, *mb, *mb - *mf, *ms);
  }
  auto mean = [](const std::vector<double>& v) { return v.empty() ? 0.0 : std::accumulate(v.begin(), v.end(), 0.0) / v.size(); };
  const double diff = mean(map_bounded) - mean(map_full);
  std::printf("mean test MAP: full %.4f, bounded %.4f, bounded - full %+.4f (target: within 0.01 — %s); from scratch %.4f\n",
              mean(map_full), mean(map_bounded), diff, std::abs(diff) <= 0.01 ? "met" : "NOT met", mean(map_scratch));
  std::printf("a retraining: full median %.0f ms, bounded median %.0f ms (%.1fx)\n", Median(full_ms), Median(bounded_ms),
              Median(bounded_ms) > 0 ? Median(full_ms) / Median(bounded_ms) : 0.0);
  return kExitOk;
}

}  // namespace

void RegisterRetrainBench(CommandGroups& groups) {
  auto o = std::make_shared<RetrainBenchOptions>();
  CLI::App* b = groups.bench->add_subcommand(
      "retrain", "Bounded vs full retraining on SG14000-R, labels arriving in batches: test MAP on context-aware splits");
  b->add_option("--data", o->data, "SG14000-R folder")->capture_default_str();
  b->add_option("--splits", o->splits, "Context-aware splits (cage eval's)")->capture_default_str()->check(CLI::Range(1, 50));
  b->add_option("--seed", o->seed, "Split seed (cage eval --seed)")->capture_default_str();
  b->add_option("--initial", o->initial, "Share of a split's training contexts the first model is trained on")
      ->capture_default_str()
      ->check(CLI::Range(0.05, 0.95));
  b->add_option("--batches", o->batches, "Batches the other training contexts arrive in")->capture_default_str()->check(CLI::Range(1, 100));
  b->add_option("--epochs", o->epochs, "Epochs of a full retraining (cage serve --retrain-epochs)")->capture_default_str()->check(CLI::Range(1, 1000));
  b->add_option("--bounded-steps", o->bounded_steps, "Steps of a bounded retraining (cage serve --retrain-bounded-steps)")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  b->add_option("--full-every", o->full_every, "Every Nth bounded retraining is a full one (0 = never)")->capture_default_str();
  b->add_option("--learning-rate", o->learning_rate, "Learning rate of both (cage serve --retrain-learning-rate)")->capture_default_str();
  b->callback([o] { ExitWith(RunBench(*o)); });
}

}  // namespace cage::cli
