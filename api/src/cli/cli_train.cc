// `cage train`: trains the Wide&Deep grasp scorer on every labelled (context, grasp) pair of a
// graph and writes a model file; `cage bench train`: training and scoring figures on SG14000-R,
// optionally against a PyTorch reference of the same model (embeddings/bench/torch_reference.py).
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <numeric>
#include <random>
#include <set>
#include <sstream>

#include "cage/datasets/metrics.h"
#include "cage/datasets/sg14000.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/triple_store.h"
#include "cli/commands.h"
#include "cli/progress.h"

namespace cage::cli {
namespace {

namespace fs = std::filesystem;
using embeddings::ExampleSet;
using embeddings::ModelOptions;
using embeddings::WideDeepModel;

int Fail(const std::string& command, const std::string& message, int code = kExitError) {
  std::cerr << "cage " << command << ": " << message << "\n";
  return code;
}

// The default SG14000-R folder: ../shared/datasets/sg14000 relative to the repository.
std::string DefaultData() {
#ifdef CAGE_SHARED_DIR
  return std::string(CAGE_SHARED_DIR) + "/datasets/sg14000";
#else
  return "../shared/datasets/sg14000";
#endif
}

// A store from --store (SQLite, read only) or, with --data, SG14000-R imported in memory.
StatusOr<std::unique_ptr<kg::TripleStore>> LoadStore(const std::string& store_path, const std::string& data,
                                                     bool grasp_parts) {
  if (!store_path.empty()) {
    std::error_code ec;
    if (!fs::exists(store_path, ec))
      return NotFoundError("store file '" + store_path + "' does not exist (create one with `cage graph import --store " +
                           store_path + " --sg14000 ../shared/datasets/sg14000`, or pass --data DIR)");
    return kg::TripleStore::Open({.path = store_path, .validate = true, .read_only = true});
  }
  auto store = kg::TripleStore::InMemory();
  auto imported = datasets::ImportSg14000(*store, {.dir = data, .assign_grasp_parts = grasp_parts});
  if (!imported.ok()) return imported.status().WithContext("importing SG14000-R from " + data);
  return store;
}

struct ModelArgs {
  int epochs = 150;
  uint64_t seed = 1;
  std::vector<std::string> ablations;
  int batch_size = 64;
  double learning_rate = 1e-3;
  int embedding_dim = 8;
  int part_dim = 16;
  std::vector<int> hidden = {32, 16};
  double dropout = 0.1;
  std::string pooling = "mean";
  bool esf = false;
  bool no_grasp_descriptor = false;
  bool no_object_descriptor = false;
  int grasp_dims = embeddings::FeatureOptions{}.grasp_descriptor_dims;
  std::string transfer = "off";  // off | no-class | class-oov (embeddings::ApplyTransfer)
  std::string add_crosses;
};

void AddModelOptions(CLI::App* cmd, ModelArgs* a) {
  cmd->add_option("--epochs", a->epochs, "Training epochs")->capture_default_str()->check(CLI::Range(0, 100000));
  cmd->add_option("--seed", a->seed, "Seed of initialisation, shuffling, dropout")->capture_default_str();
  cmd->add_option("--ablation", a->ablations,
                  "none | wide_only | deep_only | no_state | no_task | no_part_pooling | no_dense (repeatable)");
  cmd->add_option("--batch-size", a->batch_size, "Mini-batch size")->capture_default_str()->check(CLI::Range(1, 1 << 20));
  cmd->add_option("--learning-rate", a->learning_rate, "Adam learning rate")->capture_default_str();
  cmd->add_option("--embedding-dim", a->embedding_dim, "Embedding size per categorical feature")->capture_default_str();
  cmd->add_option("--part-dim", a->part_dim, "Part encoder / pooled object embedding size")->capture_default_str();
  cmd->add_option("--hidden", a->hidden, "MLP hidden widths, e.g. --hidden 32 16")->capture_default_str();
  cmd->add_option("--dropout", a->dropout, "Dropout after every hidden layer")->capture_default_str();
  cmd->add_option("--pooling", a->pooling, "Part pooling: mean | max")->capture_default_str()->check(CLI::IsMember({"mean", "max"}));
  cmd->add_flag("--esf", a->esf, "Also use the object's 640-bin ESF descriptor");
  cmd->add_flag("--no-grasp-descriptor", a->no_grasp_descriptor, "Do not read grasp descriptors");
  cmd->add_flag("--no-object-descriptor", a->no_object_descriptor, "Do not read object descriptors");
  cmd->add_option("--grasp-dims", a->grasp_dims,
                  "Leading grasp-descriptor entries to use (5 = the grasp's geometry in the SG14000 layout; 0 = all)")
      ->capture_default_str()->check(CLI::Range(0, 100000));
  cmd->add_option("--transfer", a->transfer,
                  "Model that transfers to new object classes: off, no-class (class-agnostic grasp-site and shape "
                  "facts, site geometry, semantic crosses, no class) or class-oov (the same, class dropped in half "
                  "the training rows); see docs/results.md")
      ->capture_default_str()
      ->check(CLI::IsMember({"off", "no-class", "class-oov"}));
  cmd->add_option("--add-crosses", a->add_crosses, "Wide crosses to add: names such as task_x_region, or 'semantic'");
}

StatusOr<ModelOptions> ToOptions(const ModelArgs& a) {
  ModelOptions o;
  o.epochs = a.epochs;
  o.seed = a.seed;
  o.batch_size = a.batch_size;
  o.learning_rate = a.learning_rate;
  o.embedding_dim = a.embedding_dim;
  o.part_dim = a.part_dim;
  o.hidden = a.hidden;
  o.dropout = a.dropout;
  o.pooling = a.pooling == "max" ? embeddings::Pooling::kMax : embeddings::Pooling::kMean;
  o.features.object_esf = a.esf;
  o.features.grasp_descriptor = !a.no_grasp_descriptor;
  o.features.object_descriptor = !a.no_object_descriptor;
  o.features.grasp_descriptor_dims = a.grasp_dims;
  if (a.transfer != "off") embeddings::ApplyTransfer(&o, a.transfer == "no-class");
  if (!a.add_crosses.empty()) {
    CAGE_ASSIGN_OR_RETURN(auto crosses, embeddings::ParseCrosses(a.add_crosses));
    o.crosses.insert(o.crosses.end(), crosses.begin(), crosses.end());
  }
  for (const std::string& ab : a.ablations) CAGE_RETURN_IF_ERROR(embeddings::ApplyAblation(ab, &o));
  CAGE_RETURN_IF_ERROR(o.Validate());
  return o;
}

double CpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_utime.tv_usec * 1e-6 + u.ru_stime.tv_sec + u.ru_stime.tv_usec * 1e-6;
}

double Accuracy(const Eigen::MatrixXd& p, const ExampleSet& set, const std::vector<size_t>& rows) {
  size_t right = 0;
  for (size_t i = 0; i < rows.size(); ++i) {
    Eigen::Index best;
    p.row(static_cast<Eigen::Index>(i)).maxCoeff(&best);
    right += best == set.examples[rows[i]].label + 1;
  }
  return rows.empty() ? 0.0 : double(right) / rows.size();
}

// Mean average precision of p(suitable) over contexts with at least one suitable grasp, with
// the evaluation's AP (datasets/metrics.h: ties count as one threshold), so `cage train` and
// `cage bench train` report the same metric as `cage eval`.
double SuitableMap(const ExampleSet& set, const std::vector<size_t>& rows, const Eigen::MatrixXd& p) {
  std::map<std::string, std::pair<std::vector<double>, std::vector<bool>>> by_context;
  for (size_t i = 0; i < rows.size(); ++i) {
    auto& [scores, relevant] = by_context[set.examples[rows[i]].context];
    scores.push_back(p(static_cast<Eigen::Index>(i), embeddings::kColSuitable));
    relevant.push_back(set.examples[rows[i]].label == 1);
  }
  double sum = 0;
  int n = 0;
  for (const auto& [ctx, v] : by_context) {
    if (auto ap = datasets::AveragePrecision(v.first, v.second)) {  // nullopt: no suitable grasp
      sum += *ap;
      ++n;
    }
  }
  return n ? sum / n : 0.0;
}

// ---- cage train ------------------------------------------------------------------------------

struct TrainArgs {
  std::string store, data = DefaultData(), out;
  bool grasp_parts = false;
  ModelArgs model;
};

int RunTrain(const TrainArgs& a) {
  auto options = ToOptions(a.model);
  if (!options.ok()) return Fail("train", options.status().ToString(), kExitUsage);
  auto store = LoadStore(a.store, a.data, a.grasp_parts);
  if (!store.ok()) return Fail("train", store.status().ToString());
  auto set = embeddings::ExtractExamples(**store, options->features);
  if (!set.ok()) return Fail("train", set.status().ToString());
  if (set->size() == 0) return Fail("train", "the graph holds no labelled (context, grasp) pairs (cage:Label nodes)");
  std::cerr << "cage train: " << set->size() << " labelled pairs in " << set->contexts.size() << " contexts; "
            << options->Summary() << "\n";
  embeddings::TrainSummary summary;
  auto model = [&] {
    ProgressBar bar("train", static_cast<size_t>(std::max(1, options->epochs)));
    auto m = WideDeepModel::Train(*set, *options, &summary, [&](int epoch, double loss) {
      char note[64];
      std::snprintf(note, sizeof(note), "epoch %d loss %.4f", epoch, loss);
      bar.Update(static_cast<size_t>(epoch), note);
    });
    bar.Finish(summary.epoch_loss.empty() ? "" : "loss " + std::to_string(summary.epoch_loss.back()));
    return m;
  }();
  if (!model.ok()) return Fail("train", model.status().ToString());
  auto p = (*model)->Predict(*set);
  if (!p.ok()) return Fail("train", p.status().ToString());
  std::vector<size_t> rows(set->size());
  std::iota(rows.begin(), rows.end(), size_t{0});
  const Status saved = (*model)->Save(a.out);
  if (!saved.ok()) return Fail("train", saved.ToString());
  std::error_code ec;
  const auto bytes = fs::file_size(a.out, ec);
  std::printf("trained on %zu examples (%zu contexts), %zu parameters, %d epochs in %.2f s\n", summary.examples,
              set->contexts.size(), summary.parameters, summary.epochs, summary.seconds);
  if (!summary.epoch_loss.empty())
    std::printf("loss %.4f (epoch 1) -> %.4f (epoch %d)\n", summary.epoch_loss.front(), summary.epoch_loss.back(),
                summary.epochs);
  std::printf("training accuracy %.4f, training MAP(suitable) %.4f (same data: not a generalisation figure; see cage eval)\n",
              Accuracy(*p, *set, rows), SuitableMap(*set, rows, *p));
  std::printf("model: %s (%zu bytes)\n", a.out.c_str(), static_cast<size_t>(ec ? 0 : bytes));
  return kExitOk;
}

// ---- cage bench train ------------------------------------------------------------------------

struct BenchArgs {
  std::string data = DefaultData();
  uint64_t seed = 1;
  int repeats = 200;
  std::string dump;
  std::string torch_script;
  bool torch = false;
  int torch_epochs = 0;  // 0 = the model's epochs
  ModelArgs model;
};

// 70/30 split of (task, object) instances (the paper's context-aware protocol), seeded.
void ContextAwareSplit(const ExampleSet& set, uint64_t seed, std::vector<size_t>* train, std::vector<size_t>* test) {
  std::set<std::pair<std::string, int>> instances;
  for (const auto& g : set.contexts) instances.insert({g.task, g.object});
  std::vector<std::pair<std::string, int>> list(instances.begin(), instances.end());
  std::mt19937_64 rng(seed);
  std::shuffle(list.begin(), list.end(), rng);
  const std::set<std::pair<std::string, int>> chosen(list.begin(), list.begin() + list.size() * 7 / 10);
  for (const auto& g : set.contexts)
    for (size_t r : g.rows) (chosen.count({g.task, g.object}) ? train : test)->push_back(r);
}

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
  if (!options.ok()) return Fail("bench train", options.status().ToString(), kExitUsage);
  const auto t_import = std::chrono::steady_clock::now();
  auto store = LoadStore("", a.data, false);
  if (!store.ok()) return Fail("bench train", store.status().ToString());
  const double import_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_import).count();
  const auto t_walk = std::chrono::steady_clock::now();
  auto set = embeddings::ExtractExamples(**store, options->features);
  if (!set.ok()) return Fail("bench train", set.status().ToString());
  const double walk_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_walk).count();
  std::vector<size_t> train, test;
  ContextAwareSplit(*set, a.seed, &train, &test);
  std::printf("SG14000-R: %zu labelled pairs, %zu contexts; import %.3f s, graph walk (ExtractExamples) %.3f s\n",
              set->size(), set->contexts.size(), import_s, walk_s);
  std::printf("context-aware split (seed %llu): %zu train rows, %zu test rows\n", static_cast<unsigned long long>(a.seed),
              train.size(), test.size());
  std::printf("model: %s\n", options->Summary().c_str());

  // Training.
  embeddings::TrainSummary summary;
  const double cpu0 = CpuSeconds();
  const auto t0 = std::chrono::steady_clock::now();
  auto model = WideDeepModel::Train(*set, train, *options, &summary);
  const double train_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double train_cpu = CpuSeconds() - cpu0;
  if (!model.ok()) return Fail("bench train", model.status().ToString());
  auto p = (*model)->Predict(*set, test);
  if (!p.ok()) return Fail("bench train", p.status().ToString());
  std::printf("\ntraining, %d epochs: %.3f s wall, %.3f s CPU, %.1f us per example-epoch; loss %.4f -> %.4f; "
              "test MAP(suitable) %.4f, accuracy %.4f\n",
              options->epochs, train_s, train_cpu, 1e6 * train_s / (double(train.size()) * std::max(1, options->epochs)),
              summary.epoch_loss.empty() ? 0.0 : summary.epoch_loss.front(),
              summary.epoch_loss.empty() ? 0.0 : summary.epoch_loss.back(), SuitableMap(*set, test, *p),
              Accuracy(*p, *set, test));

  // Scoring: full Ranker requests (resolution, graph walk, scoring, sorting; no explanation).
  std::shared_ptr<const WideDeepModel> shared(std::move(model).value());
  auto ranker = embeddings::Ranker::FromModel(**store, shared);
  if (!ranker.ok()) return Fail("bench train", ranker.status().ToString());
  std::map<size_t, double> ours_per_request;
  std::printf("\nscoring (Ranker::Rank, stored object, inline candidates, %d requests each):\n", a.repeats);
  for (size_t n : {size_t{20}, size_t{50}, size_t{500}}) {
    const size_t count = std::min(n, embeddings::RequestLimits::kMaxGrasps);
    const auto request = ScoringRequest(*set, set->contexts.front(), count);
    auto warm = (*ranker)->Rank(request);
    if (!warm.ok()) return Fail("bench train", warm.status().ToString());
    const auto ts = std::chrono::steady_clock::now();
    for (int i = 0; i < a.repeats; ++i) {
      auto reply = (*ranker)->Rank(request);
      if (!reply.ok()) return Fail("bench train", reply.status().ToString());
    }
    const double per_request = std::chrono::duration<double>(std::chrono::steady_clock::now() - ts).count() / a.repeats;
    // The model alone (Predict on already-walked rows).
    auto req_set = embeddings::ExamplesFromRequest(**store, request, shared->features());
    if (!req_set.ok()) return Fail("bench train", req_set.status().ToString());
    const auto tm = std::chrono::steady_clock::now();
    for (int i = 0; i < a.repeats; ++i) {
      auto probs = shared->Predict(*req_set);
      if (!probs.ok()) return Fail("bench train", probs.status().ToString());
    }
    const double model_only = std::chrono::duration<double>(std::chrono::steady_clock::now() - tm).count() / a.repeats;
    ours_per_request[n] = model_only;
    std::printf("  %3zu grasps%s: %8.1f us per request, %6.2f us per grasp (model alone, WideDeepModel::Predict on the walked features: %7.1f us)\n",
                n, count < n ? " (capped)" : "", 1e6 * per_request, 1e6 * per_request / count, 1e6 * model_only);
  }

  // PyTorch reference, same architecture, sizes, batch, epochs, data; measured in this run.
  if (a.torch || !a.dump.empty()) {
    const std::string dir = a.dump.empty() ? (fs::temp_directory_path() / "cage_bench_train").string() : a.dump;
    const Status dumped = Dump(*set, train, dir);
    if (!dumped.ok()) return Fail("bench train", dumped.ToString());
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
      if (!pipe) return Fail("bench train", "cannot run python3");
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

void RegisterTrainCommands(CommandGroups& groups) {
  {
    auto args = std::make_shared<TrainArgs>();
    CLI::App* cmd = groups.root->add_subcommand(
        "train", "Train the Wide&Deep grasp scorer on every labelled (context, grasp) pair of a graph");
    cmd->add_option("--store", args->store, "Graph store (SQLite) holding labelled contexts");
    cmd->add_option("--data", args->data, "SG14000-R folder to import in memory when no --store is given")
        ->capture_default_str();
    cmd->add_option("--out", args->out, "Model file to write")->required();
    cmd->add_flag("--grasp-parts", args->grasp_parts, "With --data: infer each grasp's part from geometry");
    AddModelOptions(cmd, &args->model);
    cmd->callback([args] { ExitWith(RunTrain(*args)); });
  }
  {
    auto args = std::make_shared<BenchArgs>();
    CLI::App* cmd = groups.bench->add_subcommand(
        "train", "Training time (150 epochs, context-aware split of SG14000-R) and scoring time (20/50/500 grasps)");
    cmd->add_option("--data", args->data, "SG14000-R folder")->capture_default_str();
    cmd->add_option("--split-seed", args->seed, "Seed of the 70/30 (task, object) split")->capture_default_str();
    cmd->add_option("--repeats", args->repeats, "Scoring requests per size")->capture_default_str()->check(CLI::Range(1, 100000));
    cmd->add_option("--dump", args->dump, "Write the walked examples as CSV to this folder (for the PyTorch reference)");
    cmd->add_flag("--torch", args->torch, "Also run embeddings/bench/torch_reference.py (needs python3-torch) and print ratios");
    cmd->add_option("--torch-script", args->torch_script, "Path of torch_reference.py");
    cmd->add_option("--torch-epochs", args->torch_epochs,
                    "Epochs for the PyTorch run (0 = same as CAGE; fewer: its time is scaled per epoch)")
        ->capture_default_str();
    AddModelOptions(cmd, &args->model);
    cmd->callback([args] { ExitWith(RunBench(*args)); });
  }
}

}  // namespace cage::cli
