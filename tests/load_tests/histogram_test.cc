// The load generator's latency histogram against exact percentiles of the
// same samples (sorted, nearest rank).
#include "load_tests/histogram.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "planners/common/rng.h"

namespace aloft::load {
namespace {

std::int64_t ExactPercentile(std::vector<std::int64_t> v, double p) {
  std::sort(v.begin(), v.end());
  const auto rank = std::max<std::size_t>(1, static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(v.size()) - 1e-9)));
  return v[rank - 1];
}

TEST(LatencyHistogramTest, BucketsCoverEveryValueWithinOneSixtyFourth) {
  Rng rng(3);
  for (int i = 0; i < 200000; ++i) {
    const auto v = static_cast<std::int64_t>(std::exp(rng.Uniform(0.0, 43.0)));  // 1 ns .. ~5e18 ns
    const std::size_t b = LatencyHistogram::BucketOf(v);
    const std::int64_t lo = LatencyHistogram::BucketLower(b), hi = LatencyHistogram::BucketUpper(b);
    ASSERT_LE(lo, v) << v;
    ASSERT_LT(v, hi) << v;
    if (v >= 128) {
      ASSERT_LE(static_cast<double>(hi - lo) / static_cast<double>(lo), 1.0 / 64.0 + 1e-12) << v;
    }
  }
  // Consecutive buckets tile the line: each starts where the last ended.
  for (std::size_t b = 1; b < 3000; ++b) {
    ASSERT_EQ(LatencyHistogram::BucketLower(b), LatencyHistogram::BucketUpper(b - 1)) << b;
  }
  const std::int64_t top = std::numeric_limits<std::int64_t>::max();
  EXPECT_LE(LatencyHistogram::BucketLower(LatencyHistogram::BucketOf(top)), top);
}

TEST(LatencyHistogramTest, PercentilesWithinOnePercentOfExact) {
  Rng rng(11);
  for (const double sigma : {0.1, 1.0, 2.5}) {
    LatencyHistogram h;
    std::vector<std::int64_t> samples;
    for (int i = 0; i < 50000; ++i) {
      // Log-normal around 2 ms: the shape of service latencies.
      const auto v = static_cast<std::int64_t>(2e6 * std::exp(sigma * rng.Normal()));
      samples.push_back(v);
      h.Record(v);
    }
    ASSERT_EQ(h.count(), samples.size());
    EXPECT_EQ(h.min_ns(), *std::min_element(samples.begin(), samples.end()));
    EXPECT_EQ(h.max_ns(), *std::max_element(samples.begin(), samples.end()));
    for (const double p : {0.0, 1.0, 10.0, 50.0, 90.0, 99.0, 99.9, 99.99, 100.0}) {
      const double exact = static_cast<double>(ExactPercentile(samples, p));
      EXPECT_NEAR(static_cast<double>(h.Percentile(p)), exact, exact / 128.0 + 1.0) << "sigma " << sigma << " p" << p;
    }
  }
}

TEST(LatencyHistogramTest, SmallValuesAreExactAndNegativeOnesCountAsZero) {
  LatencyHistogram h;
  EXPECT_EQ(h.Percentile(50), 0);  // empty
  for (std::int64_t v = 0; v < 100; ++v) h.Record(v);
  h.Record(-5);
  EXPECT_EQ(h.count(), 101u);
  EXPECT_EQ(h.min_ns(), 0);
  EXPECT_EQ(h.Percentile(50), 49);  // rank 51 of 0, 0, 1, ..., 99
  EXPECT_EQ(h.Percentile(100), 99);
}

TEST(LatencyHistogramTest, MergeEqualsRecordingEverything) {
  Rng rng(5);
  LatencyHistogram a, b, all;
  for (int i = 0; i < 20000; ++i) {
    const auto v = static_cast<std::int64_t>(rng.Uniform(1e3, 1e8));
    (i % 3 ? a : b).Record(v);
    all.Record(v);
  }
  a.Merge(b);
  EXPECT_EQ(a.count(), all.count());
  EXPECT_EQ(a.min_ns(), all.min_ns());
  EXPECT_EQ(a.max_ns(), all.max_ns());
  EXPECT_DOUBLE_EQ(a.mean_ns(), all.mean_ns());
  for (const double p : {1.0, 50.0, 99.0, 99.9}) EXPECT_EQ(a.Percentile(p), all.Percentile(p));
}

}  // namespace
}  // namespace aloft::load
