// Statistics the benchmarks print (bench_*.cc): one definition, so every `cage bench` reports
// its percentiles by the same rule.
#pragma once

#include <algorithm>
#include <cstddef>
#include <utility>
#include <vector>

namespace cage::cli {

// The q-quantile (0 <= q <= 1) of `v` by the nearest-rank rule: the sorted sample at index
// floor(q * n), clamped to the last; 0 for an empty sample.
inline double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
}

// The median: Percentile(v, 0.5), the upper middle of an even-sized sample; 0 for an empty one.
inline double Median(std::vector<double> v) { return Percentile(std::move(v), 0.5); }

}  // namespace cage::cli
