// `cage bench failover` and `cage bench soak` (docs/service.md, "Replicas"): real `cage serve`
// replicas (this binary, started as child processes on the starter knowledge base and a model
// trained at start) under steady load from client threads of this process.
//
// failover: 4 clients at a steady rate against 2 replicas, one killed with SIGKILL mid-run and
// started again; then 3 replicas losing 2 at once. Per client: requests sent, answered, failed,
// wrong replies delivered (a reply that is not its own request's: a duplicate or another's),
// the longest gap between two answers; throughput before / during / after. Then the clients
// at full speed against 1 and against 2 replicas: throughput and the servers' CPU per request.
// soak: steady load (half the measured peak) for M minutes: throughput, p50/p99 latency and
// the servers' RSS at intervals, and the RSS growth after the first minute.
#include <fcntl.h>
#include <signal.h>
#include <spdlog/spdlog.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <sstream>
#include <thread>
#include <vector>

#include "cage/kg/timing.h"
#include "cage/api/client.h"
#include "cage/api/config.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/kg/rdf_io.h"
#include "cli/bench_stats.h"
#include "cli/commands.h"
#include "cli/forked_server.h"
#include "cli/service_common.h"

namespace cage::cli {

extern const std::string_view kStarterTtl;
extern const std::string_view kStarterHotMugRequest;

namespace {

using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;


// The starter store and a model trained on it, in a temporary folder (removed at the end).
struct Files {
  fs::path dir, store, model;
  ~Files() {
    std::error_code ec;
    if (!dir.empty()) fs::remove_all(dir, ec);
  }
};

Status Prepare(Files* f) {
  char tmpl[] = "/tmp/cage-bench-replicas-XXXXXX";
  if (mkdtemp(tmpl) == nullptr) return IoError(std::string("mkdtemp: ") + std::strerror(errno));
  f->dir = tmpl;
  f->store = f->dir / "starter.ttl";
  f->model = f->dir / "starter.cage";
  {
    std::ofstream out(f->store);
    out << kStarterTtl;
    if (!out) return IoError("cannot write " + f->store.string());
  }
  auto store = kg::TripleStore::InMemory();
  CAGE_RETURN_IF_ERROR(kg::ImportRdfString(*store, kStarterTtl, kg::RdfFormat::kTurtle, "starter.ttl").status());
  CAGE_ASSIGN_OR_RETURN(auto set, embeddings::ExtractExamples(*store, {.grasp_descriptor = false, .object_descriptor = false}));
  CAGE_ASSIGN_OR_RETURN(auto model, embeddings::WideDeepModel::Train(set, embeddings::ModelOptions{}));
  return model->Save(f->model.string());
}

// One `cage serve` child (this binary), its output in the bench folder.
class Replica {
 public:
  Replica(const Files& files, int domain, std::string name)
      : name_(std::move(name)),
        pid_(SpawnSelf({"serve", "--store", files.store.string(), "--model", files.model.string(), "--domain",
                        std::to_string(domain), "--replica-name", name_, "--log-level", "warn"},
                       (files.dir / (name_ + ".log")).string())) {}
  ~Replica() { Kill(); }
  const std::string& name() const { return name_; }
  pid_t pid() const { return pid_; }
  void Kill() {
    if (pid_ <= 0) return;
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
    pid_ = -1;
  }
  // User + system CPU seconds so far (/proc/<pid>/stat), 0 if gone.
  double CpuSeconds() const {
    std::ifstream in("/proc/" + std::to_string(pid_) + "/stat");
    std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const size_t close = s.rfind(')');
    if (close == std::string::npos) return 0;
    std::istringstream fields(s.substr(close + 2));
    std::string f;
    double ticks = 0;
    for (int i = 3; fields >> f; ++i) {
      if (i == 14 || i == 15) ticks += std::stod(f);
      if (i == 15) break;
    }
    return ticks / static_cast<double>(sysconf(_SC_CLK_TCK));
  }
  // Resident set size in MB (/proc/<pid>/status VmRSS), 0 if gone.
  double RssMb() const {
    std::ifstream in("/proc/" + std::to_string(pid_) + "/status");
    std::string line;
    while (std::getline(in, line))
      if (line.rfind("VmRSS:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
    return 0;
  }

 private:
  std::string name_;
  pid_t pid_ = -1;
};

// Waits until `probe` sees every replica in `names` live (the replica has loaded, warmed and
// published its status).
bool AwaitReplicas(api::Client& probe, const std::vector<std::string>& names, std::chrono::seconds timeout) {
  const auto end = Clock::now() + timeout;
  while (Clock::now() < end) {
    size_t seen = 0;
    for (const api::ReplicaInfo& r : probe.Replicas(std::chrono::milliseconds(0)))
      seen += std::count(names.begin(), names.end(), r.name);
    if (seen == names.size()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

// What each replica bench starts from: the starter files, the loopback DDS options of its domain
// and a client that watches the replicas' statuses.
struct Bench {
  Files files;
  api::DdsOptions dds;
  std::unique_ptr<api::Client> probe;

  // 0 when ready, else the exit code (the error printed).
  int SetUp(int domain) {
    spdlog::set_level(spdlog::level::warn);
    if (Status s = Prepare(&files); !s.ok()) return (std::fprintf(stderr, "error: %s\n", s.ToString().c_str()), kExitError);
    dds = {.domain = domain, .config_xml = api::LoopbackConfigXml(), .security = {}};
    auto client = api::Client::Connect({.dds = dds});
    if (!client.ok()) return (std::fprintf(stderr, "error: %s\n", client.status().ToString().c_str()), kExitNoServer);
    probe = std::move(*client);
    return kExitOk;
  }
  // Starts a replica per name (appended to `out`) and waits until the probe sees them all live;
  // false, with a message naming the logs, when they are not within 30 s.
  bool Start(const std::vector<std::string>& names, std::vector<std::unique_ptr<Replica>>* out) const {
    for (const std::string& name : names) out->push_back(std::make_unique<Replica>(files, dds.domain, name));
    return Await(names);
  }
  bool Await(const std::vector<std::string>& names) const {
    if (AwaitReplicas(*probe, names, std::chrono::seconds(30))) return true;
    std::fprintf(stderr, "error: the replicas did not start (logs in %s)\n", files.dir.c_str());
    return false;
  }
};

// One client thread's record.
struct Tally {
  size_t sent = 0, answered = 0, failed = 0, wrong = 0;
  double longest_gap = 0;
  std::vector<double> answered_at;  // seconds since the load started
  std::vector<double> latency_ms;   // since the last Drain (soak)
  std::string first_error;
  api::ClientStats stats;
};

// `clients` threads, each with its own Client, sending the starter request (its grasps renamed
// per call) at `rate` per second each (0 = as fast as it can) until Stop.
class Load {
 public:
  Load(const api::DdsOptions& dds, int clients, double rate, int timeout_ms)
      : tallies_(static_cast<size_t>(clients)), rate_(rate), timeout_ms_(timeout_ms) {
    auto request = embeddings::ParseRankRequestJson(kStarterHotMugRequest);
    if (request.ok()) request_ = *request;
    request_.explain = false;
    for (int i = 0; i < clients; ++i) {
      auto c = api::Client::Connect({.dds = dds});
      if (!c.ok()) {
        error_ = c.status();
        return;
      }
      (void)(*c)->WaitForServer(std::chrono::seconds(10));
      clients_.push_back(std::move(*c));
    }
  }
  const Status& error() const { return error_; }
  void Start() {
    t0_ = Clock::now();
    for (size_t i = 0; i < clients_.size(); ++i) threads_.emplace_back([this, i] { Run(i); });
  }
  void Stop() {
    stop_ = true;
    for (auto& t : threads_) t.join();
    threads_.clear();
    for (size_t i = 0; i < clients_.size(); ++i) tallies_[i].stats = clients_[i]->stats();
  }
  Clock::time_point t0() const { return t0_; }
  const std::vector<Tally>& tallies() const { return tallies_; }
  // Latencies since the last call, and answered / failed counts (soak).
  std::vector<double> DrainLatencies(size_t* answered, size_t* failed) {
    std::lock_guard<std::mutex> lock(mu_);
    std::vector<double> all;
    *answered = *failed = 0;
    for (Tally& t : tallies_) {
      all.insert(all.end(), t.latency_ms.begin(), t.latency_ms.end());
      t.latency_ms.clear();
      *answered += t.answered;
      *failed += t.failed;
    }
    return all;
  }
  // Answers in [from, to) seconds since the start, over all clients.
  size_t AnsweredBetween(double from, double to) const {
    size_t n = 0;
    for (const Tally& t : tallies_)
      for (double a : t.answered_at) n += a >= from && a < to;
    return n;
  }

 private:
  void Run(size_t i) {
    api::Client& client = *clients_[i];
    Tally& t = tallies_[i];
    const auto period = rate_ > 0 ? std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / rate_))
                                  : Clock::duration::zero();
    // Independent clients: each starts at its own point of the period (spread evenly, not all
    // at once, which would let one server take every client's request in one wake-up).
    auto next = Clock::now() + period * static_cast<long>(i) / static_cast<long>(tallies_.size());
    double last_answer = 0;
    embeddings::RankRequest request = request_;
    for (uint64_t seq = 0; !stop_; ++seq) {
      if (rate_ > 0) {
        std::this_thread::sleep_until(next);
        next += period;
      }
      const std::string prefix = "c" + std::to_string(i) + "s" + std::to_string(seq) + "_";
      for (size_t g = 0; g < request.grasps.size(); ++g) request.grasps[g].id = prefix + request_.grasps[g].id;
      const auto start = Clock::now();
      auto reply = client.Rank(request, std::chrono::milliseconds(timeout_ms_));
      const double now = SecondsSince(t0_);
      std::lock_guard<std::mutex> lock(mu_);
      ++t.sent;
      if (!reply.ok()) {
        ++t.failed;
        if (t.first_error.empty()) t.first_error = reply.status().ToString();
        continue;
      }
      bool own = !reply->grasps.empty();
      for (const auto& g : reply->grasps) own = own && g.id.rfind(prefix, 0) == 0;
      if (!own) ++t.wrong;
      ++t.answered;
      t.answered_at.push_back(now);
      t.latency_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - start).count());
      t.longest_gap = std::max(t.longest_gap, now - last_answer);
      last_answer = now;
    }
  }

  std::vector<std::unique_ptr<api::Client>> clients_;
  std::vector<Tally> tallies_;
  std::vector<std::thread> threads_;
  embeddings::RankRequest request_;
  double rate_;
  int timeout_ms_;
  std::atomic<bool> stop_{false};
  std::mutex mu_;
  Clock::time_point t0_;
  Status error_;
};

struct FailoverArgs {
  int domain = 225;
  int clients = 4;
  double rate = 100;     // per client, requests per second
  double phase_s = 4;    // before / during / after
  double cpu_s = 5;      // each CPU run
  double cpu_rate = 1000;  // per client, the steady CPU run
  int rounds = 3;          // of each CPU comparison
  int timeout_ms = 2000;
};

// Prints the per-client table and the phase throughputs; returns false if a target is missed.
bool Report(const char* title, Load& load, const std::vector<std::pair<const char*, std::pair<double, double>>>& phases) {
  std::printf("\n%s\n  client      sent  answered  failed  wrong  longest gap (ms)  hedges  failovers  late dropped\n",
              title);
  bool ok = true;
  double longest = 0;
  for (size_t i = 0; i < load.tallies().size(); ++i) {
    const Tally& t = load.tallies()[i];
    std::printf("  %6zu  %8zu  %8zu  %6zu  %5zu  %16.1f  %6zu  %9zu  %12zu\n", i, t.sent, t.answered, t.failed, t.wrong,
                t.longest_gap * 1e3, t.stats.hedges, t.stats.failovers, t.stats.late_replies_dropped);
    if (!t.first_error.empty()) std::printf("          first failure: %s\n", t.first_error.c_str());
    ok = ok && t.failed == 0 && t.wrong == 0 && t.sent == t.answered;
    longest = std::max(longest, t.longest_gap);
  }
  std::printf("  throughput (answers/s):");
  for (const auto& p : phases) {
    const double seconds = p.second.second - p.second.first;
    std::printf("  %s %.0f", p.first, static_cast<double>(load.AnsweredBetween(p.second.first, p.second.second)) / seconds);
  }
  std::printf("\n  longest gap %.1f ms (target <= 250 ms); failed/lost/wrong: %s\n", longest * 1e3,
              ok ? "none (target met)" : "SOME (target missed)");
  return ok && longest <= 0.25;
}

int RunFailover(const FailoverArgs& args) {
  Bench bench;
  if (const int rc = bench.SetUp(args.domain); rc != kExitOk) return rc;
  const Files& files = bench.files;
  const api::DdsOptions& dds = bench.dds;
  const auto phase = std::chrono::duration<double>(args.phase_s);
  std::printf("cage bench failover: %d clients at %.0f requests/s each (the starter request, 4 grasps), call timeout "
              "%d ms; replicas are `cage serve` processes on DDS domain %d; %u cores\n",
              args.clients, args.rate, args.timeout_ms, args.domain, std::thread::hardware_concurrency());
  bool met = true;
  {  // 2 replicas, one killed and started again
    std::vector<std::unique_ptr<Replica>> replicas;
    if (!bench.Start({"fa", "fb"}, &replicas)) return kExitNoServer;
    std::unique_ptr<Replica>& a = replicas[0];
    Load load(dds, args.clients, args.rate, args.timeout_ms);
    if (!load.error().ok()) return (std::fprintf(stderr, "error: %s\n", load.error().ToString().c_str()), kExitNoServer);
    load.Start();
    std::this_thread::sleep_for(phase);
    const double killed = SecondsSince(load.t0());
    a->Kill();
    std::this_thread::sleep_for(phase);
    const double restarted = SecondsSince(load.t0());
    a = std::make_unique<Replica>(files, args.domain, "fa");
    const bool back = AwaitReplicas(*bench.probe, {"fa", "fb"}, std::chrono::seconds(30));
    const double joined = SecondsSince(load.t0());
    std::this_thread::sleep_for(phase);
    load.Stop();
    const double end = SecondsSince(load.t0());
    char title[200];
    std::snprintf(title, sizeof title, "2 replicas: fa killed (SIGKILL) at %.1f s, started again at %.1f s (%s at %.1f s), end %.1f s",
                  killed, restarted, back ? "serving" : "NOT BACK", joined, end);
    met = Report(title, load, {{"before", {0.5, killed}}, {"during", {killed, restarted}}, {"after", {joined, end}}}) && met;
  }
  {  // 3 replicas losing 2
    std::vector<std::unique_ptr<Replica>> replicas;
    if (!bench.Start({"ta", "tb", "tc"}, &replicas)) return kExitNoServer;
    Replica &a = *replicas[0], &b = *replicas[1];
    Load load(dds, args.clients, args.rate, args.timeout_ms);
    if (!load.error().ok()) return (std::fprintf(stderr, "error: %s\n", load.error().ToString().c_str()), kExitNoServer);
    load.Start();
    std::this_thread::sleep_for(phase);
    const double killed = SecondsSince(load.t0());
    a.Kill();
    b.Kill();
    std::this_thread::sleep_for(2 * phase);
    load.Stop();
    const double end = SecondsSince(load.t0());
    char title[160];
    std::snprintf(title, sizeof title, "3 replicas: ta and tb killed (SIGKILL) together at %.1f s, end %.1f s", killed, end);
    met = Report(title, load, {{"before", {0.5, killed}}, {"during+after", {killed, end}}}) && met;
  }
  // 1, then 2 replicas, at a steady rate and at full speed: throughput and the servers' CPU
  // per request (user + system time of the `cage serve` processes over the window).
  std::printf("\n1 vs 2 replicas, %d clients, %.0f s each\n"
              "  load                  replicas  answers/s  server CPU s  CPU per request (us)  per replica\n",
              args.clients, args.cpu_s);
  // One run of `n` replicas at `rate` (0 = full speed): answers/s and CPU us per request.
  struct Run {
    double tput = 0, per = 0;
  };
  auto measure = [&](int n, double rate, const char* mode, Run* out) -> bool {
    std::vector<std::unique_ptr<Replica>> replicas;
    std::vector<std::string> names;
    static int round = 0;
    ++round;
    for (int i = 0; i < n; ++i) names.push_back("cpu" + std::to_string(round) + "r" + std::to_string(i));
    if (!bench.Start(names, &replicas)) return false;
    Load load(dds, args.clients, rate, args.timeout_ms);
    if (!load.error().ok()) return (std::fprintf(stderr, "error: %s\n", load.error().ToString().c_str()), false);
    load.Start();
    std::this_thread::sleep_for(std::chrono::milliseconds(500));  // warm
    std::vector<double> cpu0;
    for (auto& r : replicas) cpu0.push_back(r->CpuSeconds());
    const double from = SecondsSince(load.t0());
    std::this_thread::sleep_for(std::chrono::duration<double>(args.cpu_s));
    const double to = SecondsSince(load.t0());
    std::vector<double> cpu;
    double total = 0;
    for (size_t i = 0; i < replicas.size(); ++i) {
      cpu.push_back(replicas[i]->CpuSeconds() - cpu0[i]);
      total += cpu.back();
    }
    load.Stop();
    const double answered = static_cast<double>(load.AnsweredBetween(from, to));
    out->tput = answered / (to - from);
    out->per = answered > 0 ? total / answered * 1e6 : 0;
    std::string split;
    for (double c : cpu)
      split += (split.empty() ? "" : " / ") + std::to_string(static_cast<int>(c / std::max(total, 1e-9) * 100 + 0.5)) + "%";
    std::printf("  %-20s  %8d  %9.0f  %12.2f  %20.1f  %s\n", mode, n, out->tput, total, out->per, split.c_str());
    std::fflush(stdout);
    return true;
  };
  auto median = [](std::vector<double> v) { return Percentile(std::move(v), 0.5); };
  for (const double rate : {args.cpu_rate, 0.0}) {
    char mode[40];
    if (rate > 0) std::snprintf(mode, sizeof mode, "%.0f/s per client", rate);
    else std::snprintf(mode, sizeof mode, "full speed");
    // Alternating 1 and 2 replicas, `rounds` times: the medians (the machine's load moves).
    std::vector<double> tput[2], per[2];
    for (int round = 0; round < args.rounds; ++round) {
      for (int n : {1, 2}) {
        Run r;
        if (!measure(n, rate, mode, &r)) return kExitNoServer;  // the error printed
        tput[n - 1].push_back(r.tput);
        per[n - 1].push_back(r.per);
      }
    }
    const double t1 = median(tput[0]), t2 = median(tput[1]), c1 = median(per[0]), c2 = median(per[1]);
    std::printf("  %-20s  medians of %d: 2 replicas vs 1: throughput %.0f vs %.0f/s = %.2fx (target >= 1), CPU per "
                "request %.1f vs %.1f us = %.2fx (target <= 1.2)\n",
                mode, args.rounds, t2, t1, t2 / t1, c2, c1, c2 / c1);
    // "Not below": within what the window's edges can move a count (a call in flight per client).
    const double edge = args.clients / args.cpu_s;
    met = met && t2 + edge >= t1 && c2 <= 1.2 * c1;
  }
  std::printf("\ntargets %s\n", met ? "met" : "NOT all met");
  return kExitOk;
}

struct SoakArgs {
  int domain = 224;
  double minutes = 10;
  int clients = 4;
  int replicas = 2;
  double interval_s = 60;
  double rate = 0;  // per client; 0 = half the peak measured first
  int timeout_ms = 2000;
};

int RunSoak(const SoakArgs& args) {
  Bench bench;
  if (const int rc = bench.SetUp(args.domain); rc != kExitOk) return rc;
  const api::DdsOptions& dds = bench.dds;
  std::vector<std::unique_ptr<Replica>> replicas;
  std::vector<std::string> names;
  for (int i = 0; i < args.replicas; ++i) names.push_back("soak" + std::to_string(i));
  if (!bench.Start(names, &replicas)) return kExitNoServer;
  double rate = args.rate;
  if (rate <= 0) {
    Load peak(dds, args.clients, 0, args.timeout_ms);
    if (!peak.error().ok()) return (std::fprintf(stderr, "error: %s\n", peak.error().ToString().c_str()), kExitNoServer);
    peak.Start();
    std::this_thread::sleep_for(std::chrono::seconds(4));
    peak.Stop();
    const double measured = static_cast<double>(peak.AnsweredBetween(1, 4)) / 3.0;
    rate = measured / 2 / args.clients;
    std::printf("peak %.0f answers/s (%d clients at full speed, %d replicas): soaking at half, %.0f/s per client\n",
                measured, args.clients, args.replicas, rate);
  }
  std::printf("cage bench soak: %.1f min, %d clients at %.0f requests/s each, %d replicas, DDS domain %d\n"
              "  t (s)  answers/s  p50 (ms)  p99 (ms)  failed  server RSS (MB)\n",
              args.minutes, args.clients, rate, args.replicas, args.domain);
  Load load(dds, args.clients, rate, args.timeout_ms);
  if (!load.error().ok()) return (std::fprintf(stderr, "error: %s\n", load.error().ToString().c_str()), kExitNoServer);
  load.Start();
  const double total_s = args.minutes * 60;
  size_t last_answered = 0;
  std::vector<double> rss_at_minute, rss_end;
  double t = 0;
  while (t < total_s) {
    const double step = std::min(args.interval_s, total_s - t);
    std::this_thread::sleep_for(std::chrono::duration<double>(step));
    t += step;
    size_t answered = 0, failed = 0;
    const std::vector<double> lat = load.DrainLatencies(&answered, &failed);
    std::string rss;
    std::vector<double> now;
    for (auto& r : replicas) {
      now.push_back(r->RssMb());
      char b[32];
      std::snprintf(b, sizeof b, "%s%.1f", rss.empty() ? "" : " / ", now.back());
      rss += b;
    }
    if (rss_at_minute.empty() && t >= 60) rss_at_minute = now;
    rss_end = now;
    std::printf("  %5.0f  %9.0f  %8.2f  %8.2f  %6zu  %s\n", t, static_cast<double>(answered - last_answered) / step,
                Percentile(lat, 0.5), Percentile(lat, 0.99), failed, rss.c_str());
    std::fflush(stdout);
    last_answered = answered;
  }
  load.Stop();
  size_t failed = 0, sent = 0, wrong = 0;
  for (const Tally& x : load.tallies()) {
    failed += x.failed;
    sent += x.sent;
    wrong += x.wrong;
  }
  std::printf("  %zu sent, %zu failed, %zu wrong replies\n", sent, failed, wrong);
  if (!rss_at_minute.empty()) {
    for (size_t i = 0; i < replicas.size(); ++i) {
      const double growth = (rss_end[i] - rss_at_minute[i]) / rss_at_minute[i] * 100;
      std::printf("  %s: RSS %.1f MB after the first minute, %.1f MB at the end: %+.1f%% (target < 5%%)\n",
                  names[i].c_str(), rss_at_minute[i], rss_end[i], growth);
    }
  }
  return kExitOk;
}

}  // namespace

void RegisterFailoverBench(CommandGroups& groups) {
  {
    auto args = std::make_shared<FailoverArgs>();
    CLI::App* cmd = groups.bench->add_subcommand(
        "failover", "Replicas under load: kill -9 one of 2 (and restart it), 3 losing 2; CPU per request 1 vs 2");
    cmd->add_option("--domain", args->domain, "DDS domain id")->capture_default_str();
    cmd->add_option("--clients", args->clients, "Client threads")->capture_default_str()->check(CLI::Range(1, 32));
    cmd->add_option("--rate", args->rate, "Requests per second per client")->capture_default_str()->check(CLI::Range(1.0, 10000.0));
    cmd->add_option("--phase-seconds", args->phase_s, "Length of each phase")->capture_default_str()->check(CLI::Range(1.0, 600.0));
    cmd->add_option("--cpu-rate", args->cpu_rate, "Requests per second per client of the steady CPU run")
        ->capture_default_str()
        ->check(CLI::Range(1.0, 100000.0));
    cmd->add_option("--rounds", args->rounds, "Rounds of each 1-vs-2 comparison (medians)")->capture_default_str()->check(CLI::Range(1, 20));
    cmd->add_option("--cpu-seconds", args->cpu_s, "Length of each CPU run")->capture_default_str()->check(CLI::Range(1.0, 600.0));
    cmd->add_option("--timeout-ms", args->timeout_ms, "Call timeout")->capture_default_str();
    cmd->callback([args] { ExitWith(RunFailover(*args)); });
  }
  {
    auto args = std::make_shared<SoakArgs>();
    CLI::App* cmd = groups.bench->add_subcommand("soak", "Steady load for M minutes: throughput, p50/p99, server RSS");
    cmd->add_option("--minutes", args->minutes, "Length")->capture_default_str()->check(CLI::Range(0.1, 24 * 60.0));
    cmd->add_option("--domain", args->domain, "DDS domain id")->capture_default_str();
    cmd->add_option("--clients", args->clients, "Client threads")->capture_default_str()->check(CLI::Range(1, 32));
    cmd->add_option("--replicas", args->replicas, "Replicas")->capture_default_str()->check(CLI::Range(1, 8));
    cmd->add_option("--interval-seconds", args->interval_s, "Print every")->capture_default_str()->check(CLI::Range(1.0, 3600.0));
    cmd->add_option("--rate", args->rate, "Requests per second per client (0 = half the measured peak)")->capture_default_str();
    cmd->add_option("--timeout-ms", args->timeout_ms, "Call timeout")->capture_default_str();
    cmd->callback([args] { ExitWith(RunSoak(*args)); });
  }
}

}  // namespace cage::cli
