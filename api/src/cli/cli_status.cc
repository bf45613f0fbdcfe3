// `cage status --domain N [--json]`: the live replicas of a domain as their statuses show them
// (docs/service.md, "Replicas"): name, model version, store, request counts, host and pid, and
// whether they disagree on model version, store or graph, or a store does not answer (exit 1).
#include <chrono>
#include <cstdio>
#include <ctime>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <vector>

#include "cage/api/client.h"
#include "cli/commands.h"
#include "cli/service_common.h"

namespace cage::cli {

namespace {

struct StatusArgs {
  DdsArgs dds;
  bool json = false;
  int settle_ms = 1500;
};

std::string Started(int64_t unix_ms) {
  const std::time_t t = static_cast<std::time_t>(unix_ms / 1000);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

int RunStatus(const StatusArgs& args) {
  auto dds = ToDds(args.dds);
  if (!dds.ok()) {
    std::fprintf(stderr, "error: %s\n", dds.status().ToString().c_str());
    return dds.status().code() == StatusCode::kInvalidArgument ? kExitUsage : kExitError;
  }
  auto client = api::Client::Connect({.dds = *dds});
  if (!client.ok()) {
    std::fprintf(stderr, "error: %s\n", client.status().ToString().c_str());
    return ExitCodeForSecurity(client.status());
  }
  const std::vector<api::ReplicaInfo> replicas = (*client)->Replicas(std::chrono::milliseconds(args.settle_ms));
  std::set<std::string> versions, stores, graphs;
  std::vector<const api::ReplicaInfo*> unavailable;  // replicas whose store does not answer
  for (const api::ReplicaInfo& r : replicas) {
    versions.insert(r.model_version);
    stores.insert(r.store);
    if (!r.graph.empty()) graphs.insert(r.graph);
    if (!r.store_error.empty()) unavailable.push_back(&r);
  }
  const bool disagree = versions.size() > 1 || stores.size() > 1 || graphs.size() > 1 || !unavailable.empty();
  if (args.json) {
    nlohmann::json j;
    j["domain"] = args.dds.domain;
    j["replicas"] = nlohmann::json::array();
    for (const api::ReplicaInfo& r : replicas) {
      j["replicas"].push_back({{"name", r.name},
                               {"model_version", r.model_version},
                               {"store", r.store},
                               {"graph", r.graph},
                               {"store_error", r.store_error},
                               {"host", r.host},
                               {"pid", r.pid},
                               {"started", Started(r.started_unix_ms)},
                               {"rank_requests", r.rank_requests},
                               {"explain_requests", r.explain_requests},
                               {"query_requests", r.query_requests},
                               {"other_replicas_requests", r.other_replicas_requests}});
    }
    j["model_versions_disagree"] = versions.size() > 1;
    // Where clients naming no model version are routed (the same rule as the client's).
    j["routed_model_version"] = versions.size() > 1 ? api::RoutedModelVersion(replicas) : std::string();
    j["stores_disagree"] = stores.size() > 1;
    j["graphs_disagree"] = graphs.size() > 1;
    j["stores_unavailable"] = unavailable.size();
    std::printf("%s\n", j.dump(2).c_str());
  } else if (replicas.empty()) {
    std::printf("no live CAGE replica on DDS domain %d (none published a status within %d ms)\n", args.dds.domain,
                args.settle_ms);
  } else {
    std::printf("%zu live CAGE replica(s) on DDS domain %d\n", replicas.size(), args.dds.domain);
    for (const api::ReplicaInfo& r : replicas) {
      std::printf("  %s\n    model %s\n    store %s%s%s\n    %s pid %lld, started %s\n"
                  "    requests: %llu rank, %llu explain, %llu graph query (%llu for other replicas ignored)\n",
                  r.name.c_str(), r.model_version.empty() ? "(unknown)" : r.model_version.c_str(), r.store.c_str(),
                  r.graph.empty() ? "" : ": ", r.graph.c_str(),
                  r.host.c_str(), static_cast<long long>(r.pid), Started(r.started_unix_ms).c_str(),
                  static_cast<unsigned long long>(r.rank_requests), static_cast<unsigned long long>(r.explain_requests),
                  static_cast<unsigned long long>(r.query_requests),
                  static_cast<unsigned long long>(r.other_replicas_requests));
    }
    // Warnings to standard error (standard output is the listing).
    if (versions.size() > 1)
      std::fprintf(stderr,
                   "WARNING: the replicas serve %zu different model versions; requests that name none go to model "
                   "version %s\n",
                   versions.size(), api::RoutedModelVersion(replicas).c_str());
    if (stores.size() > 1) std::fprintf(stderr, "WARNING: the replicas serve %zu different stores\n", stores.size());
    if (graphs.size() > 1)
      std::fprintf(stderr, "WARNING: the replicas' graphs differ (%zu different contents; replicas of one store agree once "
                           "they have followed its commits)\n", graphs.size());
  }
  for (const api::ReplicaInfo* r : unavailable)
    std::fprintf(stderr, "WARNING: the store of replica %s does not answer: %s\n", r->name.c_str(), r->store_error.c_str());
  if (replicas.empty()) return kExitNoServer;
  return disagree ? kExitError : kExitOk;
}

}  // namespace

void RegisterStatusCommand(CommandGroups& groups) {
  auto args = std::make_shared<StatusArgs>();
  CLI::App* cmd = groups.root->add_subcommand(
      "status", "The live CAGE replicas of a DDS domain: model versions, stores and their graphs, request counts "
                "(exit 1 if they disagree on model, store or graph, or a store does not answer; 5 if there is none)");
  AddDdsOptions(cmd, &args->dds, false);
  cmd->add_flag("--json", args->json, "Print JSON");
  cmd->add_option("--settle-ms", args->settle_ms, "How long to wait for the replicas' statuses")
      ->capture_default_str()
      ->check(CLI::Range(0, 60000));
  cmd->callback([args] { ExitWith(RunStatus(*args)); });
}

}  // namespace cage::cli
