// The shares of an exact attribution (attribution_internal.h): how F's change between the two
// ends of a RowPath splits over its groups.
//
// Why the rescale rule: the network is ReLU layers over linear ones, and for a ReLU the ratio of
// its output's change to its input's is a multiplier whose product with the input's change is the
// output's change exactly; chained down the layers (the linear ones pass multipliers through
// their weights) the groups' shares add up to F's change with one forward pass at each end and
// one backward pass. Integrated gradients along the straight path give the same guarantee but
// need a pass per linear piece (~40 per row of the starter model, ~30 µs against ~1 µs): kept for
// max pooling, whose arg-max the rescale rule has no exact multiplier for.
#include <algorithm>
#include <cmath>
#include <cstring>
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

int Integrate(const NetD& net, const RowPath& r, std::vector<double>* out) {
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
// Working memory of Rescale (per thread): each layer's pre-activations at the path's two ends.
struct RescaleScratch {
  std::vector<RowD> from, to, m;  // per layer (0..L-1): at keep = 0, at keep = 1, F's multiplier
  RowD pooled_from, pooled_to, mp;
  MatD part_from, part_to;  // P x pd
};

// Layer k's units through their ReLU and W_k, plus the bias.
void Next(const NetD& net, size_t k, const RowD& z, RowD* out) {
  out->noalias() = z.cwiseMax(0.0) * net.w[k];
  *out += net.b[k];
}
}  // namespace

namespace {
// Equal entries: the same bytes first (one memcmp, what a kept start mostly is), else compared
// as numbers (an entry of the same bytes is the same number to every later operation, NaN too).
bool SameValues(const double* a, const double* b, Eigen::Index n) {
  const size_t bytes = static_cast<size_t>(n) * sizeof(double);
  return bytes == 0 || std::memcmp(a, b, bytes) == 0 || std::equal(a, a + n, b);
}
bool SameBits(const MatD& a, const MatD& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() && SameValues(a.data(), b.data(), a.size());
}
bool SameBits(const RowD& a, const RowD& b) { return a.size() == b.size() && SameValues(a.data(), b.data(), a.size()); }
}  // namespace

void Rescale(const NetD& net, const RowPath& r, std::vector<double>* out, double* f_from, double* f_to,
             RescaleStart* start) {
  const Eigen::Index G = r.U.rows();
  const int P = net.parts ? static_cast<int>(r.P0.rows()) : 0;
  out->assign(static_cast<size_t>(G), 0.0);
  Eigen::RowVector3d l_from = r.w0, l_to = r.w0 + r.DW.colwise().sum();
  thread_local RescaleScratch x;
  const size_t L = net.w.size();
  // The pass at `from` as an earlier call made it (the same start bit for bit: the same values),
  // read where it is kept; else made here, into the start when there is one.
  const bool kept = start && start->valid && start->w0 == r.w0 && SameBits(start->A, r.A) && SameBits(start->P0, r.P0);
  std::vector<RowD>& from = start ? start->from : x.from;
  MatD& part_from = start ? start->part_from : x.part_from;
  if (net.deep) {
    from.resize(L + 1);
    x.to.resize(L + 1);
    x.m.resize(L + 1);
    if (!kept) from[0] = r.A;
    x.to[0] = r.A + r.U.colwise().sum();
    if (P > 0) {  // mean pooling (max pooling: Integrate)
      if (!kept) part_from = r.P0;
      x.part_to = r.P0;
      for (int j = 0; j < P; ++j)
        for (int k = 0; k < 2; ++k)
          if (r.part_group[static_cast<size_t>(2 * j + k)] >= 0) x.part_to.row(j) += r.PD.row(2 * j + k);
      if (!kept) {
        x.pooled_from = part_from.cwiseMax(0.0).colwise().sum() / double(P);
        from[0].noalias() += x.pooled_from * net.first_top;
      }
      x.pooled_to = x.part_to.cwiseMax(0.0).colwise().sum() / double(P);
      x.to[0].noalias() += x.pooled_to * net.first_top;
    }
    for (size_t k = 0; k < L; ++k) {
      if (!kept) Next(net, k, from[k], &from[k + 1]);
      Next(net, k, x.to[k], &x.to[k + 1]);
    }
    l_from += from[L];
    l_to += x.to[L];
  }
  if (start && !kept) {
    start->valid = true;
    start->A = r.A;
    start->P0 = r.P0;
    start->w0 = r.w0;
  }
  *f_from = LogOdds(l_from);
  *f_to = LogOdds(l_to);
  // F's multipliers of the logits: F along the straight line between the two ends' logits, in
  // closed form, so that g · (l_to - l_from) = F(to) - F(from) exactly.
  const Eigen::RowVector3d g = PieceCovector(l_from, l_to - l_from, 1.0);
  for (Eigen::Index gi = 0; gi < G; ++gi) (*out)[static_cast<size_t>(gi)] = r.DW.row(gi).dot(g);
  if (!net.deep) return;
  // Down the layers: a ReLU's multiplier is its output's change over its input's (the rescale
  // rule; 0 where the input does not change, and so neither does the output).
  auto rescale = [](double before, double after) {
    const double dz = after - before;
    return dz != 0.0 ? (std::max(after, 0.0) - std::max(before, 0.0)) / dz : 0.0;
  };
  x.m[L] = g;
  for (size_t k = L; k-- > 0;) {
    x.m[k].noalias() = x.m[k + 1] * net.wt[k];
    for (Eigen::Index u = 0; u < x.m[k].size(); ++u) x.m[k](u) *= rescale(from[k](u), x.to[k](u));
  }
  const RowD& m0 = x.m[0];  // F's multipliers of the first layer's pre-activations (linear in the inputs)
  for (Eigen::Index gi = 0; gi < G; ++gi) (*out)[static_cast<size_t>(gi)] += r.U.row(gi).dot(m0);
  if (P == 0) return;
  x.mp.noalias() = m0 * net.first_top.transpose();  // of the pooled parts
  for (int j = 0; j < P; ++j)
    for (int k = 0; k < 2; ++k) {
      const int gi = r.part_group[static_cast<size_t>(2 * j + k)];
      if (gi < 0) continue;
      double v = 0.0;
      for (int c = 0; c < net.pd; ++c) v += r.PD(2 * j + k, c) * x.mp(c) * rescale(part_from(j, c), x.part_to(j, c));
      (*out)[static_cast<size_t>(gi)] += v / double(P);
    }
}

}  // namespace cage::embeddings::attribution_internal
