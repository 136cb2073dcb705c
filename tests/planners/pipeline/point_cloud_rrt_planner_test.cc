#include "planners/pipeline/point_cloud_rrt_planner.h"

#include <algorithm>
#include <limits>
#include <optional>
#include <string>

#include <gtest/gtest.h>

#include "planners/map/forest.h"
#include "tests/planners/pipeline/verified_plan.h"

namespace aloft {
namespace {

State At(const Vec3& p) {
  State s;
  s.position_m = p;
  return s;
}

PointCloudRrtPlannerOptions Options() {
  PointCloudRrtPlannerOptions o;
  o.limits.max_speed_mps = 2.0;
  o.limits.max_acceleration_mps2 = 2.0;
  o.robot_radius_m = 0.25;
  o.rrt.bounds = {Vec3(0, 0, 0.3), Vec3(30, 12, 3.7)};
  o.bezier.norm_limits = true;
  o.bezier.per_axis_limits = false;
  return o;
}

// A 30 x 12 x 4 m forest of 80 pillars, the start (1, 6, 1.5) kept clear,
// and a free goal near the far end.
struct LaneForest {
  Forest forest;
  KdTree map;
  Vec3 goal;
};
LaneForest MakeLaneForest(std::uint64_t seed) {
  ForestOptions fo;
  fo.bounds = {Vec3(0, 0, 0), Vec3(30, 12, 4)};
  fo.pillar_count = 80;
  fo.max_height_m = 4.0;
  fo.surface_spacing_m = 0.15;
  fo.keep_clear_path_m = {Vec3(1, 6, 1.5), Vec3(1.5, 6, 1.5)};
  fo.keep_clear_m = 0.8;
  Rng forest_rng(seed);
  Forest forest = GenerateForest(fo, forest_rng);
  KdTree map(forest.cloud);
  Vec3 goal(29, 6, 1.5);
  for (double y = 6; y < 12 && map.NearestDistance(goal) < 0.8; y += 0.25) goal.y() = y;
  return {std::move(forest), std::move(map), goal};
}

TEST(PointCloudRrtPlannerTest, EveryPlanPassesTheVerifierWithZeroViolations) {
  for (const std::uint64_t seed : {1, 2, 3, 4}) {
    const LaneForest lane = MakeLaneForest(seed);
    const Forest& forest = lane.forest;
    const KdTree& map = lane.map;
    const Vec3& goal = lane.goal;
    Rng rng(seed + 100);
    auto plan = PlanPointCloudRrt(map, At(Vec3(1, 6, 1.5)), At(goal), Options(), rng);
    ASSERT_TRUE(plan.ok()) << plan.status();
    const PlanResult& r = plan->result;
    ASSERT_EQ(r.outcome, Outcome::kSuccess) << "seed " << seed << ": " << r.reason;
    testing::ExpectVerifiedCorridorPlan(r);
    EXPECT_LE(r.verification.max_speed_mps, 2.0 * (1 + 1e-6));
    EXPECT_LE(r.verification.max_acceleration_mps2, 2.0 * (1 + 1e-6));
    EXPECT_EQ(plan->bezier.size(), plan->corridor.size());
    EXPECT_LE(plan->corridor.size(), plan->tree.corridor.size());
    for (std::size_t j = 0; j + 1 < plan->corridor.size(); ++j) {
      const Sphere& a = plan->corridor[j];
      const Sphere& b = plan->corridor[j + 1];
      EXPECT_LT((a.center_m - b.center_m).norm(), a.radius_m + b.radius_m) << j;
    }
    // Clearance against the raw cloud >= the safety margin beyond the
    // robot's radius: the verifier holds the curve inside the spheres (to
    // 1e-6 m), and every sphere keeps radius + margin from every point, by
    // brute force over the cloud.
    const double keep_m = Options().robot_radius_m + Options().safety_margin_m;
    for (std::size_t j = 0; j < plan->corridor.size(); ++j) {
      const Sphere& sphere = plan->corridor[j];
      double nearest_m = std::numeric_limits<double>::infinity();
      for (const Point3f& q : forest.cloud) nearest_m = std::min(nearest_m, (q.cast<double>() - sphere.center_m).norm());
      EXPECT_GE(nearest_m - sphere.radius_m, keep_m - 1e-6) << "sphere " << j << " of seed " << seed;
    }
  }
}

// Several trees from one generator: the first is the one tree a single-tree
// plan grows from the same seed, so the kept path through the centres is
// never longer, and over the seeds some are shorter, and so are the flown
// curves. Both with and without a kept tree; 0 trees is refused.
TEST(PointCloudRrtPlannerTest, MoreTreesKeepTheShortestPath) {
  int shorter = 0;
  double one_length_m = 0.0, six_length_m = 0.0;
  for (const std::uint64_t seed : {1, 2, 3, 4}) {
    const LaneForest lane = MakeLaneForest(seed);
    const KdTree& map = lane.map;
    const Vec3& goal = lane.goal;
    PointCloudRrtPlannerOptions one = Options();
    one.trees = 1;
    PointCloudRrtPlannerOptions six = Options();
    six.trees = 6;
    Rng rng_one(seed + 100), rng_six(seed + 100), rng_kept(seed + 100);
    auto a = PlanPointCloudRrt(map, At(Vec3(1, 6, 1.5)), At(goal), one, rng_one);
    auto b = PlanPointCloudRrt(map, At(Vec3(1, 6, 1.5)), At(goal), six, rng_six);
    std::optional<SafeRegionTree> kept;
    auto c = PlanPointCloudRrt(map, At(Vec3(1, 6, 1.5)), At(goal), six, rng_kept, &kept);
    ASSERT_TRUE(a.ok() && b.ok() && c.ok());
    ASSERT_EQ(a->result.outcome, Outcome::kSuccess) << a->result.reason;
    ASSERT_EQ(b->result.outcome, Outcome::kSuccess) << b->result.reason;
    ASSERT_EQ(c->result.outcome, Outcome::kSuccess) << c->result.reason;
    testing::ExpectVerifiedCorridorPlan(b->result);
    testing::ExpectVerifiedCorridorPlan(c->result);
    EXPECT_LE(b->tree.path_cost_m, a->tree.path_cost_m + 1e-9) << "seed " << seed;
    EXPECT_LE(c->tree.path_cost_m, a->tree.path_cost_m + 1e-9) << "seed " << seed;
    ASSERT_TRUE(kept.has_value());
    EXPECT_NEAR(kept->best_cost_m(), c->tree.path_cost_m, 1e-9);
    shorter += b->tree.path_cost_m < a->tree.path_cost_m - 1e-6;
    one_length_m += a->result.verification.length_m;
    six_length_m += b->result.verification.length_m;
  }
  EXPECT_GE(shorter, 2);
  EXPECT_LT(six_length_m, one_length_m);
  PointCloudRrtPlannerOptions none = Options();
  none.trees = 0;
  Rng rng(1);
  EXPECT_EQ(PlanPointCloudRrt(KdTree(std::vector<Point3f>{Point3f(5, 5, 5)}), At(Vec3(1, 6, 1.5)), At(Vec3(2, 6, 1.5)),
                              none, rng)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(PointCloudRrtPlannerTest, EnclosedGoalIsNoPath) {
  // A closed box of points around the goal.
  std::vector<Point3f> cloud;
  for (float a = 0.0f; a <= 2.0f; a += 0.1f) {
    for (float b = 0.0f; b <= 2.0f; b += 0.1f) {
      for (const float face : {0.0f, 2.0f}) {
        cloud.emplace_back(10 + face, 5 + a, 1 + b);
        cloud.emplace_back(10 + a, 5 + face, 1 + b);
        cloud.emplace_back(10 + a, 5 + b, 1 + face);
      }
    }
  }
  const KdTree map(cloud);
  PointCloudRrtPlannerOptions o = Options();
  o.rrt.max_iterations = 3000;
  Rng rng(1);
  auto plan = PlanPointCloudRrt(map, At(Vec3(2, 2, 2)), At(Vec3(11, 6, 2)), o, rng);
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ(plan->result.outcome, Outcome::kNoPath);
  EXPECT_EQ(plan->tree.iterations, 3000);
  EXPECT_NE(plan->result.reason.find("closest sphere ends"), std::string::npos) << plan->result.reason;
  EXPECT_GT(plan->tree.tree.size(), 20u);
  EXPECT_TRUE(plan->result.trajectory.pieces().empty());
}

}  // namespace
}  // namespace aloft
