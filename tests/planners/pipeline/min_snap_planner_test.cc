#include "planners/pipeline/min_snap_planner.h"

#include <gtest/gtest.h>

#include "planners/map/forest.h"

namespace aloft {
namespace {

MinSnapPlannerOptions Options(double v, double a) {
  MinSnapPlannerOptions o;
  o.limits = {v, a, 0.0};
  return o;
}

TEST(MinSnapPlannerTest, ResultIsCertifiedWithinLimits) {
  MinSnapPlannerInput in;
  in.start.position_m = Vec3(0, 0, 1);
  in.goal.position_m = Vec3(10, 4, 2);
  in.waypoints_m = {Vec3(3, 3, 1.5), Vec3(6, -1, 1), Vec3(8, 5, 2.5)};
  for (const auto& [v, a] : {std::pair{1.0, 1.0}, {3.0, 2.0}, {8.0, 6.0}}) {
    const auto r = PlanMinSnap(in, Options(v, a), StopCondition());
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->outcome, Outcome::kSuccess) << r->reason;
    EXPECT_TRUE(r->verification.passed);
    EXPECT_LE(r->verification.max_speed_mps, v * (1 + 1e-6));
    EXPECT_LE(r->verification.max_acceleration_mps2, a * (1 + 1e-6));
    // Not needlessly slow: the binding limit is close to active.
    EXPECT_GT(std::max(r->verification.max_speed_mps / v,
                       r->verification.max_acceleration_mps2 / a), 0.9);
    EXPECT_LT(r->verification.continuity_error[2], 1e-6);
    EXPECT_LT((r->trajectory.Evaluate(r->trajectory.Duration()) - in.goal.position_m).norm(), 1e-6);
  }
}

TEST(MinSnapPlannerTest, JerkLimitIsHonoured) {
  MinSnapPlannerInput in;
  in.goal.position_m = Vec3(5, 0, 0);
  auto o = Options(3.0, 3.0);
  o.limits.max_jerk_mps3 = 1.0;
  const auto r = PlanMinSnap(in, o, StopCondition());
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->outcome, Outcome::kSuccess) << r->reason;
  EXPECT_LE(r->verification.max_jerk_mps3, 1.0 * (1 + 1e-6));
}

TEST(MinSnapPlannerTest, StartFasterThanTheLimitIsInfeasible) {
  MinSnapPlannerInput in;
  in.start.velocity_mps = Vec3(3, 0, 0);
  in.goal.position_m = Vec3(5, 0, 0);
  const auto r = PlanMinSnap(in, Options(2.0, 2.0), StopCondition());
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->outcome, Outcome::kInfeasible);
  EXPECT_NE(r->reason.find("start"), std::string::npos);
}

TEST(MinSnapPlannerTest, BadInputIsAnError) {
  MinSnapPlannerInput in;
  in.goal.position_m = Vec3(5, 0, 0);
  EXPECT_EQ(PlanMinSnap(in, Options(0.0, 1.0), StopCondition()).status().code(),
            absl::StatusCode::kInvalidArgument);
  in.waypoints_m = {Vec3(5, 0, 0)};  // coincides with the goal
  EXPECT_EQ(PlanMinSnap(in, Options(1.0, 1.0), StopCondition()).status().code(),
            absl::StatusCode::kInvalidArgument);
  in.waypoints_m = {Vec3(1, std::nan(""), 0)};
  EXPECT_EQ(PlanMinSnap(in, Options(1.0, 1.0), StopCondition()).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(MinSnapPlannerTest, ClearanceIsVerifiedAgainstTheCloud) {
  // A lane kept clear through a forest: the straight route is collision-free.
  const std::vector<Vec3> route = {Vec3(2, 10, 1.5), Vec3(18, 10, 1.5)};
  ForestOptions fo;
  fo.bounds = {Vec3(0, 0, 0), Vec3(20, 20, 4)};
  fo.pillar_count = 80;
  fo.keep_clear_path_m = route;
  fo.keep_clear_m = 1.0;
  Rng rng(1);
  const Forest forest = GenerateForest(fo, rng);
  RawPointStore store;
  store.Append(forest.cloud);

  MinSnapPlannerInput in;
  in.start.position_m = route[0];
  in.goal.position_m = route[1];
  auto o = Options(2.0, 2.0);
  const double robot_radius_m = 0.3;
  o.verify.clearance_m = [&](const Vec3& p) {
    return store.NearestDistanceBruteForce(p) - robot_radius_m;
  };
  auto r = PlanMinSnap(in, o, StopCondition());
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->outcome, Outcome::kSuccess) << r->reason;
  EXPECT_TRUE(r->verification.clearance_checked);
  EXPECT_GE(r->verification.min_clearance_m, 0.0);

  // Through a pillar instead: returned, but flagged.
  const Pillar& p = forest.pillars.front();
  in.goal.position_m = Vec3(p.center_m.x(), p.center_m.y(), 0.5 * p.height_m);
  in.start.position_m = in.goal.position_m + Vec3(-4, 0, 0);
  r = PlanMinSnap(in, o, StopCondition());
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->outcome, Outcome::kVerificationFailed);
  EXPECT_LT(r->verification.min_clearance_m, 0.0);
  EXPECT_NE(r->reason.find("clearance"), std::string::npos);
}

TEST(MinSnapPlannerTest, StopConditionEndsTheStretchLoop) {
  MinSnapPlannerInput in;
  in.goal.position_m = Vec3(30, 0, 0);
  in.waypoints_m = {Vec3(10, 8, 0), Vec3(20, -8, 0)};
  const auto r = PlanMinSnap(in, Options(0.5, 0.5), StopCondition::IterationCap(0));
  ASSERT_TRUE(r.ok());
  if (r->outcome != Outcome::kSuccess) {  // succeeded at once is also legitimate
    EXPECT_EQ(r->outcome, Outcome::kBestEffortTimeout);
    EXPECT_FALSE(r->trajectory.empty());
  }
}

}  // namespace
}  // namespace aloft
