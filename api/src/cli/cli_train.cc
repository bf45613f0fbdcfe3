// `cage train`: trains the Wide&Deep grasp scorer on every labelled (context, grasp) pair of a
// graph and writes a model file. (`cage bench train` is bench_train.cc.)
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <numeric>

#include "cage/datasets/evaluation.h"
#include "cage/embeddings/model.h"
#include "cli/commands.h"
#include "cli/progress.h"
#include "cli/train_common.h"

namespace cage::cli {
namespace {

namespace fs = std::filesystem;
using embeddings::WideDeepModel;

// ---- cage train ------------------------------------------------------------------------------

struct TrainArgs {
  std::string store, data = DefaultData(), out;
  bool grasp_parts = false;
  ModelArgs model;
};

int RunTrain(const TrainArgs& a) {
  auto options = ToOptions(a.model);
  if (!options.ok()) return Fail("cage train", options.status().ToString(), kExitUsage);
  auto store = LoadTrainingStore(a.store, a.data, a.grasp_parts);
  if (!store.ok()) return Fail("cage train", store.status().ToString(), kExitError);
  auto set = embeddings::ExtractExamples(**store, options->features);
  if (!set.ok()) return Fail("cage train", set.status().ToString(), kExitError);
  if (set->size() == 0) return Fail("cage train", "the graph holds no labelled (context, grasp) pairs (cage:Label nodes)", kExitError);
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
  if (!model.ok()) return Fail("cage train", model.status().ToString(), kExitError);
  auto p = (*model)->Predict(*set);
  if (!p.ok()) return Fail("cage train", p.status().ToString(), kExitError);
  std::vector<size_t> rows(set->size());
  std::iota(rows.begin(), rows.end(), size_t{0});
  const Status saved = (*model)->Save(a.out);
  if (!saved.ok()) return Fail("cage train", saved.ToString(), kExitError);
  std::error_code ec;
  const auto bytes = fs::file_size(a.out, ec);
  std::printf("trained on %zu examples (%zu contexts), %zu parameters, %d epochs in %.2f s\n", summary.examples,
              set->contexts.size(), summary.parameters, summary.epochs, summary.seconds);
  std::printf("  and %.2f s building the vocabularies, %.2f s fitting the class-agnostic head\n", summary.build_seconds,
              summary.head_seconds);
  if (!summary.epoch_loss.empty())
    std::printf("loss %.4f (epoch 1) -> %.4f (epoch %d)\n", summary.epoch_loss.front(), summary.epoch_loss.back(),
                summary.epochs);
  // The evaluation's MAP (datasets::ScoreSplit) with every row on the test side.
  datasets::Split all;
  all.train_rows = all.test_rows = rows;
  all.test_contexts.resize(set->contexts.size());
  std::iota(all.test_contexts.begin(), all.test_contexts.end(), size_t{0});
  std::printf("training accuracy %.4f, training MAP(suitable) %.4f (same data: not a generalisation figure; see cage eval)\n",
              Accuracy(*p, *set, rows), datasets::ScoreSplit(*set, all, datasets::Protocol::kContext, *p).map);
  std::printf("model: %s (%zu bytes)\n", a.out.c_str(), static_cast<size_t>(ec ? 0 : bytes));
  return kExitOk;
}

}  // namespace

void RegisterTrainCommands(CommandGroups& groups) {
  {
    auto args = std::make_shared<TrainArgs>();
    CLI::App* cmd = groups.root->add_subcommand(
        "train", "Train the Wide&Deep grasp scorer on every labelled (context, grasp) pair of a graph");
    cmd->add_option("--store", args->store, "Graph store holding labelled contexts: a SQLite file or a postgresql:// URI");
    cmd->add_option("--data", args->data, "SG14000-R folder to import in memory when no --store is given")
        ->capture_default_str();
    cmd->add_option("--out", args->out, "Model file to write")->required();
    cmd->add_flag("--grasp-parts", args->grasp_parts, "With --data: infer each grasp's part from geometry");
    AddModelOptions(cmd, &args->model);
    cmd->callback([args] { ExitWith(RunTrain(*args)); });
  }
}

}  // namespace cage::cli
