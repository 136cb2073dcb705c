// Latency histogram with logarithmic buckets (HdrHistogram's layout): exact
// below 128 ns, above that 64 linear buckets per power of two, so a bucket
// is at most 1/64 of its lower edge wide and the value a percentile reports
// (the bucket's midpoint, clamped to the exact minimum and maximum) is
// within 1/128 (0.8 %) of the true sample. Fixed memory (30 KiB), O(1)
// record, mergeable: the load generator keeps one per RPC and outcome.
#pragma once

#include <cstdint>
#include <vector>

namespace aloft::load {

class LatencyHistogram {
 public:
  LatencyHistogram();

  // Negative values count as 0.
  void Record(std::int64_t value_ns);
  void Merge(const LatencyHistogram& other);

  std::uint64_t count() const { return count_; }
  std::int64_t min_ns() const { return count_ ? min_ns_ : 0; }
  std::int64_t max_ns() const { return count_ ? max_ns_ : 0; }
  double mean_ns() const { return count_ ? sum_ns_ / static_cast<double>(count_) : 0.0; }
  // Nearest-rank percentile, p in [0, 100]: the sample of rank
  // ceil(p / 100 * count) (at least 1), to within 0.8 %; 0 when empty.
  std::int64_t Percentile(double p) const;

  // The bucket a value falls in and its edges [lower, upper) (tests).
  static std::size_t BucketOf(std::int64_t value_ns);
  static std::int64_t BucketLower(std::size_t bucket);
  static std::int64_t BucketUpper(std::size_t bucket);

 private:
  std::vector<std::uint64_t> buckets_;
  std::uint64_t count_ = 0;
  std::int64_t min_ns_ = 0;
  std::int64_t max_ns_ = 0;
  double sum_ns_ = 0.0;
};

}  // namespace aloft::load
