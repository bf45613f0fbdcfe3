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
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "cage/api/service.h"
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
  std::string ToString() const;       // one line for the log
};

// Trains, checks and stores one model from `store` against the `serving` ranker's model, and
// fills `stored` with the version it recorded (activated only when accepted). The caller swaps
// when accepted. Errors: kFailedPrecondition (no labels, or every label held out), the
// training's and the store's own errors; on an error nothing is recorded.
StatusOr<RetrainSummary> RetrainOnce(kg::TripleStore& store, const embeddings::Ranker& serving,
                                     const RetrainOptions& options, kg::StoredModel* stored);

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
  std::thread thread_;
};

}  // namespace cage::api
