// `cage teach`: one label for a (context, grasp) pair — over DDS to a running `cage serve`
// (Client::Teach), or with --store straight into a SQLite / PostgreSQL store (ApplyTeach,
// through "cli"). docs/service.md, "Teach".
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <random>

#include "cage/api/client.h"
#include "cage/api/teach.h"
#include "cage/kg/triple_store.h"
#include "cli/commands.h"
#include "cli/service_common.h"

namespace cage::cli {
namespace {

struct TeachArgs {
  std::string object, task, state, grasp, label, by, teach_id, store;
  bool json = false;
  DdsArgs dds;
};

// A teach id nobody else picks: host, pid, time and a random draw (identity only).
std::string NewTeachId() {
  char host[64] = "host";
  gethostname(host, sizeof host - 1);
  std::random_device rd;
  const auto now = std::chrono::system_clock::now().time_since_epoch();
  char id[160];
  std::snprintf(id, sizeof id, "cli-%s-%d-%lld-%08x", host, static_cast<int>(getpid()),
                static_cast<long long>(std::chrono::duration_cast<std::chrono::milliseconds>(now).count()), rd());
  return id;
}

std::string DefaultBy() {
  const char* user = std::getenv("USER");
  return user != nullptr && *user != '\0' ? user : "cli";
}

// The ack states what the store holds now (`label`), which for a repeated teach id may be a
// later teaching's value.
void Print(const api::TeachAck& ack, const api::TeachRequest& r, bool json) {
  if (json) {
    std::printf(
        "{\"teach_id\": \"%s\", \"label_node\": \"%s\", \"context_node\": \"%s\", \"label\": \"%s\", "
        "\"label_value\": %d, \"created_context\": %s, \"repeated\": %s, \"taught_at\": \"%s\", \"labels_taught\": %llu}\n",
        ack.teach_id.c_str(), ack.label_node.c_str(), ack.context_node.c_str(), api::TeachLabelName(ack.label), ack.label,
        ack.created_context ? "true" : "false", ack.repeated ? "true" : "false", ack.taught_at.c_str(),
        static_cast<unsigned long long>(ack.labels_taught));
    return;
  }
  std::printf("%s %s: %s for %s%s%s (context %s%s), teach id %s, at %s\n", ack.repeated ? "already taught" : "taught",
              ack.label_node.c_str(), api::TeachLabelName(r.label), r.task.c_str(), r.state.empty() ? "" : "/",
              r.state.c_str(), ack.context_node.c_str(), ack.created_context ? ", new" : "", ack.teach_id.c_str(),
              ack.taught_at.c_str());
  if (ack.label != r.label)
    std::printf("the store now holds %s for this grasp in this context (a later teaching changed it)\n",
                api::TeachLabelName(ack.label));
}

// A teach id used before for another label or pair: the conflict exit code, else `otherwise`.
int ExitCodeForTeach(const Status& status, int otherwise) {
  return status.code() == StatusCode::kAlreadyExists ? kExitConflict : otherwise;
}

int RunTeach(const TeachArgs& args) {
  auto label = api::ParseTeachLabel(args.label);
  if (!label.ok()) return Fail("cage teach", label.status(), kExitUsage);
  api::TeachRequest r{.teach_id = args.teach_id.empty() ? NewTeachId() : args.teach_id,
                      .object = args.object,
                      .task = args.task,
                      .state = args.state,
                      .grasp = args.grasp,
                      .label = *label,
                      .by = args.by.empty() ? DefaultBy() : args.by};
  if (Status s = api::ValidateTeachRequest(r); !s.ok()) return Fail("cage teach", s, kExitUsage);
  if (!args.store.empty()) {  // offline: this process writes the store
    auto store = kg::TripleStore::Open({.path = args.store});
    if (!store.ok()) return Fail("cage teach", store.status(), kExitError);
    auto ack = api::ApplyTeach(**store, r, "cli");
    if (!ack.ok()) return Fail("cage teach", ack.status(), ExitCodeForTeach(ack.status(), kExitError));
    Print(*ack, r, args.json);
    return kExitOk;
  }
  auto dds = ToDds(args.dds);
  if (!dds.ok()) return Fail("cage teach", dds.status(), dds.status().code() == StatusCode::kInvalidArgument ? kExitUsage : kExitError);
  auto client = api::Client::Connect({.dds = *dds});
  if (!client.ok()) return Fail("cage teach", client.status(), ExitCodeForSecurity(client.status()));
  auto ack = (*client)->Teach(r, std::chrono::milliseconds(args.dds.timeout_ms));
  if (!ack.ok()) return Fail("cage teach", ack.status(), ExitCodeForTeach(ack.status(), ExitCodeForCall(ack.status())));
  Print(*ack, r, args.json);
  return kExitOk;
}

}  // namespace

void RegisterTeachCommands(CommandGroups& groups) {
  auto args = std::make_shared<TeachArgs>();
  CLI::App* cmd = groups.root->add_subcommand(
      "teach",
      "Teach one label: this grasp of this object is suitable / neutral / unsuitable for this task (and state).\n"
      "Over DDS to a running `cage serve` (acknowledged once committed), or --store to write a store directly.\n"
      "A context the graph lacks (a new task/state combination for the object) is created.");
  cmd->add_option("--object", args->object, "A stored object (cage:perceived_mug_1)")->required();
  cmd->add_option("--task", args->task, "The task (pour, handover, ...)")->required();
  cmd->add_option("--state", args->state, "The object's state (hot, filled, ...; default none)");
  cmd->add_option("--grasp", args->grasp, "A stored grasp of the object")->required();
  cmd->add_option("--label", args->label, "suitable, neutral or unsuitable")->required();
  cmd->add_option("--by", args->by, "Who teaches (default: $USER)");
  cmd->add_option("--teach-id", args->teach_id,
                  "Your name for this teaching: running the command again with it writes nothing twice; with another "
                  "label it is a conflict (exit 9; a correction needs a new id) (default: a new id)");
  cmd->add_option("--store", args->store, "Write this SQLite store or postgresql:// URI directly (no DDS)");
  cmd->add_flag("--json", args->json, "Print the acknowledgement as JSON");
  AddDdsOptions(cmd, &args->dds, true);
  cmd->callback([args] { ExitWith(RunTeach(*args)); });
}

}  // namespace cage::cli
