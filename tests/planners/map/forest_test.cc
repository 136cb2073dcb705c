#include "planners/map/forest.h"

#include <limits>

#include <gtest/gtest.h>

#include "planners/common/rng.h"
#include "planners/map/raw_points.h"

namespace aloft {
namespace {

TEST(ForestTest, SameSeedSameForest) {
  ForestOptions options;
  options.pillar_count = 50;
  Rng a(7), b(7), c(8);
  const Forest fa = GenerateForest(options, a);
  const Forest fb = GenerateForest(options, b);
  const Forest fc = GenerateForest(options, c);
  ASSERT_EQ(fa.cloud.size(), fb.cloud.size());
  EXPECT_EQ(fa.cloud.front(), fb.cloud.front());
  EXPECT_NE(fa.cloud.front(), fc.cloud.front());
}

TEST(ForestTest, PointsInsideBoundsAndLaneKeptClear) {
  ForestOptions options;
  options.pillar_count = 300;
  options.keep_clear_path_m = {Vec3(2, 25, 1), Vec3(48, 25, 1)};
  options.keep_clear_m = 2.0;
  Rng rng(3);
  const Forest forest = GenerateForest(options, rng);
  ASSERT_FALSE(forest.cloud.empty());
  ASSERT_LT(forest.pillars.size(), 300u);  // some were rejected for the lane
  for (const auto& p : forest.cloud) {
    const Vec3 q = p.cast<double>();
    EXPECT_GE(HorizontalDistanceToPolyline(q, options.keep_clear_path_m), 2.0 - 1e-5);
    EXPECT_GE(q.z(), -1e-6);
    EXPECT_LE(q.z(), 5.0 + 1e-6);
  }
}

// A pillar wide enough to hold a point 0.8 m from its walls: the point is
// inside, far from the cloud, and InsideAnyPillar says so; points just
// outside a wall or above the roof are not inside.
TEST(ForestTest, InsideAnyPillarSeesThroughHollowSurfaces) {
  Forest forest;
  forest.pillars.push_back({Vec3(5, 5, 0), 2.4, 3.0});
  const Vec3 inside(5.1, 4.9, 1.5);
  EXPECT_TRUE(InsideAnyPillar(forest, inside));
  EXPECT_TRUE(InsideAnyPillar(forest, Vec3(6.19, 5, 3.0)));  // under the roof, by the wall
  EXPECT_FALSE(InsideAnyPillar(forest, Vec3(6.21, 5, 1.5)));
  EXPECT_FALSE(InsideAnyPillar(forest, Vec3(5, 5, 3.01)));
  EXPECT_FALSE(InsideAnyPillar(forest, Vec3(5, 5, -0.01)));
  // The generator's own pillars: the middle of each is inside.
  ForestOptions options;
  options.pillar_count = 20;
  Rng rng(5);
  const Forest generated = GenerateForest(options, rng);
  for (const Pillar& p : generated.pillars) {
    EXPECT_TRUE(InsideAnyPillar(generated, p.center_m + Vec3(0, 0, 0.5 * p.height_m)));
  }
}

// Under a density limit, the store keeps points more than spacing_m apart,
// and its clearance bound holds for every point ever appended: below the
// brute-force distance to all of them, and within the recorded offset
// (<= spacing_m) of it.
TEST(RawPointStoreTest, DensityLimitKeepsACertifiedBound) {
  const double spacing_m = 0.05;
  RawPointStore store(spacing_m);
  RawPointStore everything;
  Rng rng(11);
  // The same noisy patches scanned again and again: the store saturates.
  std::vector<std::size_t> sizes;
  for (int scan = 0; scan < 200; ++scan) {
    std::vector<Point3f> points;
    for (int i = 0; i < 300; ++i) {
      const Vec3 centre(static_cast<double>(i % 3), 0.0, 1.0);
      points.push_back((centre + Vec3(rng.Uniform(-0.3, 0.3), rng.Uniform(-0.3, 0.3), rng.Normal() * 0.01)).cast<float>());
    }
    store.Append(points);
    everything.Append(points);
    sizes.push_back(store.size());
  }
  EXPECT_EQ(everything.size(), 200u * 300u);
  EXPECT_LT(store.size(), 3000u);  // 3 patches of 0.36 m^2, points > 5 cm apart
  // Saturating: the last 100 scans (30 000 points) add a few percent, as
  // a random packing of 5 cm gaps closes its last holes.
  EXPECT_LE(sizes[199] - sizes[99], sizes[99] / 5) << sizes[99] << " then " << sizes[199];
  EXPECT_GT(store.max_offset_m(), 0.0);
  EXPECT_LE(store.max_offset_m(), spacing_m);
  const auto& kept = store.points();
  for (std::size_t i = 0; i < kept.size(); i += 7) {
    double nearest = std::numeric_limits<double>::infinity();
    for (std::size_t j = 0; j < kept.size(); ++j) {
      if (j != i) nearest = std::min(nearest, (kept[i] - kept[j]).cast<double>().norm());
    }
    ASSERT_GT(nearest, spacing_m - 1e-6) << i;
  }
  for (int q = 0; q < 300; ++q) {
    const Vec3 p(rng.Uniform(-1, 3), rng.Uniform(-1, 1), rng.Uniform(0, 2));
    const double truth = everything.NearestDistanceBruteForce(p);
    const double bound = store.ClearanceLowerBound(p);
    EXPECT_LE(bound, truth + 1e-6) << q;
    EXPECT_GE(bound, truth - store.max_offset_m() - 1e-6) << q;
  }
  // Admit decides without changing anything; Commit is what adds.
  const std::size_t before = store.size();
  const RawAdmission admission = store.Admit({Point3f(10, 10, 10), Point3f(10, 10, 10.01f)});
  EXPECT_EQ(admission.fresh.size(), 1u);
  EXPECT_EQ(admission.dropped, 1u);
  EXPECT_EQ(store.size(), before);
  store.Commit(admission);
  EXPECT_EQ(store.size(), before + 1);
  EXPECT_EQ(store.ContentBounds().max_m, Vec3(10, 10, 10));
}

TEST(RawPointStoreTest, BruteForceDistanceAndBounds) {
  RawPointStore store;
  EXPECT_TRUE(std::isinf(store.NearestDistanceBruteForce(Vec3::Zero())));
  store.Append({Point3f(1, 0, 0), Point3f(0, 3, 0), Point3f(-2, -2, 4)});
  EXPECT_NEAR(store.NearestDistanceBruteForce(Vec3(0, 0, 0)), 1.0, 1e-6);
  EXPECT_NEAR(store.NearestDistanceBruteForce(Vec3(0, 2.5, 0)), 0.5, 1e-6);
  const Box b = store.ContentBounds();
  EXPECT_EQ(b.min_m, Vec3(-2, -2, 0));
  EXPECT_EQ(b.max_m, Vec3(1, 3, 4));
}

}  // namespace
}  // namespace aloft
