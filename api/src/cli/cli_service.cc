// Service commands: `cage rank`, `cage explain`, the client side of `cage graph query --remote`,
// and the registration of `cage serve` (cli_serve.cc), `cage demo`, `cage status` and the
// fail-over bench. What they share: service_common.h.

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>

#include "cage/api/client.h"
#include "cage/api/config.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/model_registry.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/input.h"
#include "cage/kg/format.h"
#include "cage/kg/rdf_io.h"
#include "cage/kg/vocabulary.h"
#include "cli/commands.h"
#include "cli/service_common.h"

namespace cage::cli {
namespace {

// ---- rank / explain -----------------------------------------------------------------------------

struct RankArgs {
  std::string request, store, model, grasp, versus;
  std::string object, task, state;  // a request for the stored grasps of an object, without a file
  bool offline = false, explain = false, json = false;
  int top_k = -1;  // -1: the request's (a --request file's top_k, else all)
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
  if (!request.ok()) return Fail("error", request.status(), code);
  if (args.explain) request->explain = true;
  if (args.top_k >= 0) request->top_k = args.top_k;
  StatusOr<embeddings::RankReply> reply = InternalError("unset");
  if (args.offline) {
    if (args.store.empty() || args.model.empty()) {
      return Fail("error", InvalidArgumentError("--offline needs --store and --model"), kExitUsage);
    }
    auto engine = LoadEngine(args.store, args.model);
    if (!engine.ok()) return Fail("error", engine.status(), kExitError);
    reply = engine->ranker->Rank(*request);
    if (!reply.ok()) return Fail("error", reply.status(), kExitError);
  } else {
    auto dds = ToDds(args.dds);
    if (!dds.ok()) return Fail("error", dds.status(), ExitCodeForOptions(dds.status()));
    auto client = api::Client::Connect({.dds = *dds});
    if (!client.ok()) return Fail("error", client.status(), ExitCodeForSecurity(client.status()));
    reply = (*client)->Rank(*request, std::chrono::milliseconds(args.dds.timeout_ms));
    if (!reply.ok()) return Fail("error", reply.status(), ExitCodeForCall(reply.status()));
  }
  if (args.json) std::printf("%s\n", embeddings::RankReplyToJson(*reply).c_str());
  else std::printf("%s", FormatRankReply(*request, *reply).c_str());
  return reply->rejected ? kExitRejected : kExitOk;
}

int RunExplain(const RankArgs& args) {
  int code = kExitOk;
  auto request = RequestOf(args, &code);
  if (!request.ok()) return Fail("error", request.status(), code);
  StatusOr<embeddings::ExplainReply> explained = InternalError("unset");
  if (args.offline) {
    if (args.store.empty() || args.model.empty()) {
      return Fail("error", InvalidArgumentError("--offline needs --store and --model"), kExitUsage);
    }
    auto engine = LoadEngine(args.store, args.model);
    if (!engine.ok()) return Fail("error", engine.status(), kExitError);
    auto grasp = engine->ranker->Explain(*request, args.grasp, args.versus);
    if (!grasp.ok()) return Fail("error", grasp.status(), kExitError);
    explained = embeddings::ExplainReply{std::move(*grasp), engine->ranker->version()};
  } else {
    auto dds = ToDds(args.dds);
    if (!dds.ok()) return Fail("error", dds.status(), ExitCodeForOptions(dds.status()));
    auto client = api::Client::Connect({.dds = *dds});
    if (!client.ok()) return Fail("error", client.status(), ExitCodeForSecurity(client.status()));
    explained = (*client)->Explain(*request, args.grasp, args.versus, std::chrono::milliseconds(args.dds.timeout_ms));
    if (!explained.ok()) return Fail("error", explained.status(), ExitCodeForCall(explained.status()));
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
  if (!dds.ok()) return Fail("error", dds.status(), ExitCodeForOptions(dds.status()));
  auto client = api::Client::Connect({.dds = *dds});
  if (!client.ok()) return Fail("error", client.status(), ExitCodeForSecurity(client.status()));
  auto result = (*client)->Query(text, limit, std::chrono::milliseconds(timeout_ms));
  if (!result.ok()) return Fail("error", result.status(), ExitCodeForCall(result.status()));
  if (print) return print(*result);
  if (json) std::printf("%s\n", result->ToJson().c_str());
  else std::printf("%s", result->ToTable().c_str());
  return kExitOk;
}

void RegisterServiceCommands(CommandGroups& groups) {
  RegisterServeCommand(groups);
  {
    auto args = std::make_shared<RankArgs>();
    CLI::App* cmd = groups.root->add_subcommand(
        "rank", "Rank the grasp candidates of a request (via the DDS service, or --offline in-process)");
    AddRankOptions(cmd, args.get());
    cmd->add_flag("--explain", args->explain, "Ask for explanation traces (overrides the request's flag)");
    cmd->add_option("--top-k", args->top_k,
                    "Reply with the best N grasps only (overrides the request's top_k; 0 = all). Rejection still "
                    "reads every grasp")
        ->check(CLI::Range(0, static_cast<int>(embeddings::RequestLimits::kMaxGrasps)));
    cmd->callback([args] { ExitWith(RunRank(*args)); });
  }
  {
    auto args = std::make_shared<RankArgs>();
    CLI::App* cmd = groups.root->add_subcommand("explain", "The full explanation trace of one grasp of a request");
    AddRankOptions(cmd, args.get());
    cmd->add_option("--grasp", args->grasp, "Grasp candidate id")->required();
    cmd->add_option("--versus", args->versus,
                    "Another candidate: why --grasp and not this one (contrast steps: the inputs that separate them, "
                    "each with its share of the difference)");
    cmd->callback([args] { ExitWith(RunExplain(*args)); });
  }
  RegisterDemoCommand(groups);
  RegisterStatusCommand(groups);
  RegisterFailoverBench(groups);
}

}  // namespace cage::cli