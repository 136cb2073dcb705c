// Nearest-rank percentile of a sample (p50, p95, p99 of latencies, errors).
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

namespace aloft {

// The smallest value with at least a fraction q of the sample at or below
// it; 0 for an empty sample.
inline double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double rank = std::ceil(std::clamp(q, 0.0, 1.0) * static_cast<double>(v.size()));
  const auto i = static_cast<std::size_t>(std::max(1.0, rank)) - 1;
  return v[std::min(i, v.size() - 1)];
}

}  // namespace aloft
