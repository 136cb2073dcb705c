#include "planners/map/forest.h"

#include <gtest/gtest.h>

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
