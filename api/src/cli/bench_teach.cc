// `cage bench teach` — issue 12's targets, measured on the real path (docs/service.md,
// "Figures: teach, retrain, swap"): SG14000-R in a SQLite store with a trained model, a real
// capture perceived into it (64 sampled grasps), and `cage serve --retrain-after 1` in a child
// process. Then:
//  1. a model swap under steady load: 4 clients rank without pause; each of --swaps teaches
//     triggers a retraining and a swap; every reply is checked (its own request, the object's
//     grasps, a model version); p99 while swapping (from the teach's ack until 0.5 s after the
//     first reply of the new model) against p99 before the first teach;
//  2. from the acknowledged teach to the first reply that names the new model;
//  3. ranking the perceived object's 64 stored grasps against the same request written out
//     inline (embeddings::InlineRankRequest), alternated in one run.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>
#include <vector>

#include "cage/kg/timing.h"
#include "cage/api/client.h"
#include "cage/api/config.h"
#include "cage/datasets/sg14000.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"
#include "cli/bench_stats.h"
#include "cli/commands.h"
#include "cli/forked_server.h"

namespace cage::cli {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

struct TeachBenchOptions {
  std::string sg14000_dir, capture, work_dir;
  int domain = 209;
  int clients = 4;
  int swaps = 5;
  double before_s = 3.0;
  int base_epochs = 30;
  int pairs = 500;  // stored / inline request pairs
  std::string retrain_args;  // extra `cage serve` options
  std::string only;          // "stored": part 3 only (stored vs inline), "" = all
};

int Failed(const std::string& what, const Status& s) {
  return Fail("cage bench teach: " + what, s, s.code() == StatusCode::kInvalidArgument ? kExitUsage : kExitError);
}

int Wait(pid_t pid) {
  int status = 0;
  if (waitpid(pid, &status, 0) < 0) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

struct Sample {
  double sent_s = 0, latency_ms = 0;  // since the bench's start
  bool ok = false, misrouted = false;
  std::string model;
};

int RunBench(const TeachBenchOptions& o) {
  const fs::path dir = o.work_dir.empty() ? fs::temp_directory_path() / ("cage_bench_teach_" + std::to_string(getpid()))
                                          : fs::path(o.work_dir);
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string db = (dir / "bench.db").string(), log = (dir / "serve.log").string();
  double load[3] = {0, 0, 0};
  getloadavg(load, 3);
  std::printf("cage bench teach: SG14000-R in %s, %d clients, %d swaps, load average %.2f at start\n", db.c_str(),
              o.clients, o.swaps, load[0]);

  // The store: SG14000-R, a trained model (active), a perceived capture with 64 grasps.
  {
    auto store = kg::TripleStore::Open({.path = db});
    if (!store.ok()) return Failed("store", store.status());
    auto imported = datasets::ImportSg14000(**store, {.dir = o.sg14000_dir, .assign_grasp_parts = true});
    if (!imported.ok()) return Failed("import", imported.status());
    auto set = embeddings::ExtractExamples(**store);
    if (!set.ok()) return Failed("examples", set.status());
    embeddings::ModelOptions mo;
    mo.epochs = o.base_epochs;
    const auto t = Clock::now();
    auto model = embeddings::WideDeepModel::Train(*set, mo);
    if (!model.ok()) return Failed("training the base model", model.status());
    auto stored = (*store)->PutModel((*model)->Serialize(), {.description = "cage bench teach: base model", .by = "cage bench teach"});
    if (!stored.ok()) return Failed("storing the base model", stored.status());
    std::printf("  base model: %d epochs on %zu labels in %.2f s, version %s\n", o.base_epochs, set->size(), SecondsSince(t),
                stored->id.c_str());
  }
  const pid_t perceive = SpawnSelf({"perceive", "--rgbd", o.capture, "--materials", "ceramic", "--sample", "64", "--store", db,
                                "--id", "bench_object", "--seed", "1"},
                               (dir / "perceive.log").string());
  if (perceive < 0 || Wait(perceive) != 0)
    return Failed("perceive", InternalError("cage perceive failed:\n" + ReadAll((dir / "perceive.log").string())));

  std::vector<std::string> serve = {"serve", "--store", db, "--domain", std::to_string(o.domain), "--retrain-after", "1"};
  {
    std::istringstream extra(o.retrain_args);
    for (std::string a; extra >> a;) serve.push_back(a);
  }
  const pid_t server = SpawnSelf(serve, log);
  if (server < 0) return Failed("serve", InternalError("cannot start cage serve"));
  struct Reap {
    pid_t pid;
    ~Reap() {
      if (pid <= 0) return;  // kill(-1) would signal every process this user may signal
      kill(pid, SIGTERM);
      Wait(pid);
    }
  } reap{server};

  auto xml = api::ResolveConfigXml("loopback", 0);
  if (!xml.ok()) return Failed("DDS configuration", xml.status());
  api::DdsOptions dds;
  dds.domain = o.domain;
  dds.config_xml = *xml;
  const auto start = Clock::now();

  if (o.only != "stored") {
    // ---- 1 and 2: the swap under load ------------------------------------------------------------
    embeddings::RankRequest request;
    request.task = "pour";
    request.state = "filled";
    request.object.id = "cage:sg14000_obj_0";
    const std::string grasp_prefix = "cage:sg14000_obj_0_grasp_";
    std::atomic<bool> done{false};
    std::atomic<int> ready{0};
    std::mutex mu;
    std::vector<Sample> samples;
    std::vector<std::thread> threads;
    std::atomic<int> connect_errors{0};
    for (int c = 0; c < o.clients; ++c) {
      threads.emplace_back([&] {
        auto client = api::Client::Connect({.dds = dds});
        if (!client.ok() || !(*client)->WaitForServer(30s).ok()) {
          ++connect_errors;
          ++ready;
          return;
        }
        ++ready;
        std::vector<Sample> mine;
        while (!done) {
          Sample s;
          const auto t = Clock::now();
          s.sent_s = std::chrono::duration<double>(t - start).count();
          auto reply = (*client)->Rank(request, 2s);
          s.latency_ms = std::chrono::duration<double, std::milli>(Clock::now() - t).count();
          s.ok = reply.ok();
          if (reply.ok()) {
            s.model = reply->model_version;
            s.misrouted = reply->grasps.size() != 20;
            for (const auto& g : reply->grasps) s.misrouted |= g.id.rfind(grasp_prefix, 0) != 0;
          }
          mine.push_back(std::move(s));
        }
        std::lock_guard<std::mutex> lock(mu);
        samples.insert(samples.end(), mine.begin(), mine.end());
      });
    }
    while (ready < o.clients) std::this_thread::sleep_for(10ms);
    std::this_thread::sleep_for(500ms);  // warm
    const double before_from = SecondsSince(start);
    std::this_thread::sleep_for(std::chrono::duration<double>(o.before_s));
    const double before_to = SecondsSince(start);

    auto teacher = api::Client::Connect({.dds = dds});
    if (!teacher.ok()) return Failed("teacher", teacher.status());
    struct Swap {
      double ack_s = 0, ack_ms = 0;  // when the ack came (since start), the teach round trip
      std::string old_model;
      double first_new_s = -1;
    };
    std::vector<Swap> swaps;
    for (int k = 0; k < o.swaps; ++k) {
      api::TeachRequest t{.teach_id = "bench-" + std::to_string(getpid()) + "-" + std::to_string(k),
                          .object = "cage:sg14000_obj_0",
                          .task = "pour",
                          .state = "filled",
                          .grasp = grasp_prefix + std::to_string(k % 20),
                          .label = k % 2 == 0 ? kg::vocab::kNotSuitable : kg::vocab::kSuitable,
                          .by = "cage bench teach"};
      Swap s;
      const auto t0 = Clock::now();
      auto ack = (*teacher)->Teach(t, 5s);
      if (!ack.ok()) return Failed("teach", ack.status());
      s.ack_s = SecondsSince(start);
      s.ack_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
      swaps.push_back(s);
      std::this_thread::sleep_for(2500ms);  // the retraining, the swap, and some load on the new model
    }
    done = true;
    for (auto& th : threads) th.join();
    if (connect_errors > 0) return Failed("clients", UnavailableError(std::to_string(connect_errors) + " clients found no server"));

    // Which model answered when: the first reply (by send time) naming each version.
    std::sort(samples.begin(), samples.end(), [](const Sample& a, const Sample& b) { return a.sent_s < b.sent_s; });
    for (Swap& s : swaps) {
      for (const Sample& x : samples)  // the model answering just before the ack
        if (x.ok && x.sent_s + x.latency_ms / 1e3 <= s.ack_s) s.old_model = x.model;
      for (const Sample& x : samples)
        if (x.ok && x.sent_s >= s.ack_s - 0.5 && !x.model.empty() && x.model != s.old_model &&
            x.sent_s + x.latency_ms / 1e3 >= s.ack_s) {
          s.first_new_s = x.sent_s + x.latency_ms / 1e3;  // when that reply arrived
          break;
        }
    }
    size_t failed = 0, misrouted = 0, total = samples.size();
    std::vector<double> before, during;
    for (const Sample& x : samples) {
      if (!x.ok) ++failed;
      if (x.misrouted) ++misrouted;
      if (!x.ok) continue;
      if (x.sent_s >= before_from && x.sent_s < before_to) before.push_back(x.latency_ms);
      for (const Swap& s : swaps) {
        const double end = (s.first_new_s < 0 ? s.ack_s + 2.0 : s.first_new_s) + 0.5;
        if (x.sent_s >= s.ack_s && x.sent_s < end) {
          during.push_back(x.latency_ms);
          break;
        }
      }
    }
    std::printf("\n1. model swap under steady load (%d clients ranking a 20-grasp stored object without pause)\n", o.clients);
    std::printf("  requests %zu: failed %zu, mis-routed %zu (lost = failed: every call returns a reply or an error)\n", total,
                failed, misrouted);
    const double p99_before = Percentile(before, 0.99), p99_during = Percentile(during, 0.99);
    std::printf("  before the first teach: %zu replies, median %.2f ms, p99 %.2f ms\n", before.size(), Percentile(before, 0.5),
                p99_before);
    std::printf("  while swapping (ack -> 0.5 s after the new model's first reply, %zu swaps): %zu replies, median %.2f ms, "
                "p99 %.2f ms\n",
                swaps.size(), during.size(), Percentile(during, 0.5), p99_during);
    std::printf("  p99 ratio during / before: %.2fx (target <= 2x)\n", p99_before > 0 ? p99_during / p99_before : 0.0);

    std::printf("\n2. acknowledged teach -> first reply from the new model (retrain after 1 label, warm start)\n");
    std::vector<double> delays;
    for (size_t k = 0; k < swaps.size(); ++k) {
      const Swap& s = swaps[k];
      if (s.first_new_s < 0) {
        std::printf("  swap %zu: teach ack %.1f ms; no new model within 2.5 s (refused? see %s)\n", k + 1, s.ack_ms, log.c_str());
        continue;
      }
      delays.push_back((s.first_new_s - s.ack_s) * 1e3);
      std::printf("  swap %zu: teach ack %.1f ms; first reply of the new model %.0f ms after the ack\n", k + 1, s.ack_ms,
                  delays.back());
    }
    std::printf("  median %.0f ms, slowest %.0f ms (target <= 2000 ms); %zu of %zu teaches swapped\n", Percentile(delays, 0.5),
                delays.empty() ? 0.0 : *std::max_element(delays.begin(), delays.end()), delays.size(), swaps.size());
    {  // The server's own account of each retraining.
      std::istringstream lines(ReadAll(log));
      for (std::string line; std::getline(lines, line);)
        if (line.find("retrain ") != std::string::npos) {
          const size_t at = line.find("retrain ");
          std::printf("    server: %s\n", line.substr(at).c_str());
        }
    }
  }

  // ---- 3: stored 64-grasp object vs the same request inline ---------------------------------------
  embeddings::RankRequest stored_rq, inline_rq;
  {
    auto store = kg::TripleStore::Open({.path = db, .read_only = true});
    if (!store.ok()) return Failed("store", store.status());
    auto made = embeddings::InlineRankRequest(**store, "cage:bench_object", false);
    if (!made.ok()) return Failed("inline request", made.status());
    inline_rq = *made;
  }
  stored_rq.object.id = "cage:bench_object";
  for (embeddings::RankRequest* r : {&stored_rq, &inline_rq}) {
    r->task = "pour";
    r->state = "hot";
  }
  auto client = api::Client::Connect({.dds = dds});
  if (!client.ok()) return Failed("client", client.status());
  if (Status up = (*client)->WaitForServer(30s); !up.ok()) return Failed("server", up);
  std::vector<double> lat[2];
  size_t grasps[2] = {0, 0};
  for (int i = -50; i < o.pairs; ++i) {
    for (int which = 0; which < 2; ++which) {
      const bool first_stored = (i % 2 == 0);
      const int kind = first_stored ? which : 1 - which;  // 0 stored, 1 inline; order alternates
      const auto t = Clock::now();
      auto reply = (*client)->Rank(kind == 0 ? stored_rq : inline_rq, 2s);
      const double us = std::chrono::duration<double, std::micro>(Clock::now() - t).count();
      if (!reply.ok()) return Failed(kind == 0 ? "stored rank" : "inline rank", reply.status());
      grasps[kind] = reply->grasps.size();
      if (i >= 0) lat[kind].push_back(us);
    }
  }
  std::printf("\n3. ranking a perceived object's stored grasps vs the same request inline (%d pairs, alternated)\n", o.pairs);
  std::printf("  stored (object id, no grasps): %zu grasps, median %.1f µs, p99 %.1f µs\n", grasps[0], Percentile(lat[0], 0.5),
              Percentile(lat[0], 0.99));
  std::printf("  inline (%zu grasps written out): %zu grasps, median %.1f µs, p99 %.1f µs\n", inline_rq.grasps.size(),
              grasps[1], Percentile(lat[1], 0.5), Percentile(lat[1], 0.99));
  std::printf("  stored / inline, median: %.2fx (target <= 1.1)\n", Percentile(lat[0], 0.5) / Percentile(lat[1], 0.5));
  {  // Where it goes: the same two requests ranked in this process (the backend's part of it).
    auto store = kg::TripleStore::Open({.path = db, .read_only = true});
    if (!store.ok()) return Failed("store", store.status());
    auto active = (*store)->ActiveModel();
    if (!active.ok() || !*active) return Failed("active model", active.ok() ? NotFoundError("none") : active.status());
    auto bytes = (*store)->ReadModel((*active)->id);
    if (!bytes.ok()) return Failed("model", bytes.status());
    auto model = embeddings::WideDeepModel::Deserialize(*bytes);
    if (!model.ok()) return Failed("model", model.status());
    auto ranker = embeddings::Ranker::FromModel(**store, std::shared_ptr<const embeddings::WideDeepModel>(std::move(*model)),
                                                "bench");
    if (!ranker.ok()) return Failed("ranker", ranker.status());
    (*ranker)->Warm();
    std::vector<double> in[2];
    for (int i = -50; i < o.pairs; ++i)
      for (int kind = 0; kind < 2; ++kind) {
        const auto t = Clock::now();
        auto reply = (*ranker)->Rank(kind == 0 ? stored_rq : inline_rq);
        const double us = std::chrono::duration<double, std::micro>(Clock::now() - t).count();
        if (!reply.ok()) return Failed("in-process rank", reply.status());
        if (i >= 0) in[kind].push_back(us);
      }
    std::printf("  in this process (Ranker::Rank, no DDS): stored median %.1f µs, inline median %.1f µs, ratio %.2fx\n",
                Percentile(in[0], 0.5), Percentile(in[1], 0.5), Percentile(in[0], 0.5) / Percentile(in[1], 0.5));
  }
  getloadavg(load, 3);
  std::printf("\nload average %.2f at the end; server log %s\n", load[0], log.c_str());
  if (o.work_dir.empty()) {
    kill(server, SIGTERM);
    Wait(server);
    reap.pid = -1;
    fs::remove_all(dir);
  }
  return kExitOk;
}

}  // namespace

void RegisterTeachBench(CommandGroups& groups) {
  auto o = std::make_shared<TeachBenchOptions>();
  CLI::App* b = groups.bench->add_subcommand(
      "teach", "Teach and retrain under load: a model swap with 4 clients ranking, ack -> first reply of the new model,\n"
               "a stored 64-grasp object vs the same request inline (cage serve --retrain-after 1 in a child process)");
  b->add_option("--sg14000", o->sg14000_dir, "SG14000-R folder (objects.csv, grasps.csv, labels.csv)")->required();
  b->add_option("--capture", o->capture, "An RGB-D capture folder to perceive (64 sampled grasps), e.g. .../real_rgbd/mug_1")
      ->required();
  b->add_option("--domain", o->domain, "DDS domain id")->capture_default_str()->check(CLI::Range(0, 232));
  b->add_option("--clients", o->clients, "Clients ranking without pause")->capture_default_str()->check(CLI::Range(1, 16));
  b->add_option("--swaps", o->swaps, "Teaches, each followed by a retraining and a swap")
      ->capture_default_str()
      ->check(CLI::Range(1, 100));
  b->add_option("--before-s", o->before_s, "Seconds of load before the first teach")->capture_default_str();
  b->add_option("--base-epochs", o->base_epochs, "Epochs of the base model")->capture_default_str();
  b->add_option("--pairs", o->pairs, "Stored / inline request pairs")->capture_default_str()->check(CLI::Range(1, 100000));
  b->add_option("--only", o->only, "Run one part only: \"stored\" (3, stored vs inline; no swaps)")
      ->check(CLI::IsMember({"stored"}));
  b->add_option("--serve-args", o->retrain_args, "More `cage serve` options, e.g. \"--retrain-epochs 5\"");
  b->add_option("--dir", o->work_dir, "Folder for the store and the server log (default: a temp dir, removed after)");
  b->callback([o] { ExitWith(RunBench(*o)); });
}

}  // namespace cage::cli
