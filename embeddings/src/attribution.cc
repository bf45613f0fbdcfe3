// Exact attributions (attribution.h): the row's inputs as named groups, each a straight line from
// the baseline (a RowPath), their shares by the rescale rule or, for max pooling, integrated
// gradients (attribution_path.cc); rows of the class-agnostic head by its exact terms.
//
// Why the network's weights and baseline are made once per model (AttributionNet): a traced rank
// explains a few distinct rows of one request, each in about a microsecond; converting the
// weights to double and projecting every field's OOV row each call cost more than the shares.
#include <algorithm>
#include <bit>
#include <cmath>
#include <functional>
#include <limits>
#include <cstring>
#include <string>

#include <xxhash.h>

#include "cage/embeddings/attribution.h"
#include "cage/embeddings/model.h"
#include "attribution_internal.h"
#include "model_internal.h"

namespace cage::embeddings {
namespace attribution_internal {

// What every attribution of one model reads, made once (WideDeepModel::Impl::attribution_net):
// the network in double, each embedded field's first-layer rows, the parts' encoder rows, and
// the baseline's first-layer pre-activation and wide logits.
struct AttributionNet {
  NetD net;
  MatD wide_w, first_grasp, first_obj;  // the wide weights, the grasp and object rows of the first layer
  MatD field_rows[kFieldCount];         // per embedded field: vocabulary x h1, its values' first-layer rows
  MatD part_rows[2];                    // affordance, material: vocabulary x pd, their part-encoder rows
  RowD part_base;                       // a part with an OOV affordance and material
  RowD A;                               // the baseline's first-layer pre-activation, without the parts
  Eigen::RowVector3d w0 = Eigen::RowVector3d::Zero();  // its wide logits
  int emb_col[kFieldCount] = {};        // first-layer row of each embedded field (-1: none)
  int sem_col[kAllFields] = {};         // first-layer row of each semantic field's one-hot OOV column
  bool sem_deep = false;
};

// The paths Attribute built for the rows of one scored batch (ScoredBatch::Impl::attribution_paths),
// for AttributeVersus of the same rows: a rank reply contrasts the rows it has just attributed.
// A row alike to a built one (the same network inputs) names that one's path.
struct PathMemo {
  struct Built {
    RowPath path;
    std::vector<InputAttribution> groups;  // BuildPath's (no values)
  };
  std::vector<Built> built;  // [0, count) in use (the rest: storage kept for the next batch)
  size_t count = 0;
  std::vector<std::pair<Eigen::Index, size_t>> rows;  // batch row -> its path in `built`
  Built& Add() {
    if (count == built.size()) built.emplace_back();
    return built[count++];
  }
  const Built* Find(Eigen::Index b) const {
    for (const auto& [row, k] : rows)
      if (row == b) return &built[k];
    return nullptr;
  }
};

}  // namespace attribution_internal

namespace {

using namespace attribution_internal;

constexpr const char* kQuantityNames[kQuantityCount] = {
    "position along the object's longest extent", "position along its middle extent",
    "position along its shortest extent", "opening angle", "opening distance", "height along the up axis",
    "distance along the long axis", "distance across the long axis", "position towards the wide end",
    "grasp descriptor"};
// The SG14000 layout: grasp descriptor entries 0-2 relative position, 3 opening angle, 4 opening
// distance, then image-patch histograms; cage:siteGeometry height, opening angle, |along|,
// |across|, along (kg/grasp_semantics.h).
constexpr int kSgGraspQuantity[5] = {kPositionLongestAxis, kPositionMiddleAxis, kPositionShortestAxis, kOpeningAngle,
                                     kOpeningDistance};
constexpr int kSiteQuantity[5] = {kSiteHeight, kOpeningAngle, kSiteAlong, kSiteAcross, kSiteTowardsWideEnd};

double Sigmoid(double x) { return x >= 0 ? 1.0 / (1.0 + std::exp(-x)) : std::exp(x) / (1.0 + std::exp(x)); }

std::shared_ptr<const AttributionNet> MakeAttributionNet(const WideDeepModel::Impl& m) {
  auto out = std::make_shared<AttributionNet>();
  AttributionNet& an = *out;
  const Network<float>& network = m.net;
  const NetShape& s = network.shape;
  const auto& params = network.params;
  NetD& net = an.net;
  net.wide = s.use_wide;
  net.deep = s.use_deep;
  net.parts = net.deep && s.use_parts;
  net.max_pool = s.max_pool;
  net.d = s.embedding_dim;
  net.pd = s.part_dim;
  net.h1 = s.FirstWidth();
  const int h1 = net.h1;
  if (net.parts) {
    net.part_w = params[internal::kPartW].cast<double>();
    net.part_b = params[internal::kPartB].row(0).cast<double>();
    net.first_top = params[internal::kFirstObj].topRows(net.pd).cast<double>();
    const int dd = s.embedding_dim;
    const MatD wa = net.part_w.topRows(dd), wm = net.part_w.bottomRows(dd);
    an.part_rows[0] = params[internal::kTableAffordance].cast<double>() * wa;
    an.part_rows[1] = params[internal::kTableMaterial].cast<double>() * wm;
    an.part_base = an.part_rows[0].row(0) + an.part_rows[1].row(0) + net.part_b;
  }
  if (net.deep)
    for (size_t l = 0; l < s.hidden.size(); ++l) {
      net.w.push_back(params[internal::kLayersBegin + 2 * l].cast<double>());
      net.wt.push_back(net.w.back().transpose());
      net.b.push_back(params[internal::kLayersBegin + 2 * l + 1].row(0).cast<double>());
    }
  an.wide_w = params[internal::kWideW].cast<double>();
  if (net.wide) {
    an.w0 = params[internal::kWideB].row(0).cast<double>();
    for (const WideGroup& g : m.groups) an.w0 += an.wide_w.row(g.offset);
  }
  an.first_grasp = params[internal::kFirstGrasp].cast<double>();
  an.first_obj = params[internal::kFirstObj].cast<double>();
  for (int f = 0, col = 0; f < kFieldCount; ++f) {
    an.emb_col[f] = s.use_field[f] ? col : -1;
    if (s.use_field[f]) col += s.embedding_dim;
  }
  const int grasp_sem0 = m.grasp_std.dim() + m.site_std.dim();
  const int object_sem0 = (s.use_parts ? s.part_dim : 0) + m.object_std.dim();
  for (int f = kFieldCount, gc = 0, oc = 0; f < kAllFields; ++f) {
    const int size = m.vocabs[kFieldVocab[f]].size();
    if (f < kFirstObjectSemantic) an.sem_col[f] = grasp_sem0 + gc, gc += size;
    else an.sem_col[f] = object_sem0 + oc, oc += size;
  }
  an.sem_deep = net.deep && m.SemanticDeep();
  // The baseline: every used field's OOV row (the fields a row has at their value differ from it).
  an.A = net.deep ? RowD(params[internal::kFirstB].row(0).cast<double>()) : RowD();
  for (int f = 0; f < kAllFields && net.deep; ++f) {
    if (!m.FieldUsed(f)) continue;
    if (f < kFieldCount && an.emb_col[f] >= 0) {
      const auto block = params[internal::kFirstEmb].middleRows(an.emb_col[f], s.embedding_dim).cast<double>();
      an.field_rows[f] = params[internal::TableOf(f)].cast<double>() * block;
      an.A += an.field_rows[f].row(0);
    } else if (an.sem_deep && f >= kFieldCount) {
      an.A += (f < kFirstObjectSemantic ? an.first_grasp : an.first_obj).row(an.sem_col[f]);
    }
  }
  (void)h1;
  return out;
}

// The groups' shares of F(to) - F(from) between the path's ends, and F at both: the rescale
// rule, or for max pooling integrated gradients (returns their pieces; 0 for the rescale rule).
int Shares(const NetD& net, const RowPath& path, std::vector<double>* values, std::vector<double>* keep, double* f_from,
           double* f_to, RescaleStart* start = nullptr) {
  if (!(net.deep && net.parts && net.max_pool && path.P0.rows() > 0)) {
    Rescale(net, path, values, f_from, f_to, start);
    return 0;
  }
  const int pieces = Integrate(net, path, values);
  keep->assign(values->size(), 1.0);
  *f_to = LogOdds(Evaluate(net, path, *keep));
  keep->assign(values->size(), 0.0);
  *f_from = LogOdds(Evaluate(net, path, *keep));
  return pieces;
}

// A batch row's network inputs as bytes: the object (its parts and descriptor), the categorical
// ids, the wide slots, the grasp's dense inputs (SameInputs compares the same).
template <typename F>
void ForEachInput(const EncodedBatch<float>& batch, Eigen::Index b, F&& f) {
  auto bytes = [&](const auto& m) {
    const size_t n = static_cast<size_t>(m.cols()) * sizeof(typename std::decay_t<decltype(m)>::Scalar);
    f(reinterpret_cast<const char*>(m.data()) + static_cast<size_t>(b) * n, n);
  };
  f(reinterpret_cast<const char*>(&batch.object[static_cast<size_t>(b)]), sizeof(int));
  bytes(batch.cat);
  bytes(batch.sem);
  bytes(batch.wide);
  bytes(batch.grasp_dense);
}
uint64_t InputHash(const EncodedBatch<float>& batch, Eigen::Index b) {
  uint64_t h = 0;
  ForEachInput(batch, b, [&](const char* p, size_t n) { h = XXH3_64bits_withSeed(p, n, h); });
  return h;
}
bool SameInputs(const EncodedBatch<float>& batch, Eigen::Index x, Eigen::Index y) {
  if (x == y) return true;
  // Byte for byte (a traced rank asks ~50 times), every input the network and the wide part read.
  using internal::SameRow;
  return batch.object[static_cast<size_t>(x)] == batch.object[static_cast<size_t>(y)] && SameRow(batch.cat, x, y) &&
         SameRow(batch.sem, x, y) && SameRow(batch.wide, x, y) && SameRow(batch.grasp_dense, x, y);
}

// The model's AttributionNet, made on first use.
std::shared_ptr<const AttributionNet> NetOf(const WideDeepModel::Impl& m) {
  std::lock_guard<std::mutex> lock(m.attribution_mu);
  if (!m.attribution_net) m.attribution_net = MakeAttributionNet(m);
  return m.attribution_net;
}

}  // namespace

// Builds the groups of batch row `b` (set row `row`) into `path` and `groups`.
static void BuildPath(const WideDeepModel::Impl& m, const AttributionNet& an, const ExampleSet& set, size_t row,
                      const EncodedBatch<float>& batch, Eigen::Index b, RowPath* path,
                      std::vector<InputAttribution>* groups) {
  groups->clear();
  const NetD& net = an.net;
  const NetShape& shape = m.net.shape;
  const int h1 = net.deep ? net.h1 : 0;
  const int u_obj = batch.object[b];
  const int q0 = batch.part_offsets[u_obj], P = net.parts ? batch.part_offsets[u_obj + 1] - q0 : 0;
  // Every group's rows, written in place (at most one per field, cross, part input and quantity).
  thread_local MatD U, DW;
  const Eigen::Index most = kAllFields + static_cast<Eigen::Index>(m.groups.size()) + 2 * P + kQuantityCount + 2;
  if (U.rows() < most || U.cols() != h1) U.resize(most, h1);
  if (DW.rows() < most) DW.resize(most, 3);
  auto add = [&](InputGroupKind kind, int index, int part, std::string_view name, std::string_view value) {
    const size_t gi = groups->size();
    groups->push_back({kind, index, part, name, value, 0.0});
    U.row(static_cast<Eigen::Index>(gi)).setZero();
    DW.row(static_cast<Eigen::Index>(gi)).setZero();
    return gi;
  };
  auto wide_delta = [&](size_t k, int slot, Eigen::Index gi) {  // wide group k's slot against its OOV slot
    if (net.wide) DW.row(gi) = an.wide_w.row(slot) - an.wide_w.row(m.groups[k].offset);
  };
  const int* wide_ids = batch.wide.data() + b * batch.wide.cols();
  int cat[kAllFields];
  for (int f = 0; f < kFieldCount; ++f) cat[f] = batch.cat(b, f);
  for (int f = kFieldCount; f < kAllFields; ++f) cat[f] = batch.sem(b, f - kFieldCount);

  // Categorical fields: embedding (or one-hot) and wide one-hot, against their OOV value.
  for (int f = 0; f < kAllFields; ++f) {
    if (!m.FieldUsed(f)) continue;
    const int id = cat[f];
    if (id == 0) continue;  // at the baseline already
    const Eigen::Index gi = static_cast<Eigen::Index>(
        add(InputGroupKind::kField, f, -1, kFieldNames[f], m.vocabs[kFieldVocab[f]].values[id]));
    if (net.deep && f < kFieldCount && an.emb_col[f] >= 0) {
      U.row(gi) = an.field_rows[f].row(id) - an.field_rows[f].row(0);
    } else if (an.sem_deep && f >= kFieldCount) {
      const MatD& W = f < kFirstObjectSemantic ? an.first_grasp : an.first_obj;
      U.row(gi) = W.row(an.sem_col[f] + id) - W.row(an.sem_col[f]);
    }
    for (size_t k = 0; k < m.groups.size(); ++k)
      if (m.groups[k].field == f) wide_delta(k, wide_ids[k], gi);
  }
  // Crosses (wide only).
  if (net.wide) {
    for (size_t k = 0; k < m.groups.size(); ++k) {
      const WideGroup& g = m.groups[k];
      if (g.cross < 0 || wide_ids[k] == g.offset) continue;
      const std::string_view name = m.WideName(wide_ids[k]);  // "task×class=handover×bowl"
      const size_t eq = name.find('=');
      wide_delta(k, wide_ids[k], static_cast<Eigen::Index>(add(InputGroupKind::kCross, g.cross, -1, name.substr(0, eq), name.substr(eq + 1))));
    }
  }
  // Parts.
  const std::vector<PartFeature>& parts = set.object_of(row).parts;
  path->P0.resize(P, net.pd);
  path->PD.setZero(2 * P, net.pd);
  path->part_group.assign(static_cast<size_t>(2 * P), -1);
  for (int j = 0; j < P; ++j) {
    path->P0.row(j) = an.part_base;
    const int ids[2] = {batch.parts(q0 + j, 0), batch.parts(q0 + j, 1)};
    for (int k = 0; k < 2; ++k) {
      if (ids[k] == 0) continue;
      path->PD.row(2 * j + k) = an.part_rows[k].row(ids[k]) - an.part_rows[k].row(0);
      const std::string_view value = static_cast<size_t>(j) < parts.size()
                                         ? std::string_view(k == 0 ? parts[j].affordance : parts[j].material)
                                         : std::string_view(m.vocabs[k == 0 ? kVAffordance : kVMaterial].values[ids[k]]);
      path->part_group[2 * j + k] = static_cast<int>(
          add(k == 0 ? InputGroupKind::kPartAffordance : InputGroupKind::kPartMaterial, k, j,
              k == 0 ? "part affordance" : "part material", value));
    }
  }
  // Dense inputs: the grasp's quantities, the image-patch features, the object descriptor.
  if (net.deep) {
    const float* gd = batch.grasp_dense.data() + b * batch.grasp_dense.cols();
    const bool sg_layout = m.grasp_std.dim() >= 5;
    auto quantity = [&](int kind, int index) {
      const std::string_view name = kind == 0 ? kQuantityNames[index] : (index == 0 ? "image-patch features" : "object shape descriptor");
      const InputGroupKind k = kind == 0 ? InputGroupKind::kQuantity : InputGroupKind::kDescriptor;
      for (size_t gi = 0; gi < groups->size(); ++gi)
        if ((*groups)[gi].kind == k && (*groups)[gi].index == index) return gi;
      return add(k, index, -1, name, "");
    };
    auto dense = [&](size_t gi, const MatD& W, int r, float x) {
      if (x != 0.0f) U.row(static_cast<Eigen::Index>(gi)) += double(x) * W.row(r);
    };
    for (int c = 0; c < m.grasp_std.dim(); ++c) {
      if (gd[c] == 0.0f) continue;
      const size_t gi = !sg_layout ? quantity(0, kGraspDescriptor) : c < 5 ? quantity(0, kSgGraspQuantity[c]) : quantity(1, 0);
      dense(gi, an.first_grasp, c, gd[c]);
    }
    for (int c = 0; c < m.site_std.dim(); ++c) {
      const float x = gd[m.grasp_std.dim() + c];
      if (x == 0.0f) continue;
      dense(m.site_std.dim() == 5 ? quantity(0, kSiteQuantity[c]) : quantity(0, kGraspDescriptor), an.first_grasp,
            m.grasp_std.dim() + c, x);
    }
    const float* od = batch.object_dense.data() + u_obj * batch.object_dense.cols();
    const int obj0 = shape.use_parts ? shape.part_dim : 0;
    for (int c = 0; c < m.object_std.dim(); ++c)
      if (od[c] != 0.0f) dense(quantity(1, 1), an.first_obj, obj0 + c, od[c]);
  }
  const Eigen::Index G = static_cast<Eigen::Index>(groups->size());
  path->A = an.A;
  path->w0 = an.w0;
  path->U = U.topRows(G);
  path->DW = DW.topRows(G);
}

namespace {
struct AttributionScratch {
  RowPath path;
  std::vector<double> values, keep;
  // The forward passes at the baseline (Attribute) and at the other grasp (AttributeVersus) kept
  // from the last call, for `net` (held, so that its address names it).
  std::shared_ptr<const AttributionNet> net;
  RescaleStart baseline, versus;
  void Use(const std::shared_ptr<const AttributionNet>& an) {
    if (net == an) return;
    net = an;
    baseline.valid = versus.valid = false;
  }
  std::vector<ClassAgnosticHead::Contribution> terms;
  std::vector<std::pair<uint64_t, size_t>> seen;
  std::vector<int> path_of;
};
AttributionScratch& ThreadAttributionScratch() {
  thread_local AttributionScratch s;
  return s;
}

// The head's terms: every input's, then the intercept and calibration bias (the baseline).
void HeadAttribution(const ClassAgnosticHead& head, const ExampleSet& set, size_t row,
                     std::vector<ClassAgnosticHead::Contribution>* terms, Attribution* out) {
  head.Contributions(set, row, 0, terms);
  out->class_agnostic = true;
  out->segments = 0;
  out->baseline_logit = 0.0;
  out->logit = 0.0;
  for (size_t i = 0; i < terms->size(); ++i) {
    const auto& t = (*terms)[i];
    out->logit += t.value;
    if (i + 2 >= terms->size()) {
      out->baseline_logit += t.value;
      continue;
    }
    out->groups.push_back({InputGroupKind::kHeadTerm, static_cast<int>(i), -1, t.feature, "", t.value});
  }
  // Terms sorted by size; the key must name the term, not its rank: the index is the name's hash.
  for (InputAttribution& g : out->groups)
    g.index = static_cast<int>(std::hash<std::string_view>()(g.name) & 0xffffff);
}
}  // namespace

Status WideDeepModel::Attribute(const ExampleSet& set, const ScoredBatch& scored, std::span<const size_t> rows,
                                std::vector<Attribution>* out) const {
  if (!scored.impl_ || scored.impl_->batch.size() != static_cast<Eigen::Index>(set.size()))
    return InvalidArgumentError("Attribute: the scored batch is not Score() of this set");
  AttributionScratch& w = ThreadAttributionScratch();
  const Impl& m = *impl_;
  const std::shared_ptr<const AttributionNet> an = NetOf(m);
  const NetD& net = an->net;
  out->resize(rows.size());
  // Rows with the same network inputs (alike grasps on one part, when the model reads no grasp
  // descriptor) have the same attribution: computed once.
  const EncodedBatch<float>& batch = scored.impl_->batch;
  std::vector<std::pair<uint64_t, size_t>>& seen = w.seen;  // (inputs' hash, i) of each row computed
  seen.clear();
  // The paths built, kept with the batch for AttributeVersus (at most kMaxKeptPaths of them).
  constexpr size_t kMaxKeptPaths = 128;
  // A memo no batch holds any more is filled again (its paths' storage reused).
  thread_local std::vector<std::shared_ptr<PathMemo>> memos;
  std::shared_ptr<PathMemo> memo;
  for (const auto& m : memos)
    if (m.use_count() == 1) memo = m;
  if (!memo) {
    memo = std::make_shared<PathMemo>();
    if (memos.size() < 4) memos.push_back(memo);
  }
  memo->count = 0;
  memo->rows.clear();
  std::vector<int>& path_of = w.path_of;  // per i: its path in memo->built (-1: none)
  path_of.assign(rows.size(), -1);
  auto alias = [&](size_t i, size_t from) {
    path_of[i] = path_of[from];
    if (path_of[i] >= 0) memo->rows.push_back({static_cast<Eigen::Index>(rows[i]), static_cast<size_t>(path_of[i])});
  };
  const ObjectFeatures* last_object = nullptr;  // Unfamiliar depends on the object only
  bool unfamiliar = false;
  for (size_t i = 0; i < rows.size(); ++i) {
    const size_t row = rows[i];
    if (row >= set.size()) return InvalidArgumentError("row " + std::to_string(row) + " out of range");
    Attribution& a = (*out)[i];
    // Its groups are cleared only when it is computed: a copy from an alike row then assigns
    // over the storage a caller's reused vector keeps (no element constructed afresh).
    a.class_agnostic = false;
    a.source = i;
    if (&set.object_of(row) != last_object) {
      last_object = &set.object_of(row);
      unfamiliar = m.Unfamiliar(set, row);
    }
    if (unfamiliar) {
      a.groups.clear();
      HeadAttribution(*m.head, set, row, &w.terms, &a);
      continue;
    }
    const Eigen::Index b = static_cast<Eigen::Index>(row);
    // Alike rows mostly follow each other (they score the same): the previous one first.
    if (i > 0 && !(*out)[i - 1].class_agnostic && SameInputs(batch, b, static_cast<Eigen::Index>(rows[i - 1]))) {
      a = (*out)[i - 1];
      alias(i, i - 1);
      continue;
    }
    const uint64_t hash = InputHash(batch, b);
    const auto same = std::find_if(seen.begin(), seen.end(), [&](const std::pair<uint64_t, size_t>& e) {
      return e.first == hash && SameInputs(batch, b, static_cast<Eigen::Index>(rows[e.second]));
    });
    if (same != seen.end()) {
      a = (*out)[same->second];
      alias(i, same->second);
      continue;
    }
    seen.push_back({hash, i});
    a.groups.clear();
    const RowPath* path = &w.path;
    if (memo->count < kMaxKeptPaths) {
      PathMemo::Built& kept = memo->Add();
      BuildPath(m, *an, set, row, batch, b, &kept.path, &kept.groups);
      a.groups = kept.groups;
      path = &kept.path;
      path_of[i] = static_cast<int>(memo->count - 1);
      memo->rows.push_back({b, memo->count - 1});
    } else {
      BuildPath(m, *an, set, row, batch, b, &w.path, &a.groups);
    }
    w.Use(an);
    a.segments = Shares(net, *path, &w.values, &w.keep, &a.baseline_logit, &a.logit, &w.baseline);
    for (size_t g = 0; g < a.groups.size(); ++g) a.groups[g].value_attribution = w.values[g];
  }
  if (memo->count > 0) {
    std::lock_guard<std::mutex> lock(scored.impl_->attribution_mu);
    scored.impl_->attribution_paths = std::move(memo);
  }
  return Status::Ok();
}

StatusOr<Eigen::Vector3d> WideDeepModel::ProbabilitiesKeeping(const ExampleSet& set, const ScoredBatch& scored, size_t row,
                                                              const Attribution& attribution,
                                                              std::span<const double> keep) const {
  if (!scored.impl_ || scored.impl_->batch.size() != static_cast<Eigen::Index>(set.size()))
    return InvalidArgumentError("ProbabilitiesKeeping: the scored batch is not Score() of this set");
  if (row >= set.size()) return InvalidArgumentError("row " + std::to_string(row) + " out of range");
  if (keep.size() != attribution.groups.size())
    return InvalidArgumentError("ProbabilitiesKeeping: " + std::to_string(keep.size()) + " weights for " +
                                std::to_string(attribution.groups.size()) + " groups");
  const Impl& m = *impl_;
  if (attribution.class_agnostic) {  // the head is linear: its logit less the removed terms
    double logit = attribution.baseline_logit;
    for (size_t g = 0; g < keep.size(); ++g) logit += keep[g] * attribution.groups[g].value_attribution;
    const double s = Sigmoid(logit);
    const Eigen::Vector3d p = scored.probabilities_.row(static_cast<Eigen::Index>(row)).transpose();
    const double rest = p(kColNotSuitable) + p(kColNeutral);
    Eigen::Vector3d out;
    out(kColSuitable) = s;
    out(kColNeutral) = rest > 0 ? p(kColNeutral) / rest * (1 - s) : 0.0;
    out(kColNotSuitable) = rest > 0 ? p(kColNotSuitable) / rest * (1 - s) : 1 - s;
    return out;
  }
  AttributionScratch& w = ThreadAttributionScratch();
  const std::shared_ptr<const AttributionNet> an = NetOf(m);
  thread_local std::vector<InputAttribution> groups;
  BuildPath(m, *an, set, row, scored.impl_->batch, static_cast<Eigen::Index>(row), &w.path, &groups);
  if (groups.size() != keep.size()) return InvalidArgumentError("ProbabilitiesKeeping: the attribution is not of this row");
  const Eigen::RowVector3d l = Evaluate(an->net, w.path, keep);
  const double mx = l.maxCoeff();
  Eigen::Vector3d p = (l.array() - mx).exp().transpose();
  return Eigen::Vector3d(p / p.sum());
}

Status WideDeepModel::AttributeVersus(const ExampleSet& set, const ScoredBatch& scored, size_t row, size_t versus,
                                      Attribution* out) const {
  if (!scored.impl_ || scored.impl_->batch.size() != static_cast<Eigen::Index>(set.size()))
    return InvalidArgumentError("AttributeVersus: the scored batch is not Score() of this set");
  if (row >= set.size() || versus >= set.size())
    return InvalidArgumentError("row " + std::to_string(std::max(row, versus)) + " out of range");
  if (set.examples[row].object != set.examples[versus].object)
    return InvalidArgumentError("AttributeVersus: rows " + std::to_string(row) + " and " + std::to_string(versus) +
                                " are of different objects");
  const Impl& m = *impl_;
  AttributionScratch& w = ThreadAttributionScratch();
  out->groups.clear();
  out->versus_values.clear();
  if (m.Unfamiliar(set, row) || m.Unfamiliar(set, versus)) {  // the head is linear: its terms' differences
    Attribution a, b;
    HeadAttribution(*m.head, set, row, &w.terms, &a);
    HeadAttribution(*m.head, set, versus, &w.terms, &b);
    for (const ContrastTerm& t : Contrast(a, b)) {
      InputAttribution g = t.a;
      g.value_attribution = t.difference();
      out->groups.push_back(g);
      out->versus_values.push_back(t.value_b);
    }
    out->class_agnostic = true;
    out->segments = 0;
    out->logit = a.logit;
    out->baseline_logit = b.logit;
    return Status::Ok();
  }
  const std::shared_ptr<const AttributionNet> an = NetOf(m);
  const NetD& net = an->net;
  const EncodedBatch<float>& batch = scored.impl_->batch;
  std::shared_ptr<const PathMemo> memo;
  {
    std::lock_guard<std::mutex> lock(scored.impl_->attribution_mu);
    memo = scored.impl_->attribution_paths;
  }
  // Each row's path as Attribute built it, or built here.
  thread_local std::vector<InputAttribution> built_a, built_b;
  thread_local RowPath path_a, path_b;
  const PathMemo::Built* kept_a = memo ? memo->Find(static_cast<Eigen::Index>(row)) : nullptr;
  if (!kept_a) BuildPath(m, *an, set, row, batch, static_cast<Eigen::Index>(row), &path_a, &built_a);
  const RowPath& pa = kept_a ? kept_a->path : path_a;
  const std::vector<InputAttribution>& ga = kept_a ? kept_a->groups : built_a;
  out->class_agnostic = false;
  if (SameInputs(batch, static_cast<Eigen::Index>(row), static_cast<Eigen::Index>(versus))) {
    // The same inputs (alike grasps): nothing separates them.
    w.keep.assign(ga.size(), 1.0);
    out->logit = out->baseline_logit = LogOdds(Evaluate(net, pa, w.keep));
    out->segments = 0;
    return Status::Ok();
  }
  const PathMemo::Built* kept_b = memo ? memo->Find(static_cast<Eigen::Index>(versus)) : nullptr;
  if (!kept_b) BuildPath(m, *an, set, versus, batch, static_cast<Eigen::Index>(versus), &path_b, &built_b);
  const RowPath& pb = kept_b ? kept_b->path : path_b;
  const std::vector<InputAttribution>& gb = kept_b ? kept_b->groups : built_b;
  // The path from b's inputs to a's: start at b (the common baseline plus b's directions), each
  // group's direction a's minus b's. A group only one row has moves from (or to) the baseline.
  thread_local std::vector<int> b_of, extra;
  thread_local std::vector<uint64_t> keys_a;
  b_of.assign(ga.size(), -1);
  extra.clear();
  keys_a.resize(ga.size());
  for (size_t i = 0; i < ga.size(); ++i) keys_a[i] = ga[i].key();
  for (size_t j = 0; j < gb.size(); ++j) {
    const uint64_t key = gb[j].key();
    bool found = false;
    for (size_t i = 0; i < ga.size() && !found; ++i)
      if (b_of[i] < 0 && keys_a[i] == key) b_of[i] = static_cast<int>(j), found = true;
    if (!found) extra.push_back(static_cast<int>(j));
  }
  const Eigen::Index G = static_cast<Eigen::Index>(ga.size() + extra.size());
  RowPath& c = w.path;
  const Eigen::Index h = pa.U.cols();
  c.U.resize(G, h);  // every row is written below
  c.DW.resize(G, 3);
  c.A = pa.A;
  c.w0 = pa.w0;
  // Element by element (the rows are row-major): the same sums and differences as row operations
  // (each entry one addition or subtraction, so vectorised the same bits).
  auto add_row = [](double* __restrict to, const double* __restrict x, Eigen::Index n) {
    for (Eigen::Index k = 0; k < n; ++k) to[k] += x[k];
  };
  auto difference = [](double* __restrict to, const double* __restrict x, const double* __restrict y, Eigen::Index n) {
    for (Eigen::Index k = 0; k < n; ++k) to[k] = x[k] - y[k];
  };
  for (Eigen::Index j = 0; j < pb.U.rows(); ++j) {
    if (h > 0) add_row(c.A.data(), pb.U.data() + j * h, h);
    c.w0 += pb.DW.row(j);
  }
  for (size_t i = 0; i < ga.size(); ++i) {
    const Eigen::Index gi = static_cast<Eigen::Index>(i);
    if (b_of[i] >= 0) {
      difference(c.U.data() + gi * h, pa.U.data() + gi * h, pb.U.data() + b_of[i] * h, h);
      difference(c.DW.data() + gi * 3, pa.DW.data() + gi * 3, pb.DW.data() + b_of[i] * 3, 3);
    } else {
      std::copy_n(pa.U.data() + gi * h, h, c.U.data() + gi * h);
      std::copy_n(pa.DW.data() + gi * 3, 3, c.DW.data() + gi * 3);
    }
    out->groups.push_back(ga[i]);
    out->versus_values.push_back(b_of[i] >= 0 ? gb[static_cast<size_t>(b_of[i])].value : std::string_view());
  }
  for (size_t k = 0; k < extra.size(); ++k) {
    const Eigen::Index gi = static_cast<Eigen::Index>(ga.size() + k);
    c.U.row(gi) = -pb.U.row(extra[k]);
    c.DW.row(gi) = -pb.DW.row(extra[k]);
    InputAttribution g = gb[static_cast<size_t>(extra[k])];
    g.value = {};
    out->groups.push_back(g);
    out->versus_values.push_back(gb[static_cast<size_t>(extra[k])].value);
  }
  // Parts: the same parts (one object); b's part inputs are the start, a's minus b's the direction.
  const Eigen::Index P = pa.P0.rows();
  c.P0 = pa.P0;
  c.PD.setZero(2 * P, pa.PD.cols());
  c.part_group.assign(static_cast<size_t>(2 * P), -1);
  auto group_of = [&](bool in_a, int index) -> int {  // index in `out` of a's (or b's) group `index`
    if (index < 0) return -1;
    if (in_a) return index;
    for (size_t i = 0; i < b_of.size(); ++i)
      if (b_of[i] == index) return static_cast<int>(i);
    for (size_t k = 0; k < extra.size(); ++k)
      if (extra[k] == index) return static_cast<int>(ga.size() + k);
    return -1;
  };
  for (Eigen::Index r = 0; r < 2 * P; ++r) {
    const int ia = pa.part_group[static_cast<size_t>(r)], ib = pb.part_group[static_cast<size_t>(r)];
    if (ib >= 0) c.P0.row(r / 2) += pb.PD.row(r);
    if (ia >= 0) c.PD.row(r) += pa.PD.row(r);
    if (ib >= 0) c.PD.row(r) -= pb.PD.row(r);
    const int g = ia >= 0 ? group_of(true, ia) : group_of(false, ib);
    c.part_group[static_cast<size_t>(r)] = g;
  }
  out->class_agnostic = false;
  w.Use(an);
  out->segments = Shares(net, c, &w.values, &w.keep, &out->baseline_logit, &out->logit, &w.versus);
  for (size_t g = 0; g < out->groups.size(); ++g) out->groups[g].value_attribution = w.values[g];
  // Groups whose input is the same in both rows have no direction: left out (in one pass).
  size_t kept = 0;
  for (size_t g = 0; g < out->groups.size(); ++g) {
    const Eigen::Index gi = static_cast<Eigen::Index>(g);
    bool moves = (h > 0 && c.U.row(gi).squaredNorm() > 0) || c.DW.row(gi).squaredNorm() > 0;
    for (Eigen::Index r = 0; r < 2 * P && !moves; ++r)
      moves = c.part_group[static_cast<size_t>(r)] == static_cast<int>(g) && c.PD.row(r).squaredNorm() > 0;
    if (!moves) continue;
    out->groups[kept] = out->groups[g];
    out->versus_values[kept] = out->versus_values[g];
    ++kept;
  }
  out->groups.resize(kept);
  out->versus_values.resize(kept);
  return Status::Ok();
}

std::vector<ContrastTerm> Contrast(const Attribution& a, const Attribution& b) {
  std::vector<ContrastTerm> out;
  out.reserve(a.groups.size() + b.groups.size());
  std::vector<bool> matched(b.groups.size(), false);
  for (const InputAttribution& g : a.groups) {
    ContrastTerm t{g, g.value_attribution, 0.0, {}};
    for (size_t j = 0; j < b.groups.size(); ++j)
      if (!matched[j] && b.groups[j].key() == g.key()) {
        matched[j] = true;
        t.in_b = b.groups[j].value_attribution;
        t.value_b = b.groups[j].value;
        break;
      }
    out.push_back(t);
  }
  for (size_t j = 0; j < b.groups.size(); ++j) {
    if (matched[j]) continue;
    ContrastTerm t{b.groups[j], 0.0, b.groups[j].value_attribution, b.groups[j].value};
    t.a.value = {};
    out.push_back(t);
  }
  std::erase_if(out, [](const ContrastTerm& t) { return t.difference() == 0.0; });
  std::stable_sort(out.begin(), out.end(),
                   [](const ContrastTerm& x, const ContrastTerm& y) { return std::abs(x.difference()) > std::abs(y.difference()); });
  return out;
}

}  // namespace cage::embeddings
