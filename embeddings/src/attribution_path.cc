// The path integral of an exact attribution (attribution_internal.h): integrated gradients of
// the log-odds F along a straight path through the network's input space, exact because the
// network is piecewise linear along it.
//
// Why two integrators: on each linear piece the logits' gradient is constant, so the integral is
// a sum over pieces; IntegrateByPieces does a full forward and backward pass per piece (any
// network, max pooling included). Integrate walks the same pieces as events: between two kinks
// nothing changes, and at a kink one unit switches, which changes the slopes below it (the
// forward direction) and the logits' Jacobian above it (the backward direction) by a rank-one
// term. A row of the starter model has ~40 kinks and ~100 units: a few hundred multiply-adds per
// kink instead of two passes over every layer. Same pieces, same sums up to rounding.
#include <algorithm>
#include <cmath>
#include <limits>

#include "attribution_internal.h"

namespace cage::embeddings::attribution_internal {
namespace {

double Softplus(double x) { return x > 0 ? x + std::log1p(std::exp(-x)) : std::log1p(std::exp(x)); }
double Sigmoid(double x) { return x >= 0 ? 1.0 / (1.0 + std::exp(-x)) : std::exp(x) / (1.0 + std::exp(x)); }
// A unit is on over the piece that starts here: positive, or at zero and rising.
inline bool On(double q, double slope) {
  constexpr double kTol = 1e-12;
  return q > kTol || (q >= -kTol && slope > 0);
}


// F's integral over a piece of length `len` on which the logits start at l with slopes ls, as
// the covector g with ∫ dF = g · (logits' slopes): dF/dα = (-σ(l0 - l1), -σ(l1 - l0), 1) · ls,
// whose first entry integrates in closed form (softplus).
Eigen::RowVector3d PieceCovector(const Eigen::RowVector3d& l, const Eigen::RowVector3d& ls, double len) {
  const double c0 = l(0) - l(1), cs = ls(0) - ls(1);
  const double i0 = std::abs(cs * len) > 1e-7 ? (Softplus(c0 + cs * len) - Softplus(c0)) / cs
                                               : len * Sigmoid(c0 + 0.5 * cs * len);
  return Eigen::RowVector3d(-i0, -(len - i0), len);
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

}  // namespace

double LogOdds(const Eigen::RowVector3d& l) {
  const double m = std::max(l(0), l(1));
  return l(2) - (m + std::log(std::exp(l(0) - m) + std::exp(l(1) - m)));
}

// The logits at `keep` (per group).
Eigen::RowVector3d Evaluate(const NetD& net, const RowPath& r, std::span<const double> keep) {
  Eigen::RowVector3d logits = r.w0;
  const Eigen::Index G = r.U.rows();
  for (Eigen::Index g = 0; g < G; ++g) logits += keep[g] * r.DW.row(g);
  if (!net.deep) return logits;
  thread_local RowD z, next;
  z = r.A;
  for (Eigen::Index g = 0; g < G; ++g) z += keep[g] * r.U.row(g);
  const Eigen::Index P = r.P0.rows();
  if (net.parts && P > 0) {
    thread_local RowD pooled;
    pooled.setZero(net.pd);
    if (net.max_pool) pooled.setConstant(-std::numeric_limits<double>::infinity());
    thread_local RowD p;
    for (Eigen::Index j = 0; j < P; ++j) {
      p = r.P0.row(j);
      for (int k = 0; k < 2; ++k)
        if (const int g = r.part_group[2 * j + k]; g >= 0) p += keep[g] * r.PD.row(2 * j + k);
      p = p.cwiseMax(0.0);
      if (net.max_pool) pooled = pooled.cwiseMax(p);
      else pooled += p;
    }
    if (!net.max_pool) pooled /= double(P);
    z += pooled * net.first_top;
  }
  for (size_t l = 0; l < net.w.size(); ++l) {
    next.noalias() = z.cwiseMax(0.0) * net.w[l];
    z = next + net.b[l];
  }
  return logits + z;
}

int IntegrateByPieces(const NetD& net, const RowPath& r, std::vector<double>* out) {
  thread_local IntegrateScratch x;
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
    const Eigen::RowVector3d g = PieceCovector(l, ls, t - a);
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


namespace {
// A hidden layer as Integrate reads it: W (n x m, row-major) from its units to the next layer's,
// its transpose, and where the two layers' units start in the scratch arrays.
struct LayerView {
  int n = 0, m = 0, off = 0, next = 0;
  const double* W = nullptr;
  const double* Wt = nullptr;
};

// Working memory of Integrate (per thread). Units are numbered layer by layer (the first layer
// from 0, the logits last); R holds ∂(logits)/∂(each unit's pre-activation), one array per logit.
struct EventScratch {
  std::vector<LayerView> layers;
  std::vector<double> zv, zs, R, d, dn, v, vn, Gz;
  std::vector<int> on;
  std::vector<double> S, part_acc, part_start;  // parts: slope; ∫ of the pooled unit's F-gradient while on
  std::vector<int> part_on;
  std::vector<std::pair<double, int>> part_events;  // (α where a part unit switches, the unit), sorted
};

// Layer k's slope change `d` through the layers above (with their current masks), added to their
// slopes. `d` is neither buffer.
void PushSlopes(const LayerView* layers, size_t L, size_t k, const double* d, double* buf_a, double* buf_b,
                const int* on, double* zs) {
  for (; k < L; ++k) {
    const LayerView& y = layers[k];
    double* __restrict dn = k % 2 == 0 ? buf_a : buf_b;
    for (int c = 0; c < y.m; ++c) dn[c] = 0.0;
    for (int u = 0; u < y.n; ++u) {
      const double du = d[u];
      if (!on[y.off + u] || du == 0.0) continue;
      const double* __restrict w = y.W + u * y.m;
      for (int c = 0; c < y.m; ++c) dn[c] += du * w[c];
    }
    double* __restrict z = zs + y.next;
    for (int c = 0; c < y.m; ++c) z[c] += dn[c];
    d = dn;
  }
}
}  // namespace

int Integrate(const NetD& net, const RowPath& r, std::vector<double>* out) {
  const Eigen::Index G = r.U.rows();
  const int P = net.parts ? static_cast<int>(r.P0.rows()) : 0;
  if (net.deep && net.max_pool && P > 0) return IntegrateByPieces(net, r, out);
  const Eigen::RowVector3d dw = r.DW.colwise().sum();
  out->assign(static_cast<size_t>(G), 0.0);
  if (!net.deep) {  // the wide part alone: linear, one piece
    const Eigen::RowVector3d g = PieceCovector(r.w0, dw, 1.0);
    for (Eigen::Index gi = 0; gi < G; ++gi) (*out)[static_cast<size_t>(gi)] = r.DW.row(gi).dot(g);
    return 1;
  }
  thread_local EventScratch x;
  const size_t L = net.w.size();
  const int h1 = net.h1, pd = net.pd;
  x.layers.resize(L);
  int units = h1, widest = std::max(3, h1);
  for (size_t k = 0; k < L; ++k) {
    LayerView& y = x.layers[k];
    y.n = static_cast<int>(net.w[k].rows());
    y.m = static_cast<int>(net.w[k].cols());
    y.off = units - y.n;
    y.next = units;
    y.W = net.w[k].data();
    y.Wt = net.wt[k].data();
    units += y.m;
    widest = std::max(widest, y.m);
  }
  const int hidden_units = L > 0 ? x.layers[L - 1].next : 0, top = units - 3;  // the logits' units
  x.zv.assign(static_cast<size_t>(units), 0.0);
  x.zs.assign(static_cast<size_t>(units), 0.0);
  x.R.assign(3 * static_cast<size_t>(units), 0.0);
  x.on.assign(static_cast<size_t>(std::max(hidden_units, 1)), 0);
  for (auto* buf : {&x.d, &x.dn, &x.v, &x.vn}) buf->assign(static_cast<size_t>(widest), 0.0);
  x.Gz.assign(static_cast<size_t>(h1), 0.0);
  double* __restrict zv = x.zv.data();
  double* __restrict zs = x.zs.data();
  double* __restrict Gz = x.Gz.data();
  double* R[3] = {x.R.data(), x.R.data() + units, x.R.data() + 2 * units};
  int* on = x.on.data();
  const LayerView* layers = x.layers.data();
  // The first layer at α = 0: the baseline, with every group's direction as its slope.
  for (int c = 0; c < h1; ++c) zv[c] = r.A(c);
  for (Eigen::Index gi = 0; gi < G; ++gi)
    for (int c = 0; c < h1; ++c) zs[c] += r.U(gi, c);
  const double inv_p = P > 0 ? 1.0 / P : 0.0;
  x.part_events.clear();
  if (P > 0) {
    x.S.assign(static_cast<size_t>(P * pd), 0.0);
    x.part_on.assign(static_cast<size_t>(P * pd), 0);
    x.part_acc.assign(static_cast<size_t>(P * pd), 0.0);
    x.part_start.assign(static_cast<size_t>(P * pd), 0.0);
    for (int j = 0; j < P; ++j)
      for (int k = 0; k < 2; ++k)
        if (r.part_group[static_cast<size_t>(2 * j + k)] >= 0)
          for (int c = 0; c < pd; ++c) x.S[static_cast<size_t>(j * pd + c)] += r.PD(2 * j + k, c);
    // Each part unit is linear along the whole path: it switches once at most, at -q/s.
    for (int j = 0; j < P; ++j)
      for (int c = 0; c < pd; ++c) {
        const int i = j * pd + c;
        const double q = r.P0(j, c), s = x.S[static_cast<size_t>(i)];
        const bool unit_on = On(q, s);
        x.part_on[static_cast<size_t>(i)] = unit_on;
        if ((unit_on && s < 0) || (!unit_on && s > 0))
          if (const double at = -q / s; at < 1.0) x.part_events.push_back({at, i});
        if (!unit_on) continue;
        const double* ft = net.first_top.data() + c * h1;
        for (int u = 0; u < h1; ++u) {
          zv[u] += inv_p * q * ft[u];
          zs[u] += inv_p * s * ft[u];
        }
      }
    std::sort(x.part_events.begin(), x.part_events.end());
  }
  // The layers above and their masks, then the Jacobians from the logits down.
  for (size_t k = 0; k < L; ++k) {
    const LayerView& y = layers[k];
    for (int c = 0; c < y.m; ++c) zv[y.next + c] = net.b[k](c);
    for (int u = 0; u < y.n; ++u) {
      const int i = y.off + u;
      on[i] = On(zv[i], zs[i]);
      if (!on[i]) continue;
      const double* w = y.W + u * y.m;
      for (int c = 0; c < y.m; ++c) {
        zv[y.next + c] += zv[i] * w[c];
        zs[y.next + c] += zs[i] * w[c];
      }
    }
  }
  for (int o = 0; o < 3; ++o) R[o][top + o] = 1.0;
  for (size_t k = L; k-- > 0;) {
    const LayerView& y = layers[k];
    for (int u = 0; u < y.n; ++u) {
      if (!on[y.off + u]) continue;
      const double* w = y.W + u * y.m;
      for (int o = 0; o < 3; ++o) {
        double s = 0.0;
        for (int c = 0; c < y.m; ++c) s += w[c] * R[o][y.next + c];
        R[o][y.off + u] = s;
      }
    }
  }

  Eigen::RowVector3d Gw = Eigen::RowVector3d::Zero();
  double a = 0.0;
  int pieces = 0;
  size_t next_part = 0;
  while (a < 1.0 && pieces < 100000) {
    // The piece ends where the first unit switches.
    double t = next_part < x.part_events.size() ? x.part_events[next_part].first : 1.0;
    for (int i = 0; i < hidden_units; ++i) {
      const double s = zs[i];
      if (on[i] ? s < 0 : s > 0) {
        const double at = a - zv[i] / s;
        if (at > a && at < t) t = at;
      }
    }
    const Eigen::RowVector3d l = r.w0 + a * dw + Eigen::RowVector3d(zv[top], zv[top + 1], zv[top + 2]);
    const Eigen::RowVector3d ls = dw + Eigen::RowVector3d(zs[top], zs[top + 1], zs[top + 2]);
    const double len = t - a;
    const Eigen::RowVector3d g = PieceCovector(l, ls, len);
    Gw += g;
    {
      const double g0 = g(0), g1 = g(1), g2 = g(2);
      const double *r0 = R[0], *r1 = R[1], *r2 = R[2];
      for (int u = 0; u < h1; ++u) Gz[u] += r0[u] * g0 + r1[u] * g1 + r2[u] * g2;
    }
    for (int i = 0; i < units; ++i) zv[i] += len * zs[i];
    a = t;
    ++pieces;
    if (a >= 1.0) break;
    // Parts that switch here: the pooled slopes change, and with them every slope above.
    if (next_part < x.part_events.size() && x.part_events[next_part].first == a) {
      double* __restrict v = x.v.data();
      for (int u = 0; u < h1; ++u) v[u] = 0.0;
      for (; next_part < x.part_events.size() && x.part_events[next_part].first == a; ++next_part) {
        const size_t i = static_cast<size_t>(x.part_events[next_part].second);
        const double* __restrict ft = net.first_top.data() + (static_cast<int>(i) % pd) * h1;
        double snap = 0.0;
        for (int u = 0; u < h1; ++u) snap += ft[u] * Gz[u];
        if (x.part_on[i]) x.part_acc[i] += snap - x.part_start[i];
        else x.part_start[i] = snap;
        x.part_on[i] = !x.part_on[i];
        const double ds = (x.part_on[i] ? x.S[i] : -x.S[i]) * inv_p;
        for (int u = 0; u < h1; ++u) v[u] += ds * ft[u];
      }
      for (int u = 0; u < h1; ++u) zs[u] += v[u];
      PushSlopes(layers, L, 0, v, x.d.data(), x.dn.data(), on, zs);
    }
    // Units that switch here, the lowest layer first (a switch changes the slopes above it).
    for (size_t k = 0; k < L; ++k) {
      const LayerView& y = layers[k];
      for (int u = 0; u < y.n; ++u) {
        const int i = y.off + u;
        const bool now = On(zv[i], zs[i]);
        if (now == static_cast<bool>(on[i])) continue;
        on[i] = now;
        const double* __restrict w = y.W + u * y.m;
        // Forward: the unit's output slope appears (or goes), and with it a change of the slopes above.
        const double delta = now ? zs[i] : -zs[i];
        double* __restrict v = x.v.data();
        for (int c = 0; c < y.m; ++c) v[c] = delta * w[c];
        for (int c = 0; c < y.m; ++c) zs[y.next + c] += v[c];
        PushSlopes(layers, L, k + 1, v, x.d.data(), x.dn.data(), on, zs);
        // Backward: its row of the Jacobian appears (or goes), a rank-one change (column ⊗ dr) below.
        double dr[3];
        for (int o = 0; o < 3; ++o) {
          if (now) {
            double s = 0.0;
            for (int c = 0; c < y.m; ++c) s += w[c] * R[o][y.next + c];
            dr[o] = s;
          } else {
            dr[o] = -R[o][i];
          }
          R[o][i] += dr[o];
        }
        if (k == 0) continue;
        const LayerView& below = layers[k - 1];
        double* __restrict col = x.vn.data();  // ∂(layer k-1's pre-activations)/∂(this unit's output), masked
        const double* wt = below.Wt + u * below.n;
        for (int c = 0; c < below.n; ++c) col[c] = on[below.off + c] ? wt[c] : 0.0;
        for (size_t j = k - 1;; --j) {
          const LayerView& yj = layers[j];
          for (int o = 0; o < 3; ++o) {
            double* __restrict Ro = R[o] + yj.off;
            const double dro = dr[o];
            for (int c = 0; c < yj.n; ++c) Ro[c] += col[c] * dro;
          }
          if (j == 0) break;
          // The column one layer further down: W_{j-1} (masked) times this one.
          const LayerView& yb = layers[j - 1];
          double* __restrict next_col = col == x.vn.data() ? x.d.data() : x.vn.data();
          for (int c = 0; c < yb.n; ++c) {
            double s = 0.0;
            if (on[yb.off + c]) {
              const double* row = yb.W + c * yb.m;
              for (int e = 0; e < yb.m; ++e) s += row[e] * col[e];
            }
            next_col[c] = s;
          }
          col = next_col;
        }
      }
    }
  }
  // Parts still on at the end, then each group: its direction times the integrated gradient.
  for (size_t i = 0; i < x.part_on.size() && P > 0; ++i) {
    if (!x.part_on[i]) continue;
    const double* ft = net.first_top.data() + (static_cast<int>(i) % pd) * h1;
    double snap = 0.0;
    for (int u = 0; u < h1; ++u) snap += ft[u] * Gz[u];
    x.part_acc[i] += snap - x.part_start[i];
  }
  for (Eigen::Index gi = 0; gi < G; ++gi) {
    double v = r.DW.row(gi).dot(Gw);
    for (int u = 0; u < h1; ++u) v += r.U(gi, u) * Gz[u];
    (*out)[static_cast<size_t>(gi)] = v;
  }
  for (int j = 0; j < P; ++j)
    for (int k = 0; k < 2; ++k)
      if (const int gi = r.part_group[static_cast<size_t>(2 * j + k)]; gi >= 0) {
        double v = 0.0;
        for (int c = 0; c < pd; ++c) v += r.PD(2 * j + k, c) * x.part_acc[static_cast<size_t>(j * pd + c)];
        (*out)[static_cast<size_t>(gi)] += inv_p * v;
      }
  return pieces;
}

}  // namespace cage::embeddings::attribution_internal
