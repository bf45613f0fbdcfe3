// `cage bench scale --mode serve` (the default): after Prepare (bench_scale.cc), the store served
// by a real `cage serve --retrain-after 1 --retrain-bounded --retrain-nice 0` in a child process
// (SpawnSelf), as a robot fleet's server runs: --clients DDS clients rank the 20 stored grasps of
// SG14000 object 0 (pour, filled) during the teaches, each --think-us after its reply; a fifth
// client teaches --teaches labels one after another, each timed from its send until the first
// reply (of any client) naming the new model version. The extraction after one label is the
// server's own figure (each retraining's "extract N ms" in its log, the retraining reads only
// what the teach changed), the RSS the server's (/proc/<pid>/status).
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <mutex>
#include <sstream>
#include <thread>
#include <vector>

#include "cage/api/client.h"
#include "cage/api/config.h"
#include "cage/kg/timing.h"
#include "cli/bench_scale_internal.h"
#include "cli/bench_stats.h"
#include "cli/forked_server.h"

namespace cage::cli::scale {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

std::string ReadAll(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// Waits until the server's log holds `what`; an error when the server ended or `timeout` passed.
Status WaitForLog(pid_t server, const fs::path& log, const std::string& what, std::chrono::seconds timeout) {
  const auto until = Clock::now() + timeout;
  while (ReadAll(log).find(what) == std::string::npos) {
    int status = 0;
    if (waitpid(server, &status, WNOHANG) == server) {
      const std::string text = ReadAll(log);
      return UnavailableError("cage serve ended before \"" + what + "\": " + text.substr(text.size() > 600 ? text.size() - 600 : 0));
    }
    if (Clock::now() > until) return DeadlineExceededError("cage serve: no \"" + what + "\" in " + log.string());
    std::this_thread::sleep_for(50ms);
  }
  return Status::Ok();
}

// The model that answered last and when its first reply arrived, shared by the clients.
struct Serving {
  std::mutex mu;
  std::string model;
  Clock::time_point first_reply;
};

}  // namespace

Status RunServed(const ScaleOptions& o, int factor, const std::string& location, int domain, const fs::path& dir,
                 FactorResult* r) {
  const fs::path log = dir / "serve.log";
  std::vector<std::string> serve = {"serve", "--store", location, "--domain", std::to_string(domain), "--retrain-after", "1",
                                    "--retrain-nice", "0"};
  if (o.retrain == "bounded") serve.push_back("--retrain-bounded");
  {
    std::istringstream extra(o.serve_args);
    for (std::string a; extra >> a;) serve.push_back(a);
  }
  const pid_t server = SpawnSelf(serve, log.string());
  if (server < 0) return InternalError("cannot start cage serve");
  struct Reap {
    pid_t pid;
    ~Reap() {
      kill(pid, SIGTERM);
      int status = 0;
      waitpid(pid, &status, 0);
    }
  } reap{server};
  // Serving, and the retrainer's first walk done (it holds the store's read lock for it): the
  // load and the teaches measure the steady state, as in-process mode does.
  CAGE_RETURN_IF_ERROR(WaitForLog(server, log, "ready as replica", 1200s));
  CAGE_RETURN_IF_ERROR(WaitForLog(server, log, "retraining thread: primed", 1200s));

  CAGE_ASSIGN_OR_RETURN(std::string xml, api::ResolveConfigXml("loopback", 0));
  api::DdsOptions dds;
  dds.domain = domain;
  dds.config_xml = xml;
  embeddings::RankRequest request;
  request.task = "pour";
  request.state = "filled";
  request.object.id = "cage:sg14000_obj_0";

  Serving serving;
  std::atomic<bool> measuring{false}, done{false};
  std::atomic<int> ready{0}, connect_errors{0};
  std::atomic<size_t> failures{0};
  std::mutex mu;
  std::vector<double> latencies;  // µs, while the teaches run
  std::vector<std::thread> clients;
  for (int c = 0; c < o.clients; ++c)
    clients.emplace_back([&] {
      auto client = api::Client::Connect({.dds = dds});
      if (!client.ok() || !(*client)->WaitForServer(60s).ok()) {
        ++connect_errors;
        ++ready;
        return;
      }
      ++ready;
      std::vector<double> mine;
      while (!done) {
        const auto t = Clock::now();
        auto reply = (*client)->Rank(request, 10s);
        const auto arrived = Clock::now();
        if (measuring) {
          mine.push_back(std::chrono::duration<double, std::micro>(arrived - t).count());
          if (!reply.ok()) ++failures;
        }
        if (reply.ok()) {
          std::lock_guard<std::mutex> lock(serving.mu);
          if (reply->model_version != serving.model) serving.model = reply->model_version, serving.first_reply = arrived;
        }
        if (o.think_us > 0) std::this_thread::sleep_for(std::chrono::microseconds(o.think_us));
      }
      std::lock_guard<std::mutex> lock(mu);
      latencies.insert(latencies.end(), mine.begin(), mine.end());
    });
  auto stop_clients = [&] {
    done = true;
    for (auto& th : clients)
      if (th.joinable()) th.join();
  };
  while (ready < o.clients) std::this_thread::sleep_for(10ms);
  if (connect_errors > 0) {
    stop_clients();
    return UnavailableError(std::to_string(connect_errors.load()) + " clients found no server on domain " + std::to_string(domain));
  }
  std::this_thread::sleep_for(1s);  // warm

  auto teacher = api::Client::Connect({.dds = dds});
  if (!teacher.ok()) {
    stop_clients();
    return teacher.status();
  }
  measuring = true;
  for (int k = 0; k < o.teaches; ++k) {
    std::string before;
    {
      std::lock_guard<std::mutex> lock(serving.mu);
      before = serving.model;
    }
    const auto t0 = Clock::now();
    auto ack = (*teacher)->Teach(ScaleTeach(k, "scale-" + std::to_string(getpid()) + "-" + std::to_string(k)), 30s);
    if (!ack.ok()) {
      stop_clients();
      return ack.status().WithContext("teach " + std::to_string(k + 1));
    }
    // The new model's first reply (the clients' replies say which model answered).
    const auto until = Clock::now() + 120s;
    while (Clock::now() < until) {
      {
        std::lock_guard<std::mutex> lock(serving.mu);
        if (serving.model != before) {
          r->teach_ms[r->swapped++] = std::chrono::duration<double, std::milli>(serving.first_reply - t0).count();
          break;
        }
      }
      std::this_thread::sleep_for(1ms);
    }
  }
  measuring = false;
  r->rss_mb = StatusMb("VmRSS:", server);
  r->hwm_mb = StatusMb("VmHWM:", server);
  stop_clients();
  r->ranks = latencies.size();
  r->rank_failures = failures;
  r->rank_p50_us = Percentile(latencies, 0.5);
  r->rank_p99_us = Percentile(latencies, 0.99);

  // The server's account of each retraining; its extraction is the one after one label.
  std::vector<double> extract_ms;
  std::istringstream lines(ReadAll(log));
  for (std::string line; std::getline(lines, line);) {
    const size_t at = line.find("retrain ");
    if (at == std::string::npos) continue;
    std::printf("     server: %s\n", line.substr(at).c_str());
    const size_t e = line.find("extract ");
    if (e != std::string::npos) extract_ms.push_back(std::atof(line.c_str() + e + 8));
  }
  SetUpdates(extract_ms, r);
  if (r->swapped < o.teaches)
    std::printf("     %d of %d teaches served no new model within 120 s (see %s)\n", o.teaches - r->swapped, o.teaches,
                log.c_str());
  return Status::Ok();
}

}  // namespace cage::cli::scale
