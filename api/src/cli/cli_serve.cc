// `cage serve`: the DDS service over a store and a model (a file, or the store's active version,
// followed as others activate theirs), with teach and background retraining (api/retrainer.h),
// following other writers' commits, and a stop on SIGINT / SIGTERM within a second.
#include <pthread.h>
#include <signal.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <thread>

#include "cage/kg/timing.h"
#include "cage/api/config.h"
#include "cage/api/retrainer.h"
#include "cage/api/trainer_lease.h"
#include "cage/api/service.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/model_registry.h"
#include "cage/embeddings/precedent_walk.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/input.h"
#include "cage/kg/format.h"
#include "cage/kg/rdf_io.h"
#include "cage/kg/store_follower.h"
#include "cage/kg/vocabulary.h"
#include "cli/commands.h"
#include "cli/service_common.h"

namespace cage::cli {

using api::Retrainer;
using api::RetrainOptions;

namespace {

// What a served store holds, for the replica status: replicas of one store agree once they
// have followed its commits; two different stores differ (almost surely) in one of the two.
std::string GraphSummary(const kg::TripleStore& store) {
  const auto reading = store.LockForReading();
  return std::to_string(store.size()) + " triples, commit " + std::to_string(store.commit_number());
}

// `cage serve` without --model: the store's active model version.
StatusOr<std::pair<Engine, std::string>> LoadEngineWithStoredModel(const std::string& store_path, bool writable) {
  Engine e;
  CAGE_ASSIGN_OR_RETURN(e.store, LoadStore(store_path, writable));
  CAGE_ASSIGN_OR_RETURN(std::optional<kg::StoredModel> active, e.store->ActiveModel());
  if (!active)
    return FailedPreconditionError("no --model given and " + e.store->location() +
                                   " has no active model version (store one: cage graph models --store STORE --put model.cage)");
  CAGE_ASSIGN_OR_RETURN(e.ranker, RankerForStoredModel(*e.store, *active));
  return std::make_pair(std::move(e), active->id);
}

// ---- serve ------------------------------------------------------------------------------------

struct ServeArgs {
  std::string store, model, log_level = "info";
  bool no_follow = false;
  bool no_teach = false;
  RetrainOptions retrain;
  int retrain_every_s = 0;
  DdsArgs dds;
  size_t query_max_rows_scanned = kg::QueryBudget::kDefaultMaxRowsScanned;
  int query_max_time_ms = 10000;
  size_t max_clients = 1024;
  int client_idle_ms = 60000;
  std::string replica_name;  // "" = host-pid-random (docs/service.md, "Replicas")
};

// Takes SIGINT / SIGTERM (blocked in every thread) with sigwait on a thread of its own, and
// guarantees the process is gone within 1 s of the signal: the main thread stops the server
// (which cancels a running query and joins the serving threads, normally in milliseconds);
// should anything not return in time — a backend call, or loading a large store — the
// watchdog prints the summary it has and exits.
class StopSignal {
 public:
  static constexpr auto kGrace = std::chrono::milliseconds(900);

  // Call before any other thread exists (DDS threads inherit the blocked mask).
  StopSignal() : state_(std::make_shared<State>()) {
    sigset_t signals;
    sigemptyset(&signals);
    sigaddset(&signals, SIGINT);
    sigaddset(&signals, SIGTERM);
    pthread_sigmask(SIG_BLOCK, &signals, nullptr);
    std::thread([state = state_, signals] {
      int sig = 0;
      sigwait(&signals, &sig);
      std::unique_lock<std::mutex> lock(state->mu);
      state->signal = sig;
      state->cv.notify_all();
      if (!state->cv.wait_for(lock, kGrace, [&] { return state->stopped; })) {
        std::fprintf(stderr, "cage serve: still busy %lld ms after %s; exiting without waiting\n",
                     static_cast<long long>(kGrace.count()), sig == SIGINT ? "SIGINT" : "SIGTERM");
        if (!state->summary.empty()) std::printf("cage serve: %s\n", state->summary.c_str());
        std::fflush(stdout);
        std::_Exit(kExitOk);
      }
    }).detach();  // ends with the process
  }
  // Blocks until a stop signal arrives; returns it.
  int Wait() {
    std::unique_lock<std::mutex> lock(state_->mu);
    state_->cv.wait(lock, [&] { return state_->signal != 0; });
    return state_->signal;
  }
  // What the watchdog prints if it has to exit.
  void SetSummary(std::string summary) {
    std::lock_guard<std::mutex> lock(state_->mu);
    state_->summary = std::move(summary);
  }
  void Stopped() {
    std::lock_guard<std::mutex> lock(state_->mu);
    state_->stopped = true;
    state_->cv.notify_all();
  }

 private:
  struct State {
    std::mutex mu;
    std::condition_variable cv;
    int signal = 0;
    bool stopped = false;
    std::string summary;
  };
  std::shared_ptr<State> state_;
};

int RunServe(const ServeArgs& args) {
  auto level = spdlog::level::from_str(args.log_level);
  spdlog::set_level(level);
  auto dds = ToDds(args.dds);
  if (!dds.ok()) return Fail("error", dds.status(), ExitCodeForOptions(dds.status()));
  StopSignal stop;

  RetrainOptions retrain = args.retrain;
  retrain.every = std::chrono::seconds(args.retrain_every_s);
  if (Status s = retrain.Validate(); !s.ok()) return Fail("error", s, kExitUsage);
  // Teach (docs/service.md, "Teach"): over a SQLite or PostgreSQL store, opened for writing;
  // a graph read from a Turtle / N-Triples file lives in memory only, so it is not taught.
  const bool teach = !args.no_teach && IsDatabaseStore(args.store);
  if (retrain.enabled() && !teach)
    return Fail("error", InvalidArgumentError("--retrain-after / --retrain-every need a store that is taught (a SQLite or "
                                     "PostgreSQL store, without --no-teach)"),
                kExitUsage);

  const auto t0 = std::chrono::steady_clock::now();
  const bool stored_model = args.model.empty();  // serve the store's active version, and follow it
  std::string model_id;                          // that version's id (guarded by swap_mu)
  std::mutex swap_mu;  // one ranker change at a time: the follower's and the retrainer's
  StatusOr<Engine> engine = InternalError("not loaded");
  if (stored_model) {
    auto loaded = LoadEngineWithStoredModel(args.store, teach);
    if (!loaded.ok())
      return Fail("error", loaded.status(), loaded.status().code() == StatusCode::kFailedPrecondition ? kExitUsage : kExitError);
    model_id = loaded->second;
    engine = std::move(loaded->first);
  } else {
    engine = LoadEngine(args.store, args.model, teach);
  }
  if (!engine.ok()) return Fail("error", engine.status(), kExitError);
  kg::TripleStore& store = *engine->store;
  spdlog::info("loaded {} triples from {} and the model {} in {:.2f} s", store.size(), store.location(),
               stored_model ? "version " + engine->ranker->version() + " (the store's active one)" : args.model,
               SecondsSince(t0));
  // One walk of the store's labelled examples shared by every ranker this server builds (the
  // precedents of explanations): a new ranker brings it up to date with what changed instead of
  // walking the whole graph again (embeddings/precedent_walk.h).
  auto precedents = std::make_shared<embeddings::PrecedentWalk>(store);
  {
    auto shared = embeddings::Ranker::FromModel(store, engine->ranker->shared_model(), engine->ranker->version(), precedents);
    if (!shared.ok()) return Fail("error", shared.status(), kExitError);
    engine->ranker = std::move(shared).value();
    // The shared walk done now, before serving: else the first swap (a teach's retraining) or the
    // first explanation pays it (15 s at SG14000-R x100, cage bench scale).
    const auto reading = store.LockForReading();
    engine->ranker->Warm();
  }
  auto backend = std::make_unique<api::LiveRankerBackend>(store, std::move(engine->ranker));
  // Serving a stored version `v` (activated by another process, or by the retrainer): its
  // ranker built and warmed before it answers; requests in flight finish on the old one.
  auto swap_to = [&store, &model_id, &precedents, live = backend.get()](const kg::StoredModel& v, const std::string& by) -> Status {
    CAGE_ASSIGN_OR_RETURN(std::unique_ptr<embeddings::Ranker> fresh, RankerForStoredModel(store, v, precedents));
    {
      const auto reading = store.LockForReading();  // Warm reads the graph
      fresh->Warm();
    }
    model_id = v.id;
    spdlog::info("now serving model version {} (activated by {})", fresh->version(), by);
    live->SetRanker(std::move(fresh));
    return Status::Ok();
  };
  // The retrainer, while this replica holds the trainer lease (docs/service.md, "One trainer per
  // fleet"): made when the lease is taken, stopped when it is lost. `taught` counts a label for it.
  std::mutex trainer_mu;
  std::unique_ptr<Retrainer> retrainer;
  auto taught = [&trainer_mu, &retrainer] {
    std::lock_guard<std::mutex> lock(trainer_mu);
    if (retrainer) retrainer->OnTaught();
  };
  // Live updates (docs/knowledge-graph.md, "Live updates"): what other processes commit to a
  // SQLite or PostgreSQL store is merged while serving, and the next request ranks with it (a
  // ranker built again for the refreshed graph, its precedents walked before it serves).
  std::unique_ptr<kg::StoreFollower> follower;
  if (!store.path().empty() && !args.no_follow) {
    follower = std::make_unique<kg::StoreFollower>(
        store, kg::StoreFollowerOptions{
                   .on_change =
                       [&store, &model_id, &swap_mu, &swap_to, &precedents, &taught, stored_model,
                        live = backend.get()](const kg::RefreshSummary& merged) {
                         // Labels another replica was taught reach the trainer through the store:
                         // a merge that changed the graph counts as one taught label.
                         if (merged.added > 0 || merged.removed > 0) taught();
                         std::lock_guard<std::mutex> swapping(swap_mu);
                         const auto t = std::chrono::steady_clock::now();
                         // Served from the store: another version activated (a new one, or a rollback)?
                         std::optional<kg::StoredModel> activated;
                         if (stored_model && merged.models_changed) {
                           auto active = store.ActiveModel();
                           if (!active.ok())
                             spdlog::warn("cannot read the store's active model version: {}", active.status().ToString());
                           else if (*active && (*active)->id != model_id)
                             activated = **active;
                         }
                         // Only a model change (this process's own retraining, a refused version): the
                         // graph is the same, the ranker too.
                         if (!activated && merged.added == 0 && merged.removed == 0 && !merged.reloaded) return;
                         if (activated) {
                           const Status s = swap_to(*activated, activated->activated_by.empty() ? "another process"
                                                                                               : activated->activated_by);
                           if (!s.ok()) spdlog::warn("merged others' commits but kept the previous ranker: {}", s.ToString());
                         } else {
                           const auto current = live->ranker();
                           auto fresh = embeddings::Ranker::FromModel(store, current->shared_model(), current->version(),
                                                                      precedents);
                           const auto reading = store.LockForReading();  // Warm reads the graph
                           if (!fresh.ok()) {
                             spdlog::warn("merged others' commits but kept the previous ranker: {}", fresh.status().ToString());
                             return;
                           }
                           (*fresh)->Warm();
                           live->SetRanker(std::move(fresh).value());
                         }
                         spdlog::info("merged {} commit(s) by other writers (+{} -{} triples{}), now {} triples; ranker "
                                      "rebuilt in {:.1f} ms",
                                      merged.commits, merged.added, merged.removed, merged.reloaded ? ", reloaded" : "",
                                      store.size(),
                                      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t).count());
                       },
                   .on_error = [](const Status& error) { spdlog::warn("following the store: {}", error.ToString()); }});
    spdlog::info("following {} for others' commits", store.location());
  }
  // Teach and retrain: the teaching backend answers rank/explain/query with `backend` and writes
  // labels into `store`; each committed label is counted by the retrainer.
  std::unique_ptr<api::TrainerLease> lease;
  if (retrain.enabled()) {
    auto swap_retrained = [&swap_mu, &swap_to, &model_id](const kg::StoredModel& v) {
      std::lock_guard<std::mutex> swapping(swap_mu);
      if (model_id == v.id) return Status::Ok();  // the follower saw the activation first
      return swap_to(v, "cage serve --retrain");
    };
    lease = std::make_unique<api::TrainerLease>(
        args.store, [&store, &trainer_mu, &retrainer, &retrain, swap_retrained, live = backend.get()](bool held) {
          std::unique_ptr<Retrainer> stopped;
          {
            std::lock_guard<std::mutex> lock(trainer_mu);
            if (held && !retrainer) retrainer = std::make_unique<Retrainer>(store, *live, retrain, swap_retrained);
            if (!held) stopped = std::move(retrainer);
          }
          stopped.reset();  // joins its thread (a run in flight ends first), outside trainer_mu
          if (held) spdlog::info("trainer lease: held, this replica retrains");
          else spdlog::warn("trainer lease: lost, this replica stopped retraining");
        });
    if (lease->shared() && !lease->held())
      spdlog::info("trainer lease: not held (another replica of {} may hold it); this replica follows the store's "
                   "active model version and retrains only once it takes the lease",
                   store.location());
    if (lease->shared() && !stored_model)
      spdlog::warn("--model with a shared store: this replica serves its file, not the trainer's versions");
    std::string when;
    if (retrain.after_labels > 0) when = "after " + std::to_string(retrain.after_labels) + " taught label(s)";
    if (retrain.every.count() > 0)
      when += (when.empty() ? "" : " and ") + std::string("every ") + std::to_string(retrain.every.count()) +
              " s when the store changed";
    spdlog::info("retraining in the background {} ({})", when,
                 retrain.bounded ? "bounded: " + std::to_string(retrain.bounded_steps) + " steps, a full warm start every " +
                                       std::to_string(retrain.full_every)
                                 : "warm start, " + std::to_string(retrain.epochs) + " epochs");
  }
  std::unique_ptr<api::TeachingBackend> teaching;
  if (teach) {
    teaching = std::make_unique<api::TeachingBackend>(*backend, store, [&taught](const api::TeachAck&) { taught(); });
  }
  const api::ServiceBackend& served = teaching ? static_cast<const api::ServiceBackend&>(*teaching) : *backend;
  auto server = api::Server::Start(served, {.dds = *dds,
                                              .query_max_rows_scanned = args.query_max_rows_scanned,
                                              .query_max_time = std::chrono::milliseconds(args.query_max_time_ms),
                                              .max_clients = args.max_clients,
                                              .client_idle = std::chrono::milliseconds(args.client_idle_ms),
                                              .name = "cage serve",
                                              .replica_name = args.replica_name,
                                              .store = store.location(),
                                              .model_version = [live = backend.get()] { return live->ranker()->version(); },
                                              .graph = [&store] { return GraphSummary(store); },
                                              .store_error = [f = follower.get()] { return f ? f->stats().current_error : ""; }});
  if (!server.ok()) return Fail("error", server.status(), ExitCodeForSecurity(server.status()));
  spdlog::info("ready as replica {}; stop with Ctrl-C (SIGINT) or SIGTERM", (*server)->replica_name());
  const int sig = stop.Wait();
  spdlog::info("received {}, shutting down", sig == SIGINT ? "SIGINT" : "SIGTERM");
  const api::ServerStats stats = (*server)->stats();
  stop.SetSummary(stats.ToString());
  (*server)->Stop();
  lease.reset();  // stops the retrainer (a run in flight ends first), then frees the lease
  if (follower) follower->Stop();
  stop.Stopped();
  std::printf("cage serve: %s\n", stats.ToString().c_str());
  return kExitOk;
}

}  // namespace

void RegisterServeCommand(CommandGroups& groups) {
  auto args = std::make_shared<ServeArgs>();
  CLI::App* cmd = groups.root->add_subcommand(
      "serve", "Serve rank / explain / graph-query requests over Cyclone DDS until SIGINT or SIGTERM");
  cmd->add_option("--store", args->store, "Knowledge graph (.ttl, .nt, a SQLite store or a postgresql:// URI)")->required();
  cmd->add_option("--model", args->model,
                  "Trained model file (cage train); without it, the store's active model version, followed as other "
                  "processes activate others (cage graph models)");
  cmd->add_option("--log-level", args->log_level, "trace, debug (one line per request), info, warn, error")
      ->capture_default_str();
  cmd->add_flag("--no-follow", args->no_follow,
                "Serve the store as it was at start (default: merge what other processes commit, live)");
  cmd->add_flag("--no-teach", args->no_teach,
                "Open the store read-only and offer no teach service (default: a SQLite or PostgreSQL store is "
                "taught: cage teach)");
  cmd->add_option("--retrain-after", args->retrain.after_labels,
                  "Retrain in the background after this many labels were taught here, then serve the new model if "
                  "its check-slice MAP is not worse (0 = not by count)")
      ->capture_default_str();
  cmd->add_option("--retrain-every", args->retrain_every_s,
                  "Retrain every this many seconds when the store changed since (0 = not by time)")
      ->capture_default_str();
  cmd->add_option("--retrain-epochs", args->retrain.epochs, "Warm-start epochs from the serving model's weights")
      ->capture_default_str();
  cmd->add_option("--retrain-learning-rate", args->retrain.learning_rate, "Warm-start learning rate (Adam)")
      ->capture_default_str();
  cmd->add_option("--retrain-taught-weight", args->retrain.taught_weight,
                  "Times a label taught at run time counts in retraining")
      ->capture_default_str();
  cmd->add_option("--retrain-holdout", args->retrain.holdout,
                  "Share of the contexts in the check slice (both models trained on it: a regression check)")
      ->capture_default_str();
  cmd->add_option("--retrain-nice", args->retrain.nice,
                  "Nice value of the retraining thread (0-19): it yields the CPU to the serving threads")
      ->capture_default_str();
  cmd->add_option("--retrain-tolerance", args->retrain.tolerance,
                  "A new model is refused when its check-slice MAP is below the serving model's minus this")
      ->capture_default_str();
  cmd->add_flag("--retrain-bounded", args->retrain.bounded,
                "Bounded retraining: the labels changed since the last retraining plus a seeded sample of the others, "
                "--retrain-bounded-steps batches, instead of --retrain-epochs over every label (docs/service.md)");
  cmd->add_option("--retrain-bounded-steps", args->retrain.bounded_steps, "Optimiser steps of a bounded retraining")
      ->capture_default_str();
  cmd->add_option("--retrain-full-every", args->retrain.full_every,
                  "With --retrain-bounded: every Nth retraining is a full warm start (0 = only after a refusal)")
      ->capture_default_str();
  cmd->add_option("--retrain-check-contexts", args->retrain.check_contexts,
                  "With --retrain-bounded: the check slice's contexts at most")
      ->capture_default_str();
  cmd->add_option("--query-max-rows-scanned", args->query_max_rows_scanned,
                  "Graph queries: index rows a query's join may visit (0 = no bound; out_of_range beyond)")
      ->capture_default_str();
  cmd->add_option("--query-max-time-ms", args->query_max_time_ms,
                  "Graph queries: the longest one may run, whatever its client's deadline (deadline_exceeded beyond)")
      ->capture_default_str()
      ->check(CLI::Range(1, 3600 * 1000));
  cmd->add_option("--max-clients", args->max_clients,
                  "Client ids each serving thread remembers for its statistics (the least recently seen are forgotten)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1 << 20));
  cmd->add_option("--client-idle-ms", args->client_idle_ms, "A client id unseen this long is forgotten")
      ->capture_default_str()
      ->check(CLI::Range(1, 24 * 3600 * 1000));
  cmd->add_option("--replica-name", args->replica_name,
                  "This server's name among the replicas of the domain (default: host-pid-random); "
                  "`cage status` lists them");
  AddDdsOptions(cmd, &args->dds, false);
  cmd->callback([args] { ExitWith(RunServe(*args)); });
}

}  // namespace cage::cli
