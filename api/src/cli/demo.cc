// `cage demo` — the one-minute tour: load a knowledge base, train a model, start the DDS
// service in a child process on a private loopback domain, and send it a few rank requests as a
// robot program would, printing the ranked grasps, their explanations and a rejected context.
// `--security DIR` (after `cage security init DIR`) runs both ends with DDS Security: the
// server as DIR's server role, the client as a robot (or --role).
//
// Runs on the starter knowledge base compiled into the binary (datasets/starter/starter.ttl,
// illustrative hand-written data); `--sg14000` uses the real SG14000-R data instead
// (--data DIR, default ../shared/datasets/sg14000 next to the repository).
#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <map>
#include <set>

#include "cage/kg/timing.h"
#include "cage/api/client.h"
#include "cage/api/config.h"
#include "cage/api/security.h"
#include "cage/api/service.h"
#include "cage/datasets/sg14000.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/rdf_io.h"
#include "cage/kg/vocabulary.h"
#include "cli/commands.h"
#include "cli/forked_server.h"
#include "cli/service_common.h"

namespace cage::cli {

extern const std::string_view kStarterTtl;            // starter_kb.cc (generated)
extern const std::string_view kStarterHotMugRequest;  // the same file

namespace {

using Clock = std::chrono::steady_clock;
using embeddings::GraspCandidate;
using embeddings::RankRequest;


struct DemoArgs {
  bool sg14000 = false;  // also implied by --data
  std::string data;
  int domain = 230;
  int epochs = 0;  // 0 = the default for the data
  int timeout_ms = 3000;
  bool show_all_traces = false;
  SecurityArgs security;  // a `cage security init` folder: the server's and the client's roles
};

struct Scenario {
  std::string title;   // "Hand over a hot mug"
  std::string story;   // one sentence of why it matters
  RankRequest request;
  size_t shown = 0;  // grasps shown in the table (0 = all); the request asks for the whole ranking
};

GraspCandidate Grasp(const std::string& id, const std::string& part, std::array<double, 3> position,
                     double yaw_deg = 0) {
  GraspCandidate g;
  g.id = id;
  g.part_id = part;
  g.position = position;
  const double half = yaw_deg * 3.14159265358979323846 / 360.0;
  g.orientation = {std::cos(half), 0, 0, std::sin(half)};
  return g;
}

// Objects the robot sees for the first time (described inline, as perception would), in the
// starter knowledge base's vocabulary.
std::vector<Scenario> StarterScenarios() {
  std::vector<Scenario> s;
  {
    Scenario x{"Hand over a hot mug",
               "The person needs the handle free, and the side wall is too hot to hold.", {}};
    // datasets/starter/requests/hot_mug_handover.json, compiled in.
    auto request = embeddings::ParseRankRequestJson(kStarterHotMugRequest);
    if (!request.ok()) {  // a golden case parses the same file: this cannot happen in a tested build
      std::fprintf(stderr, "cage demo: hot_mug_handover.json: %s\n", request.status().ToString().c_str());
      std::abort();
    }
    x.request = std::move(*request);
    s.push_back(std::move(x));
  }
  {
    Scenario x{"Pour from a bottle with the lid off",
               "Hold the body; a hand on the neck would block the flow.", {}};
    RankRequest& r = x.request;
    r.task = "pour";
    r.state = "lid_off";
    r.object.object_class = "bottle";
    r.object.material = "plastic";
    r.object.parts = {{"body", "contain", ""}, {"neck", "opening", ""}, {"cap", "cover", ""}};
    r.grasps = {Grasp("body_low", "body", {0.035, 0, 0.07}), Grasp("body_high", "body", {-0.035, 0, 0.13}, 180),
                Grasp("neck", "neck", {0, 0, 0.20}, 90), Grasp("cap", "cap", {0, 0, 0.235})};
    s.push_back(std::move(x));
  }
  {
    Scenario x{"Scoop with a spatula", "Hold the handle; the blade must be free to scoop.", {}};
    RankRequest& r = x.request;
    r.task = "scoop";
    r.object.object_class = "spatula";
    r.object.parts = {{"handle", "handle", "wood"}, {"blade", "scooping_head", "metal"}};
    r.grasps = {Grasp("handle_end", "handle", {0, 0, 0.04}), Grasp("handle_mid", "handle", {0, 0, 0.11}, 30),
                Grasp("blade", "blade", {0, 0, 0.25})};
    s.push_back(std::move(x));
  }
  {
    Scenario x{"Pour from a bottle with the lid still on",
               "No grasp makes this work: the bottle has to be opened first, so CAGE should refuse.\n"
               "   (This demo rejects below p(suitable) 0.30, stricter than the service default, the paper's 0.01,\n"
               "   because a model trained on 126 illustrative labels is not calibrated that finely.)", {}};
    x.request = s[1].request;
    x.request.state = "lid_on";
    s.push_back(std::move(x));
  }
  for (auto& x : s) {
    x.request.explain = true;
    x.request.reject_threshold = 0.3;
  }
  return s;
}

// With SG14000-R: a few labelled contexts of the store, ranked by object id and grasp nodes.
std::vector<Scenario> StoreScenarios(const kg::TripleStore& store) {
  std::vector<Scenario> out;
  const kg::Term task_p = kg::vocab::Node(kg::vocab::kTaskP);
  const kg::Term state_p = kg::vocab::Node(kg::vocab::kStateP);
  const kg::Term object_p = kg::vocab::Node(kg::vocab::kObjectP);
  const kg::Term grasp_of = kg::vocab::Node(kg::vocab::kGraspOf);
  const kg::Term context_p = kg::vocab::Node(kg::vocab::kContextP);
  const kg::Term label_p = kg::vocab::Node(kg::vocab::kLabelValue);
  // Prefer contexts with at least one suitable grasp (a ranking to look at), in store order.
  auto has_suitable = [&](const kg::Term& ctx) {
    for (const kg::Term& label : store.Subjects(context_p, ctx)) {
      auto v = store.Object(label, label_p);
      if (v && v->integer() == kg::vocab::kSuitable) return true;
    }
    return false;
  };
  for (const char* wanted : {"handover", "pour", "scoop"}) {
    for (const kg::Term& ctx : store.Subjects(task_p, kg::vocab::Node(wanted))) {
      auto object = store.Object(ctx, object_p);
      if (!object || !has_suitable(ctx)) continue;
      Scenario x;
      auto state = store.Object(ctx, state_p);
      x.request.task = wanted;
      x.request.state = state ? state->LocalName() : "";
      x.request.object.id = object->ToCompact();
      auto name = store.Object(*object, kg::vocab::Node(kg::vocab::kDescription));
      x.title = std::string(wanted) + " with " + (name ? name->text() : object->LocalName()) +
                (x.request.state.empty() ? "" : " (" + x.request.state + ")");
      x.story = "A labelled context of SG14000-R (" + ctx.LocalName() + "), all its grasp candidates; top 5 shown.";
      x.shown = 5;
      for (const kg::Term& g : store.Subjects(grasp_of, *object)) {
        GraspCandidate c;
        c.id = g.ToCompact();
        x.request.grasps.push_back(c);
      }
      if (x.request.grasps.empty()) continue;
      x.request.explain = true;
      x.request.top_k = 0;  // the whole ranking: "comes last" is about its last grasp
      x.request.reject_threshold = 0.3;
      out.push_back(std::move(x));
      break;
    }
  }
  return out;
}

void PrintScenario(int number, const Scenario& s, const embeddings::RankReply& reply, bool all_traces) {
  std::printf("\n── %d. %s ──\n   %s\n", number, s.title.c_str(), s.story.c_str());
  const RankRequest& r = s.request;
  if (r.object.id.empty()) {
    std::string parts;
    for (const auto& p : r.object.parts) {
      if (!parts.empty()) parts += ", ";
      parts += p.id + " (" + p.affordance + (p.material.empty() ? "" : ", " + p.material) + ")";
    }
    std::printf("   context: task %s, state %s, a %s%s%s with parts %s; %zu grasp candidates\n\n", r.task.c_str(),
                r.state.empty() ? "none" : r.state.c_str(), r.object.material.empty() ? "" : (r.object.material + " ").c_str(),
                r.object.object_class.c_str(), "", parts.c_str(), r.grasps.size());
  } else {
    std::printf("   context: task %s, state %s, object %s from the store; %zu grasp candidates\n\n", r.task.c_str(),
                r.state.empty() ? "none" : r.state.c_str(), r.object.id.c_str(), r.grasps.size());
  }
  embeddings::RankReply table = reply;
  RankRequest shown = r;  // for the table: each stored grasp's part, from its onPart fact
  for (auto& c : shown.grasps) {
    for (const auto& g : reply.grasps) {
      if (g.id != c.id || !c.part_id.empty()) continue;
      for (const auto& step : g.trace.steps)
        if (step.kind == "fact" && step.predicate == kg::vocab::Node(kg::vocab::kOnPart).ToCompact()) {
          c.part_id = kg::Term::Iri(kg::vocab::Expand(step.object)).LocalName();
        }
    }
  }
  if (s.shown > 0 && table.grasps.size() > s.shown) table.grasps.resize(s.shown);
  if (!all_traces) {
    for (auto& g : table.grasps) g.trace = {};
    table.context_steps.clear();  // the context is described above in words
  }
  std::printf("%s", FormatRankReply(shown, table).c_str());
  if (table.grasps.size() < reply.grasps.size()) {
    std::printf("   ... and %zu more, down to rank %d\n", reply.grasps.size() - table.grasps.size(), reply.grasps.back().rank);
  }
  if (all_traces || reply.grasps.empty()) return;
  const auto& best = reply.grasps.front();
  const auto& worst = reply.grasps.back();  // the ranking's last, shown in the table or not
  if (reply.rejected) {
    std::printf("\n   Why even the best candidate (%s) is refused:\n%s", best.id.c_str(), FormatTraceBrief(best, "     ").c_str());
    return;
  }
  std::printf("\n   Why %s comes first:\n%s", best.id.c_str(), FormatTraceBrief(best, "     ").c_str());
  if (&worst != &best) {
    // Its trace ends with what separates it from the first (the contrast steps every grasp
    // after the first carries): why the first and not this one.
    std::printf("   Why %s comes last (rank %d of %zu), and not first like %s:\n%s", worst.id.c_str(), worst.rank,
                reply.grasps.size(), best.id.c_str(), FormatTraceBrief(worst, "     ").c_str());
  }
}

int RunDemo(DemoArgs args) {
  if (!args.data.empty()) args.sg14000 = true;
  spdlog::set_level(spdlog::level::warn);
  std::printf("CAGE — Context-Aware Grasping Engine: demo\n"
              "A robot has several stable grasps on an object. Which one suits the task, given the\n"
              "object's parts, materials and state? CAGE ranks them by p(suitable) and says why.\n\n");
  // 1. Knowledge base.
  auto t0 = Clock::now();
  auto store = kg::TripleStore::InMemory();
  std::string kb_name;
  if (args.sg14000 || !args.data.empty()) {
    std::string dir = args.data;
    if (dir.empty()) dir = std::string(CAGE_SHARED_DIR) + "/datasets/sg14000";
    if (!std::filesystem::exists(dir)) {
      std::fprintf(stderr, "error: SG14000-R not found at %s (give --data DIR)\n", dir.c_str());
      return kExitError;
    }
    auto summary = datasets::ImportSg14000(*store, {.dir = dir, .assign_grasp_parts = true});
    if (!summary.ok()) {
      std::fprintf(stderr, "error: %s\n", summary.status().ToString().c_str());
      return kExitError;
    }
    kb_name = "SG14000-R from " + dir;
  } else {
    auto summary = kg::ImportRdfString(*store, kStarterTtl, kg::RdfFormat::kTurtle, "starter.ttl");
    if (!summary.ok()) {
      std::fprintf(stderr, "error: the built-in starter knowledge base: %s\n", summary.status().ToString().c_str());
      return kExitError;
    }
    kb_name = "the starter knowledge base (datasets/starter/starter.ttl, illustrative hand-written data)";
  }
  std::printf("[1/3] Knowledge graph: %s — %zu triples, loaded in %.2f s.\n", kb_name.c_str(), store->size(), SecondsSince(t0));

  // 2. Model.
  t0 = Clock::now();
  embeddings::FeatureOptions features;
  if (!args.sg14000) features = {.grasp_descriptor = false, .object_descriptor = false, .object_esf = false};
  auto set = embeddings::ExtractExamples(*store, features);
  if (!set.ok()) {
    std::fprintf(stderr, "error: feature extraction: %s\n", set.status().ToString().c_str());
    return kExitError;
  }
  embeddings::ModelOptions options;
  options.epochs = args.epochs > 0 ? args.epochs : (args.sg14000 ? 30 : 150);
  embeddings::TrainSummary train;
  auto model = embeddings::WideDeepModel::Train(*set, options, &train);
  if (!model.ok()) {
    std::fprintf(stderr, "error: training: %s\n", model.status().ToString().c_str());
    return kExitError;
  }
  std::shared_ptr<const embeddings::WideDeepModel> shared_model = std::move(*model);
  auto ranker = embeddings::Ranker::FromModel(*store, shared_model);
  if (!ranker.ok()) {
    std::fprintf(stderr, "error: %s\n", ranker.status().ToString().c_str());
    return kExitError;
  }
  std::printf("[2/3] Model: Wide&Deep trained on %zu labelled grasps (%d epochs) in %.2f s.\n", set->size(),
              options.epochs, SecondsSince(t0));

  // 3. Service and client, as two programs would use them: the server in a child process.
  t0 = Clock::now();
  api::DdsOptions server_dds{.domain = args.domain, .config_xml = api::LoopbackConfigXml(), .security = {}};
  api::DdsOptions client_dds = server_dds;
  if (!args.security.path.empty()) {
    auto server_security = api::ResolveSecurity(args.security.path, api::kServerRole);
    auto client_security =
        api::ResolveSecurity(args.security.path, args.security.role.empty() ? api::kRobotRole : args.security.role);
    for (const auto* s : {&server_security, &client_security}) {
      if (!s->ok()) {
        std::fprintf(stderr, "error: %s\n", s->status().ToString().c_str());
        return kExitError;
      }
    }
    server_dds.security = *server_security;
    client_dds.security = *client_security;
  }
  auto backend = api::MakeRankerBackend(*store, **ranker);
  auto server = ForkedServer::Start(*backend, {.dds = server_dds, .name = "cage demo"});
  if (!server.ok()) {
    std::fprintf(stderr, "error: starting the service: %s\n", server.status().ToString().c_str());
    return ExitCodeForSecurity(server.status());
  }
  auto client = api::Client::Connect({.dds = client_dds});
  if (!client.ok()) {
    std::fprintf(stderr, "error: %s\n", client.status().ToString().c_str());
    return ExitCodeForSecurity(client.status());
  }
  if (!(*client)->WaitForServer(std::chrono::milliseconds(args.timeout_ms)).ok()) {
    std::fprintf(stderr, "error: the client did not find the service on DDS domain %d\n", args.domain);
    return kExitNoServer;
  }
  const std::string secured =
      client_dds.security.enabled()
          ? "DDS Security on: server role '" + server_dds.security.role + "', client role '" +
                client_dds.security.role + "', traffic encrypted (" + args.security.path + ")"
          : "no DDS Security (add --security DIR after `cage security init DIR`)";
  std::printf("[3/3] Service: `cage serve` started in a child process on DDS domain %d (loopback only);\n"
              "      %s;\n"
              "      a client found it in %.2f s. Every request below travels over DDS.\n",
              args.domain, secured.c_str(), SecondsSince(t0));

  const auto scenarios = args.sg14000 ? StoreScenarios(*store) : StarterScenarios();
  int number = 0, failures = 0;
  for (const Scenario& s : scenarios) {
    ++number;
    const auto start = Clock::now();
    auto reply = (*client)->Rank(s.request, std::chrono::milliseconds(args.timeout_ms));
    const double ms = SecondsSince(start) * 1e3;
    if (!reply.ok()) {
      std::printf("\n── %d. %s ──\n   error reply: %s\n", number, s.title.c_str(), reply.status().ToString().c_str());
      ++failures;
      continue;
    }
    PrintScenario(number, s, *reply, args.show_all_traces);
    std::printf("   (round trip %.1f ms)\n", ms);
  }

  // A mistake a robot program might make: the server answers with a typed error, not silence.
  if (!args.sg14000) {
    RankRequest bad = scenarios.front().request;
    bad.task = "juggle";
    auto reply = (*client)->Rank(bad, std::chrono::milliseconds(args.timeout_ms));
    std::printf("\n── %d. A bad request: task \"juggle\" ──\n   %s\n", ++number,
                reply.ok() ? "unexpectedly accepted" : ("error reply: " + reply.status().ToString()).c_str());
  }
  client->reset();  // leave before the server does
  const std::string stats = (*server)->Stop();
  std::printf("\nService summary: %s.\n"
              "Next: `cage serve --store KB --model MODEL` runs the service on its own; `cage rank\n"
              "--request REQ.json` asks it (see docs/service.md).\n",
              stats.c_str());
  return failures == 0 ? kExitOk : kExitError;
}

}  // namespace

void RegisterDemoCommand(CommandGroups& groups) {
  auto args = std::make_shared<DemoArgs>();
  CLI::App* cmd = groups.root->add_subcommand(
      "demo", "One-minute tour: train on the starter knowledge base, start the service, rank and explain grasps");
  cmd->add_flag("--sg14000", args->sg14000, "Use SG14000-R instead of the starter knowledge base");
  cmd->add_option("--data", args->data, "SG14000-R folder (default ../shared/datasets/sg14000)");
  cmd->add_option("--domain", args->domain, "Private DDS domain id for the demo")->capture_default_str();
  cmd->add_option("--epochs", args->epochs, "Training epochs (default 150 starter, 30 SG14000-R)");
  cmd->add_flag("--all-traces", args->show_all_traces, "Print the explanation of every grasp");
  cmd->add_option("--security", args->security.path,
                  "DDS Security: a `cage security init` folder (the server runs as its server role)");
  cmd->add_option("--role", args->security.role, "The client's role in the --security folder (default robot)");
  cmd->callback([args] { ExitWith(RunDemo(*args)); });
}

}  // namespace cage::cli
