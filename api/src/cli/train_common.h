// What `cage train` (cli_train.cc) and `cage bench train` (bench_train.cc) share: the model
// options of the command line, the store they train on, and the figures they print.
#pragma once

#include <CLI/CLI.hpp>
#include <Eigen/Core>
#include <memory>
#include <string>
#include <vector>

#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"

namespace cage::cli {

// The default SG14000-R folder: ../shared/datasets/sg14000 beside the repository.
std::string DefaultData();

// A store from --store (SQLite, read only) or, when that is empty, SG14000-R imported in memory
// from `data` (grasps assigned to parts by geometry when `grasp_parts`).
StatusOr<std::unique_ptr<kg::TripleStore>> LoadTrainingStore(const std::string& store_path, const std::string& data,
                                                             bool grasp_parts);

// The model options of the command line (defaults: ModelOptions's).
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
  std::string object_descriptor = "off";  // on | off (FeatureOptions::object_descriptor)
  std::string invariant_geometry = "on";  // on | off (ModelOptions::invariant_geometry)
  std::string class_agnostic_head = "on";  // on | off (ModelOptions::class_agnostic_head)
  int grasp_dims = embeddings::FeatureOptions{}.grasp_descriptor_dims;
  std::string transfer = "off";  // off | no-class | class-oov (embeddings::ApplyTransfer)
  std::string add_crosses;
};

// --epochs, --seed, --ablation, ... on `cmd`.
void AddModelOptions(CLI::App* cmd, ModelArgs* a);
// The options, validated (kInvalidArgument naming the bad one).
StatusOr<embeddings::ModelOptions> ToOptions(const ModelArgs& a);
// Process CPU time (user + system), seconds.
double CpuSeconds();
// Share of `rows` whose most probable label (row i of `p`) is their label.
double Accuracy(const Eigen::MatrixXd& p, const embeddings::ExampleSet& set, const std::vector<size_t>& rows);

}  // namespace cage::cli
