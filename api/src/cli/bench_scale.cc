// `cage bench scale` — issue 26's figures on graphs N times SG14000-R (docs/service.md, "Figures:
// learning at fleet scale"). For each factor, in a child process of its own (so that its RSS is
// its own): SG14000-R's CSVs written N times with the object ids shifted by 1000 per copy, then
//  1. imported into a temporary SQLite store (datasets::ImportSg14000, as `cage graph import`);
//  2. the training walk in full (ExtractExamples) and the incremental set's first walk;
//  3. a model trained on every label (`cage train`'s options, --epochs), stored and activated;
//  4. serving it as `cage serve --retrain-after 1` does, in this process (no DDS): a
//     LiveRankerBackend, --clients threads ranking the stored grasps of one object (--think-us
//     apart, as a client over DDS waits for its reply), the Retrainer with its swap (the new version's ranker built and warmed, then set);
//     --teaches labels taught one after another (api::ApplyTeach, what a DDS teach runs), each
//     timed from its commit until the new model serves;
//  5. the incremental extraction after one label (IncrementalExamples::Update), timed alone;
//  6. the stored-grasp rank latency under that load (p50 / p99) and the RSS.
// Growth ratios are against the first factor of the same run.
#include <malloc.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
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
#include "cli/train_common.h"

namespace cage::cli {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

struct ScaleOptions {
  std::string data = DefaultData();
  std::vector<int> factors = {1, 10};
  int epochs = 10;
  int teaches = 5;
  int clients = 4;
  int think_us = 500;  // each ranking thread's pause between requests (a DDS client's round trip)
  std::string retrain = "bounded";  // bounded | full
  std::string dir;
};

// What one factor measured (a plain struct: the child writes it to the parent through a pipe).
struct FactorResult {
  int factor = 0;
  int ok = 0;
  size_t triples = 0, labels = 0;
  double import_s = 0, import_rss_mb = 0, walk_s = 0, incremental_walk_s = 0, train_s = 0;
  double update_ms = 0;                          // extraction after one label, median
  double teach_median_ms = 0, teach_max_ms = 0;  // commit -> new model serving
  int swapped = 0;
  double rank_p50_us = 0, rank_p99_us = 0;
  size_t ranks = 0;
  double rss_mb = 0, hwm_mb = 0;
  char error[256] = {};
};

double StatusMb(const char* key) {
  std::ifstream in("/proc/self/status");
  for (std::string line; std::getline(in, line);)
    if (line.rfind(key, 0) == 0) return std::stod(line.substr(std::string(key).size())) / 1024.0;
  return 0;
}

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

Status RunFactor(const ScaleOptions& o, int factor, FactorResult* r) {
  r->factor = factor;
  const fs::path dir = fs::path(o.dir) / ("x" + std::to_string(factor));
  fs::remove_all(dir);
  CAGE_RETURN_IF_ERROR(WriteCopies(o.data, factor, dir / "csv"));
  const std::string db = (dir / "scale.db").string();

  // 1. Import.
  auto opened = kg::TripleStore::Open({.path = db});
  if (!opened.ok()) return opened.status();
  kg::TripleStore& store = **opened;
  auto t = Clock::now();
  CAGE_ASSIGN_OR_RETURN(datasets::Sg14000ImportSummary imported, datasets::ImportSg14000(store, {.dir = (dir / "csv").string()}));
  r->import_s = SecondsSince(t);
  r->import_rss_mb = StatusMb("VmRSS:");
  r->triples = store.size();
  r->labels = imported.labels;

  // 2 and 3. The walk and a model trained on every label.
  ModelArgs args;
  args.epochs = o.epochs;
  CAGE_ASSIGN_OR_RETURN(embeddings::ModelOptions options, ToOptions(args));
  t = Clock::now();
  CAGE_ASSIGN_OR_RETURN(embeddings::ExampleSet set, embeddings::ExtractExamples(store, options.features));
  r->walk_s = SecondsSince(t);
  t = Clock::now();
  CAGE_ASSIGN_OR_RETURN(std::unique_ptr<embeddings::WideDeepModel> trained, embeddings::WideDeepModel::Train(set, options));
  r->train_s = SecondsSince(t);
  set = embeddings::ExampleSet{};  // the serving side walks its own
  CAGE_ASSIGN_OR_RETURN(kg::StoredModel base, store.PutModel(trained->Serialize(), {.description = "cage bench scale", .by = "cage bench scale"}));
  trained.reset();
  // The heap the import and the training freed, returned to the system: `cage serve` loads its
  // store in a process of its own, which never held them (the RSS below is the serving part's).
  malloc_trim(0);
  t = Clock::now();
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
  std::vector<double> delays;
  for (int k = 0; k < o.teaches; ++k) {
    std::string before;
    {
      std::lock_guard<std::mutex> lock(mu);
      before = serving_id;
    }
    const auto t0 = Clock::now();
    auto ack = api::ApplyTeach(store,
                               {.teach_id = "scale-" + std::to_string(k),
                                .object = "cage:sg14000_obj_0",
                                .task = "pour",
                                .state = "filled",
                                .grasp = "cage:sg14000_obj_0_grasp_" + std::to_string(k % 20),
                                .label = k % 2 == 0 ? kg::vocab::kNotSuitable : kg::vocab::kSuitable,
                                .by = "cage bench scale"},
                               "cage bench scale");
    if (!ack.ok()) {
      done = true;
      for (auto& th : load) th.join();
      return ack.status();
    }
    retrainer.OnTaught();
    std::unique_lock<std::mutex> lock(mu);
    if (swapped_cv.wait_for(lock, 120s, [&] { return serving_id != before; })) {
      delays.push_back(std::chrono::duration<double, std::milli>(swapped_at - t0).count());
      ++r->swapped;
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
  r->teach_median_ms = Median(delays);
  r->teach_max_ms = delays.empty() ? 0 : *std::max_element(delays.begin(), delays.end());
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
    r->update_ms = Median(ms);
  }
  r->rss_mb = StatusMb("VmRSS:");
  r->hwm_mb = StatusMb("VmHWM:");
  r->ok = 1;
  return Status::Ok();
}

int RunBench(ScaleOptions o) {
  const bool temp = o.dir.empty();
  if (temp) o.dir = (fs::temp_directory_path() / ("cage_bench_scale_" + std::to_string(getpid()))).string();
  fs::create_directories(o.dir);
  double load[3] = {0, 0, 0};
  getloadavg(load, 3);
  std::printf("cage bench scale: SG14000-R x%s in %s, %d training epochs, %d teaches under %d ranking threads (%d µs apart), %s retraining; "
              "load average %.2f at start\n",
              [&] {
                std::string f;
                for (int x : o.factors) f += (f.empty() ? "" : ",") + std::to_string(x);
                return f;
              }()
                  .c_str(),
              o.dir.c_str(), o.epochs, o.teaches, o.clients, o.think_us, o.retrain.c_str(), load[0]);
  std::fflush(stdout);
  std::vector<FactorResult> results;
  for (int factor : o.factors) {
    int fd[2];
    if (pipe(fd) != 0) return Fail("cage bench scale", IoError("pipe failed"), kExitError);
    const pid_t child = fork();
    if (child == 0) {
      close(fd[0]);
      FactorResult r;
      const Status s = RunFactor(o, factor, &r);
      if (!s.ok()) std::snprintf(r.error, sizeof r.error, "%s", s.ToString().c_str());
      const ssize_t n = write(fd[1], &r, sizeof r);
      _exit(n == static_cast<ssize_t>(sizeof r) ? 0 : 1);
    }
    close(fd[1]);
    FactorResult r;
    const ssize_t n = read(fd[0], &r, sizeof r);
    close(fd[0]);
    int status = 0;
    waitpid(child, &status, 0);
    if (n != static_cast<ssize_t>(sizeof r) || !r.ok) {
      std::printf("x%d: FAILED: %s\n", factor, n == static_cast<ssize_t>(sizeof r) ? r.error : "the child died");
      continue;
    }
    std::printf(
        "x%-3d %zu triples, %zu labels: import %.2f s (RSS %.0f MB); walk %.2f s (incremental set's first walk %.2f s); "
        "train %d epochs %.2f s\n"
        "     teach -> new model serving: median %.0f ms, slowest %.0f ms (%d of %d swapped); extraction after one label "
        "%.2f ms (median of 5)\n"
        "     stored-grasp rank under load: p50 %.1f us, p99 %.1f us (%zu requests); RSS %.0f MB, peak %.0f MB\n",
        factor, r.triples, r.labels, r.import_s, r.import_rss_mb, r.walk_s, r.incremental_walk_s, o.epochs, r.train_s,
        r.teach_median_ms, r.teach_max_ms, r.swapped, o.teaches, r.update_ms, r.rank_p50_us, r.rank_p99_us, r.ranks, r.rss_mb,
        r.hwm_mb);
    std::fflush(stdout);
    results.push_back(r);
  }
  if (results.size() > 1) {
    const FactorResult& b = results.front();
    std::printf("\ngrowth against x%d (data ratio = triples ratio):\n", b.factor);
    for (size_t i = 1; i < results.size(); ++i) {
      const FactorResult& r = results[i];
      const double data = static_cast<double>(r.triples) / static_cast<double>(b.triples);
      std::printf("  x%d: data %.1fx; import %.1fx (%.2f of the data ratio, target <= 1.2); train %.1fx (%.2f, target <= 1.2); "
                  "teach -> serving %.1fx; extraction after one label %.1fx; rank p99 %.2fx (target <= 1.5 at x100); RSS %.1fx\n",
                  r.factor, data, r.import_s / b.import_s, r.import_s / b.import_s / data, r.train_s / b.train_s,
                  r.train_s / b.train_s / data, r.teach_median_ms / b.teach_median_ms, r.update_ms / b.update_ms,
                  r.rank_p99_us / b.rank_p99_us, r.rss_mb / b.rss_mb);
    }
  }
  getloadavg(load, 3);
  std::printf("load average %.2f at the end\n", load[0]);
  if (temp) fs::remove_all(o.dir);
  return kExitOk;
}

}  // namespace

void RegisterScaleBench(CommandGroups& groups) {
  auto o = std::make_shared<ScaleOptions>();
  CLI::App* b = groups.bench->add_subcommand(
      "scale", "Learning at fleet scale: import, training, teach -> serving, stored-grasp rank latency and RSS on graphs\n"
               "N times SG14000-R (object ids shifted per copy), each factor in a child process, with growth ratios");
  b->add_option("--data", o->data, "SG14000-R folder (objects.csv, grasps.csv, labels.csv)")->capture_default_str();
  b->add_option("--factor", o->factors, "Copies of SG14000-R, e.g. 1,10,100")->delimiter(',')->capture_default_str()->check(CLI::Range(1, 1000));
  b->add_option("--epochs", o->epochs, "Epochs of the full training timed (`cage train` uses 150)")->capture_default_str()->check(CLI::Range(1, 1000));
  b->add_option("--teaches", o->teaches, "Labels taught one after another, each retrained and swapped in")
      ->capture_default_str()
      ->check(CLI::Range(1, 100));
  b->add_option("--clients", o->clients, "Threads ranking a stored object without pause")->capture_default_str()->check(CLI::Range(0, 16));
  b->add_option("--think-us", o->think_us, "Each ranking thread's pause between requests, µs (a client's round trip over DDS)")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000000));
  b->add_option("--retrain", o->retrain, "bounded (--retrain-bounded) or full (every label, 3 epochs)")
      ->capture_default_str()
      ->check(CLI::IsMember({"bounded", "full"}));
  b->add_option("--dir", o->dir, "Folder for the stores (default: a temp dir, removed after)");
  b->callback([o] { ExitWith(RunBench(*o)); });
}

}  // namespace cage::cli
