// Exact attributions (attribution.h): the row's inputs as named groups, each a straight line from
// the baseline, and integrated gradients along it computed piece by piece where the network is
// linear; rows of the class-agnostic head by its exact terms.
//
// Why exact and not sampled: the network is linear between the points where a ReLU or a max
// pooling switches, so the path splits into pieces on each of which the logits' gradient is
// constant; only the softmax bends F on a piece, and F's derivative along it is
// σ-weighted sums of the logits' slopes, whose integral has a closed form (softplus). A Riemann
// sum would need hundreds of forward passes for 1e-6; this needs one small pass per piece (a few
// dozen per row) and completeness holds to rounding.
#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <unordered_map>

#include "cage/embeddings/attribution.h"
#include "cage/embeddings/model.h"
#include "model_internal.h"

namespace cage::embeddings {
namespace {

using MatD = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowD = Eigen::RowVectorXd;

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

// The network's weights in double (per call: a few thousand numbers).
struct NetD {
  bool wide = false, deep = false, parts = false, max_pool = false;
  int d = 0, pd = 0, h1 = 0;
  MatD part_w, first_top;  // 2d x pd; pd x h1 (the pooled parts' rows of the first layer)
  RowD part_b;
  std::vector<MatD> w;     // hidden layers: W_l (in x out)
  std::vector<RowD> b;
  void From(const Network<float>& net) {
    const NetShape& s = net.shape;
    wide = s.use_wide;
    deep = s.use_deep;
    parts = deep && s.use_parts;
    max_pool = s.max_pool;
    d = s.embedding_dim;
    pd = s.part_dim;
    h1 = s.FirstWidth();
    if (parts) {
      part_w = net.params[internal::kPartW].cast<double>();
      part_b = net.params[internal::kPartB].row(0).cast<double>();
      first_top = net.params[internal::kFirstObj].topRows(pd).cast<double>();
    }
    w.clear();
    b.clear();
    if (!deep) return;
    for (size_t l = 0; l < s.hidden.size(); ++l) {
      w.push_back(net.params[internal::kLayersBegin + 2 * l].cast<double>());
      b.push_back(net.params[internal::kLayersBegin + 2 * l + 1].row(0).cast<double>());
    }
  }
};

// One row as lines from the baseline: input(m) = baseline + m_G (input - baseline) per group G.
struct RowPath {
  RowD A;            // first-layer pre-activation at the baseline, without the parts
  MatD U;            // G x h1: each group's first-layer direction (not the parts')
  MatD DW;           // G x 3: each group's wide-logit direction
  Eigen::RowVector3d w0 = Eigen::RowVector3d::Zero();  // wide logits at the baseline
  MatD P0;           // P x pd: part pre-activations at the baseline
  MatD PD;           // 2P x pd: part j's affordance direction (row 2j), material direction (2j + 1)
  std::vector<int> part_group;  // 2P: the group of each PD row (-1: none)
};

double Softplus(double x) { return x > 0 ? x + std::log1p(std::exp(-x)) : std::log1p(std::exp(x)); }
double Sigmoid(double x) { return x >= 0 ? 1.0 / (1.0 + std::exp(-x)) : std::exp(x) / (1.0 + std::exp(x)); }
// F = l2 - log(exp l0 + exp l1).
double LogOdds(const Eigen::RowVector3d& l) {
  const double m = std::max(l(0), l(1));
  return l(2) - (m + std::log(std::exp(l(0) - m) + std::exp(l(1) - m)));
}

// A unit is on over the piece that starts here: positive, or at zero and rising.
inline bool On(double q, double slope) {
  constexpr double kTol = 1e-12;
  return q > kTol || (q >= -kTol && slope > 0);
}

// The logits at `keep` (per group).
Eigen::RowVector3d Evaluate(const NetD& net, const RowPath& r, std::span<const double> keep) {
  Eigen::RowVector3d logits = r.w0;
  const Eigen::Index G = r.U.rows();
  for (Eigen::Index g = 0; g < G; ++g) logits += keep[g] * r.DW.row(g);
  if (!net.deep) return logits;
  RowD z = r.A;
  for (Eigen::Index g = 0; g < G; ++g) z += keep[g] * r.U.row(g);
  const Eigen::Index P = r.P0.rows();
  if (net.parts && P > 0) {
    RowD pooled = RowD::Zero(net.pd);
    if (net.max_pool) pooled.setConstant(-std::numeric_limits<double>::infinity());
    for (Eigen::Index j = 0; j < P; ++j) {
      RowD p = r.P0.row(j);
      for (int k = 0; k < 2; ++k)
        if (const int g = r.part_group[2 * j + k]; g >= 0) p += keep[g] * r.PD.row(2 * j + k);
      p = p.cwiseMax(0.0);
      if (net.max_pool) pooled = pooled.cwiseMax(p);
      else pooled += p;
    }
    if (!net.max_pool) pooled /= double(P);
    z += pooled * net.first_top;
  }
  for (size_t l = 0; l < net.w.size(); ++l) z = z.cwiseMax(0.0) * net.w[l] + net.b[l];
  return logits + z;
}

// Working memory of Integrate (per thread): a row's pieces allocate nothing after the first row.
struct IntegrateScratch {
  RowD D, Gz, pooled, pooled_s, gp;
  MatD S, Gp, act, act_s;
  Eigen::Array<bool, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> part_on;
  std::vector<RowD> z, zs, g;  // per layer: pre-activation, its slope, F's covector
  std::vector<Eigen::Array<bool, 1, Eigen::Dynamic>> masks;
  std::vector<int> best;
};

// Integrated gradients along keep = (α, ..., α), α from 0 to 1, piece by piece. Returns the
// groups' values and the number of pieces.
int Integrate(const NetD& net, const RowPath& r, IntegrateScratch& x, std::vector<double>* out) {
  const Eigen::Index G = r.U.rows(), P = net.parts ? r.P0.rows() : 0;
  const Eigen::RowVector3d dw = r.DW.colwise().sum();
  const size_t L = net.w.size();
  if (net.deep) {
    x.D.noalias() = r.U.colwise().sum();
    x.Gz.setZero(net.h1);
    x.z.resize(L + 1);
    x.zs.resize(L + 1);
    x.g.resize(L + 1);
    x.masks.resize(L);
    x.z[0].resize(net.h1);
    for (size_t k = 0; k < L; ++k) {
      x.z[k + 1].resize(net.w[k].cols());
      x.masks[k].resize(net.w[k].rows());
    }
  }
  if (P > 0) {
    x.S.setZero(P, net.pd);  // part pre-activation slopes along the path
    for (Eigen::Index j = 0; j < P; ++j)
      for (int k = 0; k < 2; ++k)
        if (r.part_group[2 * j + k] >= 0) x.S.row(j) += r.PD.row(2 * j + k);
    x.Gp.setZero(P, net.pd);  // ∫ dF/d(part pre-activation) dα
    x.act.resize(P, net.pd);
    x.act_s.resize(P, net.pd);
    x.part_on.resize(P, net.pd);
    x.best.assign(static_cast<size_t>(net.pd), 0);
  }
  Eigen::RowVector3d Gw = Eigen::RowVector3d::Zero();
  double a = 0.0;
  int pieces = 0;
  while (a < 1.0 && pieces < 100000) {
    double t = 1.0;
    auto crossing = [&](double q, double s, bool on) {  // where a unit at q with slope s switches
      if ((on && s < 0) || (!on && s > 0)) {
        const double at = a - q / s;
        if (at > a) t = std::min(t, at);
      }
    };
    Eigen::RowVector3d l = r.w0 + a * dw, ls = dw;
    if (net.deep) {
      RowD& z = x.z[0];
      RowD& zs = x.zs[0];
      z.noalias() = r.A + a * x.D;
      zs = x.D;
      if (P > 0) {
        for (Eigen::Index j = 0; j < P; ++j)
          for (int c = 0; c < net.pd; ++c) {
            const double q = r.P0(j, c) + a * x.S(j, c), s = x.S(j, c);
            const bool on = On(q, s);
            x.part_on(j, c) = on;
            x.act(j, c) = on ? q : 0.0;
            x.act_s(j, c) = on ? s : 0.0;
            crossing(q, s, on);
          }
        if (net.max_pool) {
          x.pooled.resize(net.pd);
          x.pooled_s.resize(net.pd);
          for (int c = 0; c < net.pd; ++c) {
            int k = 0;  // the arg-max over the piece: the largest, then the steepest
            for (int j = 1; j < P; ++j)
              if (x.act(j, c) > x.act(k, c) + 1e-12 || (x.act(j, c) >= x.act(k, c) - 1e-12 && x.act_s(j, c) > x.act_s(k, c)))
                k = j;
            x.best[static_cast<size_t>(c)] = k;
            x.pooled(c) = x.act(k, c);
            x.pooled_s(c) = x.act_s(k, c);
            for (int j = 0; j < P; ++j)
              if (j != k && x.act_s(j, c) > x.act_s(k, c))
                crossing(x.act(j, c) - x.act(k, c), x.act_s(j, c) - x.act_s(k, c), false);
          }
        } else {
          x.pooled.noalias() = x.act.colwise().sum() / double(P);
          x.pooled_s.noalias() = x.act_s.colwise().sum() / double(P);
        }
        z.noalias() += x.pooled * net.first_top;
        zs.noalias() += x.pooled_s * net.first_top;
      }
      for (size_t k = 0; k < L; ++k) {
        RowD& h = x.z[k];
        RowD& hs = x.zs[k];
        for (Eigen::Index c = 0; c < h.size(); ++c) {
          const bool on = On(h(c), hs(c));
          x.masks[k](c) = on;
          crossing(h(c), hs(c), on);
          if (!on) h(c) = hs(c) = 0.0;
        }
        x.z[k + 1].noalias() = h * net.w[k];
        x.z[k + 1] += net.b[k];
        x.zs[k + 1].noalias() = hs * net.w[k];
      }
      l += x.z[L];
      ls += x.zs[L];
    }
    // F's derivative on the piece: (-σ(l0 - l1), -σ(l1 - l0), 1) · the logits' slopes.
    const double len = t - a, c0 = l(0) - l(1), cs = ls(0) - ls(1);
    const double i0 = std::abs(cs * len) > 1e-7 ? (Softplus(c0 + cs * len) - Softplus(c0)) / cs
                                                 : len * Sigmoid(c0 + 0.5 * cs * len);
    const Eigen::RowVector3d g(-i0, -(len - i0), len);
    Gw += g;
    if (net.deep) {
      x.g[L] = g;
      for (size_t k = L; k-- > 0;) {
        x.g[k].noalias() = x.g[k + 1] * net.w[k].transpose();
        for (Eigen::Index c = 0; c < x.g[k].size(); ++c)
          if (!x.masks[k](c)) x.g[k](c) = 0.0;
      }
      const RowD& gz = x.g[0];
      x.Gz += gz;
      if (P > 0) {
        x.gp.noalias() = gz * net.first_top.transpose();
        for (int c = 0; c < net.pd; ++c) {
          if (net.max_pool) {
            const int j = x.best[static_cast<size_t>(c)];
            if (x.part_on(j, c)) x.Gp(j, c) += x.gp(c);
          } else {
            for (Eigen::Index j = 0; j < P; ++j)
              if (x.part_on(j, c)) x.Gp(j, c) += x.gp(c) / double(P);
          }
        }
      }
    }
    a = t;
    ++pieces;
  }
  out->assign(static_cast<size_t>(G), 0.0);
  for (Eigen::Index gi = 0; gi < G; ++gi) {
    double v = r.DW.row(gi).dot(Gw);
    if (net.deep) v += r.U.row(gi).dot(x.Gz);
    (*out)[static_cast<size_t>(gi)] = v;
  }
  for (Eigen::Index j = 0; j < P; ++j)
    for (int k = 0; k < 2; ++k)
      if (const int gi = r.part_group[2 * j + k]; gi >= 0) (*out)[static_cast<size_t>(gi)] += r.PD.row(2 * j + k).dot(x.Gp.row(j));
  return pieces;
}

}  // namespace

// Builds the groups of batch row `b` (set row `row`) into `path` and `groups`.
static void BuildPath(const WideDeepModel::Impl& m, const NetD& net, const ExampleSet& set, size_t row,
                      const EncodedBatch<float>& batch, Eigen::Index b, RowPath* path,
                      std::vector<InputAttribution>* groups) {
  groups->clear();
  const NetShape& shape = m.net.shape;
  const auto& params = m.net.params;
  const int h1 = net.h1;
  // Rows of the directions, grown per group.
  std::vector<RowD> U;
  std::vector<Eigen::RowVector3d> DW;
  RowD A = net.deep ? RowD(params[internal::kFirstB].row(0).cast<double>()) : RowD();
  Eigen::RowVector3d w0 = Eigen::RowVector3d::Zero();
  if (net.wide) {
    w0 = params[internal::kWideB].row(0).cast<double>();
    for (const WideGroup& g : m.groups) w0 += params[internal::kWideW].row(g.offset).cast<double>();
  }
  auto add = [&](InputGroupKind kind, int index, int part, std::string_view name, std::string_view value) {
    groups->push_back({kind, index, part, name, value, 0.0});
    U.push_back(RowD::Zero(net.deep ? h1 : 0));
    DW.push_back(Eigen::RowVector3d::Zero());
    return groups->size() - 1;
  };
  auto wide_delta = [&](size_t k, int slot) {  // wide group k's slot against its OOV slot
    if (!net.wide) return Eigen::RowVector3d(Eigen::RowVector3d::Zero());
    const WideGroup& g = m.groups[k];
    return Eigen::RowVector3d(params[internal::kWideW].row(slot).cast<double>() -
                              params[internal::kWideW].row(g.offset).cast<double>());
  };
  const int* wide_ids = batch.wide.data() + b * batch.wide.cols();
  int cat[kAllFields];
  for (int f = 0; f < kFieldCount; ++f) cat[f] = batch.cat(b, f);
  for (int f = kFieldCount; f < kAllFields; ++f) cat[f] = batch.sem(b, f - kFieldCount);
  // The first-layer rows of the embeddings and of the one-hot semantic columns.
  int emb_col[kFieldCount];
  for (int f = 0, col = 0; f < kFieldCount; ++f) {
    emb_col[f] = shape.use_field[f] ? col : -1;
    if (shape.use_field[f]) col += shape.embedding_dim;
  }
  const int grasp_sem0 = m.grasp_std.dim() + m.site_std.dim();
  const int object_sem0 = (shape.use_parts ? shape.part_dim : 0) + m.object_std.dim();
  int sem_col[kAllFields] = {};
  for (int f = kFieldCount, gc = 0, oc = 0; f < kAllFields; ++f) {
    const int size = m.vocabs[kFieldVocab[f]].size();
    if (f < kFirstObjectSemantic) sem_col[f] = grasp_sem0 + gc, gc += size;
    else sem_col[f] = object_sem0 + oc, oc += size;
  }
  const bool sem_deep = net.deep && m.SemanticDeep();

  // Categorical fields: embedding (or one-hot) and wide one-hot.
  for (int f = 0; f < kAllFields; ++f) {
    if (!m.FieldUsed(f)) continue;
    const int id = cat[f];
    RowD u = RowD::Zero(net.deep ? h1 : 0), base = RowD::Zero(net.deep ? h1 : 0);
    if (net.deep && f < kFieldCount && emb_col[f] >= 0) {
      const Mat<float>& table = params[internal::TableOf(f)];
      const auto block = params[internal::kFirstEmb].middleRows(emb_col[f], shape.embedding_dim).cast<double>();
      base = table.row(0).cast<double>() * block;
      u = table.row(id).cast<double>() * block - base;
    } else if (sem_deep && f >= kFieldCount) {
      const Mat<float>& W = f < kFirstObjectSemantic ? params[internal::kFirstGrasp] : params[internal::kFirstObj];
      base = W.row(sem_col[f]).cast<double>();
      u = W.row(sem_col[f] + id).cast<double>() - base;
    }
    if (net.deep) A += base;
    Eigen::RowVector3d dw = Eigen::RowVector3d::Zero();
    for (size_t k = 0; k < m.groups.size(); ++k)
      if (m.groups[k].field == f) dw = wide_delta(k, wide_ids[k]);
    if (id == 0) continue;  // at the baseline already
    const size_t gi = add(InputGroupKind::kField, f, -1, kFieldNames[f], m.vocabs[kFieldVocab[f]].values[id]);
    U[gi] = u;
    DW[gi] = dw;
  }
  // Crosses (wide only).
  if (net.wide) {
    for (size_t k = 0; k < m.groups.size(); ++k) {
      const WideGroup& g = m.groups[k];
      if (g.cross < 0 || wide_ids[k] == g.offset) continue;
      const std::string_view name = m.WideName(wide_ids[k]);  // "task×class=handover×bowl"
      const size_t eq = name.find('=');
      const size_t gi = add(InputGroupKind::kCross, g.cross, -1, name.substr(0, eq), name.substr(eq + 1));
      DW[gi] = wide_delta(k, wide_ids[k]);
    }
  }
  // Parts.
  const int u_obj = batch.object[b];
  const int q0 = batch.part_offsets[u_obj], P = net.parts ? batch.part_offsets[u_obj + 1] - q0 : 0;
  const std::vector<PartFeature>& parts = set.object_of(row).parts;
  path->P0.resize(P, net.pd);
  path->PD.setZero(2 * P, net.pd);
  path->part_group.assign(static_cast<size_t>(2 * P), -1);
  if (P > 0) {
    const Mat<float>& ta = params[internal::kTableAffordance];
    const Mat<float>& tm = params[internal::kTableMaterial];
    const int dd = shape.embedding_dim;
    const MatD wa = net.part_w.topRows(dd), wm = net.part_w.bottomRows(dd);
    const RowD base = ta.row(0).cast<double>() * wa + tm.row(0).cast<double>() * wm + net.part_b;
    for (int j = 0; j < P; ++j) {
      path->P0.row(j) = base;
      const int ids[2] = {batch.parts(q0 + j, 0), batch.parts(q0 + j, 1)};
      for (int k = 0; k < 2; ++k) {
        if (ids[k] == 0) continue;
        const Mat<float>& table = k == 0 ? ta : tm;
        path->PD.row(2 * j + k) = (table.row(ids[k]).cast<double>() - table.row(0).cast<double>()) * (k == 0 ? wa : wm);
        const std::string_view value = static_cast<size_t>(j) < parts.size()
                                           ? std::string_view(k == 0 ? parts[j].affordance : parts[j].material)
                                           : std::string_view(m.vocabs[k == 0 ? kVAffordance : kVMaterial].values[ids[k]]);
        path->part_group[2 * j + k] = static_cast<int>(
            add(k == 0 ? InputGroupKind::kPartAffordance : InputGroupKind::kPartMaterial, k, j,
                k == 0 ? "part affordance" : "part material", value));
      }
    }
  }
  // Dense inputs: the grasp's quantities, the image-patch features, the object descriptor.
  if (net.deep) {
    const float* gd = batch.grasp_dense.data() + b * batch.grasp_dense.cols();
    const Mat<float>& Wg = params[internal::kFirstGrasp];
    const bool sg_layout = m.grasp_std.dim() >= 5;
    auto quantity = [&](int kind, int index) {
      const std::string_view name = kind == 0 ? kQuantityNames[index] : (index == 0 ? "image-patch features" : "object shape descriptor");
      const InputGroupKind k = kind == 0 ? InputGroupKind::kQuantity : InputGroupKind::kDescriptor;
      for (size_t gi = 0; gi < groups->size(); ++gi)
        if ((*groups)[gi].kind == k && (*groups)[gi].index == index) return gi;
      return add(k, index, -1, name, "");
    };
    auto dense = [&](size_t gi, const Mat<float>& W, int row, float x) {
      if (x != 0.0f) U[gi] += double(x) * W.row(row).cast<double>();
    };
    for (int c = 0; c < m.grasp_std.dim(); ++c) {
      if (gd[c] == 0.0f) continue;
      const size_t gi = !sg_layout ? quantity(0, kGraspDescriptor) : c < 5 ? quantity(0, kSgGraspQuantity[c]) : quantity(1, 0);
      dense(gi, Wg, c, gd[c]);
    }
    for (int c = 0; c < m.site_std.dim(); ++c) {
      const float x = gd[m.grasp_std.dim() + c];
      if (x == 0.0f) continue;
      dense(m.site_std.dim() == 5 ? quantity(0, kSiteQuantity[c]) : quantity(0, kGraspDescriptor), Wg, m.grasp_std.dim() + c, x);
    }
    const float* od = batch.object_dense.data() + u_obj * batch.object_dense.cols();
    const int obj0 = shape.use_parts ? shape.part_dim : 0;
    for (int c = 0; c < m.object_std.dim(); ++c)
      if (od[c] != 0.0f) dense(quantity(1, 1), params[internal::kFirstObj], obj0 + c, od[c]);
  }
  const Eigen::Index G = static_cast<Eigen::Index>(groups->size());
  path->A = A;
  path->w0 = w0;
  path->U.resize(G, net.deep ? h1 : 0);
  path->DW.resize(G, 3);
  for (Eigen::Index g = 0; g < G; ++g) {
    if (net.deep) path->U.row(g) = U[static_cast<size_t>(g)];
    path->DW.row(g) = DW[static_cast<size_t>(g)];
  }
}

namespace {
struct AttributionScratch {
  NetD net;
  RowPath path;
  std::vector<double> values, keep;
  std::vector<ClassAgnosticHead::Contribution> terms;
  std::unordered_map<std::string, size_t> seen;
  IntegrateScratch integrate;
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
  w.net.From(m.net);
  out->resize(rows.size());
  // Rows with the same network inputs (alike grasps on one part, when the model reads no grasp
  // descriptor) have the same attribution: computed once.
  const EncodedBatch<float>& batch = scored.impl_->batch;
  auto bytes = [](const auto& m, Eigen::Index r) {
    const size_t n = static_cast<size_t>(m.cols()) * sizeof(typename std::decay_t<decltype(m)>::Scalar);
    return std::string_view(reinterpret_cast<const char*>(m.data()) + static_cast<size_t>(r) * n, n);
  };
  std::unordered_map<std::string, size_t>& seen = w.seen;
  seen.clear();
  for (size_t i = 0; i < rows.size(); ++i) {
    const size_t row = rows[i];
    if (row >= set.size()) return InvalidArgumentError("row " + std::to_string(row) + " out of range");
    Attribution& a = (*out)[i];
    a.groups.clear();
    a.class_agnostic = false;
    if (m.Unfamiliar(set, row)) {
      HeadAttribution(*m.head, set, row, &w.terms, &a);
      continue;
    }
    const Eigen::Index b = static_cast<Eigen::Index>(row);
    std::string key(reinterpret_cast<const char*>(&batch.object[static_cast<size_t>(b)]), sizeof(int));
    for (std::string_view part : {bytes(batch.cat, b), bytes(batch.sem, b), bytes(batch.wide, b), bytes(batch.grasp_dense, b)})
      key.append(part);
    if (auto [it, fresh] = seen.emplace(std::move(key), i); !fresh) {
      a = (*out)[it->second];
      continue;
    }
    BuildPath(m, w.net, set, row, scored.impl_->batch, static_cast<Eigen::Index>(row), &w.path, &a.groups);
    a.segments = Integrate(w.net, w.path, w.integrate, &w.values);
    for (size_t g = 0; g < a.groups.size(); ++g) a.groups[g].value_attribution = w.values[g];
    w.keep.assign(a.groups.size(), 1.0);
    a.logit = LogOdds(Evaluate(w.net, w.path, w.keep));
    w.keep.assign(a.groups.size(), 0.0);
    a.baseline_logit = LogOdds(Evaluate(w.net, w.path, w.keep));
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
  w.net.From(m.net);
  std::vector<InputAttribution> groups;
  BuildPath(m, w.net, set, row, scored.impl_->batch, static_cast<Eigen::Index>(row), &w.path, &groups);
  if (groups.size() != keep.size()) return InvalidArgumentError("ProbabilitiesKeeping: the attribution is not of this row");
  const Eigen::RowVector3d l = Evaluate(w.net, w.path, keep);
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
  w.net.From(m.net);
  const EncodedBatch<float>& batch = scored.impl_->batch;
  std::vector<InputAttribution> ga, gb;
  RowPath pa, pb;
  BuildPath(m, w.net, set, row, batch, static_cast<Eigen::Index>(row), &pa, &ga);
  BuildPath(m, w.net, set, versus, batch, static_cast<Eigen::Index>(versus), &pb, &gb);
  // The path from b's inputs to a's: start at b (the common baseline plus b's directions), each
  // group's direction a's minus b's. A group only one row has moves from (or to) the baseline.
  std::vector<int> b_of(ga.size(), -1), extra;
  for (size_t j = 0; j < gb.size(); ++j) {
    bool found = false;
    for (size_t i = 0; i < ga.size() && !found; ++i)
      if (b_of[i] < 0 && ga[i].key() == gb[j].key()) b_of[i] = static_cast<int>(j), found = true;
    if (!found) extra.push_back(static_cast<int>(j));
  }
  const Eigen::Index G = static_cast<Eigen::Index>(ga.size() + extra.size());
  RowPath& c = w.path;
  const Eigen::Index h = pa.U.cols();
  c.U.setZero(G, h);
  c.DW.setZero(G, 3);
  c.A = pa.A;
  c.w0 = pa.w0;
  for (Eigen::Index j = 0; j < pb.U.rows(); ++j) {
    if (h > 0) c.A += pb.U.row(j);
    c.w0 += pb.DW.row(j);
  }
  for (size_t i = 0; i < ga.size(); ++i) {
    const Eigen::Index gi = static_cast<Eigen::Index>(i);
    c.U.row(gi) = pa.U.row(gi);
    c.DW.row(gi) = pa.DW.row(gi);
    if (b_of[i] >= 0) {
      c.U.row(gi) -= pb.U.row(b_of[i]);
      c.DW.row(gi) -= pb.DW.row(b_of[i]);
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
  out->segments = Integrate(w.net, c, w.integrate, &w.values);
  for (size_t g = 0; g < out->groups.size(); ++g) out->groups[g].value_attribution = w.values[g];
  w.keep.assign(out->groups.size(), 1.0);
  out->logit = LogOdds(Evaluate(w.net, c, w.keep));
  w.keep.assign(out->groups.size(), 0.0);
  out->baseline_logit = LogOdds(Evaluate(w.net, c, w.keep));
  // Groups whose input is the same in both rows have no direction: left out.
  for (size_t g = out->groups.size(); g-- > 0;) {
    const Eigen::Index gi = static_cast<Eigen::Index>(g);
    bool moves = (h > 0 && c.U.row(gi).squaredNorm() > 0) || c.DW.row(gi).squaredNorm() > 0;
    for (Eigen::Index r = 0; r < 2 * P && !moves; ++r)
      moves = c.part_group[static_cast<size_t>(r)] == static_cast<int>(g) && c.PD.row(r).squaredNorm() > 0;
    if (moves) continue;
    out->groups.erase(out->groups.begin() + static_cast<long>(g));
    out->versus_values.erase(out->versus_values.begin() + static_cast<long>(g));
  }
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
