// The evaluation's starting points: the Wide&Deep preset, the candidates of nested selection and
// the VF baseline's features (evaluation.h). Shared by `cage eval` and the Python cage.evaluate.
#include "cage/datasets/evaluation.h"

namespace cage::datasets {

embeddings::ModelOptions EvalPresetModelOptions() {
  embeddings::ModelOptions o;
  o.epochs = 30;
  o.batch_size = 128;
  o.learning_rate = 0.01;
  o.hidden = {64, 32};
  // The product's defaults for a model that meets new objects (docs/results.md, "Objects never
  // seen"): geometry in the object's own frame, and no object descriptor — with 32 objects its
  // six numbers name the object, and an unseen one's drive the deep part into certainty.
  // The walk still collects the descriptor: the class-agnostic head, which scores a class the
  // model never saw, reads the object's shape from it.
  o.invariant_geometry = true;
  o.features.object_descriptor = true;
  o.ignore_object_descriptor = true;
  o.class_agnostic_head = true;
  return o;
}

std::vector<ModelCandidate> TransferCandidates(const embeddings::ModelOptions& preset) {
  embeddings::ModelOptions no_class = preset, class_oov = preset;
  embeddings::ApplyTransfer(&no_class, /*without_class=*/true);
  embeddings::ApplyTransfer(&class_oov, /*without_class=*/false);
  return {{"preset", preset}, {"transfer-no-class", no_class}, {"transfer-class-oov", class_oov}};
}

StatusOr<embeddings::FeatureOptions> VisualBaselineFeatures(std::string_view name) {
  if (name != "grasp" && name != "grasp+object" && name != "all")
    return InvalidArgumentError("VF features: '" + std::string(name) + "' is not grasp, grasp+object or all");
  embeddings::FeatureOptions f;  // what VF's k-NN sees: every visual feature (the paper's VF)
  f.grasp_descriptor_dims = 0;
  f.object_descriptor = name != "grasp";
  f.object_esf = name == "all";
  return f;
}

}  // namespace cage::datasets
