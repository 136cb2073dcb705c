#include "planners/search/safe_region_rrt.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "planners/map/forest.h"

namespace aloft {
namespace {

Forest MakeForest(std::uint64_t seed) {
  ForestOptions fo;
  fo.bounds = {Vec3(0, 0, 0), Vec3(20, 10, 4)};
  fo.pillar_count = 50;
  fo.max_height_m = 4.0;
  fo.surface_spacing_m = 0.15;
  Rng rng(seed);
  return GenerateForest(fo, rng);
}

double BruteNearest(const Forest& f, const Vec3& p) {
  double best = std::numeric_limits<double>::infinity();
  for (const Point3f& q : f.cloud) best = std::min(best, (q.cast<double>() - p).norm());
  return best;
}

// A point with at least 0.6 m clearance near x = x0 (scanning y).
Vec3 FreeNear(const Forest& f, double x0) {
  for (double y = 5.0; y < 10.0; y += 0.25) {
    for (const double yy : {y, 10.0 - y}) {
      const Vec3 p(x0, yy, 1.5);
      if (BruteNearest(f, p) >= 0.6) return p;
    }
  }
  return Vec3(x0, 5, 1.5);
}

SafeRegionRrtOptions Options() {
  SafeRegionRrtOptions o;
  o.bounds = {Vec3(0, 0, 0.3), Vec3(20, 10, 3.7)};
  o.margin_m = 0.3;
  return o;
}

TEST(SafeRegionRrtTest, TreeOfOverlappingFreeSpheresReachesTheGoal) {
  for (const std::uint64_t seed : {1, 2, 3}) {
    const Forest forest = MakeForest(seed);
    const KdTree tree(forest.cloud);
    Rng rng(seed + 10);
    const Vec3 start = FreeNear(forest, 0.5), goal = FreeNear(forest, 19.5);
    auto r = PlanSafeRegionRrt(tree, start, goal, Options(), rng);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_TRUE(r->reached) << "seed " << seed;
    // Every sphere is free by brute force against the cloud, every edge is
    // an overlap, and costs add up along the edges.
    for (std::size_t i = 0; i < r->tree.size(); ++i) {
      const SafeRegionNode& n = r->tree[i];
      EXPECT_LE(n.sphere.radius_m, BruteNearest(forest, n.sphere.center_m) - 0.3 + 1e-5) << i;
      if (n.parent < 0) continue;
      const SafeRegionNode& p = r->tree[static_cast<std::size_t>(n.parent)];
      const double d = (n.sphere.center_m - p.sphere.center_m).norm();
      EXPECT_LT(d, n.sphere.radius_m + p.sphere.radius_m) << i;
      EXPECT_NEAR(n.cost_m, p.cost_m + d, 1e-9) << i;
    }
    ASSERT_GE(r->corridor.size(), 2u);
    EXPECT_LE((r->corridor.front().center_m - start).norm(), r->corridor.front().radius_m + 1e-9);
    EXPECT_LE((r->corridor.back().center_m - goal).norm(), r->corridor.back().radius_m + 1e-9);
    for (std::size_t j = 0; j + 1 < r->corridor.size(); ++j) {
      EXPECT_LT((r->corridor[j].center_m - r->corridor[j + 1].center_m).norm(),
                r->corridor[j].radius_m + r->corridor[j + 1].radius_m);
    }
    EXPECT_GE(r->path_cost_m, (goal - start).norm() - 1e-9);
    // Refinement (rewiring, informed samples) never makes the path longer.
    EXPECT_LE(r->path_cost_m, r->first_path_cost_m + 1e-9);
  }
}

TEST(SafeRegionRrtTest, LongerRefinementShortensThePath) {
  const Forest forest = MakeForest(5);
  const KdTree tree(forest.cloud);
  const Vec3 start = FreeNear(forest, 0.5), goal = FreeNear(forest, 19.5);
  double previous = std::numeric_limits<double>::infinity();
  int improved = 0;
  for (const int refine : {0, 300, 3000}) {
    SafeRegionRrtOptions o = Options();
    o.refine_iterations = refine;
    Rng rng(21);  // the same tree up to the first solution
    auto r = PlanSafeRegionRrt(tree, start, goal, o, rng);
    ASSERT_TRUE(r.ok() && r->reached);
    EXPECT_LE(r->path_cost_m, previous + 1e-9) << refine;
    improved += r->path_cost_m < previous - 1e-6 ? 1 : 0;
    previous = r->path_cost_m;
  }
  EXPECT_GE(improved, 2);  // the first run counts as an improvement on infinity
}

TEST(SafeRegionRrtTest, SeededRunsRepeatAndBadInputIsRefused) {
  const Forest forest = MakeForest(4);
  const KdTree tree(forest.cloud);
  Rng a(7), b(7);
  const Vec3 start = FreeNear(forest, 0.5), goal = FreeNear(forest, 19.5);
  auto ra = PlanSafeRegionRrt(tree, start, goal, Options(), a);
  auto rb = PlanSafeRegionRrt(tree, start, goal, Options(), b);
  ASSERT_TRUE(ra.ok() && rb.ok());
  ASSERT_EQ(ra->corridor.size(), rb->corridor.size());
  for (std::size_t j = 0; j < ra->corridor.size(); ++j) {
    EXPECT_EQ(ra->corridor[j].center_m, rb->corridor[j].center_m);
  }
  Rng c(1);
  const Vec3 on_point = forest.cloud.front().cast<double>();
  EXPECT_EQ(PlanSafeRegionRrt(tree, on_point, goal, Options(), c).status().code(),
            absl::StatusCode::kFailedPrecondition);
  // A required overlap makes every edge at least that deep.
  SafeRegionRrtOptions deep = Options();
  deep.min_overlap_m = 0.1;
  Rng d(3);
  auto rd = PlanSafeRegionRrt(tree, start, goal, deep, d);
  ASSERT_TRUE(rd.ok());
  for (const SafeRegionNode& n : rd->tree) {
    if (n.parent < 0) continue;
    const SafeRegionNode& p = rd->tree[static_cast<std::size_t>(n.parent)];
    EXPECT_LE((n.sphere.center_m - p.sphere.center_m).norm(), n.sphere.radius_m + p.sphere.radius_m - 0.1 + 1e-9);
  }
  SafeRegionRrtOptions bad = Options();
  bad.min_radius_m = 0.0;
  EXPECT_EQ(PlanSafeRegionRrt(tree, start, goal, bad, c).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace aloft
