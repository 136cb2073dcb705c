// Nearest-rank percentile of a sample, for the benchmarks' p50/p90 counters.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

namespace aloft::bench {

inline double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(std::ceil(q * static_cast<double>(v.size()))) - 1;
  return v[std::min(i, v.size() - 1)];
}

}  // namespace aloft::bench
