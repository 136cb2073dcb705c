#include "planners/pipeline/gradient_planner.h"

#include <chrono>
#include <cmath>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "planners/common/rng.h"
#include "planners/map/kd_tree.h"
#include "planners/optimize/time_heuristic.h"
#include "planners/pipeline/corridor_trajectory.h"
#include "tests/planners/forest_scene.h"

namespace aloft {
namespace {

constexpr double kRadius = 0.2;
constexpr double kMargin = 0.1;

// The clutter-gtop family (DESIGN §7): 20 x 20 x 5 m, 50 pillars, 0.1 m.
struct Scene {
  testing::ForestScene scene;
  KdTree tree;
  const EsdfMap& esdf() const { return scene.esdf; }
  double Clearance(const Vec3& p) const { return tree.NearestDistance(p) - kRadius; }
};

Scene MakeClutter(std::uint64_t seed) {
  testing::ForestScene scene = testing::MakeForestScene(Vec3(20, 20, 5), 50, 0.0, seed, 0.1);
  KdTree tree(scene.forest.cloud);
  return {std::move(scene), std::move(tree)};
}

GradientPlannerOptions Options(const Scene& s) {
  GradientPlannerOptions o;
  o.limits = {2.0, 2.0, 0.0};
  o.safety_margin_m = kMargin;
  o.search.robot_radius_m = kRadius;
  o.clearance_m = [&s](const Vec3& p) { return s.Clearance(p); };
  return o;
}

PointCloudDistance Distance(const Scene& s) {
  PointCloudDistanceOptions po;
  po.robot_radius_m = kRadius;
  return PointCloudDistance(s.tree, po);
}

State At(const Vec3& p) {
  State st;
  st.position_m = p;
  return st;
}

// A random free point at least `clear_m` from the pillars.
Vec3 FreePoint(const Scene& s, Rng& rng, double clear_m) {
  for (;;) {
    const Vec3 p = rng.UniformInBox({Vec3(1, 1, 1), Vec3(19, 19, 4)});
    if (s.Clearance(p) >= clear_m) return p;
  }
}

// Two free points at least min_apart_m apart.
std::pair<Vec3, Vec3> FreePair(const Scene& s, Rng& rng, double clear_m, double min_apart_m) {
  const Vec3 a = FreePoint(s, rng, clear_m);
  Vec3 b = FreePoint(s, rng, clear_m);
  while ((b - a).norm() < min_apart_m) b = FreePoint(s, rng, clear_m);
  return {a, b};
}

TEST(GradientPlannerTest, SeededClutterCasesPassTheVerifierAndFailuresAreOutcomes) {
  int cases = 0, successes = 0;
  double worst_clearance = 1e9;
  for (const std::uint64_t seed : {1, 2, 3, 4}) {
    const Scene s = MakeClutter(seed);
    Rng rng(100 + seed);
    for (int k = 0; k < 10; ++k) {
      const auto [a, b] = FreePair(s, rng, 0.4, 8.0);
      PointCloudDistance distance = Distance(s);
      const auto plan = PlanGradient({At(a), At(b), {}}, &s.esdf(), distance, Options(s));
      ASSERT_TRUE(plan.ok()) << plan.status();
      const PlanResult& r = plan->result;
      if (r.outcome == Outcome::kNoPath) continue;  // the map, not the optimizer
      ++cases;
      SCOPED_TRACE("seed " + std::to_string(seed) + " case " + std::to_string(k) + ": " + r.reason);
      ASSERT_FALSE(r.trajectory.empty());
      // The outcome is exactly the verifier's verdict.
      EXPECT_EQ(r.outcome == Outcome::kSuccess, r.verification.passed);
      if (r.outcome != Outcome::kSuccess) {
        std::printf("not verified: seed %d case %d: %s\n", static_cast<int>(seed), k, r.reason.c_str());
        EXPECT_EQ(r.outcome, Outcome::kVerificationFailed);
        EXPECT_FALSE(r.verification.violations.empty());
        continue;
      }
      ++successes;
      if (getenv("ALOFT_GRADIENT_TIMINGS")) {
        for (const auto& t : r.timings) std::printf("%s %.1f ms  ", t.stage.c_str(), 1e3 * t.seconds);
        for (const auto& so : r.solver) std::printf("[%s %s %d it] ", so.solver.c_str(), so.status.c_str(), so.iterations);
        std::printf("\n");
      }
      EXPECT_TRUE(r.verification.clearance_checked);
      EXPECT_GE(r.verification.min_clearance_m, kMargin);
      EXPECT_LE(r.verification.max_speed_mps, 2.0 * (1 + 1e-6));
      EXPECT_LE(r.verification.max_acceleration_mps2, 2.0 * (1 + 1e-6));
      // C3: position to acceleration to 1e-6, jerk to 1e-6 of its maximum.
      for (int d = 0; d <= 2; ++d) EXPECT_LE(r.verification.continuity_error[static_cast<std::size_t>(d)], 1e-6);
      EXPECT_LE(r.verification.continuity_error[3], 1e-6 * std::max(1.0, r.verification.max_jerk_mps3));
      EXPECT_LT((r.trajectory.Evaluate(0.0) - a).norm(), 1e-9);
      EXPECT_LT((r.trajectory.Evaluate(r.trajectory.Duration()) - b).norm(), 1e-6);
      worst_clearance = std::min(worst_clearance, r.verification.min_clearance_m);
      // The second stage lowered its cost and the re-timing made the
      // tightest limit (nearly) active.
      EXPECT_LE(plan->second_stage.final.total, plan->second_stage.initial.total);
      EXPECT_GT(std::max(r.verification.max_speed_mps / 2.0, r.verification.max_acceleration_mps2 / 2.0), 0.99);
    }
  }
  ASSERT_GE(cases, 36);
  // At least 99 % (every one of these cases).
  EXPECT_GE(successes, static_cast<int>(std::ceil(0.99 * cases))) << successes << " of " << cases;
  std::printf("gradient planner: %d of %d verified, worst clearance %.3f m\n", successes, cases, worst_clearance);
}

// Largest distance of the centre outside `bounds` over dense samples (a
// lower bound of the true maximum; <= 0 inside).
double SampledBoundsViolation(const PiecewisePolynomial& t, const Box& bounds) {
  double worst = -1e9;
  for (int k = 0; k <= 4000; ++k) {
    const Vec3 p = t.Evaluate(t.Duration() * k / 4000);
    worst = std::max(worst, std::max((bounds.min_m - p).maxCoeff(), (p - bounds.max_m).maxCoeff()));
  }
  return worst;
}

TEST(GradientPlannerTest, KeepsToTheMapBoundsWhichTheVerifierCertifies) {
  // Pillars reach the 5 m top of these maps; pairs up to 4.5 m high. Above
  // the map nothing is known: the curve's centre must stay inside it.
  const Box bounds{Vec3::Zero(), Vec3(20, 20, 5)};
  int cases = 0, successes = 0, left_without_walls = 0;
  for (const std::uint64_t seed : {1, 2, 3, 4, 5, 6}) {
    const Scene s = MakeClutter(seed);
    Rng rng(300 + seed);
    for (int k = 0; k < 8; ++k) {
      auto [a, b] = FreePair(s, rng, 0.4, 8.0);
      a.z() = 3.5 + 0.125 * k;  // high flights, near the top
      b.z() = 4.5 - 0.125 * k;
      if (s.Clearance(a) < 0.4 || s.Clearance(b) < 0.4) continue;
      ++cases;
      GradientPlannerOptions o = Options(s);
      {
        PointCloudDistance distance = Distance(s);
        const auto free = PlanGradient({At(a), At(b), {}}, &s.esdf(), distance, o);
        ASSERT_TRUE(free.ok()) << free.status();
        if (!free->result.trajectory.empty() && SampledBoundsViolation(free->result.trajectory, bounds) > 1e-3) {
          ++left_without_walls;
        }
      }
      o.bounds = bounds;
      PointCloudDistance distance = Distance(s);
      const auto plan = PlanGradient({At(a), At(b), {}}, &s.esdf(), distance, o);
      ASSERT_TRUE(plan.ok()) << plan.status();
      const PlanResult& r = plan->result;
      if (r.trajectory.empty()) continue;
      const VerificationReport& v = r.verification;
      ASSERT_TRUE(v.bounds_checked);
      // Certified: never below what dense samples see, and tight.
      const double sampled = SampledBoundsViolation(r.trajectory, bounds);
      EXPECT_GE(v.max_bounds_violation_m, sampled - 1e-9);
      EXPECT_LE(v.max_bounds_violation_m, sampled + 1e-3);
      if (r.outcome == Outcome::kSuccess) {
        ++successes;
        EXPECT_LE(v.max_bounds_violation_m, 1e-6 * 20) << "seed " << seed << " case " << k;
      }
      // A curve outside the bounds is never a success.
      if (v.max_bounds_violation_m > 1e-4) {
        EXPECT_NE(r.outcome, Outcome::kSuccess);
      }
    }
  }
  std::cout << "near the top: " << successes << " of " << cases << " verified inside the bounds; "
            << left_without_walls << " left the map without the walls\n";
  EXPECT_GE(successes, cases * 8 / 10);
  EXPECT_GT(left_without_walls, 0);  // a scenario where the walls matter
}

TEST(GradientPlannerTest, TheOptimizationImprovesClearanceAndSmoothnessOverTheInitialPath) {
  const Scene s = MakeClutter(7);
  Rng rng(7);
  const auto [a, b] = FreePair(s, rng, 0.5, 10.0);
  PointCloudDistance distance = Distance(s);
  const auto plan = PlanGradient({At(a), At(b), {}}, &s.esdf(), distance, Options(s));
  ASSERT_TRUE(plan.ok());
  ASSERT_EQ(plan->result.outcome, Outcome::kSuccess) << plan->result.reason;
  const GradientOptimization& s1 = plan->first_stage;
  const GradientOptimization& s2 = plan->second_stage;
  EXPECT_LE(s1.final.collision, s1.initial.collision);
  EXPECT_LT(s2.final.total, s2.initial.total);
  EXPECT_LT(s2.final.smoothness, s2.initial.smoothness);
  EXPECT_GE(plan->initial_path_m.size(), 2u);
}

TEST(GradientPlannerTest, AnExpiredDeadlineReturnsTheBestSoFarAsAnOutcome) {
  const Scene s = MakeClutter(5);
  Rng rng(5);
  const auto [a, b] = FreePair(s, rng, 0.8, 8.0);
  GradientPlannerOptions o = Options(s);
  o.stop = StopCondition::Timeout(std::chrono::nanoseconds(0));
  PointCloudDistance distance = Distance(s);
  // The search itself stops: no path yet, no trajectory.
  const auto searched = PlanGradient({At(a), At(b), {}}, &s.esdf(), distance, o);
  ASSERT_TRUE(searched.ok()) << searched.status();
  EXPECT_EQ(searched->result.outcome, Outcome::kBestEffortTimeout);
  EXPECT_TRUE(searched->result.trajectory.empty());
  // With a path given, both stages stop at once and the rest-to-rest start
  // is what comes back: still verified, never claimed better than it is.
  const auto given = PlanGradient({At(a), At(b), {}}, &s.esdf(), distance, Options(s));
  ASSERT_TRUE(given.ok());
  std::vector<Vec3> corners(given->initial_path_m.begin() + 1, given->initial_path_m.end() - 1);
  o.stop = StopCondition::Timeout(std::chrono::nanoseconds(0));
  const auto stopped = PlanGradient({At(a), At(b), corners}, nullptr, distance, o);
  ASSERT_TRUE(stopped.ok());
  EXPECT_EQ(stopped->first_stage.status, "STOPPED");
  EXPECT_EQ(stopped->second_stage.status, "STOPPED");
  EXPECT_EQ(stopped->second_stage.iterations, 0);
  ASSERT_FALSE(stopped->result.trajectory.empty());
  // Stopped is never SUCCESS; the report says whether the curve so far holds.
  EXPECT_EQ(stopped->result.outcome, Outcome::kBestEffortTimeout);
  EXPECT_THAT(stopped->result.reason, ::testing::HasSubstr(stopped->result.verification.passed ? "passed verification"
                                                                                                  : "fails verification"));
}

// A vehicle replanning in flight: the start moves at 1.5 m/s toward the
// goal. Stage 2 is timed on one trapezoidal profile from that speed to
// rest at 0.8 / 0.6 of the limits instead of rest-to-rest pieces, which
// stop at every 1.5 m joint (what made receding-horizon flights slow).
TEST(GradientPlannerTest, AMovingStartIsTimedOnOneProfileNotStoppedAtEveryJoint) {
  int cases = 0, successes = 0, stretched = 0;
  double worst_ratio = 0.0;
  for (const std::uint64_t seed : {1, 2}) {
    const Scene s = MakeClutter(seed);
    Rng rng(300 + seed);
    for (int k = 0; k < 8; ++k) {
      const auto [a, b] = FreePair(s, rng, 0.6, 6.0);
      State start = At(a);
      start.velocity_mps = 1.5 * (b - a).normalized();
      PointCloudDistance distance = Distance(s);
      const GradientPlannerOptions o = Options(s);
      const auto plan = PlanGradient({start, At(b), {}}, &s.esdf(), distance, o);
      ASSERT_TRUE(plan.ok()) << plan.status();
      const PlanResult& r = plan->result;
      if (r.outcome == Outcome::kNoPath) continue;
      ++cases;
      SCOPED_TRACE("seed " + std::to_string(seed) + " case " + std::to_string(k) + ": " + r.reason);
      EXPECT_EQ(r.outcome == Outcome::kSuccess, r.verification.passed);
      if (r.outcome != Outcome::kSuccess) continue;
      ++successes;
      EXPECT_LE(r.verification.max_speed_mps, 2.0 * (1 + 1e-6));
      EXPECT_LE(r.verification.max_acceleration_mps2, 2.0 * (1 + 1e-6));
      EXPECT_LT((r.trajectory.Evaluate(0.0, 1) - start.velocity_mps).norm(), 1e-9);
      // The joints of stage 2 move, and its durations are the profile's
      // (at most the rest-to-rest ones, summed).
      const std::vector<double>& d = plan->second_stage_durations_s;
      double rest_to_rest_s = 0.0, length_m = 0.0;
      const JointDerivatives& joints = plan->second_stage_start;
      for (std::size_t i = 0; i < d.size(); ++i) {
        const auto row = static_cast<Eigen::Index>(kMinSnapJointDerivatives * i);
        const double leg_m = (joints.row(row + kMinSnapJointDerivatives) - joints.row(row)).norm();
        rest_to_rest_s += RestToRestDuration(leg_m, o.limits);
        length_m += leg_m;
      }
      if (d.size() > 1) {
        EXPECT_GT(joints.row(kMinSnapJointDerivatives + 1).norm(), 0.1);
      }
      const double profile_s =
          TrapezoidalTimeAt(length_m, length_m, ScaledLimits(o.limits, 0.8, 0.6), 1.5, 0.0);
      // The profile's time, or that stretched x1.5 per failed attempt.
      const double total_s = r.trajectory.Duration();
      const double stretch = total_s / profile_s;
      const double attempts = std::log(stretch) / std::log(o.moving_stretch_factor);
      EXPECT_NEAR(attempts, std::round(attempts), 1e-6) << total_s << " s against a profile of " << profile_s << " s";
      EXPECT_LE(std::round(attempts), o.moving_stretches);
      stretched += attempts > 0.5 ? 1 : 0;
      EXPECT_LT(total_s, rest_to_rest_s);
      worst_ratio = std::max(worst_ratio, total_s / rest_to_rest_s);
    }
  }
  ASSERT_GE(cases, 12);
  EXPECT_EQ(successes, cases);
  EXPECT_LE(stretched, cases / 4);
  std::printf("moving start: %d of %d verified (%d after stretches), duration at most %.2f of the rest-to-rest "
              "allocation\n",
              successes, cases, stretched, worst_ratio);
}

TEST(GradientPlannerTest, UsesAGivenPathAndReportsBadInput) {
  const Scene s = MakeClutter(3);
  GradientPlannerOptions o = Options(s);
  PointCloudDistance distance = Distance(s);
  // A path in the open above the pillars' reach is not needed: a given path
  // is used as it is (here a straight line at z = 4.8 above 5 m-clipped
  // pillars would be inside some; take a free two-corner path instead).
  Rng rng(3);
  const Vec3 a = FreePoint(s, rng, 0.6);
  const Vec3 b = a + Vec3(0.5, 0.3, 0.0);
  const auto plan = PlanGradient({At(a), At(b), {}}, nullptr, distance, o);
  EXPECT_EQ(plan.status().code(), absl::StatusCode::kFailedPrecondition);  // no path and no ESDF
  const auto given = PlanGradient({At(a), At(b), {0.5 * (a + b)}}, nullptr, distance, o);
  ASSERT_TRUE(given.ok()) << given.status();
  EXPECT_EQ(given->initial_path_m.size(), 3u);

  // Start inside an obstacle: closer to a map point than the robot radius.
  const Vec3 inside = s.scene.forest.cloud.front().cast<double>() + Vec3(0.05, 0.0, 0.0);
  const auto blocked = PlanGradient({At(inside), At(b), {}}, &s.esdf(), distance, o);
  EXPECT_EQ(blocked.status().code(), absl::StatusCode::kFailedPrecondition);
  State nan = At(a);
  nan.velocity_mps.x() = std::nan("");
  EXPECT_EQ(PlanGradient({nan, At(b), {}}, &s.esdf(), distance, o).status().code(),
            absl::StatusCode::kInvalidArgument);
  GradientPlannerOptions bad = o;
  bad.limits.max_speed_mps = 0.0;
  EXPECT_EQ(PlanGradient({At(a), At(b), {}}, &s.esdf(), distance, bad).status().code(),
            absl::StatusCode::kInvalidArgument);
  bad = o;
  bad.moving_speed_fraction = 1.5;
  EXPECT_EQ(PlanGradient({At(a), At(b), {}}, &s.esdf(), distance, bad).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace aloft
