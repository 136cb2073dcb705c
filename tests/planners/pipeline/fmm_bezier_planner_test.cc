#include "planners/pipeline/fmm_bezier_planner.h"

#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "planners/map/kd_tree.h"
#include "tests/planners/forest_scene.h"
#include "tests/planners/pipeline/verified_plan.h"

namespace aloft {
namespace {

struct Scene {
  testing::ForestScene scene;
  KdTree tree;
  const EsdfMap& esdf() const { return scene.esdf; }
};

// A 30 x 12 x 4 m forest at 0.2 m with a lane 0.9 m clear along y = 6.
Scene MakeScene(std::uint64_t seed, int pillars = 90) {
  testing::ForestScene scene = testing::MakeForestScene(Vec3(30, 12, 4), pillars, 0.9, seed);
  KdTree tree(scene.forest.cloud);
  return {std::move(scene), std::move(tree)};
}

// The defaults, or the single-shot ones of ch. 4 (arrival-time allocation,
// the tests of its floors and stretches).
FmmBezierPlannerOptions Options(const Scene& s, double radius_m, bool single_shot = false) {
  FmmBezierPlannerOptions o = single_shot ? SingleShotFmmBezierOptions() : FmmBezierPlannerOptions{};
  o.limits.max_speed_mps = 2.0;
  o.limits.max_acceleration_mps2 = 2.0;
  o.robot_radius_m = radius_m;
  o.average_speed_mps = 1.0;
  o.clearance_m = [&s, radius_m](const Vec3& p) { return s.tree.NearestDistance(p) - radius_m; };
  return o;
}

State At(const Vec3& p) {
  State s;
  s.position_m = p;
  return s;
}

TEST(FmmBezierPlannerTest, EveryPlanPassesTheVerifierWithZeroViolations) {
  int planned = 0;
  for (const std::uint64_t seed : {1, 2, 3, 4}) {
    const Scene s = MakeScene(seed);
    for (const bool norm : {false, true}) {
      FmmBezierPlannerOptions o = Options(s, 0.25);
      o.bezier.norm_limits = norm;
      o.bezier.per_axis_limits = !norm;
      auto plan = PlanFmmBezier(s.esdf(), At(Vec3(1, 6, 1.5)), At(Vec3(29, 6, 1.5)), o);
      ASSERT_TRUE(plan.ok()) << plan.status();
      const PlanResult& r = plan->result;
      ASSERT_EQ(r.outcome, Outcome::kSuccess) << "seed " << seed << ": " << r.reason;
      testing::ExpectVerifiedCorridorPlan(r);
      if (norm) {
        EXPECT_LE(r.verification.max_speed_mps, 2.0 * (1 + 1e-6));
      } else {
        EXPECT_LE(r.verification.max_abs_velocity_mps.maxCoeff(), 2.0 * (1 + 1e-6));
      }
      // C^3: jerk continuous at the joints.
      for (int d = 0; d <= 3; ++d) EXPECT_LE(r.verification.continuity_error[static_cast<std::size_t>(d)], 1e-5);
      EXPECT_EQ(plan->bezier.size(), plan->corridor.boxes.size());
      // Space-time optimization flies it well above the 1 m/s the
      // single-shot allocation asks for.
      EXPECT_GT(r.verification.length_m / r.verification.duration_s, 1.2);
      ++planned;
    }
  }
  EXPECT_EQ(planned, 8);
}

TEST(FmmBezierPlannerTest, InfeasibleTimesAreStretchedAndReported) {
  const Scene s = MakeScene(2);
  FmmBezierPlannerOptions o = Options(s, 0.25, true);
  o.average_speed_mps = 3.0;  // above the 2 m/s limit: the first QP must fail
  o.max_segment_speed_fraction = 0.0;  // no per-segment floor on the times
  auto plan = PlanFmmBezier(s.esdf(), At(Vec3(1, 6, 1.5)), At(Vec3(29, 6, 1.5)), o);
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ(plan->result.outcome, Outcome::kSuccess) << plan->result.reason;
  bool stretched = false;
  for (const StageTiming& t : plan->result.timings) stretched |= t.stage.rfind("bezier_qp_stretch_", 0) == 0;
  EXPECT_TRUE(stretched);
  EXPECT_GE(plan->result.solver.size(), 2u);
  EXPECT_EQ(plan->result.solver.front().status, "PRIMAL_INFEASIBLE");
  // Without stretching it is an outcome that says why.
  o.max_time_stretches = 0;
  auto strict = PlanFmmBezier(s.esdf(), At(Vec3(1, 6, 1.5)), At(Vec3(29, 6, 1.5)), o);
  ASSERT_TRUE(strict.ok());
  EXPECT_EQ(strict->result.outcome, Outcome::kInfeasible);
  EXPECT_NE(strict->result.reason.find("allocated times"), std::string::npos);
  EXPECT_TRUE(strict->result.trajectory.pieces().empty());
}

// A solver that gives no answer (here: an iteration cap of 2) is retried
// with stretched times like an infeasible allocation, and reported with the
// solver's reason when none helps.
TEST(FmmBezierPlannerTest, SolverFailuresAreRetriedWithStretchedTimes) {
  const Scene s = MakeScene(2);
  FmmBezierPlannerOptions o = Options(s, 0.25);
  o.bezier.solver.max_iterations = 2;
  auto plan = PlanFmmBezier(s.esdf(), At(Vec3(1, 6, 1.5)), At(Vec3(29, 6, 1.5)), o);
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ(plan->result.outcome, Outcome::kInfeasible);
  EXPECT_EQ(plan->result.solver.size(), static_cast<std::size_t>(o.max_time_stretches + 1));
  for (const SolverReport& r : plan->result.solver) EXPECT_EQ(r.status, "MAX_ITERATIONS");
  EXPECT_NE(plan->result.reason.find("conic solver stopped"), std::string::npos) << plan->result.reason;
}

TEST(FmmBezierPlannerTest, SegmentTimeFloorSavesStretches) {
  // An average speed above the limit: the per-segment floor (length over
  // 0.6 v_max) takes the segments that the scaled arrival times make too
  // fast down to a feasible speed, so fewer uniform stretches are needed.
  const Scene s = MakeScene(2);
  FmmBezierPlannerOptions o = Options(s, 0.25, true);
  o.average_speed_mps = 3.0;
  FmmBezierPlannerOptions no_floor = o;
  no_floor.max_segment_speed_fraction = 0.0;
  auto with = PlanFmmBezier(s.esdf(), At(Vec3(1, 6, 1.5)), At(Vec3(29, 6, 1.5)), o);
  auto without = PlanFmmBezier(s.esdf(), At(Vec3(1, 6, 1.5)), At(Vec3(29, 6, 1.5)), no_floor);
  ASSERT_TRUE(with.ok() && without.ok());
  ASSERT_EQ(with->result.outcome, Outcome::kSuccess) << with->result.reason;
  ASSERT_EQ(without->result.outcome, Outcome::kSuccess) << without->result.reason;
  EXPECT_LT(with->result.solver.size(), without->result.solver.size());
}

// The defaults against the single-shot planner on the same maps: shorter
// paths (line of sight, a small clearance shift), faster flights (space-time
// optimization from a trapezoidal allocation), both verified.
TEST(FmmBezierPlannerTest, DefaultsFlyShorterAndFasterThanTheSingleShotPlanner) {
  for (const std::uint64_t seed : {1, 3}) {
    const Scene s = MakeScene(seed, 150);
    const Vec3 a(1, 6, 1.5), b(29, 6, 1.5);  // the ends of the clear lane
    auto fast = PlanFmmBezier(s.esdf(), At(a), At(b), Options(s, 0.25));
    auto old = PlanFmmBezier(s.esdf(), At(a), At(b), Options(s, 0.25, true));
    ASSERT_TRUE(fast.ok() && old.ok());
    ASSERT_EQ(fast->result.outcome, Outcome::kSuccess) << fast->result.reason;
    ASSERT_EQ(old->result.outcome, Outcome::kSuccess) << old->result.reason;
    testing::ExpectVerifiedCorridorPlan(fast->result);
    EXPECT_LT(fast->result.verification.length_m, old->result.verification.length_m) << seed;
    EXPECT_LT(fast->result.verification.duration_s, 0.7 * old->result.verification.duration_s) << seed;
    bool joint = false;
    for (const StageTiming& t : fast->result.timings) joint |= t.stage == "space_time";
    EXPECT_TRUE(joint);
    std::printf("seed %d: %.1f m in %.1f s (single-shot %.1f m in %.1f s)\n", static_cast<int>(seed),
                fast->result.verification.length_m, fast->result.verification.duration_s,
                old->result.verification.length_m, old->result.verification.duration_s);
  }
}

TEST(FmmBezierPlannerTest, UnreachableGoalIsNoPathAndBadEndpointsAreErrors) {
  Scene s = MakeScene(1, 0);
  // Wall off x in [20, 20.4] completely.
  for (int x = 100; x <= 101; ++x) {
    for (int y = 0; y < 60; ++y) {
      for (int z = 0; z < 20; ++z) s.scene.esdf.SetState(Index3(x, y, z), VoxelState::kOccupied);
    }
  }
  s.scene.esdf.Update();
  FmmBezierPlannerOptions o = Options(s, 0.25);
  auto plan = PlanFmmBezier(s.esdf(), At(Vec3(1, 6, 1.5)), At(Vec3(29, 6, 1.5)), o);
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ(plan->result.outcome, Outcome::kNoPath);
  EXPECT_TRUE(plan->result.trajectory.pieces().empty());
  EXPECT_EQ(PlanFmmBezier(s.esdf(), At(Vec3(20.1, 6, 1.5)), At(Vec3(29, 6, 1.5)), o).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(PlanFmmBezier(s.esdf(), At(Vec3(1, 6, 1.5)), At(Vec3(31, 6, 1.5)), o).status().code(),
            absl::StatusCode::kOutOfRange);
}

}  // namespace
}  // namespace aloft
