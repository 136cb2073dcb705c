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
