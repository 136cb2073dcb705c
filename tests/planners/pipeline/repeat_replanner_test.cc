#include "planners/pipeline/repeat_replanner.h"

#include <chrono>
#include <cmath>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "planners/common/timing.h"
#include "planners/corridor/taught_corridor.h"
#include "planners/pipeline/repeat_planner.h"
#include "tests/planners/forest_scene.h"

namespace aloft {
namespace {

constexpr double kRadius_m = 0.2;

// The pillar hall's taught weave flown by the repeat planner: the global
// trajectory the replanner works on.
struct Scene {
  EsdfMap esdf = testing::PillarHall();
  PiecewisePolynomial global;
};

Scene MakeScene() {
  Scene s;
  ConvexClusterOptions co;
  co.robot_radius_m = kRadius_m;
  co.max_half_extent_m = 2.0;
  TaughtCorridor taught(co);
  for (double x = 0.5; x <= 11.5; x += 0.05) EXPECT_TRUE(taught.Add(s.esdf, testing::HallWeave(x)).ok());
  std::vector<Polytope> corridor;
  for (const ConvexCluster& c : taught.polytopes()) corridor.push_back(c.polytope);
  RepeatPlannerOptions o;
  o.limits.max_speed_mps = 2.0;
  o.limits.max_acceleration_mps2 = 2.0;
  const EsdfMap& esdf = s.esdf;
  o.clearance_m = [&esdf](const Vec3& p) { return esdf.ClearanceLowerBound(p) - kRadius_m; };
  o.bounds = esdf.WindowBounds();
  State start, goal;
  start.position_m = testing::HallWeave(0.5);
  goal.position_m = testing::HallWeave(11.5);
  auto plan = PlanRepeatTrajectory(corridor, start, goal, o);
  EXPECT_TRUE(plan.ok() && plan->result.outcome == Outcome::kSuccess);
  if (plan.ok()) s.global = plan->result.trajectory;
  return s;
}

RepeatReplanOptions Options(const EsdfMap& esdf) {
  RepeatReplanOptions o;
  o.limits.max_speed_mps = 2.0;
  o.limits.max_acceleration_mps2 = 2.0;
  o.robot_radius_m = kRadius_m;
  o.bounds = esdf.WindowBounds();
  // d0 beyond the certified bound's gap to the trilinear field at 0.2 m
  // (up to 0.25 m).
  o.expected_clearance_m = 0.5;
  return o;
}

std::function<double(const Vec3&)> Clearance(const EsdfMap& esdf) {
  return [&esdf](const Vec3& p) { return esdf.ClearanceLowerBound(p) - kRadius_m; };
}

// A column 0.4 m square from floor to ceiling where the trajectory is at
// time_s: dropped after teaching, as an obstacle that was not there.
void DropColumn(EsdfMap& esdf, const Vec3& at_m) {
  const Index3 c = esdf.IndexOf(at_m);
  for (int z = 0; z < esdf.dims().z(); ++z) {
    for (int dx = -1; dx <= 0; ++dx) {
      for (int dy = -1; dy <= 0; ++dy) esdf.SetState(Index3(c.x() + dx, c.y() + dy, z), VoxelState::kOccupied);
    }
  }
  esdf.Update();
}

void ExpectRejoins(const RepeatReplan& r, const PiecewisePolynomial& reference) {
  const PiecewisePolynomial& local = r.result.trajectory;
  for (int order = 0; order <= 2; ++order) {
    EXPECT_LT((local.Evaluate(local.Duration(), order) - reference.Evaluate(r.rejoin_time_s, order)).norm(), 1e-8)
        << "rejoin, order " << order;
  }
}

// A repeat flight of the scene's global trajectory with Options.
absl::StatusOr<RepeatMission> MissionOn(const Scene& s) { return RepeatMission::Create(s.global, Options(s.esdf)); }

// With nothing new on the map, the window is clear: the answer is the
// trajectory's next window_s itself, verified, and no plan is made.
TEST(RepeatReplannerTest, AClearWindowIsTheTrajectoryItself) {
  Scene s = MakeScene();
  ASSERT_FALSE(s.global.empty());
  const RepeatReplanOptions o = Options(s.esdf);
  const double t = 0.3 * s.global.Duration();
  auto r = ReplanRepeatWindow(s.global, t, s.global.StateAt(t), s.esdf, Clearance(s.esdf), o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_FALSE(r->replanned);
  ASSERT_EQ(r->result.outcome, Outcome::kSuccess) << r->result.reason;
  EXPECT_GE(r->window_clearance_m, 0.0);
  EXPECT_NEAR(r->rejoin_time_s, t + o.window_s, 1e-9);
  EXPECT_NEAR(r->result.trajectory.Duration(), o.window_s, 1e-9);
  for (double u = 0; u <= o.window_s; u += 0.1) {
    EXPECT_LT((r->result.trajectory.Evaluate(u) - s.global.Evaluate(t + u)).norm(), 1e-9);
  }
  EXPECT_TRUE(r->result.verification.clearance_checked);
}

// A column dropped on the trajectory ahead: the window shows the
// collision, and the local B-spline goes around it, verified clear on the
// updated map and within the limits, from the vehicle's state to the
// trajectory's state where it rejoins (beyond the column), in bounded time.
TEST(RepeatReplannerTest, AnObstacleDroppedAheadIsAvoidedAndTheTrajectoryRejoined) {
  Scene s = MakeScene();
  ASSERT_FALSE(s.global.empty());
  const double hit_s = 0.4 * s.global.Duration();
  DropColumn(s.esdf, s.global.Evaluate(hit_s));
  const RepeatReplanOptions o = Options(s.esdf);
  const double t = hit_s - 2.5;  // the window (3 s) has just reached it
  const State current = s.global.StateAt(t);
  const auto t0 = std::chrono::steady_clock::now();
  auto r = ReplanRepeatWindow(s.global, t, current, s.esdf, Clearance(s.esdf), o);
  const double elapsed_s = SecondsSince(t0);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(r->replanned);
  EXPECT_LT(r->window_clearance_m, 0.0);
  ASSERT_EQ(r->result.outcome, Outcome::kSuccess) << r->result.reason;
  const VerificationReport& v = r->result.verification;
  EXPECT_TRUE(v.passed);
  EXPECT_TRUE(v.clearance_checked);
  EXPECT_GE(v.min_clearance_m, 0.0);
  EXPECT_TRUE(v.bounds_checked);
  EXPECT_LE(v.max_speed_mps, o.limits.max_speed_mps * (1 + 1e-6));
  EXPECT_LE(v.max_acceleration_mps2, o.limits.max_acceleration_mps2 * (1 + 1e-6));
  ASSERT_EQ(v.continuity_error.size(), 3u);
  for (double e : v.continuity_error) EXPECT_LT(e, 1e-6);
  EXPECT_GT(r->rejoin_time_s, hit_s);
  for (int order = 0; order <= 2; ++order) {
    const Vec3 expected = order == 0 ? current.position_m : order == 1 ? current.velocity_mps : current.acceleration_mps2;
    EXPECT_LT((r->result.trajectory.Evaluate(0.0, order) - expected).norm(), 1e-9) << "start, order " << order;
  }
  ExpectRejoins(*r, s.global);
  ASSERT_TRUE(r->bspline.has_value());
  EXPECT_TRUE(r->bspline->collision_free);
  EXPECT_LT(elapsed_s, 0.5);
  std::printf("window %.2f s (clearance %.2f m): %d spans, %d refinements (%d retimes), %d Ceres iterations, %.1f ms\n",
              r->window_s, r->window_clearance_m, r->bspline->spline.spans(), r->bspline->refinements,
              r->bspline->retimes, r->bspline->solver_iterations, 1e3 * elapsed_s);
}

// A vehicle 0.3 m off the trajectory (a gust, drift) is led back to it:
// the plan starts in its state and rejoins, verified.
TEST(RepeatReplannerTest, AVehicleOffTheTrajectoryIsLedBack) {
  Scene s = MakeScene();
  ASSERT_FALSE(s.global.empty());
  const RepeatReplanOptions o = Options(s.esdf);
  const double t = 0.6 * s.global.Duration();
  State current = s.global.StateAt(t);
  const Vec3 v = current.velocity_mps;
  current.position_m += 0.3 * Vec3(-v.y(), v.x(), 0.0).normalized();
  auto r = ReplanRepeatWindow(s.global, t, current, s.esdf, Clearance(s.esdf), o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(r->replanned);
  ASSERT_EQ(r->result.outcome, Outcome::kSuccess) << r->result.reason;
  EXPECT_LT((r->result.trajectory.Evaluate(0.0) - current.position_m).norm(), 1e-9);
  ExpectRejoins(*r, s.global);
}

TEST(RepeatReplannerTest, BadInputIsRefused) {
  Scene s = MakeScene();
  ASSERT_FALSE(s.global.empty());
  const RepeatReplanOptions o = Options(s.esdf);
  const double total = s.global.Duration();
  State nan = s.global.StateAt(1.0);
  nan.velocity_mps.x() = std::numeric_limits<double>::quiet_NaN();
  const auto code = [&](double t, const State& c, const RepeatReplanOptions& opts) {
    return ReplanRepeatWindow(s.global, t, c, s.esdf, Clearance(s.esdf), opts).status().code();
  };
  EXPECT_EQ(code(1.0, nan, o), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(-0.1, s.global.StateAt(0.0), o), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(total + 1.0, s.global.StateAt(total), o), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(code(total, s.global.StateAt(total), o), absl::StatusCode::kInvalidArgument);  // nothing left
  EXPECT_EQ(code(std::nan(""), s.global.StateAt(0.0), o), absl::StatusCode::kInvalidArgument);
  RepeatReplanOptions bad = o;
  bad.window_s = 0.0;
  EXPECT_EQ(code(1.0, s.global.StateAt(1.0), bad), absl::StatusCode::kInvalidArgument);
  bad = o;
  bad.max_window_s = 1.0;  // below the window
  EXPECT_EQ(code(1.0, s.global.StateAt(1.0), bad), absl::StatusCode::kInvalidArgument);
}

// A whole repeat flight, the vehicle on its trajectory: the column dropped
// mid-flight is seen in the window, a local plan is spliced in, and the
// trajectory to the goal stays verified clear of it; the flight ends at
// the taught path's end. A vehicle away from the start cannot start.
TEST(RepeatReplannerTest, ARepeatFlightAvoidsWhatWasDroppedAfterTeaching) {
  Scene s = MakeScene();
  ASSERT_FALSE(s.global.empty());
  const RepeatReplanOptions o = Options(s.esdf);
  const double total = s.global.Duration();
  auto mission = MissionOn(s);
  ASSERT_TRUE(mission.ok()) << mission.status();
  State away = s.global.StateAt(0.0);
  away.position_m.x() += 2.0;
  EXPECT_EQ(mission->Update(0.0, away, s.esdf, Clearance(s.esdf)).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_FALSE(mission->started());

  const Vec3 column_m = s.global.Evaluate(0.4 * total);  // between the first two pillars
  int collisions = 0;
  double closest_m = std::numeric_limits<double>::infinity();  // of the vehicle to the column's axis
  bool dropped = false, reached = false;
  for (double t = 0.0; t <= 2.0 * total && !reached; t += 0.1) {
    if (!dropped && t >= 0.15 * total) {
      DropColumn(s.esdf, column_m);
      dropped = true;
    }
    const State current = mission->trajectory().StateAt(t - mission->trajectory_start_s());
    if (dropped) closest_m = std::min(closest_m, (current.position_m - column_m).head<2>().norm());
    auto step = mission->Update(t, current, s.esdf, Clearance(s.esdf));
    ASSERT_TRUE(step.ok()) << step.status();
    if (t == 0.0) {
      EXPECT_EQ(step->decision, RepeatDecision::kStart);
      ASSERT_TRUE(step->whole.has_value());
      EXPECT_EQ(step->whole->outcome, Outcome::kSuccess) << step->whole->reason;
    }
    if (step->decision == RepeatDecision::kCollision) {
      ++collisions;
      ASSERT_TRUE(step->replan.has_value());
      ASSERT_EQ(step->replan->result.outcome, Outcome::kSuccess) << step->reason;
      ASSERT_TRUE(step->whole.has_value());
      ASSERT_EQ(step->whole->outcome, Outcome::kSuccess) << step->whole->reason;
      EXPECT_TRUE(step->whole->verification.passed);
      EXPECT_DOUBLE_EQ(mission->trajectory_start_s(), t);
      // The whole rest, local plan and what follows it, is verified clear.
      VerifyOptions v;
      v.limits = o.limits;
      v.clearance_m = Clearance(s.esdf);
      v.bounds = o.bounds;
      const VerificationReport report = Verify(mission->trajectory(), v);
      EXPECT_TRUE(report.passed) << (report.violations.empty() ? "" : report.violations[0]);
    }
    reached = step->decision == RepeatDecision::kGoalReached;
  }
  EXPECT_TRUE(dropped);
  EXPECT_GE(collisions, 1);
  EXPECT_LE(collisions, 3);
  EXPECT_EQ(mission->plans(), collisions);
  EXPECT_TRUE(reached);
  // The vehicle passed the column (0.2 m from its axis to a face) with
  // room for its radius.
  EXPECT_GT(closest_m, 0.2 + kRadius_m);
}

// A vehicle held where it is for 2 s mid-flight (braking into HOLD, say)
// falls behind the clock: the mission places it at the nearest point of
// the trajectory, plans it back onto it from rest (verified, starting in
// its state) and the flight ends at the goal.
TEST(RepeatReplannerTest, AVehicleHeldBackIsPlannedBackOntoTheTrajectory) {
  Scene s = MakeScene();
  ASSERT_FALSE(s.global.empty());
  const RepeatReplanOptions o = Options(s.esdf);
  const double total = s.global.Duration();
  auto mission = MissionOn(s);
  ASSERT_TRUE(mission.ok()) << mission.status();
  const double hold_from_s = 0.3 * total;
  State held;
  int off_track = 0;
  bool reached = false;
  for (double t = 0.0; t <= 3.0 * total && !reached; t += 0.1) {
    State current = mission->trajectory().StateAt(t - mission->trajectory_start_s());
    if (t >= hold_from_s && t < hold_from_s + 2.0) {
      if (held.position_m.isZero()) held.position_m = current.position_m;
      current = held;  // at rest where it stopped
    }
    auto step = mission->Update(t, current, s.esdf, Clearance(s.esdf));
    ASSERT_TRUE(step.ok()) << step.status();
    if (step->decision == RepeatDecision::kOffTrack) {
      ++off_track;
      ASSERT_TRUE(step->whole.has_value()) << step->reason;
      ASSERT_EQ(step->whole->outcome, Outcome::kSuccess) << step->reason;
      EXPECT_LT((mission->trajectory().Evaluate(0.0) - current.position_m).norm(), 1e-9);
      EXPECT_LT(mission->trajectory().Evaluate(0.0, 1).norm(), 1e-9);
      EXPECT_DOUBLE_EQ(mission->trajectory_start_s(), t);
    }
    reached = step->decision == RepeatDecision::kGoalReached;
  }
  EXPECT_GE(off_track, 1);
  EXPECT_TRUE(reached);
}

}  // namespace
}  // namespace aloft
