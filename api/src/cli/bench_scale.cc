// `cage bench scale` — issue 26's figures on graphs N times SG14000-R (docs/service.md, "Issue 26:
// learning at fleet scale"). For each factor and store (SQLite, PostgreSQL: a temporary cluster of
// scripts/pg_test_cluster.sh unless --postgres), in a child process of its own: SG14000-R's CSVs
// written N times with the object ids shifted by 1000 per copy, then
//  1. imported into an empty store (datasets::ImportSg14000, as `cage graph import`);
//  2. the training walk in full (ExtractExamples);
//  3. a model trained on every label (`cage train`'s options, --epochs), stored and activated;
//  4. served with `cage serve --retrain-after 1` (bench_scale_serve.cc, --mode serve, the default:
//     the real server in a child process, --clients DDS clients ranking the stored grasps of one
//     object, --teaches labels taught over DDS, each timed from its send until the first reply
//     that names the new model; the extraction after one label from the server's log) or, with
//     --mode in-process, as cage serve does it but in this process (a LiveRankerBackend, client
//     threads, the Retrainer and its swap, api::ApplyTeach, each teach timed from its commit until
//     the new model serves; the incremental extraction after one label timed alone);
//  5. the stored-grasp rank latency under that load (p50 / p99) and the serving process's RSS.
// Growth ratios are against the first factor of the same run and store; the targets are printed
// met / NOT met.
#include <malloc.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <numeric>
#include <sstream>
#include <thread>
#include <vector>

#include "cage/api/retrainer.h"
#include "cage/api/service.h"
#include "cage/api/teach.h"
#include "cage/datasets/sg14000.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/incremental_examples.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/model_registry.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/timing.h"
#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"
#include "cli/bench_stats.h"
#include "cli/commands.h"
#include "cli/service_common.h"
#include "cli/bench_scale_internal.h"
#include "cli/train_common.h"

namespace cage::cli::scale {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

// SG14000-R's three CSVs written `factor` times into `out`, object ids + 1000 per copy.
Status WriteCopies(const std::string& data, int factor, const fs::path& out) {
  fs::create_directories(out);
  for (const char* name : {"objects.csv", "grasps.csv", "labels.csv"}) {
    std::ifstream in(fs::path(data) / name);
    if (!in) return NotFoundError("cannot read " + (fs::path(data) / name).string());
    std::vector<std::string> lines;
    for (std::string line; std::getline(in, line);) lines.push_back(std::move(line));
    std::ofstream o(out / name);
    if (!o) return IoError("cannot write " + (out / name).string());
    if (!lines.empty()) o << lines[0] << '\n';
    for (int k = 0; k < factor; ++k)
      for (size_t i = 1; i < lines.size(); ++i) {
        const std::string& l = lines[i];
        const size_t comma = l.find(',');
        if (comma == std::string::npos) continue;
        o << std::stol(l.substr(0, comma)) + 1000L * k << l.substr(comma) << '\n';
      }
  }
  return Status::Ok();
}

}  // namespace

api::TeachRequest ScaleTeach(int k, std::string teach_id) {
  return {.teach_id = std::move(teach_id),
          .object = "cage:sg14000_obj_0",
          .task = "pour",
          .state = "filled",
          .grasp = "cage:sg14000_obj_0_grasp_" + std::to_string(k % 20),
          .label = k % 2 == 0 ? kg::vocab::kNotSuitable : kg::vocab::kSuitable,
          .by = "cage bench scale"};
}

void SetUpdates(const std::vector<double>& ms, FactorResult* r) {
  r->update_ms = Median(ms);
  r->update_min_ms = ms.empty() ? 0 : *std::min_element(ms.begin(), ms.end());
  r->update_max_ms = ms.empty() ? 0 : *std::max_element(ms.begin(), ms.end());
  r->updates = static_cast<int>(ms.size());
}

double StatusMb(const char* key, int pid) {
  std::ifstream in(pid == 0 ? std::string("/proc/self/status") : "/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(in, line);)
    if (line.rfind(key, 0) == 0) return std::stod(line.substr(std::string(key).size())) / 1024.0;
  return 0;
}

StatusOr<Prepared> Prepare(const ScaleOptions& o, int factor, const std::string& location, const fs::path& dir,
                           FactorResult* r) {
  r->factor = factor;
  CAGE_RETURN_IF_ERROR(WriteCopies(o.data, factor, dir / "csv"));

  // 1. Import into a new store. One shorter than a second is repeated, each into a new store (up
  // to 5 times, the medians kept), as the training below: it is every import ratio's baseline.
  Prepared p;
  datasets::Sg14000ImportSummary imported;
  std::vector<double> import_wall, import_cpu;
  auto t = Clock::now();
  while (import_wall.size() < 5 &&
         (import_wall.empty() || std::accumulate(import_wall.begin(), import_wall.end(), 0.0) < 1.0)) {
    p.store.reset();
    if (kg::IsPostgresUri(location)) {
      CAGE_RETURN_IF_ERROR(kg::DropStore(location));
    } else {
      std::error_code ec;
      for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(location + suffix, ec);
    }
    CAGE_ASSIGN_OR_RETURN(p.store, kg::TripleStore::Open({.path = location}));
    t = Clock::now();
    const double cpu0 = CpuSeconds();
    CAGE_ASSIGN_OR_RETURN(imported, datasets::ImportSg14000(*p.store, {.dir = (dir / "csv").string()}));
    import_wall.push_back(SecondsSince(t));
    import_cpu.push_back(CpuSeconds() - cpu0);
  }
  kg::TripleStore& store = *p.store;
  r->import_s = Median(import_wall);
  r->import_cpu_s = Median(import_cpu);
  r->import_runs = static_cast<int>(import_wall.size());
  r->import_rss_mb = StatusMb("VmRSS:");
  r->triples = store.size();
  r->labels = imported.labels;

  // 2 and 3. The walk and a model trained on every label.
  ModelArgs args;
  args.epochs = o.epochs;
  CAGE_ASSIGN_OR_RETURN(p.options, ToOptions(args));
  t = Clock::now();
  CAGE_ASSIGN_OR_RETURN(embeddings::ExampleSet set, embeddings::ExtractExamples(store, p.options.features));
  r->walk_s = SecondsSince(t);
  // Timed in wall and in the process's CPU time (nothing else runs in it yet), which another
  // process's load moves far less. A training shorter than a second is repeated (up to 5 times,
  // the same seed and so the same model) and the medians kept: a ×1 training of a tenth of a
  // second is otherwise at the mercy of one scheduling delay, and it is every ratio's baseline.
  std::unique_ptr<embeddings::WideDeepModel> trained;
  std::vector<double> wall, cpu, network, head;
  while (wall.size() < 5 && (wall.empty() || std::accumulate(wall.begin(), wall.end(), 0.0) < 1.0)) {
    embeddings::TrainSummary summary;
    const double cpu0 = CpuSeconds();
    t = Clock::now();
    CAGE_ASSIGN_OR_RETURN(trained, embeddings::WideDeepModel::Train(set, p.options, &summary));
    wall.push_back(SecondsSince(t));
    cpu.push_back(CpuSeconds() - cpu0);
    network.push_back(summary.seconds);
    head.push_back(summary.head_seconds);
  }
  r->train_s = Median(wall);
  r->train_cpu_s = Median(cpu);
  r->train_network_s = Median(network);
  r->train_head_s = Median(head);
  r->train_runs = static_cast<int>(wall.size());
  set = embeddings::ExampleSet{};  // the serving side walks its own
  CAGE_ASSIGN_OR_RETURN(p.base, store.PutModel(trained->Serialize(), {.description = "cage bench scale", .by = "cage bench scale"}));
  trained.reset();
  // The heap the import and the training freed, returned to the system: `cage serve` loads its
  // store in a process of its own, which never held them (the RSS of the in-process mode is the
  // serving part's).
  malloc_trim(0);
  return p;
}

namespace {

// The in-process mode after Prepare: the serving of `cage serve --retrain-after 1` without DDS.
Status RunInProcess(const ScaleOptions& o, Prepared prepared, FactorResult* r) {
  kg::TripleStore& store = *prepared.store;
  const embeddings::ModelOptions& options = prepared.options;
  const kg::StoredModel& base = prepared.base;
  auto t = Clock::now();
  CAGE_ASSIGN_OR_RETURN(std::unique_ptr<embeddings::IncrementalExamples> kept,
                        embeddings::IncrementalExamples::Extract(store, options.features));
  r->incremental_walk_s = SecondsSince(t);

  // 4. Serving, with the retrainer and a rank load.
  auto precedents = std::make_shared<embeddings::PrecedentWalk>(store);  // as `cage serve` shares one
  CAGE_ASSIGN_OR_RETURN(std::unique_ptr<embeddings::Ranker> first, RankerForStoredModel(store, base, precedents));
  first->Warm();
  api::LiveRankerBackend live(store, std::shared_ptr<const embeddings::Ranker>(std::move(first)));
  std::mutex mu;
  std::condition_variable swapped_cv;
  std::string serving_id = base.id;
  Clock::time_point swapped_at;
  api::RetrainOptions retrain{.after_labels = 1, .nice = 0};
  retrain.bounded = o.retrain == "bounded";
  api::Retrainer retrainer(store, live, retrain, [&](const kg::StoredModel& v) -> Status {
    CAGE_ASSIGN_OR_RETURN(std::unique_ptr<embeddings::Ranker> fresh, RankerForStoredModel(store, v, precedents));
    {
      const auto reading = store.LockForReading();
      fresh->Warm();
    }
    live.SetRanker(std::move(fresh));
    std::lock_guard<std::mutex> lock(mu);
    serving_id = v.id;
    swapped_at = Clock::now();
    swapped_cv.notify_all();
    return Status::Ok();
  });
  // The retrainer walks the examples once when it starts (holding the store's read lock): the
  // load and the teaches start after it, so that they measure the steady state.
  while (!retrainer.primed()) std::this_thread::sleep_for(20ms);
  embeddings::RankRequest request;
  request.task = "pour";
  request.state = "filled";
  request.object.id = "cage:sg14000_obj_0";
  // Validated once, as the server does before its backend sees a request.
  CAGE_ASSIGN_OR_RETURN(const embeddings::ValidRankRequest valid, embeddings::ValidRankRequest::Check(request));
  std::atomic<bool> done{false};
  std::vector<std::vector<double>> latencies(static_cast<size_t>(o.clients));
  std::atomic<int> failures{0};
  std::vector<std::thread> load;
  for (int c = 0; c < o.clients; ++c)
    load.emplace_back([&, c] {
      while (!done) {
        const auto s = Clock::now();
        auto reply = live.Rank(valid);
        latencies[static_cast<size_t>(c)].push_back(std::chrono::duration<double, std::micro>(Clock::now() - s).count());
        if (!reply.ok()) ++failures;
        if (o.think_us > 0) std::this_thread::sleep_for(std::chrono::microseconds(o.think_us));
      }
    });
  for (int k = 0; k < o.teaches; ++k) {
    std::string before;
    {
      std::lock_guard<std::mutex> lock(mu);
      before = serving_id;
    }
    const auto t0 = Clock::now();
    auto ack = api::ApplyTeach(store, ScaleTeach(k, "scale-" + std::to_string(k)), "cage bench scale");
    if (!ack.ok()) {
      done = true;
      for (auto& th : load) th.join();
      return ack.status();
    }
    retrainer.OnTaught();
    std::unique_lock<std::mutex> lock(mu);
    if (swapped_cv.wait_for(lock, 120s, [&] { return serving_id != before; })) {
      r->teach_ms[r->swapped++] = std::chrono::duration<double, std::milli>(swapped_at - t0).count();
    }
  }
  done = true;
  for (auto& th : load) th.join();
  retrainer.Stop();
  std::vector<double> all;
  for (auto& l : latencies) all.insert(all.end(), l.begin(), l.end());
  r->ranks = all.size();
  r->rank_p50_us = Percentile(all, 0.5);
  r->rank_p99_us = Percentile(all, 0.99);
  r->rank_failures = static_cast<size_t>(failures.load());
  if (failures > 0) return InternalError(std::to_string(failures.load()) + " rank requests failed");

  // 5. Extraction after one label, alone.
  {
    CAGE_ASSIGN_OR_RETURN(embeddings::ExampleUpdate caught_up, kept->Update(store));  // the teaches above
    (void)caught_up;
    std::vector<double> ms;
    for (int k = 0; k < 5; ++k) {
      auto ack = api::ApplyTeach(store,
                                 {.teach_id = "scale-alone-" + std::to_string(k),
                                  .object = "cage:sg14000_obj_1",
                                  .task = "pour",
                                  .state = "filled",
                                  .grasp = "cage:sg14000_obj_1_grasp_" + std::to_string(k),
                                  .label = kg::vocab::kSuitable,
                                  .by = "cage bench scale"},
                                 "cage bench scale");
      if (!ack.ok()) return ack.status();
      CAGE_ASSIGN_OR_RETURN(embeddings::ExampleUpdate u, kept->Update(store));
      if (u.full) return InternalError("the update after one label walked everything: " + u.reason);
      ms.push_back(u.seconds * 1e3);
    }
    SetUpdates(ms, r);
  }
  r->rss_mb = StatusMb("VmRSS:");
  r->hwm_mb = StatusMb("VmHWM:");
  r->ok = 1;
  return Status::Ok();
}

// A temporary PostgreSQL cluster (scripts/pg_test_cluster.sh, the tests' own: initdb in a
// temporary folder, a Unix socket there, no TCP), stopped and removed by the destructor.
class TemporaryPostgres {
 public:
  ~TemporaryPostgres() { Stop(); }
  // Idempotent; before the folder holding its state file is removed.
  void Stop() {
    if (state_.empty()) return;
    const std::string cmd = "bash '" + Script() + "' stop '" + state_ + "' >/dev/null 2>&1";
    if (std::system(cmd.c_str()) != 0) std::fprintf(stderr, "cage bench scale: could not stop the PostgreSQL cluster\n");
    state_.clear();
  }
  // The URI of its `postgres` database, or why there is none.
  StatusOr<std::string> Start(const fs::path& dir) {
    state_ = (dir / "pg.state").string();
    const std::string cmd = "bash '" + Script() + "' start '" + state_ + "'";
    const int rc = std::system(cmd.c_str());
    std::ifstream in(state_);
    std::string status, socket_dir, port;
    in >> status >> socket_dir >> port;
    if (rc != 0 || status != "ok") {
      std::string why;
      std::getline(in, why);
      return UnavailableError("no PostgreSQL cluster (" + Script() + "): " + status + " " + socket_dir + " " + port + why);
    }
    return "postgresql:///postgres?host=" + socket_dir + "&port=" + port + "&user=postgres";
  }

 private:
  static std::string Script() { return std::string(CAGE_SOURCE_DIR) + "/scripts/pg_test_cluster.sh"; }
  std::string state_;
};

// One (store, factor) in a child process of its own (its RSS its own, its DDS entities too).
FactorResult RunChild(const ScaleOptions& o, int factor, const std::string& store, const std::string& location, int domain) {
  FactorResult r;
  r.factor = factor;
  std::snprintf(r.store, sizeof r.store, "%s", store.c_str());
  int fd[2];
  if (pipe(fd) != 0) {
    std::snprintf(r.error, sizeof r.error, "pipe failed");
    return r;
  }
  std::fflush(stdout);
  const pid_t child = fork();
  if (child == 0) {
    close(fd[0]);
    const fs::path dir = fs::path(o.dir) / (store + "_x" + std::to_string(factor));
    fs::remove_all(dir);
    Status s = [&]() -> Status {
      CAGE_ASSIGN_OR_RETURN(Prepared prepared, Prepare(o, factor, location, dir, &r));
      if (o.mode == "in-process") return RunInProcess(o, std::move(prepared), &r);
      prepared.store.reset();  // the server opens it
      return RunServed(o, factor, location, domain, dir, &r);
    }();
    if (!s.ok()) std::snprintf(r.error, sizeof r.error, "%s", s.ToString().c_str());
    if (s.ok()) r.ok = 1;
    if (kg::IsPostgresUri(location)) (void)kg::DropStore(location);
    if (!o.keep_files) fs::remove_all(dir);
    std::fflush(stdout);
    const ssize_t n = write(fd[1], &r, sizeof r);
    _exit(n == static_cast<ssize_t>(sizeof r) ? 0 : 1);
  }
  close(fd[1]);
  FactorResult got;
  const ssize_t n = read(fd[0], &got, sizeof got);
  close(fd[0]);
  int status = 0;
  waitpid(child, &status, 0);
  if (n != static_cast<ssize_t>(sizeof got)) {
    std::snprintf(r.error, sizeof r.error, "the child died");
    return r;
  }
  return got;
}

std::vector<double> Delays(const FactorResult& r) { return {r.teach_ms, r.teach_ms + r.swapped}; }

void PrintFactor(const ScaleOptions& o, const FactorResult& r) {
  const std::vector<double> d = Delays(r);
  std::string each;
  for (double ms : d) each += (each.empty() ? "" : ", ") + std::to_string(static_cast<long>(ms + 0.5));
  std::printf(
      "%-8s x%-3d %zu triples, %zu labels: import %.2f s (CPU %.2f s, median of %d; RSS %.0f MB); walk %.2f s; train %d epochs %.2f s (CPU %.2f s; network %.2f s, "
      "head %.2f s; median of %d)\n"
      "     teach -> new model serving: median %.0f ms, slowest %.0f ms (%d of %d swapped: %s ms); extraction after one "
      "label %.2f ms (median; %.2f-%.2f ms over %d)\n"
      "     stored-grasp rank under load (%d clients): p50 %.1f us, p99 %.1f us (%zu requests, %zu failed); RSS of the "
      "server %.0f MB, peak %.0f MB\n",
      r.store, r.factor, r.triples, r.labels, r.import_s, r.import_cpu_s, r.import_runs, r.import_rss_mb, r.walk_s, o.epochs, r.train_s, r.train_cpu_s, r.train_network_s, r.train_head_s, r.train_runs, Median(d),
      d.empty() ? 0.0 : *std::max_element(d.begin(), d.end()), r.swapped, o.teaches, each.c_str(), r.update_ms, r.update_min_ms,
      r.update_max_ms, r.updates, o.clients,
      r.rank_p50_us, r.rank_p99_us, r.ranks, r.rank_failures, r.rss_mb, r.hwm_mb);
  std::fflush(stdout);
}

const char* Met(bool met) { return met ? "met" : "NOT met"; }

// r's growth against base as a share of the data ratio (the triples ratio). The training's is
// judged on CPU time: it reads no store and waits on nothing, so its CPU time is its work, and
// another process's load moves it far less than the wall time (printed beside it). The import's
// is on wall time: on PostgreSQL part of its work is the server's.
struct Growth {
  double data = 0, import = 0, train = 0, train_wall = 0;
};
Growth GrowthOf(const FactorResult& base, const FactorResult& r) {
  const double data = static_cast<double>(r.triples) / static_cast<double>(base.triples);
  return {data, r.import_s / base.import_s / data, r.train_cpu_s / base.train_cpu_s / data, r.train_s / base.train_s / data};
}

// Growth against the store's first factor, and issue 26's targets.
void PrintTargets(const ScaleOptions& o, const std::vector<FactorResult>& results) {
  for (const std::string& store : o.stores) {
    std::vector<const FactorResult*> of;
    for (const FactorResult& r : results)
      if (r.ok && store == r.store) of.push_back(&r);
    if (of.empty()) continue;
    const FactorResult& b = *of.front();
    if (of.size() > 1) std::printf("\n%s, growth against x%d (data ratio = triples ratio):\n", store.c_str(), b.factor);
    for (size_t i = 1; i < of.size(); ++i) {
      const FactorResult& r = *of[i];
      const Growth g = GrowthOf(b, r);
      std::printf("  x%d: data %.1fx; import %.1fx (%.2f of the data ratio); train %.1fx (%.2f; CPU time %.2f); "
                  "teach -> serving %.1fx; extraction after one label %.1fx; rank p99 %.2fx; RSS %.1fx\n",
                  r.factor, g.data, r.import_s / b.import_s, g.import, r.train_s / b.train_s, g.train_wall, g.train,
                  Median(Delays(r)) / Median(Delays(b)),
                  b.update_ms > 0 ? r.update_ms / b.update_ms : 0.0, b.rank_p99_us > 0 ? r.rank_p99_us / b.rank_p99_us : 0.0,
                  r.rss_mb / b.rss_mb);
    }
    std::printf("\n%s, targets (issue 26; %s):\n", store.c_str(),
                o.mode == "serve" ? "cage serve over DDS" : "in process, no DDS");
    for (const FactorResult* r : of) {
      const double median = Median(Delays(*r));
      const bool all = r->swapped == o.teaches;
      if (r->factor == 10 || r->factor == 100) {
        const double limit = r->factor == 10 ? 2000 : 5000;
        const bool as_stated = o.teaches >= 5 && o.clients >= 4;  // the target's conditions
        std::printf("  x%d teach -> serving median %.0f ms of %d teaches (target <= %.0f ms, median of 5 under a 4-client "
                    "load; this run: %d teaches, %d clients): %s\n",
                    r->factor, median, r->swapped, limit, o.teaches, o.clients,
                    !as_stated ? "not measured as stated (--teaches >= 5, --clients >= 4)" : Met(all && median <= limit));
      }
      if (r->factor == 100) {
        std::printf("  x100 extraction after one label %.1f ms (target <= 50 ms): %s\n", r->update_ms, Met(r->update_ms <= 50));
        const bool ranked = r->rank_p99_us > 0 && b.rank_p99_us > 0;
        std::printf("  x100 rank p99 %.2fx x%d's (target <= 1.5x x1): %s\n", ranked ? r->rank_p99_us / b.rank_p99_us : 0.0,
                    b.factor,
                    !ranked ? "not measured (no ranking clients)"
                    : b.factor == 1 ? Met(r->rank_p99_us <= 1.5 * b.rank_p99_us)
                                    : "no x1 in this run");
        std::printf("  x100 RSS of the server %.0f MB, peak %.0f MB (target <= 2048 MB): %s\n", r->rss_mb, r->hwm_mb,
                    Met(r->hwm_mb <= 2048));
      }
      if (r != &b) {
        const Growth g = GrowthOf(b, *r);
        std::printf("  x%d import growth %.2f (wall) and training growth %.2f (CPU time; wall %.2f) of the data ratio "
                    "(target <= 1.2): %s, %s\n",
                    r->factor, g.import, g.train, g.train_wall, Met(g.import <= 1.2), Met(g.train <= 1.2));
      }
    }
  }
}

// Import and training growth of every sweep, their medians and range, and the linearity verdict
// on the medians: each sweep's ratios are measured minutes apart, the sweeps tens of minutes.
void PrintGrowthOverSweeps(const ScaleOptions& o, const std::vector<std::vector<FactorResult>>& sweeps) {
  for (const std::string& store : o.stores)
    for (size_t f = 1; f < o.factors.size(); ++f) {
      std::vector<double> import, train;
      for (const std::vector<FactorResult>& sweep : sweeps) {
        const FactorResult *base = nullptr, *r = nullptr;
        for (const FactorResult& x : sweep) {
          if (!x.ok || store != x.store) continue;
          if (x.factor == o.factors.front()) base = &x;
          if (x.factor == o.factors[f]) r = &x;
        }
        if (base == nullptr || r == nullptr) continue;
        const Growth g = GrowthOf(*base, *r);
        import.push_back(g.import);
        train.push_back(g.train);
      }
      if (import.empty()) continue;
      auto range = [](const std::vector<double>& v) {
        char text[64];
        std::snprintf(text, sizeof text, "%.2f (%.2f-%.2f)", Median(v), *std::min_element(v.begin(), v.end()),
                      *std::max_element(v.begin(), v.end()));
        return std::string(text);
      };
      std::printf("%s x%d over %zu sweeps: import growth median %s, training growth (CPU time) median %s of the data "
                  "ratio (target <= 1.2, on the medians): %s, %s\n",
                  store.c_str(), o.factors[f], import.size(), range(import).c_str(), range(train).c_str(),
                  Met(Median(import) <= 1.2), Met(Median(train) <= 1.2));
    }
}

int RunBench(ScaleOptions o) {
  const bool temp = o.dir.empty();
  o.keep_files = !temp;
  if (temp) o.dir = (fs::temp_directory_path() / ("cage_bench_scale_" + std::to_string(getpid()))).string();
  fs::create_directories(o.dir);
  double load[3] = {0, 0, 0};
  getloadavg(load, 3);
  std::string factors, stores;
  for (int x : o.factors) factors += (factors.empty() ? "" : ",") + std::to_string(x);
  for (const std::string& s : o.stores) stores += (stores.empty() ? "" : ",") + s;
  std::printf("cage bench scale: SG14000-R x%s on %s, %s, in %s, %d training epochs, %d teaches under %d ranking "
              "clients (%d µs apart), %s retraining; load average %.2f at start\n",
              factors.c_str(), stores.c_str(), o.mode == "serve" ? "`cage serve` over DDS" : "in process (no DDS)",
              o.dir.c_str(), o.epochs, o.teaches, o.clients, o.think_us, o.retrain.c_str(), load[0]);
  std::fflush(stdout);
  std::string postgres = o.postgres;
  TemporaryPostgres cluster;  // started only if needed
  if (postgres.empty() && std::find(o.stores.begin(), o.stores.end(), "postgres") != o.stores.end()) {
    auto uri = cluster.Start(o.dir);
    if (!uri.ok()) {
      std::printf("postgres: FAILED: %s\n", uri.status().ToString().c_str());
      std::erase(o.stores, "postgres");
    } else {
      postgres = *uri;
      std::printf("PostgreSQL: a temporary cluster (%s)\n", postgres.c_str());
    }
  }
  std::vector<std::vector<FactorResult>> sweeps(static_cast<size_t>(o.repeats));
  int run = 0;
  for (int k = 0; k < o.repeats; ++k) {
    if (o.repeats > 1) std::printf("\nsweep %d of %d\n", k + 1, o.repeats);
    std::vector<FactorResult>& results = sweeps[static_cast<size_t>(k)];
    for (int factor : o.factors)
      for (const std::string& store : o.stores) {
        const std::string location =
            store == "postgres" ? postgres : (fs::path(o.dir) / (store + "_x" + std::to_string(factor)) / "scale.db").string();
        // Serve mode: each run the next DDS domain, cycling through 8 (<= 232: --domain <= 224).
        FactorResult r = RunChild(o, factor, store, location, o.domain + run++ % 8);
        if (!r.ok) {
          std::printf("%s x%d: FAILED: %s\n", store.c_str(), factor, r.error);
          continue;
        }
        PrintFactor(o, r);
        results.push_back(r);
      }
    PrintTargets(o, results);
  }
  if (o.repeats > 1) {
    std::printf("\n");
    PrintGrowthOverSweeps(o, sweeps);
  }
  getloadavg(load, 3);
  std::printf("load average %.2f at the end\n", load[0]);
  cluster.Stop();  // its state file is in o.dir
  if (temp) fs::remove_all(o.dir);
  return kExitOk;
}

}  // namespace
}  // namespace cage::cli::scale

namespace cage::cli {

void RegisterScaleBench(CommandGroups& groups) {
  auto o = std::make_shared<scale::ScaleOptions>();
  o->data = DefaultData();
  CLI::App* b = groups.bench->add_subcommand(
      "scale", "Learning at fleet scale: import, training, teach -> serving, stored-grasp rank latency and RSS on graphs\n"
               "N times SG14000-R (object ids shifted per copy) in SQLite and PostgreSQL, each (store, factor) in a child\n"
               "process, served by a real `cage serve` over DDS (run it in a network namespace:\n"
               "  unshare -n bash -c 'ip link set lo up; cage bench scale --factor 1,10') or in process, with growth\n"
               "ratios and issue 26's targets");
  b->add_option("--data", o->data, "SG14000-R folder (objects.csv, grasps.csv, labels.csv)")->capture_default_str();
  b->add_option("--factor", o->factors, "Copies of SG14000-R, e.g. 1,10,100")->delimiter(',')->capture_default_str()->check(CLI::Range(1, 1000));
  b->add_option("--store", o->stores, "Stores, each measured: sqlite, postgres (a temporary cluster unless --postgres)")
      ->delimiter(',')
      ->capture_default_str()
      ->check(CLI::IsMember({"sqlite", "postgres"}));
  b->add_option("--mode", o->mode, "serve: `cage serve --retrain-after 1 --retrain-bounded --retrain-nice 0` in a child process, "
                                   "clients and teaches over DDS; in-process: the same serving in the bench's process, no DDS")
      ->capture_default_str()
      ->check(CLI::IsMember({"serve", "in-process"}));
  b->add_option("--epochs", o->epochs, "Epochs of the full training timed (`cage train` uses 150)")->capture_default_str()->check(CLI::Range(1, 1000));
  b->add_option("--teaches", o->teaches, "Labels taught one after another, each retrained and swapped in")
      ->capture_default_str()
      ->check(CLI::Range(1, scale::kMaxTeaches));
  b->add_option("--clients", o->clients, "Clients (threads) ranking a stored object's 20 grasps during the teaches")->capture_default_str()->check(CLI::Range(0, 16));
  b->add_option("--think-us", o->think_us, "Each ranking client's pause between requests, µs")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000000));
  b->add_option("--retrain", o->retrain, "bounded (--retrain-bounded) or full (every label, 3 epochs)")
      ->capture_default_str()
      ->check(CLI::IsMember({"bounded", "full"}));
  b->add_option("--postgres", o->postgres, "A PostgreSQL database (libpq URI) the bench may wipe (kg::DropStore) instead of a "
                                           "temporary cluster");
  b->add_option("--domain", o->domain, "serve: DDS domain id of the first run (each next run the next id, cycling through 8)")
      ->capture_default_str()
      ->check(CLI::Range(0, 224));
  b->add_option("--serve-args", o->serve_args, "serve: more `cage serve` options, e.g. \"--retrain-nice 19\"");
  b->add_option("--repeats", o->repeats, "Sweeps of every factor and store, one after another; the import and training growth "
                                         "verdicts are then on the medians over the sweeps")
      ->capture_default_str()
      ->check(CLI::Range(1, 20));
  b->add_option("--dir", o->dir, "Folder for the stores and the server logs (default: a temp dir, removed after)");
  b->callback([o] { ExitWith(scale::RunBench(*o)); });
}

}  // namespace cage::cli
