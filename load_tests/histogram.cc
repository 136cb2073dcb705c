#include "load_tests/histogram.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace aloft::load {

namespace {

// Values below 2^kLinearBits are their own bucket; every octave above
// [2^e, 2^(e+1)) splits into kSubBuckets buckets of width 2^(e - kSubBits).
constexpr int kLinearBits = 7;
constexpr int kSubBits = 6;
constexpr std::int64_t kLinear = std::int64_t{1} << kLinearBits;  // 128
constexpr std::int64_t kSubBuckets = std::int64_t{1} << kSubBits;  // 64
constexpr int kTopExponent = 62;  // int64 values up to 2^63 - 1
constexpr std::size_t kBuckets = static_cast<std::size_t>(kLinear + (kTopExponent - kLinearBits + 1) * kSubBuckets);

int FloorLog2(std::uint64_t v) { return 63 - __builtin_clzll(v); }

}  // namespace

LatencyHistogram::LatencyHistogram() : buckets_(kBuckets, 0) {}

std::size_t LatencyHistogram::BucketOf(std::int64_t value_ns) {
  const std::int64_t v = std::max<std::int64_t>(0, value_ns);
  if (v < kLinear) return static_cast<std::size_t>(v);
  const int e = FloorLog2(static_cast<std::uint64_t>(v));
  const int shift = e - kSubBits;
  const std::int64_t sub = v >> shift;  // in [64, 128)
  return static_cast<std::size_t>(kLinear + (e - kLinearBits) * kSubBuckets + (sub - kSubBuckets));
}

std::int64_t LatencyHistogram::BucketLower(std::size_t bucket) {
  const auto b = static_cast<std::int64_t>(bucket);
  if (b < kLinear) return b;
  const std::int64_t octave = (b - kLinear) / kSubBuckets, sub = (b - kLinear) % kSubBuckets + kSubBuckets;
  const int shift = static_cast<int>(octave) + kLinearBits - kSubBits;
  return sub << shift;
}

std::int64_t LatencyHistogram::BucketUpper(std::size_t bucket) {
  const auto b = static_cast<std::int64_t>(bucket);
  if (b < kLinear) return b + 1;
  const std::int64_t octave = (b - kLinear) / kSubBuckets;
  const int shift = static_cast<int>(octave) + kLinearBits - kSubBits;
  const std::int64_t lower = BucketLower(bucket);
  // The top bucket's edge would overflow: it ends at the largest value.
  return lower > std::numeric_limits<std::int64_t>::max() - (std::int64_t{1} << shift)
             ? std::numeric_limits<std::int64_t>::max()
             : lower + (std::int64_t{1} << shift);
}

void LatencyHistogram::Record(std::int64_t value_ns) {
  const std::int64_t v = std::max<std::int64_t>(0, value_ns);
  ++buckets_[BucketOf(v)];
  if (count_ == 0 || v < min_ns_) min_ns_ = v;
  if (count_ == 0 || v > max_ns_) max_ns_ = v;
  ++count_;
  sum_ns_ += static_cast<double>(v);
}

void LatencyHistogram::Merge(const LatencyHistogram& other) {
  if (other.count_ == 0) return;
  for (std::size_t i = 0; i < kBuckets; ++i) buckets_[i] += other.buckets_[i];
  min_ns_ = count_ ? std::min(min_ns_, other.min_ns_) : other.min_ns_;
  max_ns_ = count_ ? std::max(max_ns_, other.max_ns_) : other.max_ns_;
  count_ += other.count_;
  sum_ns_ += other.sum_ns_;
}

std::int64_t LatencyHistogram::Percentile(double p) const {
  if (count_ == 0) return 0;
  const double clamped = std::clamp(p, 0.0, 100.0);
  const auto rank = std::max<std::uint64_t>(
      1, static_cast<std::uint64_t>(std::ceil(clamped / 100.0 * static_cast<double>(count_) - 1e-9)));
  std::uint64_t seen = 0;
  for (std::size_t i = 0; i < kBuckets; ++i) {
    seen += buckets_[i];
    if (seen >= rank) {
      const std::int64_t lower = BucketLower(i), upper = BucketUpper(i);
      const std::int64_t mid = lower + (upper - 1 - lower) / 2;
      return std::clamp(mid, min_ns_, max_ns_);
    }
  }
  return max_ns_;
}

}  // namespace aloft::load
