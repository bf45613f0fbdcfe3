// `cage ask`: which grasps of an object an operator should label for a task (and state) so that the
// model learns most (embeddings/label_query.h) — over DDS from a running `cage serve`
// (Client::Ask), or --store in this process. docs/service.md, "Ask for labels".
#include <chrono>
#include <cstdio>
#include <memory>

#include "cage/api/client.h"
#include "cage/embeddings/label_query.h"
#include "cage/embeddings/ranker.h"
#include "cage/embeddings/request_json.h"
#include "cage/kg/triple_store.h"
#include "cli/commands.h"
#include "cli/service_common.h"

namespace cage::cli {
namespace {

struct AskArgs {
  std::string object, task, state, criterion = "diverse", store, model;
  int count = 3;
  bool json = false;
  DdsArgs dds;
};

void Print(const embeddings::RankRequest& request, const embeddings::LabelQueryOptions& options,
           const embeddings::RankReply& reply) {
  std::printf("ask: %zu grasp(s) of %s to label for %s%s%s (criterion %s%s%s)\n", reply.grasps.size(),
              request.object.id.c_str(), request.task.c_str(), request.state.empty() ? "" : "/", request.state.c_str(),
              embeddings::LabelCriterionName(options.criterion), reply.model_version.empty() ? "" : ", model ",
              reply.model_version.c_str());
  if (reply.grasps.empty()) std::printf("  every grasp of this context is labelled already\n");
  for (const embeddings::RankedGrasp& g : reply.grasps) {
    const double score = g.trace.steps.empty() ? 0.0 : g.trace.steps.front().weight;
    std::printf("  %2d  %-40s score %.3f  p(suitable) %.3f\n", g.rank, g.id.c_str(), score, g.p_suitable);
    if (!g.trace.steps.empty()) std::printf("      %s\n", std::string(g.trace.steps.front().text).c_str());
  }
  const std::string facts = FormatContextSteps(reply.context_steps, "  ");
  if (!facts.empty()) std::printf("%s", facts.c_str());
}

// The ranker --store and --model name (no --model: the store's active model version).
StatusOr<Engine> LoadAskEngine(const AskArgs& args) {
  if (!args.model.empty()) return LoadEngine(args.store, args.model);
  Engine e;
  CAGE_ASSIGN_OR_RETURN(e.store, LoadStore(args.store));
  CAGE_ASSIGN_OR_RETURN(std::optional<kg::StoredModel> active, e.store->ActiveModel());
  if (!active)
    return FailedPreconditionError("no --model given and " + e.store->location() +
                                   " has no active model version (store one: cage graph models --store STORE --put model.cage)");
  CAGE_ASSIGN_OR_RETURN(e.ranker, RankerForStoredModel(*e.store, *active));
  return e;
}

int RunAsk(const AskArgs& args) {
  auto criterion = embeddings::ParseLabelCriterion(args.criterion);
  if (!criterion.ok()) return Fail("cage ask", criterion.status(), kExitUsage);
  const embeddings::LabelQueryOptions options{.count = args.count, .criterion = *criterion};
  if (Status s = options.Validate(); !s.ok()) return Fail("cage ask", s, kExitUsage);
  embeddings::RankRequest request;
  request.object.id = args.object;
  request.task = args.task;
  request.state = args.state;
  StatusOr<embeddings::RankReply> reply = InternalError("not asked");
  if (!args.store.empty()) {  // offline: this process reads the store and the model
    auto engine = LoadAskEngine(args);
    if (!engine.ok())
      return Fail("cage ask", engine.status(),
                  engine.status().code() == StatusCode::kFailedPrecondition ? kExitUsage : kExitError);
    reply = embeddings::AskForLabels(*engine->store, *engine->ranker, request, options);
    if (!reply.ok()) return Fail("cage ask", reply.status(), kExitErrorReply);
  } else {
    if (!args.model.empty()) return Fail("cage ask", InvalidArgumentError("--model needs --store"), kExitUsage);
    auto dds = ToDds(args.dds);
    if (!dds.ok()) return Fail("cage ask", dds.status(), ExitCodeForOptions(dds.status()));
    auto client = api::Client::Connect({.dds = *dds});
    if (!client.ok()) return Fail("cage ask", client.status(), ExitCodeForSecurity(client.status()));
    reply = (*client)->Ask(request, options, std::chrono::milliseconds(args.dds.timeout_ms));
    if (!reply.ok()) return Fail("cage ask", reply.status(), ExitCodeForCall(reply.status()));
  }
  if (args.json) std::printf("%s\n", embeddings::RankReplyToJson(*reply).c_str());
  else Print(request, options, *reply);
  return kExitOk;
}

}  // namespace

void RegisterAskCommand(CommandGroups& groups) {
  auto args = std::make_shared<AskArgs>();
  CLI::App* cmd = groups.root->add_subcommand(
      "ask",
      "Name the grasps of an object whose labels (cage teach) would teach the model most for a task (and state):\n"
      "the ones it is least sure are suitable, spread over the object's grasp sites (criterion diverse), or by\n"
      "uncertainty alone (suitable: of p(suitable); entropy: of the 3-way softmax), or without the model\n"
      "(spread: the grasp sites farthest from every label of the task; cover: the sites that cover most of the\n"
      "grasps no label covers yet; batch: k-means++ over the sites, away from the object's labels of any context,\n"
      "seeded at 0; importance: drawn by site density, each with the weight its label should carry; distinct: the\n"
      "grasps no other context of the object has a label for, the most typical first). Grasps labelled in this\n"
      "context are never asked for. Over DDS from a running `cage serve`, or --store in this process.");
  cmd->add_option("--object", args->object, "A stored object (cage:perceived_mug_1)")->required();
  cmd->add_option("--task", args->task, "The task (pour, handover, ...)")->required();
  cmd->add_option("--state", args->state, "The object's state (hot, filled, ...; default none)");
  cmd->add_option("--count", args->count, "How many grasps to ask for (1-512)")->capture_default_str();
  cmd->add_option("--criterion", args->criterion, "diverse, diverse-task, likely, spread, cover, batch, importance, distinct, change, facts, suitable or entropy (docs/service.md, \"Ask for labels\")")
      ->capture_default_str();
  cmd->add_option("--store", args->store, "Ask in this process, over this graph (.ttl, .nt, SQLite, postgresql://)");
  cmd->add_option("--model", args->model, "With --store: the model file (default: the store's active model version)");
  cmd->add_flag("--json", args->json, "Print the reply as JSON (a rank reply: the asked grasps, best first)");
  AddDdsOptions(cmd, &args->dds, true);
  cmd->callback([args] { ExitWith(RunAsk(*args)); });
}

}  // namespace cage::cli
