// The retrainer behind `cage serve --retrain-after N / --retrain-every SECONDS` (docs/service.md,
// "Retrain and hot-swap"): a background thread that trains a new model from the graph while the old one
// serves, checks it on a held-out slice against the serving model, records it in the store —
// activated if it is not worse, refused (not activated, its figures in the description)
// otherwise — and hands an accepted one to `swap`, which makes the server answer with it.
//
//   Retrainer retrainer(store, live, {.after_labels = 1}, swap);   // thread started
//   teaching backend's on_taught: retrainer.OnTaught();            // counts, wakes the thread
//   retrainer.Stop();                                              // joins (a run in flight ends first)
//
// Training is a warm start (WideDeepModel::ContinueTraining) from the serving model's weights:
// a few epochs over every label, the labels taught at run time (api::IsTaughtLabel) repeated
// `taught_weight` times so that a correction counts. The check slice is a fixed share of the
// contexts (by a hash of the context node), none with a taught label, on which the new model
// must not be worse than the serving one. Both models were trained on it (the serving model by
// `cage train` on everything; leaving it out of the warm start made every retraining forget it
// and the slice's MAP drift down from one accepted model to the next), so it is a regression
// check — a model wrecked by its training or by wrong labels is refused — not a test score.
// The examples are kept between retrainings (RetrainState, embeddings::IncrementalExamples): a
// retraining reads only what the graph changed since the last one. With RetrainOptions::bounded
// it also trains only on that and a replayed sample (docs/service.md, "Bounded retraining").
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include "cage/api/service.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"

namespace cage::api {

struct RetrainOptions {
  int after_labels = 0;               // retrain once this many labels were taught here (0: not by count)
  std::chrono::seconds every{0};      // and/or this often, when the store changed since (0: not by time)
  int epochs = 3;                     // warm-start epochs
  double learning_rate = 1e-3;
  uint64_t seed = 1;
  int taught_weight = 20;             // times a taught label is repeated in the training rows
  // The retraining thread's nice value (Linux, per thread): training and the new ranker's
  // build yield the CPU to the serving threads, which keeps their latency during a swap.
  int nice = 19;
  double holdout = 0.2;               // share of the contexts in the check slice
  // Refused when the slice's MAP < serving MAP - tolerance (training noise: a warm start of a
  // few epochs moves it by a few thousandths on SG14000-R).
  double tolerance = 0.01;
  // Bounded retraining (docs/service.md, "Bounded retraining"); off by default. Off, every
  // retraining is the warm start above: `epochs` over every label. On, a retraining trains on
  // the rows the change touched since the last one (each `epochs` times, taught ones
  // `epochs` x `taught_weight` times: as often as a full warm start shows them) and a
  // seeded sample of the others, `bounded_steps` batches of 64 in all, in one pass; it is a
  // full warm start instead when the examples were walked in full (the first retraining, a
  // reload), every `full_every`-th retraining (0: never by count), after a run that failed or
  // was refused, and at once in place of a bounded model the check slice refuses. The check
  // slice is cut to the `check_contexts` held-out contexts of the smallest hash.
  bool bounded = false;
  int bounded_steps = 200;
  int full_every = 20;
  int check_contexts = 2000;
  bool enabled() const { return after_labels > 0 || every.count() > 0; }
  // Ok, or kInvalidArgument naming the bad field.
  Status Validate() const;
};

// One retraining, as logged and recorded.
struct RetrainSummary {
  bool accepted = false;
  std::string version;                // the new model's "<id>@<created>" (refused ones too)
  std::string serving;                // the version it was checked against
  double map_new = 0, map_serving = 0;
  size_t examples = 0, taught = 0, holdout_contexts = 0;
  double extract_s = 0, train_s = 0, check_s = 0, store_s = 0, swap_s = 0;
  // Bounded retraining: whether this one was bounded, the rows it trained on (the changed
  // ones and the replayed sample), and whether a refused bounded model was replaced by a full
  // warm start. `extraction` says how the examples were brought up to date.
  bool bounded = false, fell_back = false;
  size_t changed_rows = 0, trained_rows = 0;
  std::string extraction;
  std::string ToString() const;       // one line for the log
};

// Trains, checks and stores one model from `store` against the `serving` ranker's model, and
// fills `stored` with the version it recorded (activated only when accepted). The caller swaps
// when accepted. Errors: kFailedPrecondition (no labels, or every label held out), the
// training's and the store's own errors; on an error nothing is recorded.
StatusOr<RetrainSummary> RetrainOnce(kg::TripleStore& store, const embeddings::Ranker& serving,
                                     const RetrainOptions& options, kg::StoredModel* stored);

// What retraining keeps from one run to the next: the example set kept current with the store
// (embeddings::IncrementalExamples, so that a retraining reads only what changed), which labels
// were taught, and the bounded runs since the last full one. The Retrainer holds one.
class RetrainState {
 public:
  RetrainState();
  ~RetrainState();
  RetrainState(const RetrainState&) = delete;
  RetrainState& operator=(const RetrainState&) = delete;
  // Walks the store's examples now (under store.LockForReading()), so that the first retraining
  // reads only what changed since. Errors: the walk's.
  Status Prime(const kg::TripleStore& store, const embeddings::FeatureOptions& features);
  struct Impl;

 private:
  friend StatusOr<RetrainSummary> RetrainOnce(kg::TripleStore&, const embeddings::Ranker&, const RetrainOptions&,
                                              kg::StoredModel*, RetrainState*);
  std::unique_ptr<Impl> impl_;
};

// RetrainOnce with `state` carried from the previous run (the same store and serving model
// lineage): the examples are updated, not walked again, and with options.bounded the
// training is bounded by the change. The same model as RetrainOnce without a state when not
// bounded.
StatusOr<RetrainSummary> RetrainOnce(kg::TripleStore& store, const embeddings::Ranker& serving,
                                     const RetrainOptions& options, kg::StoredModel* stored, RetrainState* state);

// The rows of a bounded retraining: each of `changed` `copies(row)` times, then rows drawn
// uniformly (seeded by `seed`) from `pool` — from [0, rows) when `pool` is empty — until there
// are `steps` batches of `batch` rows (all of `changed` when they alone are more); sorted.
// Shared by the Retrainer and `cage bench retrain`.
std::vector<size_t> BoundedTrainingRows(std::span<const size_t> changed, size_t rows, std::span<const size_t> pool, int steps,
                                        int batch, uint64_t seed, const std::function<int(size_t)>& copies);

class Retrainer {
 public:
  // `swap` makes the server answer with a stored, activated version (`cage serve`: a ranker for
  // it, set on `live`). The thread starts here; `live` serves the model retraining starts from.
  using Swap = std::function<Status(const kg::StoredModel&)>;
  Retrainer(kg::TripleStore& store, const LiveRankerBackend& live, RetrainOptions options, Swap swap);
  ~Retrainer();
  Retrainer(const Retrainer&) = delete;
  Retrainer& operator=(const Retrainer&) = delete;

  // A label was committed here (TeachingBackend's on_taught; any thread).
  void OnTaught();
  // Stops the thread (a run in flight ends first); idempotent, also done by the destructor.
  void Stop();
  // Retrainings finished so far (accepted, refused or failed).
  size_t runs() const;
  // Whether the thread has walked the store's examples once (RetrainState::Prime, done when it
  // starts; until then it holds store.LockForReading() for the walk, which at SG14000-R x100
  // takes seconds: a teach committed meanwhile waits for it).
  bool primed() const { return primed_.load(); }

 private:
  void Run();

  kg::TripleStore& store_;
  const LiveRankerBackend& live_;
  const RetrainOptions options_;
  const Swap swap_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  int pending_labels_ = 0;
  bool stop_ = false;
  size_t runs_ = 0;
  RetrainState state_;  // used by the thread only
  std::atomic<bool> primed_{false};
  std::thread thread_;
};

}  // namespace cage::api
