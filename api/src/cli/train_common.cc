#include "cli/train_common.h"

#include <sys/resource.h>

#include <filesystem>
#include <iostream>

#include "cage/datasets/sg14000.h"
#include "cli/service_common.h"

namespace cage::cli {

namespace fs = std::filesystem;

// The default SG14000-R folder: ../shared/datasets/sg14000 relative to the repository.
std::string DefaultData() {
#ifdef CAGE_SHARED_DIR
  return std::string(CAGE_SHARED_DIR) + "/datasets/sg14000";
#else
  return "../shared/datasets/sg14000";
#endif
}

StatusOr<std::unique_ptr<kg::TripleStore>> LoadTrainingStore(const std::string& store_path, const std::string& data,
                                                             bool grasp_parts) {
  if (!store_path.empty()) {
    return LoadStore(store_path, false, ", or pass --data DIR");
  }
  auto store = kg::TripleStore::InMemory();
  auto imported = datasets::ImportSg14000(*store, {.dir = data, .assign_grasp_parts = grasp_parts});
  if (!imported.ok()) return imported.status().WithContext("importing SG14000-R from " + data);
  return store;
}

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
  cmd->add_flag("--no-object-descriptor", a->no_object_descriptor, "Do not read object descriptors (the default)");
  cmd->add_option("--object-descriptor", a->object_descriptor,
                  "Read the object's shape descriptor (on | off): with SG14000-R's 32 objects its six numbers name "
                  "the object, and an unseen object's drive the deep part into certainty (docs/results.md)")
      ->capture_default_str()
      ->check(CLI::IsMember({"on", "off"}));
  cmd->add_option("--grasp-dims", a->grasp_dims,
                  "Leading grasp-descriptor entries to use (5 = the grasp's geometry in the SG14000 layout; 0 = all)")
      ->capture_default_str()->check(CLI::Range(0, 100000));
  cmd->add_option("--class-agnostic-head", a->class_agnostic_head,
                  "Score an object class the model never saw with a calibrated logistic regression over task x the "
                  "grasp's invariant site and the object's shape, kept in the model file (on | off; docs/model.md)")
      ->capture_default_str()
      ->check(CLI::IsMember({"on", "off"}));
  cmd->add_option("--invariant-geometry", a->invariant_geometry,
                  "Read the grasp's site in the object's own frame instead of its frame-dependent relative position "
                  "(on | off): mirroring an object's horizontal axes then changes no score")
      ->capture_default_str()
      ->check(CLI::IsMember({"on", "off"}));
  cmd->add_option("--transfer", a->transfer,
                  "Model that transfers to new object classes: off, no-class (class-agnostic grasp-site and shape "
                  "facts, site geometry, semantic crosses, no class) or class-oov (the same, class dropped in half "
                  "the training rows); see docs/results.md")
      ->capture_default_str()
      ->check(CLI::IsMember({"off", "no-class", "class-oov"}));
  cmd->add_option("--add-crosses", a->add_crosses, "Wide crosses to add: names such as task_x_region, or 'semantic'");
}

StatusOr<embeddings::ModelOptions> ToOptions(const ModelArgs& a) {
  embeddings::ModelOptions o;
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
  // The network reads the object descriptor only when asked; the walk collects it for the
  // class-agnostic head, which reads the object's shape from it.
  o.class_agnostic_head = a.class_agnostic_head == "on";
  o.features.object_descriptor = true;
  o.ignore_object_descriptor = a.object_descriptor != "on" || a.no_object_descriptor;
  o.features.grasp_descriptor_dims = a.grasp_dims;
  o.invariant_geometry = a.invariant_geometry == "on";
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

double Accuracy(const Eigen::MatrixXd& p, const embeddings::ExampleSet& set, const std::vector<size_t>& rows) {
  size_t right = 0;
  for (size_t i = 0; i < rows.size(); ++i) {
    Eigen::Index best;
    p.row(static_cast<Eigen::Index>(i)).maxCoeff(&best);
    right += best == set.examples[rows[i]].label + 1;
  }
  return rows.empty() ? 0.0 : double(right) / rows.size();
}

}  // namespace cage::cli
