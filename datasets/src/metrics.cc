#include "cage/datasets/metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

namespace cage::datasets {

std::optional<double> AveragePrecision(const std::vector<double>& scores, const std::vector<bool>& relevant) {
  const size_t n = std::min(scores.size(), relevant.size());
  const size_t total = std::count(relevant.begin(), relevant.begin() + n, true);
  if (n == 0 || total == 0) return std::nullopt;
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return scores[a] > scores[b]; });
  double ap = 0, previous_recall = 0;
  size_t seen = 0, hits = 0;
  for (size_t i = 0; i < n;) {
    size_t j = i;
    while (j < n && scores[order[j]] == scores[order[i]]) {  // one threshold per distinct score
      hits += relevant[order[j]];
      ++j;
    }
    seen = j;
    double recall = static_cast<double>(hits) / total;
    double precision = static_cast<double>(hits) / seen;
    ap += (recall - previous_recall) * precision;
    previous_recall = recall;
    i = j;
  }
  return ap;
}

std::optional<double> HitAtOne(const std::vector<double>& scores, const std::vector<bool>& relevant) {
  const size_t n = std::min(scores.size(), relevant.size());
  if (n == 0) return std::nullopt;
  double top = *std::max_element(scores.begin(), scores.begin() + n);
  size_t tied = 0, hits = 0;
  for (size_t i = 0; i < n; ++i)
    if (scores[i] == top) ++tied, hits += relevant[i];
  return static_cast<double>(hits) / tied;
}

MeanStd ComputeMeanStd(const std::vector<double>& values) {
  MeanStd out;
  out.n = values.size();
  if (values.empty()) return out;
  out.mean = std::accumulate(values.begin(), values.end(), 0.0) / values.size();
  if (values.size() > 1) {
    double ss = 0;
    for (double v : values) ss += (v - out.mean) * (v - out.mean);
    out.std = std::sqrt(ss / (values.size() - 1));
  }
  return out;
}

namespace {

// Continued fraction for I_x(a, b) (modified Lentz), valid for x < (a + 1) / (a + b + 2).
double BetaContinuedFraction(double a, double b, double x) {
  constexpr double kTiny = 1e-300, kEps = 1e-15;
  double qab = a + b, qap = a + 1, qam = a - 1;
  double c = 1, d = 1 - qab * x / qap;
  if (std::fabs(d) < kTiny) d = kTiny;
  d = 1 / d;
  double h = d;
  for (int m = 1; m <= 500; ++m) {
    int m2 = 2 * m;
    double aa = m * (b - m) * x / ((qam + m2) * (a + m2));
    d = 1 + aa * d;
    if (std::fabs(d) < kTiny) d = kTiny;
    c = 1 + aa / c;
    if (std::fabs(c) < kTiny) c = kTiny;
    d = 1 / d;
    h *= d * c;
    aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
    d = 1 + aa * d;
    if (std::fabs(d) < kTiny) d = kTiny;
    c = 1 + aa / c;
    if (std::fabs(c) < kTiny) c = kTiny;
    d = 1 / d;
    double delta = d * c;
    h *= delta;
    if (std::fabs(delta - 1) < kEps) break;
  }
  return h;
}

}  // namespace

double RegularizedIncompleteBeta(double a, double b, double x) {
  if (!(a > 0) || !(b > 0) || std::isnan(x)) return std::numeric_limits<double>::quiet_NaN();
  if (x <= 0) return 0;
  if (x >= 1) return 1;
  double log_front = std::lgamma(a + b) - std::lgamma(a) - std::lgamma(b) + a * std::log(x) + b * std::log1p(-x);
  double front = std::exp(log_front);
  if (x < (a + 1) / (a + b + 2)) return front * BetaContinuedFraction(a, b, x) / a;
  return 1 - front * BetaContinuedFraction(b, a, 1 - x) / b;
}

double StudentTCdf(double t, double dof) {
  if (std::isnan(t) || !(dof > 0)) return std::numeric_limits<double>::quiet_NaN();
  if (std::isinf(t)) return t > 0 ? 1.0 : 0.0;
  double x = dof / (dof + t * t);
  double tail = 0.5 * RegularizedIncompleteBeta(dof / 2, 0.5, x);  // P(T > |t|)
  return t > 0 ? 1 - tail : tail;
}

TTestResult PairedTTest(const std::vector<double>& a, const std::vector<double>& b) {
  TTestResult r;
  const size_t n = std::min(a.size(), b.size());
  r.n = n;
  if (n == 0) return r;
  std::vector<double> d(n);
  for (size_t i = 0; i < n; ++i) d[i] = a[i] - b[i];
  MeanStd ms = ComputeMeanStd(d);
  r.mean_difference = ms.mean;
  if (n < 2) return r;
  r.dof = static_cast<double>(n - 1);
  if (ms.std == 0) {
    if (ms.mean == 0) return r;
    r.t = ms.mean > 0 ? std::numeric_limits<double>::infinity() : -std::numeric_limits<double>::infinity();
    r.p_value = 0;
    return r;
  }
  r.t = ms.mean / (ms.std / std::sqrt(static_cast<double>(n)));
  r.p_value = 2 * StudentTCdf(-std::fabs(r.t), r.dof);
  return r;
}

}  // namespace cage::datasets
