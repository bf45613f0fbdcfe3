// ModelOptions: the crosses' names and parsing, the ablations, the transfer options,
// Validate and Summary (model.h).
#include "cage/embeddings/model.h"

#include <algorithm>
#include <sstream>
#include <string>

#include "model_internal.h"

namespace cage::embeddings {

const char* CrossName(Cross cross) {
  const size_t i = static_cast<size_t>(cross);
  return i < std::size(kCrossTable) ? kCrossTable[i].name : "unknown";
}

StatusOr<Cross> ParseCross(std::string_view name) {
  std::string names;
  for (const CrossSpec& c : kCrossTable) {
    if (name == c.name) return c.cross;
    names += (names.empty() ? "" : ", ") + std::string(c.name);
  }
  return InvalidArgumentError("unknown cross '" + std::string(name) + "' (" + names + ")");
}

StatusOr<std::vector<Cross>> ParseCrosses(std::string_view list) {
  std::vector<Cross> out;
  if (list == "none") return out;
  size_t start = 0;
  while (start <= list.size()) {
    size_t end = list.find(',', start);
    if (end == std::string_view::npos) end = list.size();
    const std::string_view name = list.substr(start, end - start);
    start = end + 1;
    if (name.empty()) continue;
    if (name == "semantic") {
      for (Cross c : SemanticCrosses()) out.push_back(c);
      continue;
    }
    CAGE_ASSIGN_OR_RETURN(Cross c, ParseCross(name));
    out.push_back(c);
  }
  return out;
}

void ApplyTransfer(ModelOptions* o, bool without_class) {
  o->grasp_semantics = true;
  o->site_geometry = true;
  for (Cross c : SemanticCrosses())
    if (std::find(o->crosses.begin(), o->crosses.end(), c) == o->crosses.end()) o->crosses.push_back(c);
  if (without_class) o->no_class = true;
  else o->class_oov_rate = 0.5;
}

std::vector<Cross> SemanticCrosses() {
  std::vector<Cross> out;
  for (const CrossSpec& c : kCrossTable)
    if (c.semantic) out.push_back(c.cross);
  return out;
}

Status ModelOptions::Validate() const {
  if (embedding_dim < 1 || embedding_dim > 1024) return InvalidArgumentError("embedding_dim must be in [1, 1024]");
  if (part_dim < 1 || part_dim > 1024) return InvalidArgumentError("part_dim must be in [1, 1024]");
  for (int h : hidden)
    if (h < 1 || h > 4096) return InvalidArgumentError("hidden layer widths must be in [1, 4096]");
  if (!(dropout >= 0.0 && dropout < 1.0)) return InvalidArgumentError("dropout must be in [0, 1)");
  if (wide_only && deep_only) return InvalidArgumentError("wide_only and deep_only exclude each other");
  if (features.grasp_descriptor_dims < 0) return InvalidArgumentError("grasp_descriptor_dims must be >= 0 (0 = all)");
  if (epochs < 0 || epochs > 100000) return InvalidArgumentError("epochs must be in [0, 100000]");
  if (min_steps < 0 || min_steps > 10000000) return InvalidArgumentError("min_steps must be in [0, 10000000]");
  if (!(learning_rate > 0.0 && std::isfinite(learning_rate))) return InvalidArgumentError("learning_rate must be > 0");
  if (!(beta1 >= 0.0 && beta1 < 1.0) || !(beta2 >= 0.0 && beta2 < 1.0)) return InvalidArgumentError("Adam betas must be in [0, 1)");
  if (!(epsilon > 0.0)) return InvalidArgumentError("epsilon must be > 0");
  if (batch_size < 1) return InvalidArgumentError("batch_size must be >= 1");
  if (!(weight_decay >= 0.0)) return InvalidArgumentError("weight_decay must be >= 0");
  if (!(oov_rate >= 0.0 && oov_rate < 1.0)) return InvalidArgumentError("oov_rate must be in [0, 1)");
  if (!(class_oov_rate >= 0.0 && class_oov_rate <= 1.0)) return InvalidArgumentError("class_oov_rate must be in [0, 1]");
  if (class_agnostic_head) CAGE_RETURN_IF_ERROR(head.Validate());
  return Status::Ok();
}

namespace {
// Every ablation once: its name (the ModelOptions switch), the evaluation's method name for it,
// another accepted spelling, and the switch.
struct Ablation {
  const char* name;
  const char* method;
  const char* alias;
  bool ModelOptions::*flag;
};
constexpr Ablation kAblations[] = {
    {"wide_only", "wide", "no_deep", &ModelOptions::wide_only},
    {"deep_only", "deep", "no_wide", &ModelOptions::deep_only},
    {"no_state", "no_state", "no_state", &ModelOptions::no_state},
    {"no_task", "no_task", "no_task", &ModelOptions::no_task},
    {"no_part_pooling", "no_pooling", "no_pooling", &ModelOptions::no_part_pooling},
    {"no_dense", "no_dense", "no_dense", &ModelOptions::no_dense},
    {"no_class", "no_class", "no_class", &ModelOptions::no_class},
};
}  // namespace

std::string ModelOptions::Summary() const {
  std::ostringstream s;
  s << "emb " << embedding_dim << ", parts " << part_dim << (pooling == Pooling::kMax ? " max" : " mean") << ", hidden ";
  for (size_t i = 0; i < hidden.size(); ++i) s << (i ? "-" : "") << hidden[i];
  if (hidden.empty()) s << "none";
  s << ", dropout " << dropout << ", crosses ";
  for (size_t i = 0; i < crosses.size(); ++i) s << (i ? "," : "") << CrossName(crosses[i]);
  if (crosses.empty()) s << "none";
  std::string ab;
  for (const Ablation& a : kAblations)
    if (this->*a.flag) {  // appended piecewise: GCC 12 warns (-Wrestrict, falsely) on "" + std::string here
      if (!ab.empty()) ab += ',';
      ab += a.name;
    }
  s << ", ablation " << (ab.empty() ? "none" : ab) << ", dense " << (features.grasp_descriptor ? "grasp" : "")
    << (features.grasp_descriptor && features.grasp_descriptor_dims > 0
            ? "[:" + std::to_string(features.grasp_descriptor_dims) + "]"
            : std::string())
    << (features.object_descriptor ? "+object" : "") << (features.object_esf ? "+esf" : "")
    << (grasp_semantics ? ", grasp semantics" : "") << (site_geometry ? ", site geometry" : "")
    << (invariant_geometry ? ", invariant geometry" : "") << (ignore_object_descriptor ? ", object descriptor not read" : "")
    << (class_agnostic_head ? ", class-agnostic head" : "");
  if (class_oov_rate > 0) s << ", class oov " << class_oov_rate;
  s << ", epochs " << epochs;
  if (min_steps > 0) s << " (>= " << min_steps << " steps)";
  s << ", batch " << batch_size << ", lr " << learning_rate << ", seed " << seed;
  return s.str();
}

Status ApplyAblation(std::string_view ablation, ModelOptions* options) {
  std::string a(ablation);
  std::replace(a.begin(), a.end(), '-', '_');
  if (a == "none" || a == "wd" || a.empty()) return Status::Ok();
  if (a == "no_semantics") {  // the ablations that clear an option
    options->grasp_semantics = false;
    options->site_geometry = false;
    return Status::Ok();
  }
  if (a == "no_head") {  // the network alone, also on a class it never saw
    options->class_agnostic_head = false;
    return Status::Ok();
  }
  for (const Ablation& ab : kAblations) {
    if (a == ab.name || a == ab.method || a == ab.alias) {
      options->*ab.flag = true;
      return Status::Ok();
    }
  }
  return InvalidArgumentError("unknown ablation '" + a +
                              "' (none, wide_only, deep_only, no_state, no_task, no_part_pooling, no_dense, "
                              "no_class, no_semantics, no_head)");
}

}  // namespace cage::embeddings
