// What the stages of the Wide&Deep model share (model_internal.h): the categorical fields and
// their vocabularies, the crosses' fields, the wide groups, the dense standardiser, and the
// model's state, WideDeepModel::Impl, whose member functions are defined by the stages:
//   feature_encoder.cc  vocabularies, crosses, wide groups, standardisation; Build and Encode
//   training.cc         Fit (batching, OOV dropout, Adam), Train and ContinueTraining
//   model_file.cc       the model file: Serialize/Deserialize, magic, version, checksum
//   inference.cc        Predict and Score, with the class-agnostic head composed in
//   explanation.cc      Explain (wide terms, leave-one-part-out part effects), ExplainByHead
//   model_options.cc    ModelOptions, crosses' names, ablations (no Impl)
// Internal to embeddings/src: nothing outside these files includes it.
#pragma once

#include <iterator>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "cage/embeddings/model.h"
#include "binary_io_internal.h"
#include "network_internal.h"

namespace cage::embeddings::wide_deep {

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

// Every cross, once, in the enum's order: its name (CrossName, ParseCross, model options), the
// two fields it combines, and whether it is one of SemanticCrosses() (the crosses over the
// class-agnostic facts that ApplyTransfer adds, in this order).
struct CrossSpec {
  Cross cross;
  const char* name;
  int a, b;  // fields (internal::Field, SemanticField)
  bool semantic;
};
inline constexpr CrossSpec kCrossTable[] = {
    {Cross::kTaskXGraspAffordance, "task_x_grasp_affordance", internal::kTask, internal::kGraspAffordance, false},
    {Cross::kStateXGraspAffordance, "state_x_grasp_affordance", internal::kState, internal::kGraspAffordance, false},
    {Cross::kTaskXClass, "task_x_class", internal::kTask, internal::kClass, false},
    {Cross::kTaskXState, "task_x_state", internal::kTask, internal::kState, false},
    {Cross::kTaskXGraspMaterial, "task_x_grasp_material", internal::kTask, internal::kGraspMaterial, false},
    {Cross::kClassXGraspAffordance, "class_x_grasp_affordance", internal::kClass, internal::kGraspAffordance, false},
    {Cross::kTaskXRegion, "task_x_region", internal::kTask, kRegion, true},
    {Cross::kTaskXApproach, "task_x_approach", internal::kTask, kApproach, true},
    {Cross::kTaskXProtrusion, "task_x_protrusion", internal::kTask, kProtrusion, true},
    {Cross::kTaskXAlong, "task_x_along", internal::kTask, kAlong, true},
    {Cross::kStateXRegion, "state_x_region", internal::kState, kRegion, true},
    {Cross::kStateXApproach, "state_x_approach", internal::kState, kApproach, true},
    {Cross::kStateXProtrusion, "state_x_protrusion", internal::kState, kProtrusion, false},
    {Cross::kShapeXApproach, "shape_x_approach", kShape, kApproach, true},
    {Cross::kShapeXRegion, "shape_x_region", kShape, kRegion, true},
    {Cross::kContainmentXRegion, "containment_x_region", kContainment, kRegion, true},
    {Cross::kTaskXShape, "task_x_shape", internal::kTask, kShape, false},
    {Cross::kTaskXContainment, "task_x_containment", internal::kTask, kContainment, false},
    {Cross::kTaskXFootprint, "task_x_footprint", internal::kTask, kFootprint, false},
    {Cross::kApproachXRegion, "approach_x_region", kApproach, kRegion, true},
};
constexpr bool CrossTableInEnumOrder() {
  for (size_t i = 0; i < std::size(kCrossTable); ++i)
    if (static_cast<size_t>(kCrossTable[i].cross) != i) return false;
  return true;
}
static_assert(CrossTableInEnumOrder(), "kCrossTable lists every Cross once, in the enum's order");
constexpr Cross kLastCross = kCrossTable[std::size(kCrossTable) - 1].cross;

// Which fields a cross combines.
inline std::pair<int, int> CrossFields(Cross c) {
  const CrossSpec& spec = kCrossTable[static_cast<size_t>(c)];
  return {spec.a, spec.b};
}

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
inline void SemanticValues(const ObjectFeatures& o, const GraspFeatures& g, const std::string** out) {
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

inline uint64_t PairKey(int a, int b) { return (static_cast<uint64_t>(static_cast<uint32_t>(a)) << 32) | static_cast<uint32_t>(b); }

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

// A loaded model's weights are finite, yet large ones can still overflow a forward pass (a
// fuzzed model file did): such a score is refused, never returned. `rows[i]` is the set row of
// output row i. kDataLoss: the model file is unusable. (inference.cc)
Status RequireFiniteScores(const Mat<float>& m, std::span<const size_t> rows, const char* what);

using Writer = internal::BinaryWriter;
using Reader = internal::BinaryReader;

}  // namespace cage::embeddings::wide_deep

namespace cage::embeddings {
// The stages' shared names, unqualified as in one file (internal TUs only).
using namespace wide_deep;

namespace attribution_internal {
struct AttributionNet;  // attribution.cc
struct PathMemo;        // attribution.cc
}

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
  // The network in double and its baseline, for exact attributions (attribution.cc): made on the
  // first attribution after the weights are final, shared by the threads; Fit drops it.
  mutable std::mutex attribution_mu;
  mutable std::shared_ptr<const attribution_internal::AttributionNet> attribution_net;

  // The class-agnostic head scores the row: its class is one the model never saw.
  bool Unfamiliar(const ExampleSet& set, size_t row) const {
    return head && !head->Fitted(set.object_of(row).object_class);
  }
  // p(suitable) of an unfamiliar row from the head; the network's p(neutral) : p(not suitable)
  // shares the rest. Returns the network's p(suitable).
  template <typename Row>
  double ComposeHead(const ExampleSet& set, size_t row, Row&& p) const {
    using T = std::decay_t<decltype(p(0))>;  // float (a scored batch) or double (Predict)
    const double network = p(kColSuitable);
    const double suitable = head->Suitable(set, row);
    const double rest = double(p(kColNeutral)) + double(p(kColNotSuitable));
    if (rest > 0) {
      const double share = (1.0 - suitable) / rest;
      p(kColNeutral) = static_cast<T>(p(kColNeutral) * share);
      p(kColNotSuitable) = static_cast<T>(p(kColNotSuitable) * share);
    } else {
      p(kColNeutral) = 0;
      p(kColNotSuitable) = static_cast<T>(1.0 - suitable);
    }
    p(kColSuitable) = static_cast<T>(suitable);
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
  Status Build(const ExampleSet& set, std::span<const size_t> rows);
  void BuildGroups();
  std::string_view WideName(int slot) const {
    return std::string_view(wide_names).substr(wide_name_offsets[slot], wide_name_offsets[slot + 1] - wide_name_offsets[slot]);
  }

  NetShape Shape() const;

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
                   LookupCache* cache = nullptr) const;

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

  std::string WideFeatureName(const WideGroup& g, int slot_in_group) const;

  // Encodes `rows` into a batch (no randomness). An object's part list can be overridden
  // (leave-one-part-out) via `drop_part` (index into the row's object parts; -1 = none).
  Status Encode(const ExampleSet& set, std::span<const size_t> rows, EncodedBatch<float>* b, int drop_part = -1) const;

  StatusOr<Eigen::MatrixXd> Predict(const ExampleSet& set, std::span<const size_t> rows) const;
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

// The encoded rows and their forward pass (probabilities, wide and deep logits).
class ScoredBatch::Impl {
 public:
  EncodedBatch<float> batch;
  Mat<float> probs, wide_logits, deep_logits;  // probs: with the class-agnostic head's where it scored
  std::vector<float> network_suitable;         // per row: the network's p(suitable) where the head scored, else NaN
  // The attribution paths Attribute built for rows of this batch, which AttributeVersus of the
  // same rows reads instead of building them again (attribution.cc); null until then.
  mutable std::mutex attribution_mu;
  mutable std::shared_ptr<attribution_internal::PathMemo> attribution_paths;
};

}  // namespace cage::embeddings
