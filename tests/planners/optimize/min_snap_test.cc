#include "planners/optimize/min_snap.h"

#include <gtest/gtest.h>

#include "planners/common/rng.h"

namespace aloft {
namespace {

MinSnapProblem RandomProblem(Rng& rng, int pieces) {
  MinSnapProblem p;
  const Box box{Vec3(-5, -5, 0), Vec3(5, 5, 3)};
  p.start.position_m = rng.UniformInBox(box);
  p.start.velocity_mps = Vec3(rng.Normal(), rng.Normal(), rng.Normal()) * 0.3;
  p.goal.position_m = rng.UniformInBox(box);
  p.goal.acceleration_mps2 = Vec3(rng.Normal(), rng.Normal(), rng.Normal()) * 0.3;
  for (int i = 0; i + 1 < pieces; ++i) p.waypoints_m.push_back(rng.UniformInBox(box));
  for (int i = 0; i < pieces; ++i) p.durations_s.push_back(rng.Uniform(0.5, 3.0));
  return p;
}

TEST(MinSnapTest, InterpolatesWaypointsAndBoundaryStatesAndIsC3) {
  Rng rng(3);
  const MinSnapProblem problem = RandomProblem(rng, 5);
  const auto solution = SolveMinSnap(problem);
  ASSERT_TRUE(solution.ok()) << solution.status();
  const auto& pieces = solution->trajectory.pieces();
  ASSERT_EQ(pieces.size(), 5u);
  EXPECT_LT((pieces[0].Evaluate(0, 0) - problem.start.position_m).norm(), 1e-9);
  EXPECT_LT((pieces[0].Evaluate(0, 1) - problem.start.velocity_mps).norm(), 1e-9);
  const auto& last = pieces.back();
  EXPECT_LT((last.Evaluate(last.duration_s, 0) - problem.goal.position_m).norm(), 1e-8);
  EXPECT_LT((last.Evaluate(last.duration_s, 2) - problem.goal.acceleration_mps2).norm(), 1e-7);
  for (std::size_t i = 0; i + 1 < pieces.size(); ++i) {
    EXPECT_LT((pieces[i].Evaluate(pieces[i].duration_s, 0) - problem.waypoints_m[i]).norm(), 1e-8);
    for (int k = 0; k <= 3; ++k) {
      EXPECT_LT((pieces[i].Evaluate(pieces[i].duration_s, k) - pieces[i + 1].Evaluate(0, k)).norm(),
                1e-7)
          << "joint " << i << " derivative " << k;
    }
  }
}

TEST(MinSnapTest, RandomPerturbationOfFreeDerivativesNeverLowersTheCost) {
  Rng rng(42);
  for (int trial = 0; trial < 20; ++trial) {
    const int pieces = static_cast<int>(rng.UniformInt(2, 6));
    const MinSnapProblem problem = RandomProblem(rng, pieces);
    const auto solution = SolveMinSnap(problem);
    ASSERT_TRUE(solution.ok());
    const double optimum = solution->snap_energy;
    for (int k = 0; k < 20; ++k) {
      auto d = solution->joint_derivatives;
      const double scale = std::pow(10.0, rng.Uniform(-4, 0));
      for (int j = 1; j < pieces; ++j) {  // inner joints: v, a, j are free
        for (int r = 1; r < 4; ++r) {
          for (int axis = 0; axis < 3; ++axis) d(4 * j + r, axis) += scale * rng.Normal();
        }
      }
      const double perturbed =
          TrajectoryFromJointDerivatives(d, problem.durations_s).DerivativeEnergy(4);
      EXPECT_GE(perturbed, optimum * (1 - 1e-9)) << "trial " << trial;
    }
  }
}

TEST(MinSnapTest, StraightRestToRestIsSymmetric) {
  MinSnapProblem problem;
  problem.goal.position_m = Vec3(4, 0, 0);
  problem.durations_s = {2.0};
  const auto s = SolveMinSnap(problem);
  ASSERT_TRUE(s.ok());
  // Rest-to-rest septic: half way at half time, peak speed at the middle.
  EXPECT_NEAR(s->trajectory.Evaluate(1.0).x(), 2.0, 1e-12);
  EXPECT_NEAR(s->trajectory.Evaluate(1.0, 1).x(), 35.0 / 16.0 * 4.0 / 2.0, 1e-9);
  EXPECT_NEAR(s->trajectory.Evaluate(1.0).y(), 0.0, 1e-12);
}

TEST(MinSnapTest, RejectsBadInput) {
  MinSnapProblem p;
  p.durations_s = {};
  EXPECT_EQ(SolveMinSnap(p).status().code(), absl::StatusCode::kInvalidArgument);
  p.durations_s = {1.0, 1.0};  // needs one waypoint
  EXPECT_EQ(SolveMinSnap(p).status().code(), absl::StatusCode::kInvalidArgument);
  p.waypoints_m = {Vec3(1, 0, 0)};
  p.durations_s = {1.0, -1.0};
  EXPECT_EQ(SolveMinSnap(p).status().code(), absl::StatusCode::kInvalidArgument);
  p.durations_s = {1.0, 1.0};
  p.waypoints_m = {Vec3(std::nan(""), 0, 0)};
  EXPECT_EQ(SolveMinSnap(p).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace aloft

namespace aloft {
namespace {

TEST(RefineSegmentTimesTest, LowersEnergyKeepsTotalAndStopsRinging) {
  // A zig-zag whose proportional times make the septic pieces ring: x is
  // spaced evenly, yet the unrefined optimum moves backwards in x.
  MinSnapProblem problem;
  problem.start.position_m = Vec3(2, 10, 1.5);
  problem.goal.position_m = Vec3(38, 10, 1.5);
  problem.waypoints_m = {Vec3(12, 5, 2.0), Vec3(22, 15, 2.5), Vec3(32, 6, 2.0)};
  problem.durations_s = {12.55, 14.57, 13.86, 8.47};
  const auto before = SolveMinSnap(problem);
  ASSERT_TRUE(before.ok());
  const auto monotone_in_x = [](const PiecewisePolynomial& t) {
    for (double s = 0; s + 0.1 <= t.Duration(); s += 0.1) {
      if (t.Evaluate(s + 0.1).x() < t.Evaluate(s).x() - 1e-9) return false;
    }
    return true;
  };
  EXPECT_FALSE(monotone_in_x(before->trajectory));

  const double total = 12.55 + 14.57 + 13.86 + 8.47;
  const auto after = RefineSegmentTimes(problem);
  ASSERT_TRUE(after.ok());
  double refined_total = 0;
  for (double t : problem.durations_s) refined_total += t;
  EXPECT_NEAR(refined_total, total, 1e-9);
  EXPECT_LT(after->snap_energy, before->snap_energy);
  EXPECT_TRUE(monotone_in_x(after->trajectory));
}

}  // namespace
}  // namespace aloft
