// Service commands: `cage serve`, `cage rank`, `cage explain`, the client side of
// `cage graph query --remote`, and the registration of `cage demo`.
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

#include "cage/api/client.h"
#include "cage/api/config.h"
#include "cage/api/service.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/model_registry.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/input.h"
#include "cage/kg/format.h"
#include "cage/kg/rdf_io.h"
#include "cage/kg/store_follower.h"
#include "cage/kg/vocabulary.h"
#include "cli/commands.h"
#include "cli/retrain.h"
#include "cli/service_common.h"

namespace cage::cli {

// ---- Shared helpers -------------------------------------------------------------------------

StatusOr<std::string> ReadTextFile(const std::string& path) { return kg::ReadInputFile(path, kg::InputKind::kRequest); }

StatusOr<std::unique_ptr<kg::TripleStore>> LoadStore(const std::string& path, bool writable) {
  auto format = kg::RdfFormatFromPath(path);
  if (format.ok()) {
    auto store = kg::TripleStore::InMemory();
    auto summary = kg::ImportRdfFile(*store, path, *format);
    if (!summary.ok()) return summary.status();
    return store;
  }
  return kg::TripleStore::Open({.path = path, .validate = true, .read_only = !writable});
}

bool IsDatabaseStore(const std::string& path) { return !kg::RdfFormatFromPath(path).ok(); }

namespace {

std::string Short(std::string_view term) { return std::string(kg::vocab::LocalName(term)); }

std::string Signed(double x) { return Fixed(x, 2, /*sign=*/true); }

// One trace step as a sentence (the structured fields are on the wire; this is only display).
std::string StepLine(const embeddings::TraceStep& s) {
  const std::string text(s.text);
  if (s.kind == "fact") {
    return "fact       " + Short(s.subject) + " " + Short(s.predicate) + " " + Short(s.object) +
           (text.empty() ? "" : "   [" + text + "]");
  }
  if (s.kind == "wide") return "learned    " + Signed(s.weight) + "  " + (s.subject.empty() ? text : std::string(s.subject));
  if (s.kind == "deep") return "network    " + text;
  if (s.kind == "part") {
    return "part       without " + Short(s.subject) + " (" + std::string(s.predicate) +
           (s.object.empty() ? "" : ", " + std::string(s.object)) + "): " + text;
  }
  if (s.kind == "precedent") return "precedent  " + text + (s.subject.empty() ? "" : "   [" + Short(s.subject) + "]");
  if (s.kind == "oov") return "unknown    " + text;
  if (s.kind == "reject") return (s.text.find("not rejected") != std::string_view::npos ? "not rejected " : "rejected   ") + text;
  if (s.kind == "unfamiliar") return "unfamiliar " + text;
  return PadRight(s.kind, 10) + " " +
         (text.empty() ? std::string(s.subject) + " " + std::string(s.predicate) + " " + std::string(s.object) : text);
}

}  // namespace

std::string FormatTrace(const embeddings::RankedGrasp& grasp, const std::string& indent) {
  std::string out;
  if (!grasp.trace.summary.empty()) out += indent + std::string(grasp.trace.summary) + "\n";
  for (const embeddings::TraceStep& s : grasp.trace.steps) out += indent + "  " + StepLine(s) + "\n";
  return out;
}

std::string FormatTraceBrief(const embeddings::RankedGrasp& grasp, const std::string& indent) {
  std::string out;
  if (!grasp.trace.summary.empty()) out += indent + std::string(grasp.trace.summary) + "\n";
  std::vector<std::string> wide, facts, precedents, other;
  std::string deep;
  for (const embeddings::TraceStep& s : grasp.trace.steps) {
    if (s.kind == "wide") {
      wide.push_back(std::string(s.subject) + " " + Signed(s.weight));
    } else if (s.kind == "fact") {
      facts.push_back(Short(s.subject) + " " + Short(s.predicate) + " " + Short(s.object));
    } else if (s.kind == "precedent") {
      precedents.emplace_back(s.text);
    } else if (s.kind == "deep") {
      deep = s.text;
    } else if (s.kind == "oov" || s.kind == "reject") {
      other.emplace_back(s.text);
    }
  }
  auto join = [](const std::vector<std::string>& v, size_t max) {
    std::string r;
    for (size_t i = 0; i < v.size() && i < max; ++i) r += (i ? "; " : "") + v[i];
    if (v.size() > max) r += "; ... (" + std::to_string(v.size()) + " in all)";
    return r;
  };
  if (!wide.empty()) out += indent + "  strongest learned terms: " + join(wide, 3) + "\n";
  if (!deep.empty()) out += indent + "  network: " + deep + "\n";
  if (!precedents.empty()) {
    // Precedents are usually alike: say each distinct one once, with its count.
    std::map<std::string, int> count;
    std::vector<std::string> order;
    for (const auto& p : precedents) {
      if (count[p]++ == 0) order.push_back(p);
    }
    std::vector<std::string> shown;
    for (const auto& p : order) shown.push_back(p + (count[p] > 1 ? " (x" + std::to_string(count[p]) + ")" : ""));
    out += indent + "  similar labelled grasps: " + join(shown, 2) + "\n";
  }
  if (!facts.empty()) out += indent + "  graph facts used: " + join(facts, 4) + "\n";
  for (const auto& o : other) out += indent + "  " + o + "\n";
  return out;
}

std::string FormatContextSteps(const std::vector<embeddings::TraceStep>& steps, const std::string& indent) {
  std::vector<std::string> facts, other;
  for (const embeddings::TraceStep& s : steps) {
    if (s.kind == "fact") {
      facts.push_back(Short(s.subject) + " " + Short(s.predicate) + " " + Short(s.object));
    } else {
      other.emplace_back(s.text);
    }
  }
  std::string out;
  if (!facts.empty()) {
    // Every fact once, wrapped at about 100 columns.
    const std::string head = indent + "graph facts of the context (shared by every grasp): ";
    const std::string cont(indent.size() + 2, ' ');
    std::string line = head;
    for (size_t i = 0; i < facts.size(); ++i) {
      const std::string item = facts[i] + (i + 1 < facts.size() ? ";" : "");
      if (i > 0 && line.size() + 1 + item.size() > 100) {
        out += line + "\n";
        line = cont + item;
      } else {
        line += (i > 0 ? " " : "") + item;
      }
    }
    out += line + "\n";
  }
  for (const auto& o : other) out += indent + o + "\n";
  return out;
}

std::string FormatRankReply(const embeddings::RankRequest& request, const embeddings::RankReply& reply) {
  std::map<std::string, std::string> part_of;
  size_t id_width = 5;
  for (const auto& g : request.grasps) {
    part_of[g.id] = g.part_id;
    id_width = std::max(id_width, g.id.size());
  }
  // A grasp of a stored object names no part in the request: its trace's onPart fact does.
  std::vector<std::string> parts;
  size_t part_width = 10;
  for (const auto& g : reply.grasps) {
    id_width = std::max(id_width, g.id.size());  // a stored object's grasps are not in the request
    std::string part = part_of.count(g.id) ? part_of[g.id] : "";
    for (const embeddings::TraceStep& s : g.trace.steps)
      if (part.empty() && s.kind == "fact" && Short(s.predicate) == "onPart") part = Short(s.object);
    parts.push_back(part.empty() ? "-" : part);
    part_width = std::max(part_width, parts.back().size());
  }
  std::string out = FormatContextSteps(reply.context_steps, "  ");
  out += "  rank  " + PadRight("grasp", id_width) + "  " + PadRight("part", part_width) +
                    "  p(suitable)  p(neutral)  p(not suitable)\n";
  for (size_t i = 0; i < reply.grasps.size(); ++i) {
    const auto& g = reply.grasps[i];
    char rank[16];
    std::snprintf(rank, sizeof rank, "%6d", g.rank);
    out += std::string(rank) + "  " + PadRight(g.id, id_width) + "  " + PadRight(parts[i], part_width) + "  " +
           PadRight("   " + Fixed(g.p_suitable, 3), 11) + "  " + PadRight("  " + Fixed(g.p_neutral, 3), 10) + "  " +
           "   " + Fixed(g.p_not_suitable, 3) + "\n";
    if (!g.trace.steps.empty() || !g.trace.summary.empty()) out += FormatTraceBrief(g, "        ");
  }
  if (reply.rejected) {
    out += "  REJECTED: no candidate reaches p(suitable) >= " + Fixed(request.reject_threshold, 2) +
           " in this context; do not grasp.\n";
  } else if (!reply.grasps.empty() && (embeddings::RanksStoredGrasps(request) || !reply.grasps.front().frame.empty())) {
    out += "  best: " + FormatPose(reply.grasps.front()) + "\n";
  }
  if (!reply.model_version.empty()) out += "  model " + reply.model_version + "\n";
  return out;
}

std::string FormatPose(const embeddings::RankedGrasp& g) {
  if (!g.has_pose) return g.id + " (no pose stored)";
  auto num = [](double x) { return Fixed(x, 4); };
  return g.id + " at position (" + num(g.position[0]) + ", " + num(g.position[1]) + ", " + num(g.position[2]) +
         ") m, orientation w x y z (" + num(g.orientation[0]) + ", " + num(g.orientation[1]) + ", " +
         num(g.orientation[2]) + ", " + num(g.orientation[3]) + ")" + (g.frame.empty() ? "" : " in frame " + g.frame);
}

int ExitCodeForCall(const Status& status) {
  switch (status.code()) {
    case StatusCode::kOk: return kExitOk;
    case StatusCode::kUnavailable: return kExitNoServer;
    case StatusCode::kDeadlineExceeded: return kExitTimeout;
    case StatusCode::kPermissionDenied: return kExitPermissionDenied;
    case StatusCode::kResourceExhausted: return kExitNoSlot;
    default: return kExitErrorReply;
  }
}

void AddDdsOptions(CLI::App* cmd, DdsArgs* args, bool with_timeout) {
  cmd->add_option("--domain", args->domain, "DDS domain id (0-232)")->capture_default_str();
  cmd->add_option("--config", args->config,
                  "Cyclone DDS configuration: loopback (built-in, lo only), default (CYCLONEDDS_URI), "
                  "or an XML file")
      ->capture_default_str();
  cmd->add_option("--max-participants", args->max_participants,
                  "With the loopback configuration: processes per DDS domain on this machine (default: "
                  "CAGE_DDS_MAX_PARTICIPANTS, else 32; the same on every process of the domain)");
  if (with_timeout) cmd->add_option("--timeout-ms", args->timeout_ms, "Reply timeout")->capture_default_str();
  AddSecurityOptions(cmd, &args->security);
}

StatusOr<api::DdsOptions> ToDds(const DdsArgs& args) {
  CAGE_RETURN_IF_ERROR(api::CheckDomainId(args.domain));
  CAGE_ASSIGN_OR_RETURN(std::string xml, api::ResolveConfigXml(args.config, args.max_participants));
  CAGE_ASSIGN_OR_RETURN(api::SecurityOptions security, ToSecurity(args.security));
  return api::DdsOptions{.domain = args.domain, .config_xml = std::move(xml), .security = std::move(security)};
}

namespace {

int Fail(const Status& status, int code) {
  std::fprintf(stderr, "error: %s\n", status.ToString().c_str());
  return code;
}

// Bad options are usage errors; a --security folder or profile that is missing is a local one.
int ExitCodeForOptions(const Status& status) {
  return status.code() == StatusCode::kInvalidArgument ? kExitUsage : kExitError;
}

// A store and a ranker loaded from files (for serve and --offline).
struct Engine {
  std::unique_ptr<kg::TripleStore> store;
  std::unique_ptr<embeddings::Ranker> ranker;
};

// What a served store holds, for the replica status: replicas of one store agree once they
// have followed its commits; two different stores differ (almost surely) in one of the two.
std::string GraphSummary(const kg::TripleStore& store) {
  const auto reading = store.LockForReading();
  return std::to_string(store.size()) + " triples, commit " + std::to_string(store.commit_number());
}

StatusOr<Engine> LoadEngine(const std::string& store_path, const std::string& model_path, bool writable = false) {
  Engine e;
  CAGE_ASSIGN_OR_RETURN(e.store, LoadStore(store_path, writable));
  CAGE_ASSIGN_OR_RETURN(e.ranker, embeddings::Ranker::FromModelFile(*e.store, model_path));
  return e;
}

// A ranker for the model version `v` kept in the store (docs/knowledge-graph.md, "Model
// versions"); the version it names is `<id>@<created>`, the id being the content hash.
}  // namespace

StatusOr<std::unique_ptr<embeddings::Ranker>> RankerForStoredModel(const kg::TripleStore& store, const kg::StoredModel& v) {
  CAGE_ASSIGN_OR_RETURN(std::string bytes, store.ReadModel(v.id));
  auto model = embeddings::WideDeepModel::Deserialize(bytes);
  if (!model.ok()) return Status(model.status().code(), "stored model version " + v.id + ": " + model.status().message());
  const embeddings::ModelVersion version{
      v.id, embeddings::UtcTimestamp(std::chrono::system_clock::time_point(std::chrono::milliseconds(v.created_unix_ms)))};
  return embeddings::Ranker::FromModel(store, std::shared_ptr<const embeddings::WideDeepModel>(std::move(model).value()),
                                       version.ToString());
}

namespace {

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
  if (!dds.ok()) return Fail(dds.status(), ExitCodeForOptions(dds.status()));
  StopSignal stop;

  RetrainOptions retrain = args.retrain;
  retrain.every = std::chrono::seconds(args.retrain_every_s);
  if (Status s = retrain.Validate(); !s.ok()) return Fail(s, kExitUsage);
  // Teach (docs/service.md, "Teach"): over a SQLite or PostgreSQL store, opened for writing;
  // a graph read from a Turtle / N-Triples file lives in memory only, so it is not taught.
  const bool teach = !args.no_teach && IsDatabaseStore(args.store);
  if (retrain.enabled() && !teach)
    return Fail(InvalidArgumentError("--retrain-after / --retrain-every need a store that is taught (a SQLite or "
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
      return Fail(loaded.status(), loaded.status().code() == StatusCode::kFailedPrecondition ? kExitUsage : kExitError);
    model_id = loaded->second;
    engine = std::move(loaded->first);
  } else {
    engine = LoadEngine(args.store, args.model, teach);
  }
  if (!engine.ok()) return Fail(engine.status(), kExitError);
  kg::TripleStore& store = *engine->store;
  spdlog::info("loaded {} triples from {} and the model {} in {:.2f} s", store.size(), store.location(),
               stored_model ? "version " + engine->ranker->version() + " (the store's active one)" : args.model,
               std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  auto backend = std::make_unique<api::LiveRankerBackend>(store, std::move(engine->ranker));
  // Serving a stored version `v` (activated by another process, or by the retrainer): its
  // ranker built and warmed before it answers; requests in flight finish on the old one.
  auto swap_to = [&store, &model_id, live = backend.get()](const kg::StoredModel& v, const std::string& by) -> Status {
    CAGE_ASSIGN_OR_RETURN(std::unique_ptr<embeddings::Ranker> fresh, RankerForStoredModel(store, v));
    {
      const auto reading = store.LockForReading();  // Warm reads the graph
      fresh->Warm();
    }
    model_id = v.id;
    spdlog::info("now serving model version {} (activated by {})", fresh->version(), by);
    live->SetRanker(std::move(fresh));
    return Status::Ok();
  };
  // Live updates (docs/knowledge-graph.md, "Live updates"): what other processes commit to a
  // SQLite or PostgreSQL store is merged while serving, and the next request ranks with it (a
  // ranker built again for the refreshed graph, its precedents walked before it serves).
  std::unique_ptr<kg::StoreFollower> follower;
  if (!store.path().empty() && !args.no_follow) {
    follower = std::make_unique<kg::StoreFollower>(
        store, kg::StoreFollowerOptions{
                   .on_change =
                       [&store, &model_id, &swap_mu, &swap_to, stored_model,
                        live = backend.get()](const kg::RefreshSummary& merged) {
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
                           auto fresh = embeddings::Ranker::FromModel(store, current->shared_model(), current->version());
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
  std::unique_ptr<Retrainer> retrainer;
  if (retrain.enabled()) {
    retrainer = std::make_unique<Retrainer>(store, *backend, retrain, [&swap_mu, &swap_to, &model_id](const kg::StoredModel& v) {
      std::lock_guard<std::mutex> swapping(swap_mu);
      if (model_id == v.id) return Status::Ok();  // the follower saw the activation first
      return swap_to(v, "cage serve --retrain");
    });
    std::string when;
    if (retrain.after_labels > 0) when = "after " + std::to_string(retrain.after_labels) + " taught label(s)";
    if (retrain.every.count() > 0)
      when += (when.empty() ? "" : " and ") + std::string("every ") + std::to_string(retrain.every.count()) +
              " s when the store changed";
    spdlog::info("retraining in the background {} (warm start, {} epochs)", when, retrain.epochs);
  }
  std::unique_ptr<api::TeachingBackend> teaching;
  if (teach) {
    teaching = std::make_unique<api::TeachingBackend>(*backend, store, [r = retrainer.get()](const api::TeachAck&) {
      if (r) r->OnTaught();
    });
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
  if (!server.ok()) return Fail(server.status(), ExitCodeForSecurity(server.status()));
  spdlog::info("ready as replica {}; stop with Ctrl-C (SIGINT) or SIGTERM", (*server)->replica_name());
  const int sig = stop.Wait();
  spdlog::info("received {}, shutting down", sig == SIGINT ? "SIGINT" : "SIGTERM");
  const api::ServerStats stats = (*server)->stats();
  stop.SetSummary(stats.ToString());
  (*server)->Stop();
  if (retrainer) retrainer->Stop();
  if (follower) follower->Stop();
  stop.Stopped();
  std::printf("cage serve: %s\n", stats.ToString().c_str());
  return kExitOk;
}

// ---- rank / explain -----------------------------------------------------------------------------

struct RankArgs {
  std::string request, store, model, grasp;
  std::string object, task, state;  // a request for the stored grasps of an object, without a file
  bool offline = false, explain = false, json = false;
  DdsArgs dds;
};

void AddRankOptions(CLI::App* cmd, RankArgs* args) {
  cmd->add_option("--request", args->request, "Request file (JSON, see docs/service.md)");
  cmd->add_option("--object", args->object,
                  "Instead of --request: rank the stored grasps of this object of the graph (e.g. cage:perceived_mug_1)");
  cmd->add_option("--task", args->task, "With --object: the task (pour, handover, ...)");
  cmd->add_option("--state", args->state, "With --object: the object's state (hot, filled, ...; default none)");
  cmd->add_flag("--offline", args->offline, "Rank in this process (no DDS); needs --store and --model");
  cmd->add_option("--store", args->store, "Graph for --offline (.ttl, .nt, a SQLite store or a postgresql:// URI)");
  cmd->add_option("--model", args->model, "Model file for --offline");
  cmd->add_flag("--json", args->json, "Print the reply as JSON");
  AddDdsOptions(cmd, &args->dds, true);
}

// The request: from --request's file, or for the stored grasps of --object (--task, --state).
// Usage errors exit kExitUsage, a bad file kExitError.
StatusOr<embeddings::RankRequest> RequestOf(const RankArgs& args, int* exit_code) {
  *exit_code = kExitUsage;
  if (args.request.empty() == args.object.empty()) {
    return InvalidArgumentError("give either --request FILE or --object NODE --task TASK [--state STATE]");
  }
  if (!args.object.empty()) {
    if (args.task.empty()) return InvalidArgumentError("--object needs --task");
    embeddings::RankRequest r;
    r.task = args.task;
    r.state = args.state;
    r.object.id = args.object;
    return r;
  }
  if (!args.task.empty() || !args.state.empty()) return InvalidArgumentError("--task and --state go with --object, not --request");
  *exit_code = kExitError;
  auto text = ReadTextFile(args.request);
  if (!text.ok()) return text.status();
  auto request = embeddings::ParseRankRequestJson(*text);
  if (!request.ok()) return request.status().WithContext(args.request);
  return request;
}

int RunRank(const RankArgs& args) {
  int code = kExitOk;
  auto request = RequestOf(args, &code);
  if (!request.ok()) return Fail(request.status(), code);
  if (args.explain) request->explain = true;
  StatusOr<embeddings::RankReply> reply = InternalError("unset");
  if (args.offline) {
    if (args.store.empty() || args.model.empty()) {
      return Fail(InvalidArgumentError("--offline needs --store and --model"), kExitUsage);
    }
    auto engine = LoadEngine(args.store, args.model);
    if (!engine.ok()) return Fail(engine.status(), kExitError);
    reply = engine->ranker->Rank(*request);
    if (!reply.ok()) return Fail(reply.status(), kExitError);
  } else {
    auto dds = ToDds(args.dds);
    if (!dds.ok()) return Fail(dds.status(), ExitCodeForOptions(dds.status()));
    auto client = api::Client::Connect({.dds = *dds});
    if (!client.ok()) return Fail(client.status(), ExitCodeForSecurity(client.status()));
    reply = (*client)->Rank(*request, std::chrono::milliseconds(args.dds.timeout_ms));
    if (!reply.ok()) return Fail(reply.status(), ExitCodeForCall(reply.status()));
  }
  if (args.json) std::printf("%s\n", embeddings::RankReplyToJson(*reply).c_str());
  else std::printf("%s", FormatRankReply(*request, *reply).c_str());
  return reply->rejected ? kExitRejected : kExitOk;
}

int RunExplain(const RankArgs& args) {
  int code = kExitOk;
  auto request = RequestOf(args, &code);
  if (!request.ok()) return Fail(request.status(), code);
  StatusOr<embeddings::ExplainReply> explained = InternalError("unset");
  if (args.offline) {
    if (args.store.empty() || args.model.empty()) {
      return Fail(InvalidArgumentError("--offline needs --store and --model"), kExitUsage);
    }
    auto engine = LoadEngine(args.store, args.model);
    if (!engine.ok()) return Fail(engine.status(), kExitError);
    auto grasp = engine->ranker->Explain(*request, args.grasp);
    if (!grasp.ok()) return Fail(grasp.status(), kExitError);
    explained = embeddings::ExplainReply{std::move(*grasp), engine->ranker->version()};
  } else {
    auto dds = ToDds(args.dds);
    if (!dds.ok()) return Fail(dds.status(), ExitCodeForOptions(dds.status()));
    auto client = api::Client::Connect({.dds = *dds});
    if (!client.ok()) return Fail(client.status(), ExitCodeForSecurity(client.status()));
    explained = (*client)->Explain(*request, args.grasp, std::chrono::milliseconds(args.dds.timeout_ms));
    if (!explained.ok()) return Fail(explained.status(), ExitCodeForCall(explained.status()));
  }
  const embeddings::RankedGrasp& grasp = explained->grasp;
  embeddings::RankReply one;
  one.grasps.push_back(grasp);
  one.model_version = explained->model_version;
  if (args.json) {
    std::printf("%s\n", embeddings::RankReplyToJson(one).c_str());
  } else {
    std::printf("grasp %s: p(suitable) %.3f, p(neutral) %.3f, p(not suitable) %.3f\n%s", grasp.id.c_str(),
                grasp.p_suitable, grasp.p_neutral, grasp.p_not_suitable, FormatTrace(grasp, "  ").c_str());
    if (grasp.has_pose) std::printf("  pose: %s\n", FormatPose(grasp).c_str());
    if (!one.model_version.empty()) std::printf("  model %s\n", one.model_version.c_str());
  }
  return kExitOk;
}

}  // namespace

int RunRemoteGraphQuery(const std::string& text, size_t limit, int domain, int timeout_ms,
                        const std::string& config_xml, int max_participants, const SecurityArgs& security,
                        bool json, const std::function<int(const kg::QueryResult&)>& print) {
  DdsArgs args{.domain = domain,
               .config = config_xml.empty() ? "loopback" : config_xml,
               .timeout_ms = timeout_ms,
               .max_participants = max_participants,
               .security = security};
  auto dds = ToDds(args);
  if (!dds.ok()) return Fail(dds.status(), ExitCodeForOptions(dds.status()));
  auto client = api::Client::Connect({.dds = *dds});
  if (!client.ok()) return Fail(client.status(), ExitCodeForSecurity(client.status()));
  auto result = (*client)->Query(text, limit, std::chrono::milliseconds(timeout_ms));
  if (!result.ok()) return Fail(result.status(), ExitCodeForCall(result.status()));
  if (print) return print(*result);
  if (json) std::printf("%s\n", result->ToJson().c_str());
  else std::printf("%s", result->ToTable().c_str());
  return kExitOk;
}

void RegisterServiceCommands(CommandGroups& groups) {
  {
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
  {
    auto args = std::make_shared<RankArgs>();
    CLI::App* cmd = groups.root->add_subcommand(
        "rank", "Rank the grasp candidates of a request (via the DDS service, or --offline in-process)");
    AddRankOptions(cmd, args.get());
    cmd->add_flag("--explain", args->explain, "Ask for explanation traces (overrides the request's flag)");
    cmd->callback([args] { ExitWith(RunRank(*args)); });
  }
  {
    auto args = std::make_shared<RankArgs>();
    CLI::App* cmd = groups.root->add_subcommand("explain", "The full explanation trace of one grasp of a request");
    AddRankOptions(cmd, args.get());
    cmd->add_option("--grasp", args->grasp, "Grasp candidate id")->required();
    cmd->callback([args] { ExitWith(RunExplain(*args)); });
  }
  RegisterDemoCommand(groups);
  RegisterStatusCommand(groups);
  RegisterFailoverBench(groups);
}

}  // namespace cage::cli
