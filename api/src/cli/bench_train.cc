// `cage bench train` — training and scoring figures on SG14000-R, on split 0 of the evaluation's
// context protocol (datasets::MakeSplits) with the evaluation's MAP (datasets::ScoreSplit), so
// its test MAP is the one `cage eval --protocol context` reports for that split; optionally
// against a PyTorch reference of the same model (embeddings/bench/torch_reference.py).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <vector>

#include "cage/kg/timing.h"
#include "cage/datasets/evaluation.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/ranker.h"
#include "cli/bench_stats.h"
#include "cli/commands.h"
#include "cli/train_common.h"

namespace cage::cli {
namespace {

namespace fs = std::filesystem;
using embeddings::ExampleSet;
using embeddings::WideDeepModel;

struct BenchArgs {
  std::string data = DefaultData();
  uint64_t seed = datasets::SplitOptions{}.seed;  // `cage eval`'s
  int repeats = 200;
  std::string dump;
  std::string torch_script;
  bool torch = false;
  int torch_epochs = 0;  // 0 = the model's epochs
  ModelArgs model;
  bool model_seed_given = false;  // --seed; otherwise the split's seed, as cage eval seeds its models
};

// Writes the walked examples for the PyTorch reference: examples.csv, objects.csv, grasps.csv.
Status Dump(const ExampleSet& set, const std::vector<size_t>& train, const std::string& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  std::vector<char> is_train(set.size(), 0);
  for (size_t r : train) is_train[r] = 1;
  auto val = [](const std::string& s) { return s.empty() ? std::string("<none>") : s; };
  {
    std::ofstream out(dir + "/examples.csv");
    if (!out) return IoError("cannot write " + dir + "/examples.csv");
    out << "row,train,label,task,state,object,grasp,grasp_affordance,grasp_material,context\n";
    for (size_t r = 0; r < set.size(); ++r) {
      const auto& e = set.examples[r];
      out << r << ',' << int(is_train[r]) << ',' << e.label << ',' << val(e.task) << ',' << val(e.state) << ','
          << e.object << ',' << e.grasp << ',' << val(set.grasp_of(r).affordance) << ','
          << val(set.grasp_of(r).material) << ',' << e.context << '\n';
    }
  }
  {
    std::ofstream out(dir + "/objects.csv");
    out << "object,class,parts,dense\n";
    for (size_t i = 0; i < set.objects.size(); ++i) {
      const auto& o = set.objects[i];
      out << i << ',' << val(o.object_class) << ',';
      for (size_t j = 0; j < o.parts.size(); ++j) out << (j ? "|" : "") << val(o.parts[j].affordance) << ':' << val(o.parts[j].material);
      out << ',';
      for (size_t j = 0; j < o.dense.size(); ++j) out << (j ? " " : "") << o.dense[j];
      out << '\n';
    }
  }
  {
    std::ofstream out(dir + "/grasps.csv");
    out << "grasp,dense\n";
    out.precision(9);
    for (size_t i = 0; i < set.grasps.size(); ++i) {
      out << i << ',';
      for (size_t j = 0; j < set.grasps[i].dense.size(); ++j) out << (j ? " " : "") << set.grasps[i].dense[j];
      out << '\n';
    }
  }
  return Status::Ok();
}

// A request on a stored object with `n` candidates (descriptors cycled from its stored grasps).
embeddings::RankRequest ScoringRequest(const ExampleSet& set, const embeddings::ContextGroup& ctx, size_t n) {
  embeddings::RankRequest r;
  r.task = ctx.task;
  r.state = ctx.state;
  r.object.id = set.objects[ctx.object].object;
  for (size_t i = 0; i < n; ++i) {
    embeddings::GraspCandidate g;
    g.id = "candidate_" + std::to_string(i);
    g.descriptor = set.grasp_of(ctx.rows[i % ctx.rows.size()]).dense;
    r.grasps.push_back(std::move(g));
  }
  return r;
}

int RunBench(const BenchArgs& a) {
  auto options = ToOptions(a.model);
  if (!options.ok()) return Fail("cage bench train", options.status().ToString(), kExitUsage);
  const auto t_import = std::chrono::steady_clock::now();
  auto store = LoadTrainingStore("", a.data, false);
  if (!store.ok()) return Fail("cage bench train", store.status().ToString(), kExitError);
  const double import_s = SecondsSince(t_import);
  const auto t_walk = std::chrono::steady_clock::now();
  auto set = embeddings::ExtractExamples(**store, options->features);
  if (!set.ok()) return Fail("cage bench train", set.status().ToString(), kExitError);
  const double walk_s = SecondsSince(t_walk);
  // The evaluation's own split and score: split 0 of `cage eval --protocol context --seed S`.
  auto splits = datasets::MakeSplits(*set, datasets::Protocol::kContext, {.splits = 1, .seed = a.seed});
  if (!splits.ok()) return Fail("cage bench train", splits.status().ToString(), kExitError);
  const datasets::Split& split = splits->front();
  const std::vector<size_t>& train = split.train_rows;
  const std::vector<size_t>& test = split.test_rows;
  std::printf("SG14000-R: %zu labelled pairs, %zu contexts; import %.3f s, graph walk (ExtractExamples) %.3f s\n",
              set->size(), set->contexts.size(), import_s, walk_s);
  std::printf("context-aware split 0 of `cage eval --protocol context --seed %llu` (datasets::MakeSplits): %zu train "
              "rows, %zu test rows\n",
              static_cast<unsigned long long>(a.seed), train.size(), test.size());
  // The evaluation trains each split's model with the split's seed: so does the bench, unless
  // --seed says otherwise, so that its test MAP is the number `cage eval` reports for split 0.
  if (!a.model_seed_given) options->seed = split.seed;
  std::printf("model: %s\n", options->Summary().c_str());

  // Training.
  embeddings::TrainSummary summary;
  const double cpu0 = CpuSeconds();
  const auto t0 = std::chrono::steady_clock::now();
  auto model = WideDeepModel::Train(*set, train, *options, &summary);
  const double train_s = SecondsSince(t0);
  const double train_cpu = CpuSeconds() - cpu0;
  if (!model.ok()) return Fail("cage bench train", model.status().ToString(), kExitError);
  auto p = (*model)->Predict(*set, test);
  if (!p.ok()) return Fail("cage bench train", p.status().ToString(), kExitError);
  std::printf("\ntraining, %d epochs: %.3f s wall, %.3f s CPU, %.1f us per example-epoch; loss %.4f -> %.4f; "
              "test MAP(suitable) %.4f (datasets::ScoreSplit), accuracy %.4f\n",
              options->epochs, train_s, train_cpu, 1e6 * train_s / (double(train.size()) * std::max(1, options->epochs)),
              summary.epoch_loss.empty() ? 0.0 : summary.epoch_loss.front(),
              summary.epoch_loss.empty() ? 0.0 : summary.epoch_loss.back(),
              datasets::ScoreSplit(*set, split, datasets::Protocol::kContext, *p).map, Accuracy(*p, *set, test));

  // Scoring: full Ranker requests (resolution, graph walk, scoring, sorting; no explanation).
  std::shared_ptr<const WideDeepModel> shared(std::move(model).value());
  auto ranker = embeddings::Ranker::FromModel(**store, shared);
  if (!ranker.ok()) return Fail("cage bench train", ranker.status().ToString(), kExitError);
  std::map<size_t, double> ours_per_request;
  // One warm-up Rank of `request`, then `a.repeats` timed: the mean (the whole run / repeats) and
  // the median of the requests timed one by one (what a busy machine, other processes taking
  // the core now and then, leaves of the mean).
  auto time_ranks = [&](const embeddings::RankRequest& request, double* mean, double* median) -> Status {
    CAGE_RETURN_IF_ERROR((*ranker)->Rank(request).status());
    std::vector<double> each;
    each.reserve(static_cast<size_t>(a.repeats));
    const auto ts = std::chrono::steady_clock::now();
    for (int i = 0; i < a.repeats; ++i) {
      const auto t0 = std::chrono::steady_clock::now();
      auto reply = (*ranker)->Rank(request);
      each.push_back(SecondsSince(t0));
      CAGE_RETURN_IF_ERROR(reply.status());
    }
    *mean = SecondsSince(ts) / a.repeats;
    *median = Percentile(std::move(each), 0.5);
    return Status::Ok();
  };
  std::printf("\nscoring (Ranker::Rank, stored object, inline candidates, %d requests each; mean and median):\n", a.repeats);
  for (size_t n : {size_t{20}, size_t{50}, size_t{500}}) {
    const size_t count = std::min(n, embeddings::RequestLimits::kMaxGrasps);
    const auto request = ScoringRequest(*set, set->contexts.front(), count);
    double per_request = 0, median = 0;
    if (Status s = time_ranks(request, &per_request, &median); !s.ok()) return Fail("cage bench train", s.ToString(), kExitError);
    // The model alone (Predict on already-walked rows).
    auto req_set = embeddings::ExamplesFromRequest(**store, request, shared->features());
    if (!req_set.ok()) return Fail("cage bench train", req_set.status().ToString(), kExitError);
    const auto tm = std::chrono::steady_clock::now();
    for (int i = 0; i < a.repeats; ++i) {
      auto probs = shared->Predict(*req_set);
      if (!probs.ok()) return Fail("cage bench train", probs.status().ToString(), kExitError);
    }
    const double model_only = SecondsSince(tm) / a.repeats;
    ours_per_request[n] = model_only;
    std::printf("  %3zu grasps%s: %8.1f us per request (median %.1f us), %6.2f us per grasp (model alone, WideDeepModel::Predict on the walked features: %7.1f us)\n",
                n, count < n ? " (capped)" : "", 1e6 * per_request, 1e6 * median, 1e6 * per_request / count, 1e6 * model_only);
    if (n != 50) continue;
    // The same request with traces (precedents from every labelled grasp of the graph).
    auto traced = request;
    traced.explain = true;
    double traced_mean = 0, traced_median = 0;
    if (Status s = time_ranks(traced, &traced_mean, &traced_median); !s.ok())
      return Fail("cage bench train", s.ToString(), kExitError);
    std::printf("  %3zu grasps, traced: median %.1f us per request = %.2fx untraced\n", n, 1e6 * traced_median,
                traced_median / median);
  }

  // PyTorch reference, same architecture, sizes, batch, epochs, data; measured in this run.
  if (a.torch || !a.dump.empty()) {
    const std::string dir = a.dump.empty() ? (fs::temp_directory_path() / "cage_bench_train").string() : a.dump;
    const Status dumped = Dump(*set, train, dir);
    if (!dumped.ok()) return Fail("cage bench train", dumped.ToString(), kExitError);
    std::printf("\nwrote %s/{examples,objects,grasps}.csv\n", dir.c_str());
    if (a.torch) {
      std::string script = a.torch_script;
      if (script.empty()) {
        // The repository's copy: from the working directory, or beside build/bin/cage.
        script = "embeddings/bench/torch_reference.py";
        std::error_code ec;
        const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
        if (!fs::exists(script) && !ec) script = (exe.parent_path() / "../../embeddings/bench/torch_reference.py").string();
      }
      std::ostringstream cmd;
      // Debian's python3-torch lives in the system interpreter (a pyenv shim may shadow it).
      const int torch_epochs = a.torch_epochs > 0 ? a.torch_epochs : options->epochs;
      cmd << (fs::exists("/usr/bin/python3") ? "/usr/bin/python3 " : "python3 ") << script << " --data " << dir << " --epochs " << torch_epochs << " --batch-size "
          << options->batch_size << " --lr " << options->learning_rate << " --embedding-dim " << options->embedding_dim
          << " --part-dim " << options->part_dim << " --dropout " << options->dropout << " --hidden";
      for (int h : options->hidden) cmd << ' ' << h;
      cmd << " --repeats " << a.repeats << " --threads 1";
      std::printf("running: %s\n", cmd.str().c_str());
      std::fflush(stdout);
      FILE* pipe = popen(cmd.str().c_str(), "r");
      if (!pipe) return Fail("cage bench train", "cannot run python3", kExitError);
      std::map<std::string, double> torch;
      char line[1024];
      while (std::fgets(line, sizeof(line), pipe)) {
        std::fputs(("  torch| " + std::string(line)).c_str(), stdout);
        char key[128];
        double value;
        if (std::sscanf(line, "RESULT %127s %lf", key, &value) == 2) torch[key] = value;
      }
      const int rc = pclose(pipe);
      if (rc != 0 || !torch.count("train_seconds")) {
        std::printf("PyTorch reference failed (exit %d): no comparison (is python3-torch installed?)\n", rc);
      } else {
        std::printf("\nvs PyTorch CPU (1 thread), same model, data, batch size and epochs:\n");
        const double scale = double(options->epochs) / torch_epochs;
        std::printf("  training, %d epochs: torch %.3f s%s, CAGE %.3f s -> %.1fx faster (CAGE CPU time %.3f s -> %.1fx)\n",
                    options->epochs, torch["train_seconds"] * scale,
                    scale != 1.0 ? (" (extrapolated from " + std::to_string(torch_epochs) + " epochs)").c_str() : "",
                    train_s, torch["train_seconds"] * scale / train_s, train_cpu,
                    torch.count("train_cpu_seconds") ? torch["train_cpu_seconds"] * scale / train_cpu : 0.0);
        for (size_t n : {size_t{20}, size_t{50}, size_t{500}}) {
          const std::string k = "score_" + std::to_string(n) + "_seconds";
          if (!torch.count(k)) continue;
          std::printf("  scoring %3zu grasps, torch forward on prepared tensors: torch %.1f us, CAGE %.1f us -> %.1fx faster\n", n,
                      1e6 * torch[k], 1e6 * ours_per_request[n], torch[k] / ours_per_request[n]);
          const std::string kf = "score_" + std::to_string(n) + "_from_features_seconds";
          if (torch.count(kf))
            std::printf("  scoring %3zu grasps, both from the walked features:    torch %.1f us, CAGE %.1f us -> %.1fx faster\n", n,
                        1e6 * torch[kf], 1e6 * ours_per_request[n], torch[kf] / ours_per_request[n]);
        }
        if (torch.count("test_map")) std::printf("  torch test MAP(suitable) %.4f\n", torch["test_map"]);
      }
    }
  }
  return kExitOk;
}

}  // namespace

void RegisterTrainBench(CommandGroups& groups) {
  auto args = std::make_shared<BenchArgs>();
  CLI::App* cmd = groups.bench->add_subcommand(
      "train", "Training time (150 epochs, context-aware split of SG14000-R) and scoring time (20/50/500 grasps)");
  cmd->add_option("--data", args->data, "SG14000-R folder")->capture_default_str();
  cmd->add_option("--split-seed", args->seed, "Seed of the context protocol's splits (as cage eval --seed); split 0 is used")->capture_default_str();
  cmd->add_option("--repeats", args->repeats, "Scoring requests per size")->capture_default_str()->check(CLI::Range(1, 100000));
  cmd->add_option("--dump", args->dump, "Write the walked examples as CSV to this folder (for the PyTorch reference)");
  cmd->add_flag("--torch", args->torch, "Also run embeddings/bench/torch_reference.py (needs python3-torch) and print ratios");
  cmd->add_option("--torch-script", args->torch_script, "Path of torch_reference.py");
  cmd->add_option("--torch-epochs", args->torch_epochs,
                  "Epochs for the PyTorch run (0 = same as CAGE; fewer: its time is scaled per epoch)")
      ->capture_default_str();
  AddModelOptions(cmd, &args->model);
  cmd->callback([args, cmd] {
    args->model_seed_given = cmd->count("--seed") > 0;
    ExitWith(RunBench(*args));
  });
}

}  // namespace cage::cli
