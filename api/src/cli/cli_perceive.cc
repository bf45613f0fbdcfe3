// `cage perceive`: RGB-D capture or cloud -> graph facts.
#include <chrono>
#include <cstdlib>
#include <optional>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <iostream>
#include <map>
#include <sstream>

#include "cage/api/client.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/reasoning.h"
#include "cage/kg/format.h"
#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"
#include "cage/perception/io.h"
#include "cage/perception/pipeline.h"
#include "cli/commands.h"
#include "cli/service_common.h"

namespace cage::cli {
namespace {

namespace fs = std::filesystem;
using namespace cage::perception;

struct PerceiveArgs {
  std::string rgbd, cloud, mask, mask_labels, materials, spectra, spectral_library, grasps, store, draw;
  std::string object_class, id;
  int sample = 50;
  double grasp_offset = -1.0;
  uint64_t seed = 7;
  bool no_descriptors = false;
  bool check_part_rule = false;
  // --rank: rank the perceived grasps for --task / --state, offline with --model or over DDS.
  bool rank = false, explain = false;
  std::string task, state, model;
  double reject_threshold = 0.01;
  int show = 10;
  DdsArgs dds;
};

// "mug_1" -> "mug", "pan_1" -> "pan", "spat_1" -> "spatula": the real captures' folder names.
std::string GuessClass(const std::string& path) {
  std::string stem = fs::path(path).filename().string();
  if (stem.empty() || stem == "." ) stem = fs::path(path).parent_path().filename().string();
  if (stem == "object_cloud.pcd" || fs::path(path).extension() == ".pcd" || fs::path(path).extension() == ".ply") {
    stem = fs::path(path).parent_path().filename().string();
  }
  for (const char* c : {"mug", "cup", "pan", "pot", "spatula", "whisk", "turner"}) {
    if (stem.rfind(c, 0) == 0) return c;
  }
  if (stem.rfind("spat", 0) == 0) return "spatula";
  return "";
}

std::string DefaultId(const std::string& path) {
  fs::path p(path);
  std::string stem = fs::is_directory(p) ? p.filename().string() : p.parent_path().filename().string() + "_" + p.stem().string();
  if (stem.empty()) stem = p.parent_path().filename().string();
  std::string id = "perceived_";
  for (char c : stem) id += std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
  return id;
}

StatusOr<std::map<int, std::string>> ParseMaskLabels(const std::string& text) {
  std::map<int, std::string> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const size_t eq = item.find('=');
    if (eq == std::string::npos) return InvalidArgumentError("--mask-labels: expected id=affordance, got '" + item + "'");
    try {
      out[std::stoi(item.substr(0, eq))] = item.substr(eq + 1);
    } catch (const std::exception&) {
      return InvalidArgumentError("--mask-labels: not a label id: '" + item.substr(0, eq) + "'");
    }
  }
  return out;
}

// Loads the inputs and options from the command line.
Status Prepare(const PerceiveArgs& a, PerceptionInput* in, PerceptionOptions* opt, std::unique_ptr<NearestSpectrumClassifier>* clf) {
  if (!a.rgbd.empty()) {
    CAGE_ASSIGN_OR_RETURN(in->frame, LoadRgbdFolder(a.rgbd));
  } else {
    CAGE_ASSIGN_OR_RETURN(in->cloud, LoadCloudFile(a.cloud));
    in->source = a.cloud;
  }
  if (!a.mask.empty()) {
    if (a.rgbd.empty()) return InvalidArgumentError("--mask needs --rgbd (the mask is mapped through the capture's camera)");
    CAGE_ASSIGN_OR_RETURN(in->mask, LoadLabelImage(a.mask));
    if (!a.mask_labels.empty()) {
      CAGE_ASSIGN_OR_RETURN(opt->mask.labels, ParseMaskLabels(a.mask_labels));
    }
  }
  opt->object_class = a.object_class.empty() ? GuessClass(a.rgbd.empty() ? a.cloud : a.rgbd) : a.object_class;
  if (opt->object_class.empty()) return InvalidArgumentError("cannot tell the object class from the path: pass --object-class");
  if (!a.materials.empty()) {
    CAGE_ASSIGN_OR_RETURN(opt->materials, ParseMaterialLabels(a.materials));
  }
  if (!a.spectra.empty() || !a.spectral_library.empty()) {
    if (a.spectra.empty() || a.spectral_library.empty()) return InvalidArgumentError("--spectra and --spectral-library go together");
    CAGE_ASSIGN_OR_RETURN(SpectralLibrary lib, LoadSpectralLibrary(a.spectral_library));
    CAGE_ASSIGN_OR_RETURN(opt->spectral_readings, LoadSpectralReadings(a.spectra));
    *clf = std::make_unique<NearestSpectrumClassifier>(std::move(lib));
    opt->material_classifier = clf->get();
  }
  opt->grasps_csv = a.grasps;
  opt->grasp_centre_offset = a.grasp_offset;
  opt->sampler.count = a.sample;
  opt->sampler.seed = a.seed;
  opt->scene.seed = a.seed;
  opt->compute_descriptors = !a.no_descriptors;
  return Status::Ok();
}

// Ranks the perceived object's grasps (already in `store` as cage:<id>): offline with --model
// (the stored grasps of the object), or over DDS (the object and its grasps inline: the server's
// graph need not hold them). Prints the best grasp's pose or the rejection; returns the exit code
// (kExitRejected when rejected) and fills `drawing` for --draw.
StatusOr<int> RankPerceived(const PerceiveArgs& a, const kg::TripleStore& store, const std::string& id,
                            const PerceivedObject& obj, std::optional<RankingDrawing>* drawing) {
  const std::string node = kg::vocab::Node(id).ToCompact();
  embeddings::RankReply reply;
  embeddings::RankRequest request;
  // Why the best candidate is not good enough, when the context is rejected: its explanation.
  std::function<StatusOr<embeddings::RankedGrasp>(const std::string&)> explain;
  std::unique_ptr<embeddings::Ranker> ranker;
  std::unique_ptr<api::Client> client;
  const auto timeout = std::chrono::milliseconds(a.dds.timeout_ms);
  if (!a.model.empty()) {
    request.object.id = node;  // what the graph holds: the object's stored grasps
    CAGE_ASSIGN_OR_RETURN(ranker, embeddings::Ranker::FromModelFile(store, a.model));
    explain = [&](const std::string& grasp) { return ranker->Explain(request, grasp); };
  } else {
    CAGE_ASSIGN_OR_RETURN(request, embeddings::InlineRankRequest(store, node, /*inline_object=*/true));
    CAGE_ASSIGN_OR_RETURN(const api::DdsOptions dds, ToDds(a.dds));
    CAGE_ASSIGN_OR_RETURN(client, api::Client::Connect({.dds = dds}));
    explain = [&](const std::string& grasp) -> StatusOr<embeddings::RankedGrasp> {
      CAGE_ASSIGN_OR_RETURN(embeddings::ExplainReply e, client->Explain(request, grasp, timeout));
      return e.grasp;
    };
  }
  request.task = a.task;
  request.state = a.state;
  request.explain = a.explain;
  request.reject_threshold = a.reject_threshold;
  if (ranker) {
    CAGE_ASSIGN_OR_RETURN(reply, ranker->Rank(request));
  } else {
    CAGE_ASSIGN_OR_RETURN(reply, client->Rank(request, timeout));
  }
  const std::string context = a.task + (a.state.empty() ? "" : " (" + a.state + ")");
  std::cout << "ranking: " << reply.grasps.size() << " grasps of " << node << " for " << context
            << (a.model.empty() ? " over DDS domain " + std::to_string(a.dds.domain) : " with " + a.model) << "\n";
  embeddings::RankReply shown = reply;
  if (a.show > 0 && shown.grasps.size() > static_cast<size_t>(a.show)) shown.grasps.resize(a.show);
  std::cout << FormatRankReply(request, shown);
  if (shown.grasps.size() < reply.grasps.size()) {
    std::cout << "  (" << reply.grasps.size() - shown.grasps.size() << " more; --show 0 lists them all)\n";
  }
  if (reply.rejected) {
    std::cout << "decision: REJECTED — no grasp reaches p(suitable) " << Fixed(request.reject_threshold, 2) << " for "
              << context << "; do not grasp\n";
    if (!reply.grasps.empty()) {
      auto why = explain(reply.grasps.front().id);
      if (why.ok()) std::cout << "why (the best candidate): " << why->trace.summary << "\n";
    }
  } else if (!reply.grasps.empty()) {
    std::cout << "decision: execute " << FormatPose(reply.grasps.front()) << "\n";
  }
  RankingDrawing d;
  d.title = context;
  d.reject_threshold = request.reject_threshold;
  d.rejected = reply.rejected;
  for (const embeddings::RankedGrasp& g : reply.grasps) {
    // The grasp node cage:<id>_grasp_<index> names the perceived grasp it came from.
    const std::string suffix = "_grasp_";
    const size_t at = g.id.rfind(suffix);
    if (at == std::string::npos) continue;
    const int index = std::atoi(g.id.c_str() + at + suffix.size());
    for (size_t k = 0; k < obj.grasps.size(); ++k)
      if (obj.grasps[k].index == index) d.marks.push_back({static_cast<int>(k), g.rank, g.p_suitable});
  }
  *drawing = std::move(d);
  return reply.rejected ? kExitRejected : kExitOk;
}

int RunPerceive(const PerceiveArgs& a) {
  PerceptionInput in;
  PerceptionOptions opt;
  std::unique_ptr<NearestSpectrumClassifier> clf;
  if (Status s = Prepare(a, &in, &opt, &clf); !s.ok()) {
    std::cerr << "cage perceive: " << s.ToString() << "\n";
    return kExitError;
  }
  auto obj = Perceive(in, opt);
  if (!obj.ok()) {
    std::cerr << "cage perceive: " << obj.status().ToString() << "\n";
    return kExitError;
  }
  std::cout << PerceptionReport(*obj);
  if (a.check_part_rule) {
    auto agreement = CheckPartRule(*obj);
    if (!agreement.ok()) {
      std::cerr << "cage perceive: " << agreement.status().ToString() << "\n";
      return kExitError;
    }
    std::cout << agreement->ToString(*obj);
    if (a.store.empty()) return kExitOk;
  }
  if (a.store.empty() && !a.rank) {
    std::cerr << "cage perceive: --store is required (only --check-part-rule and --rank run without one)\n";
    return kExitUsage;
  }
  const std::string id = a.id.empty() ? DefaultId(a.rgbd.empty() ? a.cloud : a.rgbd) : a.id;
  auto batch = ToGraphBatch(*obj, {.id = id});
  if (!batch.ok()) {
    std::cerr << "cage perceive: " << batch.status().ToString() << "\n";
    return kExitError;
  }
  // The facts go to --store, or (--rank without one) to a graph in memory that only ranking reads.
  auto store = a.store.empty() ? StatusOr<std::unique_ptr<kg::TripleStore>>(kg::TripleStore::InMemory())
                               : kg::TripleStore::Open({.path = a.store});
  if (!store.ok()) {
    std::cerr << "cage perceive: cannot open store " << a.store << ": " << store.status().ToString() << "\n";
    return kExitError;
  }
  kg::ApplySummary summary;
  if (Status s = (*store)->Apply(ReplacingBatch(**store, id, *batch), &summary); !s.ok()) {
    std::cerr << "cage perceive: the graph rejected the facts: " << s.ToString() << "\n";
    return kExitError;
  }
  if (!a.store.empty()) {
    std::cout << "graph: object cage:" << id << " written to " << a.store << " (" << batch->size() << " facts; "
              << summary.added << " added, " << summary.unchanged << " unchanged, " << summary.removed << " removed)\n";
    // Its parts' affordances as the model will read them (through the store's affordance ontology).
    std::string parts;
    auto facts = kg::ObjectParts(**store, kg::vocab::Node(id));
    if (facts.ok())
      for (const kg::PartFact& p : *facts)
        parts += (parts.empty() ? "" : ", ") + p.kind.LocalName() +
                 (p.affordance_mapped ? " -> " + p.affordance.LocalName() : " (unmapped)");
    if (!parts.empty()) std::cout << "parts as the model reads them: " << parts << "\n";
  }
  std::optional<RankingDrawing> drawing;
  int exit_code = kExitOk;
  if (a.rank) {
    auto ranked = RankPerceived(a, **store, id, *obj, &drawing);
    if (!ranked.ok()) {
      std::cerr << "cage perceive: ranking failed: " << ranked.status().ToString() << "\n";
      return a.model.empty() ? ExitCodeForCall(ranked.status()) : kExitError;
    }
    exit_code = *ranked;
  }
  if (!a.draw.empty()) {
    auto img = DrawPerception(*obj, in, drawing ? &*drawing : nullptr);
    Status s = img.ok() ? SaveImage(*img, a.draw) : img.status();
    if (!s.ok()) {
      std::cerr << "cage perceive: drawing failed: " << s.ToString() << "\n";
      return kExitError;
    }
    std::cout << "drawing: " << a.draw << "\n";
  }
  return exit_code;
}

}  // namespace

void RegisterPerceiveCommands(CommandGroups& groups) {
  auto args = std::make_shared<PerceiveArgs>();
  CLI::App* cmd = groups.root->add_subcommand(
      "perceive",
      "Perceive an object from an RGB-D capture or a point cloud and write it to the graph:\n"
      "table removal, object cluster, parts + affordances (affordance mask or geometric\n"
      "segmenter), materials, grasps (given or sampled) with their parts, VF descriptors.");
  auto* in_rgbd = cmd->add_option("--rgbd", args->rgbd, "Capture folder: depth.png, color.png, camera_intrinsics.txt, camera_pose.txt");
  auto* in_cloud = cmd->add_option("--cloud", args->cloud, "Point cloud file (.pcd / .ply), z-up world frame");
  in_rgbd->excludes(in_cloud);
  cmd->add_option("--mask", args->mask, "Affordance label image (8-bit PNG, AffordanceNet ids) registered to the capture");
  cmd->add_option("--mask-labels", args->mask_labels, "Label ids of the mask, e.g. 1=contain,5=grasp (default AffordanceNet's)");
  cmd->add_option("--materials", args->materials, "Material labels: 'ceramic' for all parts and/or part=material items, comma separated");
  cmd->add_option("--spectra", args->spectra, "Spectral readings CSV (part,<nm>...) classified against --spectral-library");
  cmd->add_option("--spectral-library", args->spectral_library, "Reference spectra CSV (material,<nm>...)");
  auto* g_csv = cmd->add_option("--grasps", args->grasps, "Grasp candidates CSV (grasp_id,m00..m33)");
  auto* g_sample = cmd->add_option("--sample", args->sample, "Sample this many antipodal grasps (default 50, when --grasps is absent)");
  g_csv->excludes(g_sample);
  cmd->add_option("--grasp-offset", args->grasp_offset,
                  "Metres along the approach axis from a given pose to its grasp centre (default: estimated)");
  cmd->add_option("--store", args->store, "Graph store to write the facts to: a SQLite file or a postgresql:// URI (required unless --check-part-rule)");
  cmd->add_flag("--check-part-rule", args->check_part_rule,
                "Print how far the label-free grasp -> part rule v2 (on the grasp-site facts) agrees with the parts "
                "perceived for the same grasps");
  cmd->add_option("--draw", args->draw, "Write a picture of parts and grasps (PNG)");
  cmd->add_option("--object-class", args->object_class, "Object class: mug, cup, pan, spatula, whisk, ... (default: from the folder name)");
  cmd->add_option("--id", args->id, "Object node name in cage: (default perceived_<folder>)");
  cmd->add_option("--seed", args->seed, "Seed of the grasp sampler");
  cmd->add_flag("--no-descriptors", args->no_descriptors, "Skip ESF and the VF descriptors");
  cmd->add_flag("--rank", args->rank,
                "Then rank the perceived grasps for --task (--state): offline with --model, else over DDS "
                "(--domain); print the best grasp's pose or the rejection (exit 3); --draw marks the ranking");
  cmd->add_option("--task", args->task, "With --rank: the task (pour, handover, ...)");
  cmd->add_option("--state", args->state, "With --rank: the object's state (hot, filled, ...)");
  cmd->add_option("--model", args->model, "With --rank: rank in this process with this model file (no DDS)");
  cmd->add_option("--reject-threshold", args->reject_threshold, "With --rank: reject when every p(suitable) is below")
      ->capture_default_str();
  cmd->add_option("--show", args->show, "With --rank: rows of the ranking to print (0 = all)")->capture_default_str();
  cmd->add_flag("--explain", args->explain, "With --rank: explanation traces");
  AddDdsOptions(cmd, &args->dds, true);
  cmd->callback([args, in_rgbd, in_cloud]() {
    if (in_rgbd->count() + in_cloud->count() != 1) {
      std::cerr << "cage perceive: give --rgbd DIR or --cloud FILE\n";
      ExitWith(kExitUsage);
    }
    if (args->rank && args->task.empty()) {
      std::cerr << "cage perceive: --rank needs --task\n";
      ExitWith(kExitUsage);
    }
    if (!args->rank && (!args->task.empty() || !args->model.empty())) {
      std::cerr << "cage perceive: --task and --model go with --rank\n";
      ExitWith(kExitUsage);
    }
    ExitWith(RunPerceive(*args));
  });
}

}  // namespace cage::cli
