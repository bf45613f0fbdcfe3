// `cage bench rank` — round-trip latency and throughput of the DDS rank service, measured
// against `ddsperf` ping/pong (cyclonedds-tools) in the same run and on the same loopback
// configuration. The server runs in a forked child process (forked before this process
// touches DDS), so every request really crosses the loopback interface, as ddsperf's do.
// `--security DIR` measures everything again with DDS Security in the same run (a second
// server, secured, on a domain of its own) and prints the ratios.
#include <signal.h>
#include <spdlog/spdlog.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <mutex>
#include <regex>
#include <thread>

#include "cage/kg/timing.h"
#include "cage/api/client.h"
#include "cage/api/config.h"
#include "cage/api/service.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/rdf_io.h"
#include "cage/api/security.h"
#include "cli/bench_stats.h"
#include "cli/commands.h"
#include "cli/forked_server.h"
#include "cli/service_common.h"
#include "cli/starter_request.h"
#include "wire.h"

namespace cage::cli {

extern const std::string_view kStarterTtl;

namespace {

using Clock = std::chrono::steady_clock;

struct BenchArgs {
  std::string backend = "ranker";
  int domain = 228;
  int iterations = 2000;
  double seconds = 2.0;
  int ddsperf_seconds = 3;
  bool ddsperf = true;
  int discovery_clients = 10;
  std::string security;     // a `cage security init` folder: also measure with DDS Security
  int secured_domain = 227;
  bool in_process = false;  // only the in-process stages (no DDS), e.g. for a profiler
  int stage_repeats = 2000;
  std::string traces = "both";  // the in-process stages of traced requests, untraced ones, or both
  std::vector<size_t> grasps = {1, 20, 50, 200};
  std::vector<int> clients = {1, 2, 4};  // client counts of the throughput settings
};

// Transport-only backend: echoes the candidates in order with fixed probabilities and a
// five-step trace when asked (so the reply size is like the real one's): it measures the
// transport and the server's validation of each request (service.h), without a model.
class EchoBackend : public api::ServiceBackend {
 public:
  StatusOr<embeddings::RankReply> Rank(const embeddings::ValidRankRequest& request) const override {
    const embeddings::RankRequest& r = *request;
    embeddings::RankReply reply;
    auto text = std::make_shared<embeddings::TraceText>();
    const std::string_view term = text->Cat({"task=", r.task, " x affordance=handle"});
    int rank = 0;
    for (const auto& g : r.grasps) {
      embeddings::RankedGrasp out;
      out.id = g.id;
      out.rank = ++rank;
      out.p_suitable = 0.6, out.p_neutral = 0.3, out.p_not_suitable = 0.1;
      if (r.explain) {
        for (int i = 0; i < 5; ++i) out.trace.steps.push_back({"wide", "", "", "", 0.25 * i, term});
        out.trace.summary = text->Cat({"suitable: ", g.id});
        out.trace.text = text;
      }
      reply.grasps.push_back(std::move(out));
    }
    return reply;
  }
  StatusOr<embeddings::ExplainReply> Explain(const embeddings::ValidRankRequest& r, std::string_view id) const override {
    return NotFoundError("echo backend");
  }
  StatusOr<kg::QueryResult> Query(std::string_view, size_t, const kg::QueryBudget&) const override {
    return kg::QueryResult{};
  }
};

// Transport and conversion only, with the real replies: each distinct request (grasp count,
// explain) is ranked once by the wrapped backend, then its reply is replayed.
class ReplayBackend : public api::ServiceBackend {
 public:
  explicit ReplayBackend(std::unique_ptr<api::ServiceBackend> inner) : inner_(std::move(inner)) {}
  StatusOr<embeddings::RankReply> Rank(const embeddings::ValidRankRequest& r) const override {
    std::lock_guard<std::mutex> lock(mu_);
    const auto key = std::make_pair(r->grasps.size(), r->explain);
    auto it = replies_.find(key);
    if (it == replies_.end()) {
      auto reply = inner_->Rank(r);
      if (!reply.ok()) return reply.status();
      it = replies_.emplace(key, std::move(*reply)).first;
    }
    return it->second;
  }
  StatusOr<embeddings::ExplainReply> Explain(const embeddings::ValidRankRequest& r, std::string_view id) const override {
    return inner_->Explain(r, id);
  }
  StatusOr<kg::QueryResult> Query(std::string_view q, size_t limit, const kg::QueryBudget& budget) const override {
    return inner_->Query(q, limit, budget);
  }

 private:
  std::unique_ptr<api::ServiceBackend> inner_;
  mutable std::mutex mu_;
  mutable std::map<std::pair<size_t, bool>, embeddings::RankReply> replies_;
};

// Approximate serialised size of a reply (CDR of api/idl/cage.idl): fixed fields, 48 bytes per
// trace step (ten offsets and lengths, a weight) and the text pool the steps point into, as
// the server's wire sample has them.
size_t ApproxReplyBytes(const embeddings::RankReply& reply) {
  const api::internal::RankReplyWire wire(1, 1, Status::Ok(), &reply);
  const cage_idl_RankReply& s = wire.sample();
  size_t n = 64 + 48 * size_t{s.context_steps._length} + s.text._length;
  for (uint32_t i = 0; i < s.grasps._length; ++i)
    n += 5 + std::strlen(s.grasps._buffer[i].id) + 4 + 3 * 8 + 1 + 7 * 8 + 8 + 4 + 48 * size_t{s.grasps._buffer[i].steps._length} + 8;
  return n;
}

// Median of ddsperf's printed latency (half the round trip) for `size` bytes, in µs; <0 if it failed.
double DdsperfHalfRoundTripUs(int domain, const std::string& config_file, int seconds, int size) {
  const std::string env = "CYCLONEDDS_URI=file://" + config_file + " ";
  const std::string d = std::to_string(seconds);
  const std::string cmd = "(" + env + "timeout " + std::to_string(seconds + 5) + " ddsperf -i " + std::to_string(domain) +
                          " -D " + std::to_string(seconds + 1) + " pong waitset >/dev/null 2>&1 &) ; sleep 0.3; " + env +
                          "timeout " + std::to_string(seconds + 5) + " ddsperf -i " + std::to_string(domain) + " -D " + d +
                          " ping size " + std::to_string(size) + " waitset 2>&1";
  FILE* pipe = popen(cmd.c_str(), "r");
  if (pipe == nullptr) return -1;
  char line[1024];
  std::vector<double> medians;
  const std::regex re(R"( 50% ([0-9.]+)us)");
  while (std::fgets(line, sizeof line, pipe)) {
    std::cmatch m;
    if (std::regex_search(line, m, re)) medians.push_back(std::stod(m[1].str()));
  }
  pclose(pipe);
  if (medians.empty()) return -1;
  return medians.back();  // the last report covers the steady state
}

struct Row {
  size_t grasps;
  bool explain;
  double median_us, p99_us, score_us;
  size_t reply_bytes;
};

// One configuration's figures: round trips per setting, throughput per client count, and how
// long a new client takes to find the server.
struct Measured {
  std::vector<Row> rows;
  std::vector<std::pair<int, double>> throughput;  // clients, requests/s
  double discovery_median_ms = 0, discovery_max_ms = 0;
};

// One server to measure: its clients' DDS options and a label for the printed rows.
struct Target {
  std::string label;  // "plain", "secured" ("" when there is only one)
  api::DdsOptions dds;
};

// Every figure for every target, setting by setting: with two targets (plain and secured) each
// setting is measured on one and at once on the other, so that both see the same machine (a
// busy neighbour slows both, not one). Returns one Measured per target, in order.
StatusOr<std::vector<Measured>> Measure(const BenchArgs& args, const api::ServiceBackend& backend,
                                        const std::vector<Target>& targets) {
  std::vector<Measured> m(targets.size());
  auto label = [&](size_t t) { return targets[t].label.empty() ? std::string() : targets[t].label + " "; };
  // Discovery: a new participant until it is matched with the server on every service (for a
  // secured one: the handshake and the key exchange included).
  std::printf("\ndiscovery of a new client (Connect until matched on every service), %d clients\n",
              args.discovery_clients);
  for (size_t t = 0; t < targets.size(); ++t) {
    std::vector<double> discovery;
    for (int i = 0; i < args.discovery_clients; ++i) {
      const auto t0 = Clock::now();
      CAGE_ASSIGN_OR_RETURN(auto fresh, api::Client::Connect({.dds = targets[t].dds}));
      CAGE_RETURN_IF_ERROR(fresh->WaitForServer(std::chrono::seconds(10)));
      discovery.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    }
    m[t].discovery_median_ms = Percentile(discovery, 0.5);
    m[t].discovery_max_ms = discovery.empty() ? 0 : *std::max_element(discovery.begin(), discovery.end());
    std::printf("  %smedian %.1f ms, max %.1f ms\n", label(t).c_str(), m[t].discovery_median_ms,
                m[t].discovery_max_ms);
  }

  std::vector<std::unique_ptr<api::Client>> clients;
  for (const Target& target : targets) {
    CAGE_ASSIGN_OR_RETURN(auto client, api::Client::Connect({.dds = target.dds}));
    CAGE_RETURN_IF_ERROR(client->WaitForServer(std::chrono::seconds(10)));
    clients.push_back(std::move(client));
  }
  std::printf("\nround trip (client call -> reply), %d calls each after 50 warm-up calls\n", args.iterations);
  std::printf("  %sgrasps  traces   median µs     p99 µs   scoring µs (in-process backend, median)   size\n",
              targets.size() > 1 ? "         " : "");
  for (size_t n : args.grasps) {
    for (bool explain : {false, true}) {
      // Validated once, as the server does before it calls the backend.
      CAGE_ASSIGN_OR_RETURN(const embeddings::ValidRankRequest valid,
                            embeddings::ValidRankRequest::Check(StarterMugRequest({.grasps = n, .explain = explain})));
      const embeddings::RankRequest& request = *valid;
      const int iterations = n >= 200 ? std::max(1, args.iterations / 4) : args.iterations;
      size_t reply_bytes = 0;
      if (auto one = backend.Rank(valid); one.ok()) reply_bytes = ApproxReplyBytes(*one);
      for (size_t t = 0; t < targets.size(); ++t) {
        std::vector<double> rtt, score;
        for (int i = 0; i < 50 + iterations; ++i) {
          const auto t0 = Clock::now();
          auto reply = clients[t]->Rank(request, std::chrono::seconds(5));
          const double us = std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
          if (!reply.ok()) return reply.status();
          if (i >= 50) rtt.push_back(us);
        }
        for (int i = 0; i < std::min(iterations, 500); ++i) {
          const auto t0 = Clock::now();
          auto reply = backend.Rank(valid);
          score.push_back(std::chrono::duration<double, std::micro>(Clock::now() - t0).count());
        }
        m[t].rows.push_back(
            {n, explain, Percentile(rtt, 0.5), Percentile(rtt, 0.99), Percentile(score, 0.5), reply_bytes});
        const Row& r = m[t].rows.back();
        std::printf("  %-9s%6zu  %6s  %10.1f  %10.1f  %10.1f   reply ≈ %zu bytes\n",
                    targets.size() > 1 ? targets[t].label.c_str() : "", n, explain ? "yes" : "no", r.median_us,
                    r.p99_us, r.score_us, reply_bytes);
      }
    }
  }
  clients.clear();

  std::printf("\nthroughput, 1 grasp per request, no traces, %.1f s per setting after 50 warm-up calls per client\n"
              "(each client its own participant and thread)\n",
              args.seconds);
  for (int count : args.clients) {
    for (size_t t = 0; t < targets.size(); ++t) {
      std::atomic<size_t> done{0}, failed{0};
      std::vector<std::unique_ptr<api::Client>> pool;
      const auto request = StarterMugRequest({.grasps = 1});
      for (int c = 0; c < count; ++c) {
        CAGE_ASSIGN_OR_RETURN(auto cl, api::Client::Connect({.dds = targets[t].dds}));
        CAGE_RETURN_IF_ERROR(cl->WaitForServer(std::chrono::seconds(10)));
        // Warm up: a secured pair is matched before every key has arrived; the first calls
        // pay for that, not the steady state.
        for (int i = 0; i < 50; ++i) {
          auto reply = cl->Rank(request, std::chrono::seconds(5));
          if (!reply.ok()) return reply.status();
        }
        pool.push_back(std::move(cl));
      }
      const auto t0 = Clock::now();
      const auto end = t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(args.seconds));
      std::vector<std::thread> threads;
      for (int c = 0; c < count; ++c) {
        threads.emplace_back([&, c] {
          while (Clock::now() < end) {
            (pool[c]->Rank(request, std::chrono::seconds(5)).ok() ? done : failed)++;
          }
        });
      }
      for (auto& th : threads) th.join();
      const double elapsed = SecondsSince(t0);
      m[t].throughput.emplace_back(count, static_cast<double>(done) / elapsed);
      std::printf("  %s%d client%s  %9.0f requests/s  (%zu failed)\n", label(t).c_str(), count, count == 1 ? " " : "s",
                  m[t].throughput.back().second, failed.load());
    }
  }
  return m;
}

// The secured figures beside the plain ones (same run, same backend, same requests).
void PrintSecurityCost(const Measured& plain, const Measured& secured) {
  std::printf("\nDDS Security cost (same run): secured / plain\n");
  std::printf("  grasps  traces   plain µs   secured µs   ratio   (median round trip)\n");
  const Row* plain50 = nullptr;
  const Row* secured50 = nullptr;
  for (size_t i = 0; i < plain.rows.size() && i < secured.rows.size(); ++i) {
    const Row& p = plain.rows[i];
    const Row& s = secured.rows[i];
    std::printf("  %6zu  %6s  %9.1f  %11.1f  %6.2fx\n", p.grasps, p.explain ? "yes" : "no", p.median_us, s.median_us,
                s.median_us / std::max(1e-9, p.median_us));
    if (p.grasps == 50 && !p.explain) {
      plain50 = &p;
      secured50 = &s;
    }
  }
  for (size_t i = 0; i < plain.throughput.size() && i < secured.throughput.size(); ++i) {
    std::printf("  throughput, %d client%s: %.0f plain, %.0f secured requests/s (%.2fx)\n", plain.throughput[i].first,
                plain.throughput[i].first == 1 ? "" : "s", plain.throughput[i].second, secured.throughput[i].second,
                secured.throughput[i].second / std::max(1e-9, plain.throughput[i].second));
  }
  std::printf("  discovery of a new client: median %.1f ms plain, %.1f ms secured (max %.1f / %.1f ms)\n",
              plain.discovery_median_ms, secured.discovery_median_ms, plain.discovery_max_ms, secured.discovery_max_ms);
  if (plain50 != nullptr) {
    const double ratio = secured50->median_us / std::max(1e-9, plain50->median_us);
    std::printf("\nsecurity target 1: secured round trip of 50 grasps without traces <= 1.5x plain: %.1f / %.1f µs "
                "= %.2fx — %s\n",
                secured50->median_us, plain50->median_us, ratio, ratio <= 1.5 ? "met" : "NOT met");
  }
  if (!secured.throughput.empty() && secured.throughput.back().first == 4) {
    const double four = secured.throughput.back().second;
    std::printf("security target 2: >= 10,000 requests/s with 4 clients, secured: %.0f requests/s — %s\n", four,
                four >= 10000 ? "met" : "NOT met");
  }
}

// The in-process stages of one round trip, each timed alone (median of `repeats`): the backend's
// Rank, the server's reply -> wire sample (RankReplyWire) and the client's wire sample -> reply
// (FromWire). What is left of a round trip is CDR serialisation, transport and wake-ups.
void PrintStages(const api::ServiceBackend& backend, const BenchArgs& args) {
  std::printf("\nin-process stages of a round trip (median of %d each, µs)\n", args.stage_repeats);
  std::printf("  grasps  traces      Rank   reply->wire   wire->reply   text pool bytes\n");
  for (size_t n : args.grasps) {
    for (bool explain : {false, true}) {
      if (args.traces != "both" && (args.traces == "yes") != explain) continue;
      const auto valid = embeddings::ValidRankRequest::Check(StarterMugRequest({.grasps = n, .explain = explain}));
      auto reply = valid.ok() ? backend.Rank(*valid) : StatusOr<embeddings::RankReply>(valid.status());
      if (!reply.ok()) {
        std::fprintf(stderr, "error: %s\n", reply.status().ToString().c_str());
        return;
      }
      const int repeats = n >= 200 ? std::max(1, args.stage_repeats / 4) : args.stage_repeats;
      std::vector<double> rank, to_wire, from_wire;
      for (int i = 0; i < repeats; ++i) {
        const auto t0 = Clock::now();
        auto r = backend.Rank(*valid);
        const auto t1 = Clock::now();
        api::internal::RankReplyWire wire(1, 1, Status::Ok(), &*reply);
        const auto t2 = Clock::now();
        auto back = api::internal::FromWire(wire.sample());
        const auto t3 = Clock::now();
        if (!r.ok() || !back.ok()) return;
        rank.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
        to_wire.push_back(std::chrono::duration<double, std::micro>(t2 - t1).count());
        from_wire.push_back(std::chrono::duration<double, std::micro>(t3 - t2).count());
      }
      const api::internal::RankReplyWire wire(1, 1, Status::Ok(), &*reply);
      std::printf("  %6zu  %6s  %8.1f  %12.1f  %12.1f   %zu\n", n, explain ? "yes" : "no", Percentile(rank, 0.5),
                  Percentile(to_wire, 0.5), Percentile(from_wire, 0.5), size_t{wire.sample().text._length});
    }
  }
}

int RunBench(const BenchArgs& args) {
  spdlog::set_level(spdlog::level::warn);
  // The backend, built before any DDS entity exists (the forks below must not copy DDS state).
  auto store = kg::TripleStore::InMemory();
  std::unique_ptr<embeddings::Ranker> ranker;
  std::unique_ptr<api::ServiceBackend> backend;
  if (args.backend == "ranker" || args.backend == "replay") {
    auto imported = kg::ImportRdfString(*store, kStarterTtl, kg::RdfFormat::kTurtle, "starter.ttl");
    if (!imported.ok()) return (std::fprintf(stderr, "error: %s\n", imported.status().ToString().c_str()), kExitError);
    auto set = embeddings::ExtractExamples(*store, {.grasp_descriptor = false, .object_descriptor = false});
    if (!set.ok()) return (std::fprintf(stderr, "error: %s\n", set.status().ToString().c_str()), kExitError);
    auto model = embeddings::WideDeepModel::Train(*set, embeddings::ModelOptions{});
    if (!model.ok()) return (std::fprintf(stderr, "error: %s\n", model.status().ToString().c_str()), kExitError);
    auto r = embeddings::Ranker::FromModel(*store, std::shared_ptr<const embeddings::WideDeepModel>(std::move(*model)));
    if (!r.ok()) return (std::fprintf(stderr, "error: %s\n", r.status().ToString().c_str()), kExitError);
    ranker = std::move(*r);
    backend = api::MakeRankerBackend(*store, *ranker);
    if (args.backend == "replay") backend = std::make_unique<ReplayBackend>(std::move(backend));
  } else if (args.backend == "fake") {
    backend = std::make_unique<EchoBackend>();
  } else {
    std::fprintf(stderr, "error: --backend must be ranker, replay or fake\n");
    return kExitUsage;
  }
  auto fail = [](const Status& s, int code) {
    std::fprintf(stderr, "error: %s\n", s.ToString().c_str());
    return code;
  };
  if (args.in_process) {
    PrintStages(*backend, args);
    return kExitOk;
  }
  const api::DdsOptions dds{.domain = args.domain, .config_xml = api::LoopbackConfigXml(), .security = {}};
  // With --security: the same measurements on a domain of their own, the server as the folder's
  // server role and the clients as robots.
  api::DdsOptions secured_server_dds = dds, secured_dds = dds;
  if (!args.security.empty()) {
    auto server_role = api::ResolveSecurity(args.security, api::kServerRole);
    if (!server_role.ok()) return fail(server_role.status(), kExitError);
    auto robot_role = api::ResolveSecurity(args.security, api::kRobotRole);
    if (!robot_role.ok()) return fail(robot_role.status(), kExitError);
    secured_server_dds.domain = secured_dds.domain = args.secured_domain;
    secured_server_dds.security = *server_role;
    secured_dds.security = *robot_role;
  }
  // Both servers forked before this process touches DDS.
  auto server = ForkedServer::Start(*backend, {.dds = dds, .name = "bench server"});
  if (!server.ok()) return fail(server.status(), kExitError);
  std::unique_ptr<ForkedServer> secured_server;
  if (!args.security.empty()) {
    auto started = ForkedServer::Start(*backend, {.dds = secured_server_dds, .name = "secured bench server"});
    if (!started.ok()) return fail(started.status(), ExitCodeForSecurity(started.status()));
    secured_server = std::move(*started);
  }

  std::printf("cage bench rank: backend %s, server in child process %d, DDS domain %d (loopback)\n",
              args.backend.c_str(), static_cast<int>((*server)->pid()), args.domain);
  std::vector<Target> targets = {{"", dds}};
  if (secured_server) {
    std::printf("with DDS Security (%s): a second server in child process %d (role server), DDS domain %d, its\n"
                "clients as role robot; discovery, liveliness and the cage_* data encrypted, their metadata signed.\n"
                "Every setting is measured plain, then at once secured (rows 'plain' / 'secured').\n",
                args.security.c_str(), static_cast<int>(secured_server->pid()), secured_dds.domain);
    targets = {{"plain", dds}, {"secured", secured_dds}};
  }
  auto measured = Measure(args, *backend, targets);
  (*server)->Stop();
  if (secured_server) secured_server->Stop();
  if (!measured.ok()) return fail(measured.status(), ExitCodeForCall(measured.status()));
  const std::vector<Row>& rows = measured->front().rows;
  const auto& throughput = measured->front().throughput;
  if (secured_server) PrintSecurityCost(measured->at(0), measured->at(1));
  PrintStages(*backend, args);

  // Issue 16's targets, from the rows above (same run).
  const Row* plain50 = nullptr;
  const Row* traced50 = nullptr;
  for (const Row& r : rows) {
    if (r.grasps == 50) (r.explain ? traced50 : plain50) = &r;
  }
  if (plain50 && traced50) {
    // The two medians above were timed one block after the other, so a neighbour's load that
    // comes and goes between them moves their ratio. The target's ratio is timed interleaved:
    // one request without traces, then the same with, 2,000 times, each kind's median kept.
    const auto plain = embeddings::ValidRankRequest::Check(StarterMugRequest({.grasps = 50}));
    const auto traced = embeddings::ValidRankRequest::Check(StarterMugRequest({.grasps = 50, .explain = true}));
    if (!plain.ok() || !traced.ok()) return fail(plain.ok() ? traced.status() : plain.status(), kExitError);
    std::vector<double> without, with;
    for (int i = 0; i < 2000; ++i) {
      const auto t0 = Clock::now();
      const bool a = backend->Rank(*plain).ok();
      const auto t1 = Clock::now();
      const bool b = backend->Rank(*traced).ok();
      const auto t2 = Clock::now();
      if (!a || !b) return fail(InternalError("a bench request failed"), kExitError);
      without.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
      with.push_back(std::chrono::duration<double, std::micro>(t2 - t1).count());
    }
    const double w = Percentile(with, 0.5), wo = Percentile(without, 0.5), ratio = w / std::max(1e-9, wo);
    std::printf("\nscoring 50 grasps with traces / without (in-process backend, same run): %.1f / %.1f µs = %.2fx "
                "timed apart (the rows above); interleaved, 2,000 pairs: %.1f / %.1f µs = %.2fx (target <= 2.5x) — %s\n",
                traced50->score_us, plain50->score_us, traced50->score_us / std::max(1e-9, plain50->score_us), w, wo,
                ratio, ratio <= 2.5 ? "met" : "NOT met");
    std::printf("round trip of 50 grasps with traces: median %.1f µs (target <= 300 µs) — %s\n", traced50->median_us,
                traced50->median_us <= 300 ? "met" : "NOT met");
  }

  if (!args.ddsperf) return kExitOk;
  const std::string config_file = "/tmp/cage-bench-loopback-" + std::to_string(getpid()) + ".xml";
  {
    std::ofstream(config_file) << api::LoopbackConfigXml();
  }
  // Sizes: a minimal sample, and about the size of a 50-grasp request with its traced reply.
  const size_t traced_50_bytes = 3072;
  const double tiny_half = DdsperfHalfRoundTripUs(args.domain + 1, config_file, args.ddsperf_seconds, 0);
  const double big_half = DdsperfHalfRoundTripUs(args.domain + 1, config_file, args.ddsperf_seconds, traced_50_bytes);
  size_t traced_50_reply = 0;
  for (const Row& r : rows) {
    if (r.grasps == 50 && r.explain) traced_50_reply = r.reply_bytes;
  }
  // ddsperf's ping and pong both carry the size: half of it each way matches request + reply.
  const size_t matched_size = std::max<size_t>(traced_50_reply / 2, 12);
  const double matched_half = traced_50_reply > 0
                                  ? DdsperfHalfRoundTripUs(args.domain + 1, config_file, args.ddsperf_seconds,
                                                           static_cast<int>(matched_size))
                                  : -1;
  std::remove(config_file.c_str());
  if (tiny_half < 0 || big_half < 0) {
    std::printf("\nddsperf: not available or no result (install cyclonedds-tools); ratios skipped\n");
    return kExitOk;
  }
  const double tiny_rtt = 2 * tiny_half, big_rtt = 2 * big_half;
  std::printf("\nfloor: ddsperf ping/pong, waitset, same loopback config, %d s each (ddsperf prints half the\n"
              "round trip; doubled here): %.1f µs round trip for a minimal sample, %.1f µs for %zu bytes\n",
              args.ddsperf_seconds, tiny_rtt, big_rtt, traced_50_bytes);
  std::printf("\n  grasps  traces   ours/ddsperf   ours/(ddsperf + scoring)\n");
  for (const Row& r : rows) {
    const double floor = r.grasps >= 20 ? big_rtt : tiny_rtt;
    std::printf("  %6zu  %6s  %12.2fx  %12.2fx\n", r.grasps, r.explain ? "yes" : "no", r.median_us / floor,
                r.median_us / (floor + r.score_us));
  }
  for (const Row& r : rows) {
    if (r.grasps == 50 && r.explain) {
      const double ratio = r.median_us / (big_rtt + r.score_us);
      std::printf("\ntarget 1: 50 grasps with traces within 1.5x (ddsperf round trip + scoring)\n"
                  "  vs ddsperf at %zu bytes: %.2fx — %s\n", traced_50_bytes, ratio, ratio <= 1.5 ? "met" : "NOT met");
      if (matched_half > 0) {
        const double matched = r.median_us / (2 * matched_half + r.score_us);
        std::printf("  vs ddsperf at the traced reply's size (%zu bytes each way, %.1f µs round trip): %.2fx — %s\n",
                    matched_size, 2 * matched_half, matched, matched <= 1.5 ? "met" : "NOT met");
      }
    }
  }
  if (throughput.empty() || throughput.back().first != 4) return kExitOk;
  const double four = throughput.back().second;
  std::printf("target 2: 10,000 requests/s with 4 clients: %.0f requests/s — %s\n", four, four >= 10000 ? "met" : "NOT met");
  return kExitOk;
}

}  // namespace

void RegisterRankBench(CommandGroups& groups) {
  auto args = std::make_shared<BenchArgs>();
  CLI::App* cmd = groups.bench->add_subcommand("rank", "Rank service round trip and throughput vs ddsperf ping/pong");
  cmd->add_option("--backend", args->backend,
                  "ranker (starter model), replay (the ranker's replies computed once, then replayed: transport "
                  "and conversion only) or fake (short echo replies)")
      ->capture_default_str();
  cmd->add_option("--domain", args->domain, "DDS domain (this and the next one are used)")->capture_default_str();
  cmd->add_option("--iterations", args->iterations, "Round trips per latency setting")->capture_default_str();
  cmd->add_option("--seconds", args->seconds, "Duration of each throughput setting")->capture_default_str();
  cmd->add_option("--ddsperf-seconds", args->ddsperf_seconds, "Duration of each ddsperf run")->capture_default_str();
  cmd->add_flag("!--no-ddsperf", args->ddsperf, "Skip the ddsperf baseline");
  cmd->add_option("--discovery-clients", args->discovery_clients, "New clients timed from Connect to matched")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000));
  cmd->add_option("--security", args->security,
                  "A `cage security init` folder: the same figures again with DDS Security (server role server, "
                  "clients robot), and their ratios");
  cmd->add_option("--secured-domain", args->secured_domain, "DDS domain of the secured measurements (<= 230)")
      ->capture_default_str();
  cmd->add_flag("--in-process", args->in_process, "Only the in-process stages (Rank, reply->wire, wire->reply), no DDS");
  cmd->add_option("--stage-traces", args->traces,
                  "Which requests' in-process stages to time: both, yes (traced only) or no (untraced only), e.g. "
                  "to profile one of them")
      ->check(CLI::IsMember({"both", "yes", "no"}))
      ->capture_default_str();
  cmd->add_option("--stage-repeats", args->stage_repeats, "Repetitions of each in-process stage")
      ->check(CLI::Range(1, 1000000))
      ->capture_default_str();
  cmd->add_option("--clients", args->clients,
                  "Client counts of the throughput settings (each client its own participant and thread; the "
                  "targets read the last, 4)")
      ->delimiter(',')
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  cmd->add_option("--grasps", args->grasps, "Grasp counts of the latency settings")
      ->delimiter(',')
      ->check(CLI::Range(size_t{1}, embeddings::RequestLimits::kMaxGrasps))
      ->capture_default_str();
  cmd->callback([args] { ExitWith(RunBench(*args)); });
}

}  // namespace cage::cli
