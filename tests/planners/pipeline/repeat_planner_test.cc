#include "planners/pipeline/repeat_planner.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "planners/corridor/taught_corridor.h"
#include "tests/planners/forest_scene.h"
#include "tests/planners/pipeline/verified_plan.h"

namespace aloft {
namespace {

EsdfMap Hall() { return testing::PillarHall(); }
Vec3 Weave(double x) { return testing::HallWeave(x); }

constexpr double kRadius_m = 0.2;

std::vector<Polytope> TaughtHall(const EsdfMap& esdf) {
  ConvexClusterOptions co;
  co.robot_radius_m = kRadius_m;
  co.max_half_extent_m = 2.0;
  TaughtCorridor corridor(co);
  for (double x = 0.5; x <= 11.5; x += 0.05) EXPECT_TRUE(corridor.Add(esdf, Weave(x)).ok());
  std::vector<Polytope> out;
  for (const ConvexCluster& c : corridor.polytopes()) out.push_back(c.polytope);
  return out;
}

RepeatPlannerOptions Options(const EsdfMap& esdf) {
  RepeatPlannerOptions o;
  o.limits.max_speed_mps = 2.0;
  o.limits.max_acceleration_mps2 = 2.0;
  // Clearance from the ESDF, as a lower bound for any point of its voxel.
  o.clearance_m = [&esdf](const Vec3& p) { return esdf.ClearanceLowerBound(p) - kRadius_m; };
  o.bounds = esdf.WindowBounds();
  return o;
}

State At(const Vec3& p) {
  State s;
  s.position_m = p;
  return s;
}

// The taught corridor flown rest to rest: verified inside the polytopes,
// within the limits and clear of the pillars; joints deep inside both
// polytopes they join; space-time flies it faster than the single-shot
// curve at the same corridor.
TEST(RepeatPlannerTest, TheTaughtCorridorIsFlownVerified) {
  const EsdfMap esdf = Hall();
  const std::vector<Polytope> corridor = TaughtHall(esdf);
  ASSERT_GE(corridor.size(), 3u);
  const RepeatPlannerOptions o = Options(esdf);
  auto plan = PlanRepeatTrajectory(corridor, At(Weave(0.5)), At(Weave(11.5)), o);
  ASSERT_TRUE(plan.ok()) << plan.status();
  const PlanResult& r = plan->result;
  ASSERT_EQ(r.outcome, Outcome::kSuccess) << r.reason;
  testing::ExpectVerifiedCorridorPlan(r);
  EXPECT_LE(r.verification.max_speed_mps, 2.0 * (1 + 1e-6));
  EXPECT_LE(r.verification.max_acceleration_mps2, 2.0 * (1 + 1e-6));
  EXPECT_EQ(plan->bezier.size(), corridor.size());
  ASSERT_EQ(plan->waypoints_m.size(), corridor.size() + 1);
  for (std::size_t k = 0; k + 1 < corridor.size(); ++k) {
    EXPECT_GT(plan->joint_depth_m[k], 0.0);
    EXPECT_TRUE(PolytopeHolds(corridor[k], plan->waypoints_m[k + 1], -plan->joint_depth_m[k] + 1e-6));
    EXPECT_TRUE(PolytopeHolds(corridor[k + 1], plan->waypoints_m[k + 1], -plan->joint_depth_m[k] + 1e-6));
  }
  RepeatPlannerOptions single = o;
  single.space_time.reset();
  auto once = PlanRepeatTrajectory(corridor, At(Weave(0.5)), At(Weave(11.5)), single);
  ASSERT_TRUE(once.ok()) << once.status();
  ASSERT_EQ(once->result.outcome, Outcome::kSuccess) << once->result.reason;
  testing::ExpectVerifiedCorridorPlan(once->result);
  EXPECT_LT(r.verification.duration_s, once->result.verification.duration_s);
  std::printf("%zu polytopes: %.2f s with space-time, %.2f s single-shot, %.1f m\n", corridor.size(),
              r.verification.duration_s, once->result.verification.duration_s, r.verification.length_m);
}

TEST(RepeatPlannerTest, BadCorridorsAndEndsAreReported) {
  const EsdfMap esdf = Hall();
  const std::vector<Polytope> corridor = TaughtHall(esdf);
  const RepeatPlannerOptions o = Options(esdf);
  EXPECT_EQ(PlanRepeatTrajectory({}, At(Weave(0.5)), At(Weave(11.5)), o).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(PlanRepeatTrajectory(corridor, At(Weave(11.5)), At(Weave(11.5)), o).status().code(),
            absl::StatusCode::kFailedPrecondition)
      << "the start is not in the first polytope";
  EXPECT_EQ(PlanRepeatTrajectory(corridor, At(Vec3(NAN, 1, 1)), At(Weave(11.5)), o).status().code(),
            absl::StatusCode::kInvalidArgument);
  // Two boxes that do not touch: the outcome names them.
  const std::vector<Polytope> apart = {Polytope::FromBox({Vec3(0, 0, 0), Vec3(1, 1, 1)}),
                                       Polytope::FromBox({Vec3(2, 0, 0), Vec3(3, 1, 1)})};
  auto gap = PlanRepeatTrajectory(apart, At(Vec3(0.5, 0.5, 0.5)), At(Vec3(2.5, 0.5, 0.5)), RepeatPlannerOptions{});
  ASSERT_TRUE(gap.ok()) << gap.status();
  EXPECT_EQ(gap->result.outcome, Outcome::kInfeasible);
  EXPECT_NE(gap->result.reason.find("polytopes 0 and 1"), std::string::npos) << gap->result.reason;
}

// The Chebyshev centre of two overlapping boxes is the middle of their
// overlap, its radius half the overlap's thinnest side.
TEST(RepeatPlannerTest, IntersectionCentreIsTheDeepestPoint) {
  const Polytope a = Polytope::FromBox({Vec3(0, 0, 0), Vec3(2, 2, 2)});
  const Polytope b = Polytope::FromBox({Vec3(1.5, 0.5, 0), Vec3(4, 4, 2)});
  auto ball = IntersectionCentre(a, b);
  ASSERT_TRUE(ball.ok()) << ball.status();
  EXPECT_NEAR(ball->radius_m, 0.25, 1e-6);
  EXPECT_NEAR(ball->center_m.x(), 1.75, 1e-6);
  EXPECT_GE(ball->center_m.y(), 0.75 - 1e-6);
  EXPECT_LE(ball->center_m.y(), 1.75 + 1e-6);
}

}  // namespace
}  // namespace aloft
