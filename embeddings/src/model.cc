#include "cage/embeddings/model.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <numeric>
#include <optional>
#include <random>
#include <sstream>
#include <unordered_map>
#include <xxhash.h>

#include "cage/kg/hash.h"
#include "cage/kg/input.h"
#include "binary_io_internal.h"
#include "network_internal.h"

namespace cage::embeddings {
namespace {

using internal::EncodedBatch;
using internal::ForwardCache;
using internal::IntMat;
using internal::Mat;
using internal::NetShape;
using internal::Network;
constexpr int kFieldCount = internal::kFieldCount;  // as an int: the semantic fields continue it

// The network embeds the first kFieldCount fields; the class-agnostic semantic fields after them
// (kg/grasp_semantics.h) are wide one-hot features, cross members and one-hot deep inputs.
enum SemanticField : int {
  kApproach = kFieldCount, kRegion, kProtrusion, kAlong,  // grasp facts
  kShape, kFootprint, kContainment, kSize,                  // object facts
  kAllFields
};
constexpr int kSemanticCount = kAllFields - kFieldCount;
constexpr int kFirstObjectSemantic = kShape;
constexpr const char* kFieldNames[kAllFields] = {"task",     "state",      "class",     "grasp_affordance",
                                                 "grasp_material", "approach", "region", "protrusion",
                                                 "along",    "shape",      "footprint", "containment", "size"};

// Which fields a cross combines.
std::pair<int, int> CrossFields(Cross c) {
  switch (c) {
    case Cross::kTaskXRegion: return {internal::kTask, kRegion};
    case Cross::kTaskXApproach: return {internal::kTask, kApproach};
    case Cross::kTaskXProtrusion: return {internal::kTask, kProtrusion};
    case Cross::kTaskXAlong: return {internal::kTask, kAlong};
    case Cross::kStateXRegion: return {internal::kState, kRegion};
    case Cross::kStateXApproach: return {internal::kState, kApproach};
    case Cross::kStateXProtrusion: return {internal::kState, kProtrusion};
    case Cross::kShapeXApproach: return {kShape, kApproach};
    case Cross::kShapeXRegion: return {kShape, kRegion};
    case Cross::kContainmentXRegion: return {kContainment, kRegion};
    case Cross::kTaskXShape: return {internal::kTask, kShape};
    case Cross::kTaskXContainment: return {internal::kTask, kContainment};
    case Cross::kTaskXFootprint: return {internal::kTask, kFootprint};
    case Cross::kApproachXRegion: return {kApproach, kRegion};
    case Cross::kTaskXGraspAffordance: return {internal::kTask, internal::kGraspAffordance};
    case Cross::kStateXGraspAffordance: return {internal::kState, internal::kGraspAffordance};
    case Cross::kTaskXClass: return {internal::kTask, internal::kClass};
    case Cross::kTaskXState: return {internal::kTask, internal::kState};
    case Cross::kTaskXGraspMaterial: return {internal::kTask, internal::kGraspMaterial};
    case Cross::kClassXGraspAffordance: return {internal::kClass, internal::kGraspAffordance};
  }
  return {0, 0};
}
constexpr Cross kAllCrosses[] = {
    Cross::kTaskXGraspAffordance, Cross::kStateXGraspAffordance, Cross::kTaskXClass,       Cross::kTaskXState,
    Cross::kTaskXGraspMaterial,   Cross::kClassXGraspAffordance, Cross::kTaskXRegion,      Cross::kTaskXApproach,
    Cross::kTaskXProtrusion,      Cross::kTaskXAlong,            Cross::kStateXRegion,     Cross::kStateXApproach,
    Cross::kStateXProtrusion,     Cross::kShapeXApproach,        Cross::kShapeXRegion,     Cross::kContainmentXRegion,
    Cross::kTaskXShape,           Cross::kTaskXContainment,      Cross::kTaskXFootprint,   Cross::kApproachXRegion};
constexpr Cross kLastCross = Cross::kApproachXRegion;

// A vocabulary: id 0 is the out-of-vocabulary entry, known values from 1.
struct Vocab {
  std::vector<std::string> values{"<oov>"};
  std::unordered_map<std::string, int> index;
  int Id(const std::string& v) const {
    auto it = index.find(v);
    return it == index.end() ? 0 : it->second;
  }
  void Add(const std::string& v) {
    if (index.emplace(v, static_cast<int>(values.size())).second) values.push_back(v);
  }
  int size() const { return static_cast<int>(values.size()); }
};

// Which vocabulary each field uses (affordance and material are shared with the parts).
enum VocabIndex : int {
  kVTask = 0, kVState, kVClass, kVAffordance, kVMaterial,
  kVApproach, kVRegion, kVProtrusion, kVAlong, kVShape, kVFootprint, kVContainment, kVSize, kVocabCount
};
constexpr int kFieldVocab[kAllFields] = {kVTask,   kVState,   kVClass,      kVAffordance, kVMaterial,
                                         kVApproach, kVRegion, kVProtrusion, kVAlong,      kVShape,
                                         kVFootprint, kVContainment, kVSize};

// The semantic values of a row, in SemanticField order.
void SemanticValues(const ObjectFeatures& o, const GraspFeatures& g, const std::string** out) {
  out[kApproach - kFieldCount] = &g.approach;
  out[kRegion - kFieldCount] = &g.region;
  out[kProtrusion - kFieldCount] = &g.protrusion;
  out[kAlong - kFieldCount] = &g.along;
  out[kShape - kFieldCount] = &o.upright;
  out[kFootprint - kFieldCount] = &o.footprint;
  out[kContainment - kFieldCount] = &o.containment;
  out[kSize - kFieldCount] = &o.size;
}

// One wide group: a field's one-hot or a cross's one-hot, at rows [offset, offset + size).
struct WideGroup {
  int field = -1;     // >= 0: a field
  int cross = -1;     // >= 0: index into active crosses
  int offset = 0, size = 0;
};

uint64_t PairKey(int a, int b) { return (static_cast<uint64_t>(static_cast<uint32_t>(a)) << 32) | static_cast<uint32_t>(b); }

// Standardisation of one dense block.
// The grasp descriptor's first entries in the SG14000 layout: the relative position (x3).
constexpr int kRelativePositionDims = 3;
// Standardised dense inputs are clipped to this many standard deviations of the training data.
constexpr float kDenseClip = 3.0f;

struct Standardizer {
  std::vector<float> mean, inv_std;
  int dim() const { return static_cast<int>(mean.size()); }
  // Standardised copy into `out` (dim floats); missing / non-finite values -> 0 (the mean).
  void Apply(const std::vector<float>& x, float* out) const {
    if (static_cast<int>(x.size()) != dim()) {
      std::fill(out, out + dim(), 0.0f);
      return;
    }
    // Non-finite = missing (0, the training mean). The clamp to kDenseClip standard deviations
    // keeps a value far outside the training data (a perceived mug's proportions, which no
    // SG14000 object has) from driving the deep part's relus linearly into a certain answer:
    // beyond the clip the network sees "as far as anything it was trained on", and the reply
    // says the input was unfamiliar. It also keeps an absurd but finite input (3e38) from
    // overflowing the forward pass into NaN.
    constexpr float kLimit = kDenseClip;
    for (int j = 0; j < dim(); ++j)
      out[j] = std::isfinite(x[j]) ? std::clamp((x[j] - mean[j]) * inv_std[j], -kLimit, kLimit) : 0.0f;
  }
};

// std::stable_sort without its temporary buffer: insertion sort, for the few wide terms and
// parts of one explanation.
template <typename T, typename Less>
void StableSortSmall(std::vector<T>& v, Less less) {
  for (size_t i = 1; i < v.size(); ++i)
    for (size_t j = i; j > 0 && less(v[j], v[j - 1]); --j) std::swap(v[j], v[j - 1]);
}

// What StableSortSmall(v, less) then v.resize(m) leaves, without sorting the rest: the m first
// in `less` order, ties in their order in v (a wide explanation keeps 3 of ~20 terms).
template <typename T, typename Less>
void StableTopSmall(std::vector<T>& v, size_t m, Less less) {
  size_t kept = 0;  // v[0, kept) holds the best so far, in order; kept <= i
  for (size_t i = 0; i < v.size() && m > 0; ++i) {
    const T x = v[i];
    size_t j = kept;
    while (j > 0 && less(x, v[j - 1])) --j;  // after every one it does not beat
    if (j >= m) continue;
    for (size_t k = std::min(kept, m - 1); k > j; --k) v[k] = v[k - 1];
    v[j] = x;
    kept = std::min(kept + 1, m);
  }
  v.resize(std::min(kept, v.size()));
}

bool AllFinite(const std::vector<float>& v) {
  return std::all_of(v.begin(), v.end(), [](float x) { return std::isfinite(x); });
}

// A loaded model's weights are finite, yet large ones can still overflow a forward pass (a
// fuzzed model file did): such a score is refused, never returned. `rows[i]` is the set row of
// output row i. kDataLoss: the model file is unusable.
Status RequireFiniteScores(const Mat<float>& m, std::span<const size_t> rows, const char* what) {
  if (m.allFinite()) return Status::Ok();
  Eigen::Index i = 0;
  while (i + 1 < m.rows() && m.row(i).allFinite()) ++i;
  return DataLossError(std::string("the model's weights overflow: its ") + what + " for example row " +
                       std::to_string(rows[static_cast<size_t>(i)]) + " are not finite (the model file is unusable)");
}

// The model file's checksum: FNV-1a 64-bit as kg/hash.h defines it (one definition).
uint64_t Fnv1a(std::string_view bytes) { return Fnv1a64(bytes); }

using Writer = internal::BinaryWriter;
using Reader = internal::BinaryReader;

constexpr char kMagic[8] = {'C', 'A', 'G', 'E', 'W', 'D', 'M', '\n'};
// 2: grasp_descriptor_dims; 3: grasp semantics, no_class, class_oov_rate; 4: a class-agnostic head
// after the weights. A model without a head is written as version 3, byte for byte as before.
constexpr uint32_t kFormatVersion = 4;
constexpr uint32_t kFormatWithoutHead = 3;

}  // namespace

const char* CrossName(Cross cross) {
  switch (cross) {
    case Cross::kTaskXGraspAffordance: return "task_x_grasp_affordance";
    case Cross::kStateXGraspAffordance: return "state_x_grasp_affordance";
    case Cross::kTaskXClass: return "task_x_class";
    case Cross::kTaskXState: return "task_x_state";
    case Cross::kTaskXGraspMaterial: return "task_x_grasp_material";
    case Cross::kClassXGraspAffordance: return "class_x_grasp_affordance";
    case Cross::kTaskXRegion: return "task_x_region";
    case Cross::kTaskXApproach: return "task_x_approach";
    case Cross::kTaskXProtrusion: return "task_x_protrusion";
    case Cross::kTaskXAlong: return "task_x_along";
    case Cross::kStateXRegion: return "state_x_region";
    case Cross::kStateXApproach: return "state_x_approach";
    case Cross::kStateXProtrusion: return "state_x_protrusion";
    case Cross::kShapeXApproach: return "shape_x_approach";
    case Cross::kShapeXRegion: return "shape_x_region";
    case Cross::kContainmentXRegion: return "containment_x_region";
    case Cross::kTaskXShape: return "task_x_shape";
    case Cross::kTaskXContainment: return "task_x_containment";
    case Cross::kTaskXFootprint: return "task_x_footprint";
    case Cross::kApproachXRegion: return "approach_x_region";
  }
  return "unknown";
}

StatusOr<Cross> ParseCross(std::string_view name) {
  std::string names;
  for (Cross c : kAllCrosses) {
    if (name == CrossName(c)) return c;
    names += (names.empty() ? "" : ", ") + std::string(CrossName(c));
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
  return {Cross::kTaskXRegion,    Cross::kTaskXApproach,   Cross::kTaskXProtrusion, Cross::kTaskXAlong,
          Cross::kStateXRegion,   Cross::kStateXApproach,  Cross::kShapeXApproach,  Cross::kShapeXRegion,
          Cross::kContainmentXRegion, Cross::kApproachXRegion};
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

std::string TrainSummary::ToString() const {
  std::ostringstream s;
  s << "trained on " << examples << " examples, " << parameters << " parameters, " << epochs << " epochs in "
    << seconds << " s\n";
  if (!epoch_loss.empty())
    s << "loss: first epoch " << epoch_loss.front() << ", last epoch " << epoch_loss.back() << "\n";
  return s.str();
}

// ---------------------------------------------------------------------------------------------

class WideDeepModel::Impl {
 public:
  ModelOptions options;
  Vocab vocabs[kVocabCount];
  std::vector<Cross> crosses;                               // active crosses
  std::vector<std::unordered_map<uint64_t, int>> cross_ids;  // per active cross: pair -> 1..
  std::vector<std::vector<uint64_t>> cross_pairs;            // per active cross, id-1 -> pair
  std::vector<WideGroup> groups;
  // Every wide slot's name (WideFeatureName), made once when the groups are: an explanation's
  // wide terms are views into it. Slot s is wide_names[wide_name_offsets[s], [s + 1]).
  std::string wide_names;
  std::vector<uint32_t> wide_name_offsets;
  Standardizer grasp_std, object_std, site_std;
  Network<float> net;
  // Fit continues from the current weights instead of fresh ones (ContinueTraining).
  bool warm_start = false;
  std::optional<ClassAgnosticHead> head;  // ModelOptions::class_agnostic_head

  // The class-agnostic head scores the row: its class is one the model never saw.
  bool Unfamiliar(const ExampleSet& set, size_t row) const {
    return head && !head->Fitted(set.object_of(row).object_class);
  }
  // p(suitable) of an unfamiliar row from the head; the network's p(neutral) : p(not suitable)
  // shares the rest. Returns the network's p(suitable).
  template <typename Row>
  double ComposeHead(const ExampleSet& set, size_t row, Row&& p) const {
    const double network = p(kColSuitable);
    const double suitable = head->Suitable(set, row);
    const double rest = double(p(kColNeutral)) + double(p(kColNotSuitable));
    const double share = rest > 0 ? (1.0 - suitable) / rest : 0.0;
    p(kColNeutral) = rest > 0 ? static_cast<std::decay_t<decltype(p(0))>>(p(kColNeutral) * share) : 0;
    p(kColNotSuitable) = rest > 0 ? static_cast<std::decay_t<decltype(p(0))>>(p(kColNotSuitable) * share)
                                  : static_cast<std::decay_t<decltype(p(0))>>(1.0 - suitable);
    p(kColSuitable) = static_cast<std::decay_t<decltype(p(0))>>(suitable);
    return network;
  }

  bool FieldUsed(int f) const {
    if (f == internal::kTask) return !options.no_task;
    if (f == internal::kState) return !options.no_state;
    if (f == internal::kClass) return !options.no_class;
    if (f >= kFieldCount) return options.grasp_semantics;
    return true;
  }
  // One-hot deep inputs of the semantic fields: grasp fields after the grasp descriptor,
  // object fields after the object descriptor (one column per vocabulary entry, OOV included).
  bool SemanticDeep() const { return options.grasp_semantics && !options.wide_only; }
  int SemanticColumns(bool grasp) const {
    if (!SemanticDeep()) return 0;
    int n = 0;
    for (int f = grasp ? kFieldCount : kFirstObjectSemantic; f < (grasp ? kFirstObjectSemantic : kAllFields); ++f)
      n += vocabs[kFieldVocab[f]].size();
    return n;
  }
  // Writes the one-hot columns of `ids` (semantic ids in SemanticField order) into `out`.
  void SemanticOneHot(const int* sem_ids, bool grasp, float* out) const {
    int offset = 0;
    for (int f = grasp ? kFieldCount : kFirstObjectSemantic; f < (grasp ? kFirstObjectSemantic : kAllFields); ++f) {
      const int size = vocabs[kFieldVocab[f]].size();
      std::fill(out + offset, out + offset + size, 0.0f);
      out[offset + sem_ids[f - kFieldCount]] = 1.0f;
      offset += size;
    }
  }

  // Builds vocabulary, crosses, wide groups and standardisation from the training rows.
  Status Build(const ExampleSet& set, std::span<const size_t> rows) {
    for (size_t r : rows) {
      const Example& e = set.examples[r];
      vocabs[kVTask].Add(e.task);
      vocabs[kVState].Add(e.state);
      const ObjectFeatures& o = set.objects[e.object];
      const GraspFeatures& g = set.grasps[e.grasp];
      vocabs[kVClass].Add(o.object_class);
      vocabs[kVAffordance].Add(g.affordance);
      vocabs[kVMaterial].Add(g.material);
      if (options.grasp_semantics) {
        const std::string* sem[kSemanticCount];
        SemanticValues(o, g, sem);
        for (int f = kFieldCount; f < kAllFields; ++f) vocabs[kFieldVocab[f]].Add(*sem[f - kFieldCount]);
      }
      for (const PartFeature& p : o.parts) {
        vocabs[kVAffordance].Add(p.affordance);
        vocabs[kVMaterial].Add(p.material);
      }
    }
    for (Cross c : options.crosses) {
      auto [a, b] = CrossFields(c);
      if (!FieldUsed(a) || !FieldUsed(b)) continue;
      if (std::find(crosses.begin(), crosses.end(), c) != crosses.end()) continue;
      crosses.push_back(c);
    }
    cross_ids.assign(crosses.size(), {});
    cross_pairs.assign(crosses.size(), {});
    for (size_t r : rows) {
      int cat[kAllFields];
      Categorical(set, r, cat, nullptr);
      for (size_t c = 0; c < crosses.size(); ++c) {
        auto [a, b] = CrossFields(crosses[c]);
        const uint64_t key = PairKey(cat[a], cat[b]);
        if (cross_ids[c].emplace(key, static_cast<int>(cross_pairs[c].size()) + 1).second) cross_pairs[c].push_back(key);
      }
    }
    BuildGroups();

    // Dense dimensions and statistics (training rows only).
    // block 0: grasp descriptor, 1: object descriptor, 2: grasp site geometry.
    auto block = [&](int which, size_t r) -> const std::vector<float>& {
      return which == 0 ? set.grasp_of(r).dense : which == 1 ? set.object_of(r).dense : set.grasp_of(r).site;
    };
    auto stats = [&](int which, Standardizer* st) -> Status {
      static const char* kBlock[] = {"grasp descriptors", "object descriptors", "grasp site geometries"};
      int dim = -1;
      for (size_t r : rows) {
        const std::vector<float>& v = block(which, r);
        if (v.empty()) continue;
        if (dim < 0) dim = static_cast<int>(v.size());
        if (static_cast<int>(v.size()) != dim)
          return InvalidArgumentError(std::string(kBlock[which]) + " of different sizes (" + std::to_string(dim) +
                                      " and " + std::to_string(v.size()) + ")");
      }
      if (dim <= 0 || options.no_dense || options.wide_only) return Status::Ok();
      std::vector<double> sum(dim, 0.0), sq(dim, 0.0), count(dim, 0.0);
      for (size_t r : rows) {
        const std::vector<float>& v = block(which, r);
        if (v.empty()) continue;
        for (int j = 0; j < dim; ++j)
          if (std::isfinite(v[j])) {
            sum[j] += v[j];
            sq[j] += double(v[j]) * v[j];
            count[j] += 1;
          }
      }
      st->mean.assign(dim, 0.0f);
      st->inv_std.assign(dim, 1.0f);
      for (int j = 0; j < dim; ++j) {
        if (count[j] == 0) continue;
        const double m = sum[j] / count[j];
        const double var = std::max(0.0, sq[j] / count[j] - m * m);
        st->mean[j] = static_cast<float>(m);
        st->inv_std[j] = var > 1e-12 ? static_cast<float>(1.0 / std::sqrt(var)) : 1.0f;
      }
      return Status::Ok();
    };
    CAGE_RETURN_IF_ERROR(stats(0, &grasp_std));
    CAGE_RETURN_IF_ERROR(stats(1, &object_std));
    if (options.site_geometry) CAGE_RETURN_IF_ERROR(stats(2, &site_std));
    if (options.invariant_geometry)  // the relative position reads as 0 whatever its value
      for (int j = 0; j < std::min(kRelativePositionDims, grasp_std.dim()); ++j) grasp_std.mean[j] = 0, grasp_std.inv_std[j] = 0;
    if (options.ignore_object_descriptor)  // the network reads 0 for it; the head reads it
      std::fill(object_std.mean.begin(), object_std.mean.end(), 0.0f),
          std::fill(object_std.inv_std.begin(), object_std.inv_std.end(), 0.0f);
    return Status::Ok();
  }

  void BuildGroups() {
    groups.clear();
    int offset = 0;
    static constexpr int kWideFields[] = {internal::kTask, internal::kClass, internal::kState,
                                          internal::kGraspAffordance, internal::kGraspMaterial,
                                          kApproach, kRegion, kProtrusion, kAlong,
                                          kShape, kFootprint, kContainment, kSize};
    for (int f : kWideFields) {
      if (!FieldUsed(f)) continue;
      WideGroup g;
      g.field = f;
      g.offset = offset;
      g.size = vocabs[kFieldVocab[f]].size();
      offset += g.size;
      groups.push_back(g);
    }
    for (size_t c = 0; c < crosses.size(); ++c) {
      WideGroup g;
      g.cross = static_cast<int>(c);
      g.offset = offset;
      g.size = static_cast<int>(cross_pairs[c].size()) + 1;
      offset += g.size;
      groups.push_back(g);
    }
    wide_names.clear();
    wide_name_offsets.assign(1, 0);
    for (const WideGroup& g : groups)
      for (int slot = 0; slot < g.size; ++slot) {
        wide_names += WideFeatureName(g, slot);
        wide_name_offsets.push_back(static_cast<uint32_t>(wide_names.size()));
      }
  }
  std::string_view WideName(int slot) const {
    return std::string_view(wide_names).substr(wide_name_offsets[slot], wide_name_offsets[slot + 1] - wide_name_offsets[slot]);
  }

  NetShape Shape() const {
    NetShape s;
    for (int f = 0; f < kFieldCount; ++f) {
      s.vocab[f] = vocabs[kFieldVocab[f]].size();
      s.use_field[f] = FieldUsed(f);
    }
    s.wide_slots = groups.empty() ? 0 : groups.back().offset + groups.back().size;
    s.wide_terms = static_cast<int>(groups.size());
    s.embedding_dim = options.embedding_dim;
    s.part_dim = options.part_dim;
    s.grasp_dense = grasp_std.dim() + site_std.dim() + SemanticColumns(true);
    s.object_dense = object_std.dim() + SemanticColumns(false);
    s.hidden = options.hidden;
    s.use_wide = !options.deep_only;
    s.use_deep = !options.wide_only;
    s.use_parts = !options.no_part_pooling;
    s.max_pool = options.pooling == Pooling::kMax;
    s.dropout = options.dropout;
    return s;
  }

  // The rows of a batch mostly repeat their neighbours' values (a rank request has one task,
  // state and object): Encode remembers the last lookup per field and per cross.
  struct LookupCache {
    explicit LookupCache(size_t crosses) : cross_key(crosses, ~uint64_t{0}), cross_id(crosses, 0) {}
    std::string value[kAllFields];
    int id[kAllFields] = {-1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1};
    std::vector<uint64_t> cross_key;
    std::vector<int> cross_id;
  };

  // Vocabulary ids of a row's categorical fields (kAllFields: the network's, then the semantic
  // ones); OOV features are named into `oov` (may be null). With a cache, a value equal to the
  // previous row's is not looked up again.
  void Categorical(const ExampleSet& set, size_t r, int* cat, std::vector<std::string>* oov,
                   LookupCache* cache = nullptr) const {
    const Example& e = set.examples[r];
    const ObjectFeatures& o = set.objects[e.object];
    const GraspFeatures& g = set.grasps[e.grasp];
    const std::string* values[kAllFields] = {&e.task, &e.state, &o.object_class, &g.affordance, &g.material};
    SemanticValues(o, g, values + kFieldCount);
    for (int f = 0; f < kAllFields; ++f) {
      if (!cache) {
        cat[f] = vocabs[kFieldVocab[f]].Id(*values[f]);
      } else {
        if (cache->id[f] < 0 || *values[f] != cache->value[f]) {
          cache->value[f] = *values[f];
          cache->id[f] = vocabs[kFieldVocab[f]].Id(*values[f]);
        }
        cat[f] = cache->id[f];
      }
      if (cat[f] == 0 && oov && FieldUsed(f)) oov->push_back(std::string(kFieldNames[f]) + "=" + *values[f]);
      if (!FieldUsed(f)) cat[f] = 0;  // an unused field never reaches a cross
    }
  }

  void WideIds(const int* cat, int* out, LookupCache* cache = nullptr) const {
    for (size_t k = 0; k < groups.size(); ++k) {
      const WideGroup& g = groups[k];
      if (g.field >= 0) {
        out[k] = g.offset + cat[g.field];
      } else {
        auto [a, b] = CrossFields(crosses[g.cross]);
        int id = 0;
        if (cat[a] != 0 && cat[b] != 0) {
          const uint64_t key = PairKey(cat[a], cat[b]);
          if (cache && cache->cross_key[g.cross] == key) {
            id = cache->cross_id[g.cross];
          } else {
            auto it = cross_ids[g.cross].find(key);
            if (it != cross_ids[g.cross].end()) id = it->second;
            if (cache) {
              cache->cross_key[g.cross] = key;
              cache->cross_id[g.cross] = id;
            }
          }
        }
        out[k] = g.offset + id;
      }
    }
  }

  std::string WideFeatureName(const WideGroup& g, int slot_in_group) const {
    if (g.field >= 0) {
      const Vocab& v = vocabs[kFieldVocab[g.field]];
      return std::string(kFieldNames[g.field]) + "=" + (slot_in_group == 0 ? "<oov>" : v.values[slot_in_group]);
    }
    auto [a, b] = CrossFields(crosses[g.cross]);
    std::string name = std::string(kFieldNames[a]) + "×" + kFieldNames[b] + "=";
    if (slot_in_group == 0) return name + "<unseen pair>";
    const uint64_t key = cross_pairs[g.cross][slot_in_group - 1];
    // A model file's pair outside the vocabulary can never match a row (ids are in range).
    auto label = [](const Vocab& v, uint64_t id) {
      if (id >= v.values.size()) return std::string("<not in the vocabulary>");
      return v.values[id].empty() ? std::string("none") : v.values[id];
    };
    return name + label(vocabs[kFieldVocab[a]], key >> 32) + "×" + label(vocabs[kFieldVocab[b]], key & 0xffffffffu);
  }

  // Encodes `rows` into a batch (no randomness). An object's part list can be overridden
  // (leave-one-part-out) via `drop_part` (index into the row's object parts; -1 = none).
  Status Encode(const ExampleSet& set, std::span<const size_t> rows, EncodedBatch<float>* b, int drop_part = -1) const {
    const Eigen::Index n = static_cast<Eigen::Index>(rows.size());
    const int K = static_cast<int>(groups.size());
    b->cat.resize(n, kFieldCount);
    b->sem.resize(n, kSemanticCount);
    b->wide.resize(n, K);
    b->object.assign(n, 0);
    b->labels.assign(n, 0);
    b->part_offsets.assign(1, 0);
    const int grasp_semantic = SemanticColumns(true), object_semantic = SemanticColumns(false);
    b->grasp_dense.resize(n, grasp_std.dim() + site_std.dim() + grasp_semantic);
    std::vector<int> object_first_row;
    std::vector<int> local(set.objects.size(), -1), order;
    LookupCache lookups(crosses.size());
    for (Eigen::Index i = 0; i < n; ++i) {
      const size_t r = rows[i];
      if (r >= set.examples.size()) return InvalidArgumentError("row " + std::to_string(r) + " out of range");
      const Example& e = set.examples[r];
      if (e.object < 0 || e.object >= static_cast<int>(set.objects.size()) || e.grasp < 0 ||
          e.grasp >= static_cast<int>(set.grasps.size()))
        return InvalidArgumentError("row " + std::to_string(r) + ": object or grasp index out of range");
      int ids[kAllFields];
      Categorical(set, r, ids, nullptr, &lookups);
      for (int f = 0; f < kFieldCount; ++f) b->cat(i, f) = ids[f];
      for (int f = kFieldCount; f < kAllFields; ++f) b->sem(i, f - kFieldCount) = ids[f];
      WideIds(ids, b->wide.row(i).data(), &lookups);
      b->labels[i] = std::clamp(e.label, -1, 1) + 1;
      if (local[e.object] < 0) {
        local[e.object] = static_cast<int>(order.size());
        order.push_back(e.object);
        object_first_row.push_back(static_cast<int>(i));
      }
      b->object[i] = local[e.object];
      if (grasp_std.dim() > 0) {
        const std::vector<float>& v = set.grasps[e.grasp].dense;
        if (!v.empty() && static_cast<int>(v.size()) != grasp_std.dim())
          return InvalidArgumentError("grasp " + set.grasps[e.grasp].grasp + ": descriptor has " + std::to_string(v.size()) +
                                      " values, the model expects " + std::to_string(grasp_std.dim()));
        grasp_std.Apply(v, b->grasp_dense.row(i).data());
      }
      if (site_std.dim() > 0) {
        const std::vector<float>& v = set.grasps[e.grasp].site;  // missing or another size: the mean
        site_std.Apply(v, b->grasp_dense.row(i).data() + grasp_std.dim());
      }
      if (grasp_semantic > 0)
        SemanticOneHot(ids + kFieldCount, true, b->grasp_dense.row(i).data() + grasp_std.dim() + site_std.dim());
    }
    const Eigen::Index U = static_cast<Eigen::Index>(order.size());
    b->object_dense.resize(U, object_std.dim() + object_semantic);
    std::vector<std::pair<int, int>> parts;
    for (Eigen::Index u = 0; u < U; ++u) {
      const ObjectFeatures& o = set.objects[order[u]];
      for (size_t j = 0; j < o.parts.size(); ++j) {
        if (static_cast<int>(j) == drop_part) continue;
        parts.emplace_back(vocabs[kVAffordance].Id(o.parts[j].affordance), vocabs[kVMaterial].Id(o.parts[j].material));
      }
      b->part_offsets.push_back(static_cast<int>(parts.size()));
      if (object_std.dim() > 0) {
        if (!o.dense.empty() && static_cast<int>(o.dense.size()) != object_std.dim())
          return InvalidArgumentError("object " + o.object + ": descriptor has " + std::to_string(o.dense.size()) +
                                      " values, the model expects " + std::to_string(object_std.dim()));
        object_std.Apply(o.dense, b->object_dense.row(u).data());
      }
      if (object_semantic > 0) {
        int sem_ids[kSemanticCount];
        for (int f = 0; f < kSemanticCount; ++f) sem_ids[f] = b->sem(object_first_row[u], f);
        SemanticOneHot(sem_ids, false, b->object_dense.row(u).data() + object_std.dim());
      }
    }
    b->parts.resize(static_cast<Eigen::Index>(parts.size()), 2);
    for (size_t p = 0; p < parts.size(); ++p) {
      b->parts(p, 0) = parts[p].first;
      b->parts(p, 1) = parts[p].second;
    }
    return Status::Ok();
  }

  StatusOr<Eigen::MatrixXd> Predict(const ExampleSet& set, std::span<const size_t> rows) const {
    Eigen::MatrixXd out(static_cast<Eigen::Index>(rows.size()), 3);
    constexpr size_t kChunk = 4096;
    // Per-thread working memory: a model serving requests scores without allocating.
    thread_local EncodedBatch<float> batch;
    thread_local Network<float>::Scratch scratch;
    thread_local Mat<float> probs;
    for (size_t start = 0; start < rows.size(); start += kChunk) {
      const size_t len = std::min(kChunk, rows.size() - start);
      CAGE_RETURN_IF_ERROR(Encode(set, rows.subspan(start, len), &batch));
      net.Infer(batch, &probs, nullptr, nullptr, &scratch);
      CAGE_RETURN_IF_ERROR(RequireFiniteScores(probs, rows.subspan(start, len), "probabilities"));
      out.middleRows(static_cast<Eigen::Index>(start), static_cast<Eigen::Index>(len)) = probs.cast<double>();
      if (head)
        for (size_t i = start; i < start + len; ++i)
          if (Unfamiliar(set, rows[i])) ComposeHead(set, rows[i], out.row(static_cast<Eigen::Index>(i)));
    }
    return out;
  }

  StatusOr<ScoredBatch> Score(const ExampleSet& set, std::span<const size_t> rows) const;
  Status Explain(const ExampleSet& set, const ScoredBatch::Impl& scored, std::span<const size_t> rows,
                 std::span<const Eigen::Index> positions, size_t max_wide_terms,
                 std::vector<ScoreBreakdown>* out) const;
  void ExplainByHead(const ExampleSet& set, std::span<const size_t> rows, size_t max_wide_terms,
                     std::vector<ScoreBreakdown>* out) const;
  Status Fit(const ExampleSet& set, std::span<const size_t> rows, TrainSummary* summary, const EpochCallback& on_epoch);
  void Serialize(Writer& w) const;
  Status Deserialize(Reader& r, uint32_t version);
};

Status WideDeepModel::Impl::Fit(const ExampleSet& set, std::span<const size_t> rows, TrainSummary* summary,
                                const EpochCallback& on_epoch) {
  const auto start = std::chrono::steady_clock::now();
  std::mt19937_64 rng(options.seed);
  if (!warm_start) net.Init(Shape(), rng);
  const size_t N = rows.size();

  // Encode every training row once; batches gather from these.
  EncodedBatch<float> all;
  CAGE_RETURN_IF_ERROR(Encode(set, rows, &all));
  // Per training row: its object's row in `all`'s unique-object arrays.
  const Eigen::Index U_all = all.objects();
  const int K = static_cast<int>(groups.size());

  std::vector<Mat<float>> grads(net.params.size()), m(net.params.size()), v(net.params.size());
  for (size_t i = 0; i < net.params.size(); ++i) {
    grads[i].setZero(net.params[i].rows(), net.params[i].cols());
    m[i] = grads[i];
    v[i] = grads[i];
  }
  std::vector<size_t> order(N);
  std::iota(order.begin(), order.end(), size_t{0});
  const int B = options.batch_size;
  EncodedBatch<float> batch;
  ForwardCache<float> cache;
  Mat<float> dlogits;
  std::vector<int> local(static_cast<size_t>(U_all), -1);
  std::vector<int> used_objects;
  const uint32_t oov_threshold = static_cast<uint32_t>(options.oov_rate * 65536.0);
  const bool oov = oov_threshold > 0;
  const uint32_t class_oov_threshold =
      static_cast<uint32_t>(std::min(65536.0, options.class_oov_rate * 65536.0));
  const bool class_oov = class_oov_threshold > 0 && FieldUsed(internal::kClass);
  double b1t = 1.0, b2t = 1.0;
  if (summary) {
    summary->examples = N;
    summary->parameters = net.ParameterCount();
    summary->epoch_loss.clear();
  }
  int epochs = options.epochs;
  if (options.min_steps > 0 && N > 0) {
    const size_t batches = (N + static_cast<size_t>(B) - 1) / static_cast<size_t>(B);
    epochs = std::max<int>(epochs, static_cast<int>((static_cast<size_t>(options.min_steps) + batches - 1) / batches));
  }
  for (int epoch = 1; epoch <= epochs; ++epoch) {
    std::shuffle(order.begin(), order.end(), rng);
    double epoch_loss = 0.0;
    for (size_t s = 0; s < N; s += B) {
      const Eigen::Index n = static_cast<Eigen::Index>(std::min<size_t>(B, N - s));
      // Gather the batch.
      batch.cat.resize(n, kFieldCount);
      batch.sem.resize(n, kSemanticCount);
      batch.wide.resize(n, K);
      batch.object.resize(n);
      batch.labels.resize(n);
      batch.grasp_dense.resize(n, all.grasp_dense.cols());
      used_objects.clear();
      for (Eigen::Index i = 0; i < n; ++i) {
        const Eigen::Index r = static_cast<Eigen::Index>(order[s + i]);
        batch.cat.row(i) = all.cat.row(r);
        batch.sem.row(i) = all.sem.row(r);
        batch.wide.row(i) = all.wide.row(r);
        batch.labels[i] = all.labels[r];
        if (all.grasp_dense.cols() > 0) batch.grasp_dense.row(i) = all.grasp_dense.row(r);
        const int o = all.object[r];
        if (local[o] < 0) {
          local[o] = static_cast<int>(used_objects.size());
          used_objects.push_back(o);
        }
        batch.object[i] = local[o];
        if (oov || class_oov) {
          // Feature-level dropout to OOV trains the OOV embeddings and wide weights.
          uint64_t bits = rng();
          bool changed = false;
          for (int f = 0; f < kFieldCount; ++f, bits >>= 12)
            if ((bits & 0xfff) < (oov_threshold >> 4)) {
              batch.cat(i, f) = 0;
              changed = true;
            }
          if (class_oov && batch.cat(i, internal::kClass) != 0 && (rng() & 0xffff) < class_oov_threshold) {
            batch.cat(i, internal::kClass) = 0;
            changed = true;
          }
          if (changed) {
            int ids[kAllFields];
            for (int f = 0; f < kFieldCount; ++f) ids[f] = batch.cat(i, f);
            for (int f = kFieldCount; f < kAllFields; ++f) ids[f] = batch.sem(i, f - kFieldCount);
            WideIds(ids, batch.wide.row(i).data());
          }
        }
      }
      const Eigen::Index U = static_cast<Eigen::Index>(used_objects.size());
      batch.part_offsets.assign(1, 0);
      batch.object_dense.resize(U, all.object_dense.cols());
      int P = 0;
      for (int o : used_objects) P += all.part_offsets[o + 1] - all.part_offsets[o];
      batch.parts.resize(P, 2);
      int p = 0;
      for (Eigen::Index u = 0; u < U; ++u) {
        const int o = used_objects[u];
        for (int q = all.part_offsets[o]; q < all.part_offsets[o + 1]; ++q, ++p) batch.parts.row(p) = all.parts.row(q);
        batch.part_offsets.push_back(p);
        if (all.object_dense.cols() > 0) batch.object_dense.row(u) = all.object_dense.row(o);
        local[o] = -1;
      }

      net.Forward(batch, &rng, &cache);
      const float loss = internal::CrossEntropy(cache.probs, batch.labels, &dlogits);
      epoch_loss += double(loss) * n;
      for (Mat<float>& g : grads) g.setZero();
      net.Backward(batch, cache, dlogits, &grads);

      // Adam (bias-corrected, as in Kingma & Ba / PyTorch).
      b1t *= options.beta1;
      b2t *= options.beta2;
      const float lr = static_cast<float>(options.learning_rate / (1.0 - b1t));
      const float c2 = static_cast<float>(1.0 / std::sqrt(1.0 - b2t));
      const float beta1 = static_cast<float>(options.beta1), beta2 = static_cast<float>(options.beta2);
      const float eps = static_cast<float>(options.epsilon), wd = static_cast<float>(options.weight_decay);
      for (size_t i = 0; i < net.params.size(); ++i) {
        const Eigen::Index len = net.params[i].size();
        if (len == 0) continue;
        if (wd > 0 && !internal::IsBias(static_cast<int>(i))) grads[i] += wd * net.params[i];
        float* __restrict w = net.params[i].data();
        const float* __restrict g = grads[i].data();
        float* __restrict mi = m[i].data();
        float* __restrict vi = v[i].data();
        for (Eigen::Index k = 0; k < len; ++k) {  // one fused, vectorised pass
          mi[k] = beta1 * mi[k] + (1 - beta1) * g[k];
          vi[k] = beta2 * vi[k] + (1 - beta2) * g[k] * g[k];
          w[k] -= lr * mi[k] / (std::sqrt(vi[k]) * c2 + eps);
        }
      }
    }
    epoch_loss /= std::max<size_t>(1, N);
    if (!std::isfinite(epoch_loss))  // a diverged model would rank every grasp with NaN
      return FailedPreconditionError("training diverged at epoch " + std::to_string(epoch) +
                                     ": the loss is not finite (try a lower learning_rate)");
    if (summary) summary->epoch_loss.push_back(epoch_loss);
    if (on_epoch) on_epoch(epoch, epoch_loss);
  }
  if (summary) {
    summary->epochs = epochs;
    summary->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  net.PrepareInference();
  return Status::Ok();
}

// ---- Model file -----------------------------------------------------------------------------

void WideDeepModel::Impl::Serialize(Writer& w) const {
  const ModelOptions& o = options;
  w.Pod<uint8_t>(o.features.grasp_descriptor);
  w.Pod<uint8_t>(o.features.object_descriptor);
  w.Pod<uint8_t>(o.features.object_esf);
  w.Pod<int32_t>(o.features.grasp_descriptor_dims);
  w.Pod<int32_t>(o.embedding_dim);
  w.Pod<int32_t>(o.part_dim);
  w.Pod<uint32_t>(static_cast<uint32_t>(o.hidden.size()));
  for (int h : o.hidden) w.Pod<int32_t>(h);
  w.Pod<double>(o.dropout);
  w.Pod<uint8_t>(o.pooling == Pooling::kMax);
  w.Pod<uint32_t>(static_cast<uint32_t>(o.crosses.size()));
  for (Cross c : o.crosses) w.Pod<int32_t>(static_cast<int32_t>(c));
  for (bool b : {o.wide_only, o.deep_only, o.no_state, o.no_task, o.no_part_pooling, o.no_dense, o.grasp_semantics,
                 o.no_class, o.site_geometry})
    w.Pod<uint8_t>(b);
  w.Pod<double>(o.class_oov_rate);
  w.Pod<int32_t>(o.min_steps);
  w.Pod<int32_t>(o.epochs);
  for (double d : {o.learning_rate, o.beta1, o.beta2, o.epsilon, o.weight_decay, o.oov_rate}) w.Pod<double>(d);
  w.Pod<int32_t>(o.batch_size);
  w.Pod<uint64_t>(o.seed);
  for (const Vocab& v : vocabs) {
    w.Pod<uint32_t>(static_cast<uint32_t>(v.values.size() - 1));
    for (size_t i = 1; i < v.values.size(); ++i) w.Str(v.values[i]);
  }
  for (const auto& pairs : cross_pairs) {
    w.Pod<uint64_t>(pairs.size());
    for (uint64_t k : pairs) w.Pod<uint64_t>(k);
  }
  for (const Standardizer* s : {&grasp_std, &object_std, &site_std}) {
    w.Floats(s->mean.data(), s->mean.size());
    w.Floats(s->inv_std.data(), s->inv_std.size());
  }
  w.Pod<uint32_t>(static_cast<uint32_t>(net.params.size()));
  for (const Mat<float>& p : net.params) {
    w.Pod<int64_t>(p.rows());
    w.Pod<int64_t>(p.cols());
    w.Floats(p.data(), static_cast<size_t>(p.size()));
  }
  if (head) {  // version 4
    std::string bytes;
    head->Serialize(&bytes);
    w.Array(bytes.data(), bytes.size());
  }
}

Status WideDeepModel::Impl::Deserialize(Reader& r, uint32_t version) {
  const Status truncated = DataLossError("model data truncated");
  ModelOptions& o = options;
  uint8_t b8;
  int32_t i32;
  uint32_t u32;
  auto flag = [&](bool* out) {
    if (!r.Pod(&b8)) return false;
    *out = b8 != 0;
    return true;
  };
  if (!flag(&o.features.grasp_descriptor) || !flag(&o.features.object_descriptor) || !flag(&o.features.object_esf))
    return truncated;
  if (!r.Pod(&o.features.grasp_descriptor_dims)) return truncated;  // range: o.Validate() below
  if (!r.Pod(&o.embedding_dim) || !r.Pod(&o.part_dim) || !r.Pod(&u32) || u32 > 64) return truncated;
  o.hidden.assign(u32, 0);
  for (int& h : o.hidden)
    if (!r.Pod(&h)) return truncated;
  bool max_pool;
  if (!r.Pod(&o.dropout) || !flag(&max_pool) || !r.Pod(&u32) || u32 > 64) return truncated;
  o.pooling = max_pool ? Pooling::kMax : Pooling::kMean;
  o.crosses.clear();
  for (uint32_t i = 0; i < u32; ++i) {
    if (!r.Pod(&i32)) return truncated;
    if (i32 < 0 || i32 > static_cast<int32_t>(kLastCross)) return DataLossError("unknown cross id");
    o.crosses.push_back(static_cast<Cross>(i32));
  }
  for (bool* b : {&o.wide_only, &o.deep_only, &o.no_state, &o.no_task, &o.no_part_pooling, &o.no_dense,
                  &o.grasp_semantics, &o.no_class, &o.site_geometry})
    if (!flag(b)) return truncated;
  if (!r.Pod(&o.class_oov_rate) || !r.Pod(&o.min_steps)) return truncated;
  o.features.grasp_semantics = o.grasp_semantics || o.site_geometry;
  o.invariant_geometry = false;  // from the standardiser, once it is read (ReadsRelativePosition)
  if (!r.Pod(&o.epochs)) return truncated;
  for (double* d : {&o.learning_rate, &o.beta1, &o.beta2, &o.epsilon, &o.weight_decay, &o.oov_rate})
    if (!r.Pod(d)) return truncated;
  if (!r.Pod(&o.batch_size) || !r.Pod(&o.seed)) return truncated;
  Status valid = o.Validate();
  if (!valid.ok()) return DataLossError("model options invalid: " + valid.message());
  for (Vocab& v : vocabs) {
    if (!r.Pod(&u32)) return truncated;
    for (uint32_t i = 0; i < u32; ++i) {
      std::string s;
      if (!r.Str(&s)) return truncated;
      v.Add(s);
    }
    if (v.size() != static_cast<int>(u32) + 1) return DataLossError("duplicate vocabulary entry");
  }
  // Active crosses are re-derived from the options, as at training.
  for (Cross c : o.crosses) {
    auto [a, b] = CrossFields(c);
    if (!FieldUsed(a) || !FieldUsed(b) || std::find(crosses.begin(), crosses.end(), c) != crosses.end()) continue;
    crosses.push_back(c);
  }
  cross_ids.assign(crosses.size(), {});
  cross_pairs.assign(crosses.size(), {});
  for (size_t c = 0; c < crosses.size(); ++c) {
    uint64_t n;
    if (!r.Pod(&n) || n > (1u << 24)) return truncated;
    for (uint64_t i = 0; i < n; ++i) {
      uint64_t k;
      if (!r.Pod(&k)) return truncated;
      cross_pairs[c].push_back(k);
      cross_ids[c].emplace(k, static_cast<int>(i) + 1);
    }
  }
  BuildGroups();
  for (Standardizer* s : {&grasp_std, &object_std, &site_std}) {
    if (!r.Floats(&s->mean) || !r.Floats(&s->inv_std)) return truncated;
    if (s->mean.size() != s->inv_std.size()) return DataLossError("standardisation sizes differ");
    if (!AllFinite(s->mean) || !AllFinite(s->inv_std)) return DataLossError("standardisation holds non-finite values");
  }
  {
    // A model trained invariant reads its relative position as 0: its standardiser says so.
    const Standardizer& g = grasp_std;
    o.invariant_geometry = g.dim() >= kRelativePositionDims;
    for (int j = 0; j < std::min(kRelativePositionDims, g.dim()); ++j) o.invariant_geometry &= g.inv_std[j] == 0.0f;
  }
  std::mt19937_64 rng(0);
  net.Init(Shape(), rng);  // allocates the expected shapes; weights are overwritten below
  if (!r.Pod(&u32)) return truncated;
  if (u32 != net.params.size())
    return DataLossError("model holds " + std::to_string(u32) + " parameter blocks, its options imply " +
                         std::to_string(net.params.size()));
  for (size_t i = 0; i < net.params.size(); ++i) {
    int64_t rows, cols;
    std::vector<float> data;
    if (!r.Pod(&rows) || !r.Pod(&cols) || !r.Floats(&data)) return truncated;
    if (rows != net.params[i].rows() || cols != net.params[i].cols() || static_cast<int64_t>(data.size()) != rows * cols)
      return DataLossError("parameter block " + std::to_string(i) + " has shape " + std::to_string(rows) + "x" +
                           std::to_string(cols) + ", expected " + std::to_string(net.params[i].rows()) + "x" +
                           std::to_string(net.params[i].cols()));
    if (!AllFinite(data)) return DataLossError("parameter block " + std::to_string(i) + " holds non-finite values");
    if (!data.empty()) std::memcpy(net.params[i].data(), data.data(), data.size() * sizeof(float));
  }
  if (version >= 4) {
    std::vector<char> bytes;
    if (!r.Array(&bytes)) return truncated;
    auto h = ClassAgnosticHead::Deserialize(std::string_view(bytes.data(), bytes.size()));
    if (!h.ok()) return h.status();
    head = std::move(*h);
    o.class_agnostic_head = true;
    o.head = head->options();
  }
  if (!r.done()) return DataLossError("trailing bytes after the weights");
  // A model that does not read the object descriptor says so in its standardiser.
  o.ignore_object_descriptor = object_std.dim() > 0 && std::all_of(object_std.inv_std.begin(), object_std.inv_std.end(),
                                                                   [](float v) { return v == 0.0f; });
  net.PrepareInference();
  return Status::Ok();
}

// ---- Public API ----------------------------------------------------------------------------

WideDeepModel::WideDeepModel(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
WideDeepModel::~WideDeepModel() = default;

StatusOr<std::unique_ptr<WideDeepModel>> WideDeepModel::Train(const ExampleSet& set, std::span<const size_t> rows,
                                                              const ModelOptions& options, TrainSummary* summary,
                                                              const EpochCallback& on_epoch,
                                                              const ClassAgnosticHead* fitted_head) {
  CAGE_RETURN_IF_ERROR(options.Validate());
  if (fitted_head && !(options.class_agnostic_head && fitted_head->options() == options.head))
    return InvalidArgumentError("the fitted class-agnostic head was fitted with other options than the model's");
  if (rows.empty()) return InvalidArgumentError("no training rows");
  for (size_t r : rows)
    if (r >= set.examples.size())
      return InvalidArgumentError("training row " + std::to_string(r) + " out of range (" +
                                  std::to_string(set.examples.size()) + " examples)");
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->options.features = set.options;
  if (options.invariant_geometry) impl->options.site_geometry = true;  // the site stands in for the position
  // Ranking walks the grasp-site facts only for a model that reads them.
  impl->options.features.grasp_semantics = impl->options.grasp_semantics || impl->options.site_geometry;
  CAGE_RETURN_IF_ERROR(impl->Build(set, rows));
  // As a loaded model reports it: only a descriptor the walk found can be left unread.
  impl->options.ignore_object_descriptor &= impl->object_std.dim() > 0;
  CAGE_RETURN_IF_ERROR(impl->Fit(set, rows, summary, on_epoch));
  if (fitted_head) {
    impl->head = *fitted_head;
  } else if (options.class_agnostic_head) {
    CAGE_ASSIGN_OR_RETURN(ClassAgnosticHead head, ClassAgnosticHead::Fit(set, rows, options.head));
    impl->head = std::move(head);
  }
  return std::unique_ptr<WideDeepModel>(new WideDeepModel(std::move(impl)));
}

StatusOr<std::unique_ptr<WideDeepModel>> WideDeepModel::ContinueTraining(const WideDeepModel& from, const ExampleSet& set,
                                                                         std::span<const size_t> rows,
                                                                         const WarmStartOptions& warm,
                                                                         TrainSummary* summary) {
  if (warm.epochs < 1) return InvalidArgumentError("warm start: epochs must be at least 1");
  if (!(warm.learning_rate > 0)) return InvalidArgumentError("warm start: learning_rate must be positive");
  if (rows.empty()) return InvalidArgumentError("no training rows");
  for (size_t r : rows)
    if (r >= set.examples.size())
      return InvalidArgumentError("training row " + std::to_string(r) + " out of range (" +
                                  std::to_string(set.examples.size()) + " examples)");
  // A deep copy through the model file: vocabulary, standardisation, groups and weights.
  CAGE_ASSIGN_OR_RETURN(std::unique_ptr<WideDeepModel> copy, Deserialize(from.Serialize()));
  Impl& impl = *copy->impl_;
  impl.options.epochs = warm.epochs;
  impl.options.min_steps = 0;
  impl.options.learning_rate = warm.learning_rate;
  impl.options.seed = warm.seed;
  impl.warm_start = true;
  CAGE_RETURN_IF_ERROR(impl.Fit(set, rows, summary, {}));
  impl.warm_start = false;
  if (impl.head) {  // refitted on the same rows: cheap, and a taught label reaches it at once
    CAGE_ASSIGN_OR_RETURN(ClassAgnosticHead head, ClassAgnosticHead::Fit(set, rows, impl.head->options()));
    impl.head = std::move(head);
  }
  return copy;
}

StatusOr<std::unique_ptr<WideDeepModel>> WideDeepModel::Train(const ExampleSet& set, const ModelOptions& options,
                                                              TrainSummary* summary, const EpochCallback& on_epoch) {
  std::vector<size_t> rows(set.size());
  std::iota(rows.begin(), rows.end(), size_t{0});
  return Train(set, rows, options, summary, on_epoch);
}

StatusOr<Eigen::MatrixXd> WideDeepModel::Predict(const ExampleSet& set, std::span<const size_t> rows) const {
  return impl_->Predict(set, rows);
}

StatusOr<Eigen::MatrixXd> WideDeepModel::Predict(const ExampleSet& set) const {
  std::vector<size_t> rows(set.size());
  std::iota(rows.begin(), rows.end(), size_t{0});
  return impl_->Predict(set, rows);
}

// ---- Explanations ---------------------------------------------------------------------------

// The encoded rows and their forward pass (probabilities, wide and deep logits).
class ScoredBatch::Impl {
 public:
  EncodedBatch<float> batch;
  Mat<float> probs, wide_logits, deep_logits;  // probs: with the class-agnostic head's where it scored
  std::vector<float> network_suitable;         // per row: the network's p(suitable) where the head scored, else NaN
};

ScoredBatch::ScoredBatch() = default;
ScoredBatch::ScoredBatch(ScoredBatch&&) noexcept = default;
ScoredBatch& ScoredBatch::operator=(ScoredBatch&&) noexcept = default;
ScoredBatch::~ScoredBatch() = default;

StatusOr<ScoredBatch> WideDeepModel::Score(const ExampleSet& set) const {
  std::vector<size_t> rows(set.size());
  std::iota(rows.begin(), rows.end(), size_t{0});
  return impl_->Score(set, rows);
}

StatusOr<ScoredBatch> WideDeepModel::Impl::Score(const ExampleSet& set, std::span<const size_t> rows) const {
  ScoredBatch out;
  out.impl_ = std::make_unique<ScoredBatch::Impl>();
  ScoredBatch::Impl& b = *out.impl_;
  CAGE_RETURN_IF_ERROR(Encode(set, rows, &b.batch));
  thread_local Network<float>::Scratch scratch;
  net.Infer(b.batch, &b.probs, &b.wide_logits, &b.deep_logits, &scratch);
  CAGE_RETURN_IF_ERROR(RequireFiniteScores(b.probs, rows, "probabilities"));
  CAGE_RETURN_IF_ERROR(RequireFiniteScores(b.wide_logits, rows, "wide logits"));
  CAGE_RETURN_IF_ERROR(RequireFiniteScores(b.deep_logits, rows, "deep logits"));
  if (head) {
    b.network_suitable.assign(rows.size(), std::numeric_limits<float>::quiet_NaN());
    for (size_t i = 0; i < rows.size(); ++i)
      if (Unfamiliar(set, rows[i]))
        b.network_suitable[i] = static_cast<float>(ComposeHead(set, rows[i], b.probs.row(static_cast<Eigen::Index>(i))));
  }
  out.probabilities_ = b.probs.cast<double>();
  return out;
}

namespace {

// One wide term of an explained row, before the few largest are kept.
struct TermWeight {
  double weight, magnitude;  // magnitude = |weight|, the order they are kept in
  size_t group;
  int slot;
};

// Working memory of Explain, one per thread: a server explaining replies of about the same
// size allocates nothing here after the first.
struct ExplainScratch {
  EncodedBatch<float> left;                     // the leave-one-part-out rows
  std::vector<std::pair<size_t, int>> left_of;  // per left-out row: (explained row, part index)
  std::vector<int> first_left;                  // per explained row: its first left-out row (-1: none)
  std::vector<int> slots;                       // open-addressing table of explained rows by input hash
  std::vector<int> first_variant;               // per object: its first variant (-1: none yet)
  std::vector<std::pair<int, int>> variants;    // (object, dropped part); an object's are consecutive
  std::vector<TermWeight> terms;
  std::vector<Eigen::Index> positions;
  Mat<float> left_wide, p_without;
  Network<float>::Scratch net;
};
ExplainScratch& ThreadExplainScratch() {
  thread_local ExplainScratch scratch;
  return scratch;
}

// Copies row `from` of `in` to row `to` of `out` (same column count, row-major).
template <typename M>
void CopyRow(const M& in, Eigen::Index from, M* out, Eigen::Index to) {
  const Eigen::Index cols = in.cols();
  if (cols > 0) std::copy_n(in.data() + from * cols, cols, out->data() + to * cols);
}

// Row `r` of a row-major matrix as bytes.
template <typename M>
std::string_view RowBytes(const M& m, Eigen::Index r) {
  const size_t n = static_cast<size_t>(m.cols()) * sizeof(typename M::Scalar);
  return {reinterpret_cast<const char*>(m.data()) + static_cast<size_t>(r) * n, n};
}

// Everything the network reads of batch row `b` (leave-one-part-out included): its object, its
// categorical ids, its wide ids and its grasp inputs. Rows alike in all of these have the same
// leave-one-part-out probabilities, so they are computed once.
bool SameNetworkInputs(const EncodedBatch<float>& batch, Eigen::Index a, Eigen::Index b) {
  return batch.object[a] == batch.object[b] && RowBytes(batch.cat, a) == RowBytes(batch.cat, b) &&
         RowBytes(batch.wide, a) == RowBytes(batch.wide, b) && RowBytes(batch.grasp_dense, a) == RowBytes(batch.grasp_dense, b);
}
uint64_t NetworkInputsHash(const EncodedBatch<float>& batch, Eigen::Index b) {
  uint64_t h = static_cast<uint64_t>(batch.object[b]);
  for (std::string_view bytes : {RowBytes(batch.cat, b), RowBytes(batch.wide, b), RowBytes(batch.grasp_dense, b)})
    h = XXH3_64bits_withSeed(bytes.data(), bytes.size(), h);
  return h;
}

}  // namespace

// `positions[i]`: the batch row of set row `rows[i]`. `result`'s elements are reused.
Status WideDeepModel::Impl::Explain(const ExampleSet& set, const ScoredBatch::Impl& scored, std::span<const size_t> rows,
                                    std::span<const Eigen::Index> positions, size_t max_wide_terms,
                                    std::vector<ScoreBreakdown>* result) const {
  const EncodedBatch<float>& batch = scored.batch;
  std::vector<ScoreBreakdown>& out = *result;
  out.resize(rows.size());
  ExplainScratch& w = ThreadExplainScratch();
  const bool part_effects = !options.wide_only && !options.no_part_pooling;
  // The leave-one-part-out rows of every explained row, one batch: row i's categorical, wide
  // and grasp inputs with a variant of its object that lacks one part. Variants are shared by
  // the rows of one object, and rows with the same network inputs (alike grasps on one part)
  // share their left-out rows: only the first of them is in the batch.
  w.left_of.clear();
  w.variants.clear();
  w.first_variant.assign(static_cast<size_t>(batch.objects()), -1);
  w.first_left.assign(rows.size(), -1);
  size_t table = 16;
  while (table < 2 * rows.size()) table *= 2;
  if (part_effects) w.slots.assign(table, -1);
  std::vector<TermWeight>& terms = w.terms;
  terms.reserve(groups.size());

  for (size_t i = 0; i < rows.size(); ++i) {
    const size_t row = rows[i];
    const Eigen::Index b = positions[i];
    ScoreBreakdown& o = out[i];
    o.wide_terms.clear();
    o.parts.clear();
    o.oov.clear();
    o.missing.clear();
    o.probabilities = scored.probs.row(b).transpose().cast<double>();
    o.class_agnostic = !scored.network_suitable.empty() && !std::isnan(scored.network_suitable[static_cast<size_t>(b)]);
    o.network_suitable = o.class_agnostic ? scored.network_suitable[static_cast<size_t>(b)] : o.probabilities(kColSuitable);
    o.wide_logits = scored.wide_logits.row(b).transpose().cast<double>();
    o.deep_logits = scored.deep_logits.row(b).transpose().cast<double>();

    const Example& e = set.examples[row];
    const ObjectFeatures& object = set.objects[e.object];
    const GraspFeatures& grasp = set.grasps[e.grasp];
    int cat[kAllFields];  // the network's fields, then the semantic ones
    for (int f = 0; f < kFieldCount; ++f) cat[f] = batch.cat(b, f);
    for (int f = kFieldCount; f < kAllFields; ++f) cat[f] = batch.sem(b, f - kFieldCount);
    for (int f = 0; f < kAllFields; ++f) {
      if (cat[f] != 0 || !FieldUsed(f)) continue;
      const std::string* values[kAllFields] = {&e.task, &e.state, &object.object_class, &grasp.affordance, &grasp.material};
      SemanticValues(object, grasp, values + kFieldCount);
      o.oov.push_back(std::string(kFieldNames[f]) + "=" + *values[f]);
    }
    const int u = batch.object[b];
    if (!options.wide_only) {
      for (int q = batch.part_offsets[u], j = 0; q < batch.part_offsets[u + 1]; ++q, ++j) {
        if (batch.parts(q, 0) == 0) o.oov.push_back("part affordance=" + object.parts[j].affordance);
        if (batch.parts(q, 1) == 0) o.oov.push_back("part material=" + object.parts[j].material);
      }
    }
    if (!options.deep_only) {
      const int* wide_ids = batch.wide.data() + b * batch.wide.cols();
      for (size_t k = 0; k < groups.size(); ++k) {
        const WideGroup& g = groups[k];
        if (wide_ids[k] != g.offset || g.cross < 0) continue;
        auto [fa, fb] = CrossFields(crosses[g.cross]);
        if (cat[fa] != 0 && cat[fb] != 0) o.oov.emplace_back(WideName(wide_ids[k]));
      }
      // The wide terms are a function of the row's wide ids: rows with the previous row's ids
      // (alike grasps rank next to each other) take its terms.
      if (i > 0 &&
          std::equal(wide_ids, wide_ids + groups.size(), batch.wide.data() + positions[i - 1] * batch.wide.cols())) {
        o.wide_terms.assign(out[i - 1].wide_terms.begin(), out[i - 1].wide_terms.end());
      } else {
        terms.clear();
        const float* wide_w = net.params[internal::kWideW].data();  // row-major, 3 columns
        for (size_t k = 0; k < groups.size(); ++k) {
          const int slot = wide_ids[k];
          const float* wr = wide_w + static_cast<Eigen::Index>(slot) * 3;
          const double weight = double(wr[2]) - 0.5 * (double(wr[0]) + double(wr[1]));
          terms.push_back({weight, std::abs(weight), k, slot});
        }
        StableTopSmall(terms, max_wide_terms, [](const TermWeight& x, const TermWeight& y) { return x.magnitude > y.magnitude; });
        for (const TermWeight& t : terms) o.wide_terms.push_back({WideName(t.slot), t.weight, t.slot == groups[t.group].offset});
      }
    }
    auto missing = [&](const std::vector<float>& v, const char* what) {
      const size_t bad = std::count_if(v.begin(), v.end(), [](float x) { return !std::isfinite(x); });
      if (v.empty()) o.missing.push_back(std::string(what) + " descriptor");
      else if (bad) o.missing.push_back(std::string(what) + " descriptor (" + std::to_string(bad) + " non-finite values)");
    };
    if (grasp_std.dim() > 0) missing(grasp.dense, "grasp");
    if (object_std.dim() > 0) missing(object.dense, "object");

    if (!part_effects) continue;
    const int parts = batch.part_offsets[u + 1] - batch.part_offsets[u];
    if (w.first_variant[u] < 0) {
      w.first_variant[u] = static_cast<int>(w.variants.size());
      for (int j = 0; j < parts; ++j) w.variants.emplace_back(u, j);
    }
    if (parts == 0) continue;
    size_t slot = NetworkInputsHash(batch, b) & (table - 1);
    while (w.slots[slot] >= 0 && !SameNetworkInputs(batch, positions[w.slots[slot]], b)) slot = (slot + 1) & (table - 1);
    if (w.slots[slot] >= 0) {  // an earlier row with these inputs: its left-out rows
      w.first_left[i] = w.first_left[w.slots[slot]];
      continue;
    }
    w.slots[slot] = static_cast<int>(i);
    w.first_left[i] = static_cast<int>(w.left_of.size());
    for (int j = 0; j < parts; ++j) w.left_of.emplace_back(i, j);
  }
  if (w.left_of.empty()) return Status::Ok();

  // Encode the left-out rows from the scored batch.
  EncodedBatch<float>& left = w.left;
  const Eigen::Index n = static_cast<Eigen::Index>(w.left_of.size());
  left.cat.resize(n, batch.cat.cols());
  left.wide.resize(n, batch.wide.cols());
  left.grasp_dense.resize(n, batch.grasp_dense.cols());
  left.object.resize(n);
  left.labels.assign(n, 0);
  // A left-out row's wide ids are its explained row's, so are its wide logits (computed by Score).
  Mat<float>& left_wide = w.left_wide;
  left_wide.resize(n, scored.wide_logits.cols());
  for (Eigen::Index r = 0; r < n; ++r) {
    const Eigen::Index b = positions[w.left_of[r].first];
    CopyRow(batch.cat, b, &left.cat, r);
    CopyRow(batch.wide, b, &left.wide, r);
    CopyRow(scored.wide_logits, b, &left_wide, r);
    CopyRow(batch.grasp_dense, b, &left.grasp_dense, r);
    left.object[r] = w.first_variant[batch.object[b]] + w.left_of[r].second;
  }
  const Eigen::Index V = static_cast<Eigen::Index>(w.variants.size());
  left.object_dense.resize(V, batch.object_dense.cols());
  left.part_offsets.assign(1, 0);
  Eigen::Index P = 0;
  for (const auto& [u, j] : w.variants) P += batch.part_offsets[u + 1] - batch.part_offsets[u] - 1;
  left.parts.resize(P, 2);
  Eigen::Index p = 0;
  for (Eigen::Index v = 0; v < V; ++v) {
    const auto [u, j] = w.variants[v];
    for (int q = batch.part_offsets[u]; q < batch.part_offsets[u + 1]; ++q)
      if (q - batch.part_offsets[u] != j) CopyRow(batch.parts, q, &left.parts, p++);
    left.part_offsets.push_back(static_cast<int>(p));
    CopyRow(batch.object_dense, u, &left.object_dense, v);
  }
  Mat<float>& p_without = w.p_without;
  net.Infer(left, &p_without, nullptr, nullptr, &w.net, left_wide.cols() == 3 ? &left_wide : nullptr);
  if (!p_without.allFinite()) {
    std::vector<size_t> left_rows(w.left_of.size());
    for (size_t r = 0; r < w.left_of.size(); ++r) left_rows[r] = rows[w.left_of[r].first];
    return RequireFiniteScores(p_without, left_rows, "probabilities without one part");
  }
  for (size_t i = 0; i < rows.size(); ++i) {
    if (w.first_left[i] < 0) continue;
    ScoreBreakdown& o = out[i];
    const std::vector<PartFeature>& parts = set.object_of(rows[i]).parts;
    for (size_t j = 0; j < parts.size(); ++j) {
      const PartFeature& part = parts[j];
      PartEffect& effect = o.parts.emplace_back();
      effect.part = part.part;  // views into the set
      effect.affordance = part.affordance;
      effect.material = part.material;
      effect.p_suitable_without = double(p_without(w.first_left[i] + static_cast<Eigen::Index>(j), kColSuitable));
      effect.delta = o.network_suitable - effect.p_suitable_without;  // the network's effect
    }
  }
  for (ScoreBreakdown& o : out)
    StableSortSmall(o.parts, [](const PartEffect& a, const PartEffect& b) { return a.delta > b.delta; });
  return Status::Ok();
}

// A row the class-agnostic head scored is explained by the head (after Explain).
void WideDeepModel::Impl::ExplainByHead(const ExampleSet& set, std::span<const size_t> rows, size_t max_wide_terms,
                                        std::vector<ScoreBreakdown>* out) const {
  // A row the class-agnostic head scored is explained by the head: its exact terms stand where
  // the network's wide terms were; the network's part effects and OOV features did not form
  // the score and are left out (the reply's unfamiliar step says what was unfamiliar).
  if (!head) return;
  thread_local std::vector<ClassAgnosticHead::Contribution> terms;
  for (size_t i = 0; i < rows.size(); ++i) {
    ScoreBreakdown& o = (*out)[i];
    if (!o.class_agnostic) continue;
    o.parts.clear();
    o.oov.clear();
    head->Contributions(set, rows[i], max_wide_terms, &terms);
    o.wide_terms.clear();
    for (const auto& t : terms) o.wide_terms.push_back({t.feature, t.value, false});
  }
}

Status WideDeepModel::Explain(const ExampleSet& set, const ScoredBatch& scored, std::span<const size_t> rows,
                              size_t max_wide_terms, std::vector<ScoreBreakdown>* out) const {
  if (!scored.impl_ || scored.impl_->batch.size() != static_cast<Eigen::Index>(set.size()))
    return InvalidArgumentError("Explain: the scored batch is not Score() of this set");
  std::vector<Eigen::Index>& positions = ThreadExplainScratch().positions;
  positions.clear();
  for (size_t r : rows) {
    if (r >= set.size()) return InvalidArgumentError("row " + std::to_string(r) + " out of range");
    positions.push_back(static_cast<Eigen::Index>(r));
  }
  CAGE_RETURN_IF_ERROR(impl_->Explain(set, *scored.impl_, rows, positions, max_wide_terms, out));
  impl_->ExplainByHead(set, rows, max_wide_terms, out);
  return Status::Ok();
}

StatusOr<std::vector<ScoreBreakdown>> WideDeepModel::Explain(const ExampleSet& set, const ScoredBatch& scored,
                                                             std::span<const size_t> rows,
                                                             size_t max_wide_terms) const {
  std::vector<ScoreBreakdown> out;
  CAGE_RETURN_IF_ERROR(Explain(set, scored, rows, max_wide_terms, &out));
  return out;
}

StatusOr<ScoreBreakdown> WideDeepModel::Explain(const ExampleSet& set, size_t row, size_t max_wide_terms) const {
  if (row >= set.size()) return InvalidArgumentError("row " + std::to_string(row) + " out of range");
  const size_t rows[1] = {row};
  CAGE_ASSIGN_OR_RETURN(ScoredBatch scored, impl_->Score(set, rows));
  const Eigen::Index positions[1] = {0};
  std::vector<ScoreBreakdown> out;
  CAGE_RETURN_IF_ERROR(impl_->Explain(set, *scored.impl_, rows, positions, max_wide_terms, &out));
  impl_->ExplainByHead(set, rows, max_wide_terms, &out);
  return std::move(out.front());
}

std::string WideDeepModel::Serialize() const {
  Writer payload;
  impl_->Serialize(payload);
  Writer file;
  file.str().append(kMagic, sizeof(kMagic));
  file.Pod<uint32_t>(impl_->head ? kFormatVersion : kFormatWithoutHead);
  file.Pod<uint64_t>(payload.str().size());
  file.str() += payload.str();
  file.Pod<uint64_t>(Fnv1a(payload.str()));
  return std::move(file.str());
}

StatusOr<std::unique_ptr<WideDeepModel>> WideDeepModel::Deserialize(std::string_view bytes) {
  if (bytes.size() < sizeof(kMagic) || std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0)
    return ParseError("not a CAGE model file (bad magic)");
  Reader header(bytes.substr(sizeof(kMagic)));
  uint32_t version;
  uint64_t size;
  if (!header.Pod(&version)) return DataLossError("model file truncated in its header");
  if (version != kFormatVersion && version != kFormatWithoutHead)
    return FailedPreconditionError("model format version " + std::to_string(version) + ", this build reads versions " +
                                   std::to_string(kFormatWithoutHead) + " and " + std::to_string(kFormatVersion));
  if (!header.Pod(&size)) return DataLossError("model file truncated in its header");
  const size_t head = sizeof(kMagic) + sizeof(uint32_t) + sizeof(uint64_t);
  if (bytes.size() < head + size + sizeof(uint64_t))
    return DataLossError("model file truncated: " + std::to_string(bytes.size()) + " bytes, expected " +
                         std::to_string(head + size + sizeof(uint64_t)));
  if (bytes.size() > head + size + sizeof(uint64_t)) return DataLossError("model file has trailing bytes");
  const std::string_view payload = bytes.substr(head, size);
  uint64_t checksum;
  std::memcpy(&checksum, bytes.data() + head + size, sizeof(checksum));
  if (checksum != Fnv1a(payload)) return DataLossError("model file corrupt: checksum mismatch");
  auto impl = std::make_unique<Impl>();
  Reader r(payload);
  CAGE_RETURN_IF_ERROR(impl->Deserialize(r, version));
  return std::unique_ptr<WideDeepModel>(new WideDeepModel(std::move(impl)));
}

Status WideDeepModel::Save(const std::string& path) const {
  const std::string bytes = Serialize();
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return IoError("cannot write " + tmp);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out) return IoError("write failed: " + tmp);
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) return IoError("cannot rename " + tmp + " to " + path);
  return Status::Ok();
}

StatusOr<std::unique_ptr<WideDeepModel>> WideDeepModel::Load(const std::string& path) {
  CAGE_ASSIGN_OR_RETURN(const std::string bytes, kg::ReadInputFile(path, kg::InputKind::kModel));
  auto model = Deserialize(bytes);
  if (!model.ok()) return model.status().WithContext(path);
  return model;
}

const ModelOptions& WideDeepModel::options() const { return impl_->options; }

bool WideDeepModel::InVocabulary(std::string_view field, std::string_view value) const {
  int v = -1;
  if (field == "task") v = kVTask;
  else if (field == "state") v = kVState;
  else if (field == "class") v = kVClass;
  else if (field == "affordance") v = kVAffordance;
  else if (field == "material") v = kVMaterial;
  for (int f = kFieldCount; f < kAllFields; ++f)
    if (field == kFieldNames[f]) v = kFieldVocab[f];
  if (v < 0) return false;
  return impl_->vocabs[v].Id(std::string(value)) != 0;
}

size_t WideDeepModel::parameter_count() const { return impl_->net.ParameterCount(); }

const ClassAgnosticHead* WideDeepModel::class_agnostic_head() const { return impl_->head ? &*impl_->head : nullptr; }

}  // namespace cage::embeddings
