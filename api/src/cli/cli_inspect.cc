// `cage inspect` — the local graph inspector (docs/inspector.md): the SPARQL 1.1 Protocol and the
// web inspector over one store, on loopback by default, until SIGINT or SIGTERM.
#include <pthread.h>
#include <signal.h>

#include <cstdio>
#include <iostream>

#include "cage/kg/store_follower.h"
#include "cli/commands.h"
#include "cli/service_common.h"
#include "cli/train_common.h"
#include "inspect/inspect_server.h"

namespace cage::cli {
namespace {

struct InspectArgs {
  std::string store, http = "127.0.0.1:8080";
  inspect::InspectOptions options;
  int io_timeout_ms = 5000, query_max_time_ms = 10000;
};

int RunInspect(InspectArgs args) {
  const size_t colon = args.http.rfind(':');
  if (colon == std::string::npos || colon == 0)
    return Fail("cage inspect", "--http " + args.http + ": expected HOST:PORT, e.g. 127.0.0.1:8080", kExitUsage);
  args.options.host = args.http.substr(0, colon);
  if (args.options.host.size() > 2 && args.options.host.front() == '[' && args.options.host.back() == ']')
    args.options.host = args.options.host.substr(1, args.options.host.size() - 2);  // [::1]:8080
  try {
    size_t used = 0;
    args.options.port = std::stoi(args.http.substr(colon + 1), &used);
    if (used != args.http.size() - colon - 1) throw std::invalid_argument("port");
  } catch (const std::exception&) {
    return Fail("cage inspect", "--http " + args.http + ": the port is not a number", kExitUsage);
  }
  args.options.io_timeout = std::chrono::milliseconds(args.io_timeout_ms);
  args.options.query_max_time = std::chrono::milliseconds(args.query_max_time_ms);
  if (Status valid = args.options.Validate(); !valid.ok()) return Fail("cage inspect", valid.message(), kExitUsage);

  // SIGINT / SIGTERM are taken by sigwait below: block them before the server's threads exist.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  auto store = LoadStore(args.store, args.options.writable);
  if (!store.ok()) return Fail("cage inspect", store.status().ToString(), kExitError);
  // A SQLite or PostgreSQL store is followed: what other processes commit is merged, whole
  // commits only, while the handlers hold the store's read lock (docs/knowledge-graph.md).
  std::unique_ptr<kg::StoreFollower> follower;
  if (IsDatabaseStore(args.store)) follower = std::make_unique<kg::StoreFollower>(**store);
  auto server = inspect::InspectServer::Start(**store, args.options);
  if (!server.ok()) return Fail("cage inspect", server.status().ToString(), kExitError);
  std::printf("cage inspect: %s (%zu triples) at %s — SPARQL at %ssparql%s; stop with Ctrl-C\n",
              (*store)->location().c_str(), (*store)->size(), (*server)->url().c_str(), (*server)->url().c_str(),
              args.options.writable ? "; writable (POST /store)" : "");
  std::fflush(stdout);
  int sig = 0;
  sigwait(&signals, &sig);
  (*server)->Stop();
  if (follower) follower->Stop();
  std::printf("cage inspect: stopped (%s)\n", sig == SIGINT ? "SIGINT" : "SIGTERM");
  return kExitOk;
}

}  // namespace

void RegisterInspectCommand(CommandGroups& groups) {
  auto args = std::make_shared<InspectArgs>();
  CLI::App* cmd = groups.root->add_subcommand(
      "inspect",
      "Serve the SPARQL 1.1 Protocol (GET/POST /sparql) and a web inspector over a store, e.g.\n"
      "  cage inspect --store sg.db --http 127.0.0.1:8080     then open http://127.0.0.1:8080/\n"
      "Read-only unless --writable; loopback only unless --allow-remote (docs/inspector.md).");
  cmd->add_option("--store", args->store, "Knowledge graph (.ttl, .nt, a SQLite store or a postgresql:// URI)")->required();
  cmd->add_option("--http", args->http, "HOST:PORT to listen on (PORT 0: any free port, printed)")->capture_default_str();
  cmd->add_flag("--allow-remote", args->options.allow_remote,
                "Allow a non-loopback HOST: whoever reaches it reads every fact of the store");
  cmd->add_flag("--writable", args->options.writable,
                "Offer POST /store (Turtle or N-Triples added as one validated batch); without it nothing writes");
  cmd->add_option("--max-body-bytes", args->options.max_body_bytes, "Largest request body (413 above)")->capture_default_str();
  cmd->add_option("--io-timeout-ms", args->io_timeout_ms, "Reading a request / writing a reply (one request per connection)")
      ->capture_default_str()
      ->check(CLI::Range(1, 600000));
  cmd->add_option("--query-max-rows-scanned", args->options.query_max_rows_scanned,
                  "SPARQL: index rows and solutions a query may visit (503 out_of_range beyond)")
      ->capture_default_str();
  cmd->add_option("--query-max-time-ms", args->query_max_time_ms, "SPARQL: the longest a query runs (503 deadline_exceeded)")
      ->capture_default_str()
      ->check(CLI::Range(1, 3600000));
  cmd->add_option("--max-result-rows", args->options.max_result_rows, "SPARQL: rows of one answer (then truncated)")
      ->capture_default_str();
  cmd->callback([args] { ExitWith(RunInspect(*args)); });
}

}  // namespace cage::cli
