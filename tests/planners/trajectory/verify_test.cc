#include "planners/trajectory/verify.h"

#include <chrono>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "planners/common/rng.h"
#include "test_curves.h"

namespace aloft {
namespace {

struct Sampled {
  double speed = 0, accel = 0, jerk = 0;
  Vec3 abs_v = Vec3::Zero();
  Vec3 max_position_m = Vec3::Constant(-1e300);
};

// Slow obvious reference: evaluate on a very dense grid.
Sampled DenseSample(const PiecewisePolynomial& traj, int per_piece = 20000) {
  Sampled s;
  for (const auto& piece : traj.pieces()) {
    for (int i = 0; i <= per_piece; ++i) {
      const double t = piece.duration_s * i / per_piece;
      const Vec3 v = piece.Evaluate(t, 1);
      s.speed = std::max(s.speed, v.norm());
      s.accel = std::max(s.accel, piece.Evaluate(t, 2).norm());
      s.jerk = std::max(s.jerk, piece.Evaluate(t, 3).norm());
      s.abs_v = s.abs_v.cwiseMax(v.cwiseAbs());
      s.max_position_m = s.max_position_m.cwiseMax(piece.Evaluate(t));
    }
  }
  return s;
}

TEST(VerifyTest, CertifiedMaximaBoundDenseSamplingTightly) {
  Rng rng(21);
  for (int trial = 0; trial < 40; ++trial) {
    const PiecewisePolynomial traj =
        testing::RandomTrajectory(rng, static_cast<int>(rng.UniformInt(1, 4)),
                                  static_cast<int>(rng.UniformInt(3, 10)));
    VerifyOptions options;
    options.check_limits = false;
    options.continuity_order = -1;  // random pieces do not join up
    const VerificationReport r = Verify(traj, options);
    const Sampled s = DenseSample(traj);
    // Upper bounds: never below the sampled maximum...
    EXPECT_GE(r.max_speed_mps, s.speed - 1e-12);
    EXPECT_GE(r.max_acceleration_mps2, s.accel - 1e-12);
    EXPECT_GE(r.max_jerk_mps3, s.jerk - 1e-12);
    for (int a = 0; a < 3; ++a) EXPECT_GE(r.max_abs_velocity_mps[a], s.abs_v[a] - 1e-12);
    // ...and within tolerance plus sampling error of it.
    const auto close = [](double bound, double sampled) {
      return bound - sampled <= 1e-6 * std::max(1.0, sampled) + 1e-4 * std::max(1.0, sampled);
    };
    EXPECT_TRUE(close(r.max_speed_mps, s.speed)) << r.max_speed_mps << " vs " << s.speed;
    EXPECT_TRUE(close(r.max_acceleration_mps2, s.accel));
    EXPECT_TRUE(close(r.max_jerk_mps3, s.jerk));
    EXPECT_TRUE(r.passed);
  }
}

TEST(VerifyTest, LimitsPassAndFailAtTheCertifiedValue) {
  Rng rng(8);
  const PiecewisePolynomial traj = testing::RandomTrajectory(rng, 3, 7);
  VerifyOptions options;
  options.check_limits = false;
  options.continuity_order = -1;
  const VerificationReport measured = Verify(traj, options);
  options.check_limits = true;
  options.limits = {measured.max_speed_mps * 1.001, measured.max_acceleration_mps2 * 1.001, 0.0};
  EXPECT_TRUE(Verify(traj, options).passed);
  options.limits.max_speed_mps = DenseSample(traj).speed * 0.999;
  const VerificationReport fail = Verify(traj, options);
  EXPECT_FALSE(fail.passed);
  ASSERT_EQ(fail.violations.size(), 1u);
  EXPECT_NE(fail.violations[0].find("speed"), std::string::npos);
}

TEST(VerifyTest, ContinuityErrorAtJoints) {
  PolynomialPiece a{1.0, CoeffMatrix::Zero(3, 3)}, b{1.0, CoeffMatrix::Zero(3, 3)};
  a.coeffs.col(1) = Vec3(1, 0, 0);  // ends at x = 1 with v = 1
  b.coeffs.col(0) = Vec3(1, 0, 0);
  b.coeffs.col(1) = Vec3(1, 0, 0);
  VerifyOptions options;
  options.check_limits = false;
  VerificationReport r = Verify(PiecewisePolynomial({a, b}), options);
  EXPECT_TRUE(r.passed);
  EXPECT_LT(r.continuity_error[0], 1e-15);
  b.coeffs.col(0) = Vec3(1.1, 0, 0);  // position jump
  b.coeffs.col(1) = Vec3(0.5, 0, 0);  // velocity jump
  r = Verify(PiecewisePolynomial({a, b}), options);
  EXPECT_FALSE(r.passed);
  EXPECT_NEAR(r.continuity_error[0], 0.1, 1e-12);
  EXPECT_NEAR(r.continuity_error[1], 0.5, 1e-12);
  EXPECT_EQ(r.violations.size(), 2u);
}

TEST(VerifyTest, JerkJumpsAreJudgedAgainstTheJerk) {
  // Cubic pieces with jerk 60 m/s^3: a jerk jump of 3e-6 is 5e-8 of it
  // (passes at the default 1e-6), one of 0.6 is 1 % (fails).
  PolynomialPiece a{1.0, CoeffMatrix::Zero(3, 4)}, b{1.0, CoeffMatrix::Zero(3, 4)};
  a.coeffs.col(3) = Vec3(10, 0, 0);  // p = 10 t^3: at t = 1, p 10, v 30, a 60, j 60
  b.coeffs.col(0) = Vec3(10, 0, 0);
  b.coeffs.col(1) = Vec3(30, 0, 0);
  b.coeffs.col(2) = Vec3(30, 0, 0);
  b.coeffs.col(3) = Vec3(10 + 5e-7, 0, 0);
  VerifyOptions options;
  options.check_limits = false;
  options.continuity_order = 3;
  VerificationReport r = Verify(PiecewisePolynomial({a, b}), options);
  EXPECT_NEAR(r.continuity_error[3], 3e-6, 1e-9);
  EXPECT_TRUE(r.passed) << (r.violations.empty() ? "" : r.violations.front());
  b.coeffs.col(3) = Vec3(10.1, 0, 0);
  r = Verify(PiecewisePolynomial({a, b}), options);
  EXPECT_FALSE(r.passed);
}

TEST(VerifyTest, ClearanceLowerBoundIsBelowDenseMinimumAndClose) {
  Rng rng(17);
  const Vec3 obstacle(0.3, -0.2, 0.1);
  const auto clearance = [&](const Vec3& p) { return (p - obstacle).norm() - 0.25; };
  for (int trial = 0; trial < 20; ++trial) {
    const PiecewisePolynomial traj = testing::RandomTrajectory(rng, 2, 5);
    VerifyOptions options;
    options.check_limits = false;
    options.clearance_m = clearance;
    options.min_clearance_m = -1e9;
    const VerificationReport r = Verify(traj, options);
    double dense = 1e9;
    for (double t = 0; t <= traj.Duration(); t += traj.Duration() / 200000) {
      dense = std::min(dense, clearance(traj.Evaluate(t)));
    }
    EXPECT_TRUE(r.clearance_checked);
    EXPECT_LE(r.min_clearance_m, dense + 1e-12);
    EXPECT_GE(r.min_clearance_m, dense - 0.05);  // at most the sample spacing below
  }
}

TEST(VerifyTest, CorridorContainmentForBoxesAndSpheres) {
  // A straight line from (0,0,0) to (2,0,0) in 2 s, as one piece.
  PolynomialPiece line{2.0, CoeffMatrix::Zero(3, 4)};
  line.coeffs.col(1) = Vec3(1, 0, 0);
  const PiecewisePolynomial traj({line});
  VerifyOptions options;
  options.check_limits = false;
  options.corridor = {Polytope::FromBox({Vec3(-0.5, -1, -1), Vec3(2.5, 1, 1)})};
  VerificationReport r = Verify(traj, options);
  EXPECT_TRUE(r.passed);
  EXPECT_TRUE(r.corridor_checked);
  EXPECT_NEAR(r.max_corridor_violation_m, -0.5, 1e-6);
  options.corridor = {Polytope::FromBox({Vec3(-0.5, -1, -1), Vec3(1.7, 1, 1)})};
  r = Verify(traj, options);
  EXPECT_FALSE(r.passed);
  EXPECT_NEAR(r.max_corridor_violation_m, 0.3, 1e-6);
  options.corridor = {Sphere{Vec3(1, 0, 0), 1.2}};
  r = Verify(traj, options);
  EXPECT_TRUE(r.passed);
  EXPECT_NEAR(r.max_corridor_violation_m, -0.2, 1e-6);
  options.corridor = {Sphere{Vec3(1, 0, 0), 1.0}, Sphere{Vec3(1, 0, 0), 1.0}};
  EXPECT_FALSE(Verify(traj, options).passed);  // region count != piece count
}

TEST(VerifyTest, BoundsContainmentIsCertifiedAgainstDenseSampling) {
  // A parabola that rises to z = 1 at mid-time and comes back: inside a
  // 1.2 m tall map, 0.3 m out of a 0.7 m one.
  PolynomialPiece arc{2.0, CoeffMatrix::Zero(3, 4)};
  arc.coeffs.col(1) = Vec3(1, 0, 2);
  arc.coeffs.col(2) = Vec3(0, 0, -1);
  const PiecewisePolynomial traj({arc});
  const double top = DenseSample(traj).max_position_m.z();
  VerifyOptions options;
  options.check_limits = false;
  options.bounds = Box{Vec3(-1, -1, -0.5), Vec3(3, 1, 1.2)};
  VerificationReport r = Verify(traj, options);
  EXPECT_TRUE(r.passed);
  EXPECT_TRUE(r.bounds_checked);
  // Inside by 0.2 m at the top (and at the start, 0.5 above the floor).
  EXPECT_NEAR(r.max_bounds_violation_m, -(1.2 - top), 1e-5);
  EXPECT_GE(r.max_bounds_violation_m, -(1.2 - top) - 1e-12);
  options.bounds = Box{Vec3(-1, -1, -0.5), Vec3(3, 1, 0.7)};
  r = Verify(traj, options);
  EXPECT_FALSE(r.passed);
  EXPECT_GE(r.max_bounds_violation_m, top - 0.7 - 1e-12);
  EXPECT_NEAR(r.max_bounds_violation_m, 0.3, 1e-5);
  EXPECT_THAT(r.violations.front(), ::testing::HasSubstr("leaves the map bounds"));
  // Reported but allowed (a re-timing keeps its input's geometry).
  options.allowed_bounds_violation_m = std::numeric_limits<double>::infinity();
  r = Verify(traj, options);
  EXPECT_TRUE(r.passed);
  EXPECT_NEAR(r.max_bounds_violation_m, 0.3, 1e-5);
  // Unset: not checked.
  options.bounds.reset();
  EXPECT_FALSE(Verify(traj, options).bounds_checked);
}

TEST(VerifyTest, ABoundStoppedAtTheSplitCapIsReportedAndStillABound) {
  // Nearly a circle at 1 m/s (the Taylor polynomials of sin and cos to
  // degree 11): the speed is 1 to within 1e-4 all along, so a tolerance of
  // 1e-15 asks the subdivision to resolve it everywhere, more than its cap
  // of splits allows. The bounds are reported loose and still bound the
  // dense samples from above.
  PolynomialPiece arc{2.0, CoeffMatrix::Zero(3, 12)};
  for (int k = 0; k < 12; ++k) {
    const double c = 1.0 / std::tgamma(k + 1.0);
    const double sign = (k / 2) % 2 == 0 ? 1.0 : -1.0;
    if (k % 2 == 1) arc.coeffs(0, k) = sign * c;  // sin t
    if (k % 2 == 0) arc.coeffs(1, k) = -sign * c;  // -cos t
  }
  const PiecewisePolynomial traj({arc});
  VerifyOptions options;
  options.check_limits = false;
  options.tolerance = 1e-6;
  EXPECT_EQ(Verify(traj, options).loose_bounds, 0);
  options.tolerance = 1e-15;
  const VerificationReport r = Verify(traj, options);
  EXPECT_GT(r.loose_bounds, 0);
  const Sampled dense = DenseSample(traj);
  EXPECT_GE(r.max_speed_mps, dense.speed);
  EXPECT_GE(r.max_acceleration_mps2, dense.accel);
  EXPECT_NEAR(r.max_speed_mps, dense.speed, 1e-6);
}

TEST(VerifyTest, AStoppedCheckIsIncompleteAndNeverPasses) {
  PolynomialPiece line{2.0, CoeffMatrix::Zero(3, 4)};
  line.coeffs.col(1) = Vec3(1, 0, 0);
  const PiecewisePolynomial traj({line, line});
  VerifyOptions options;
  EXPECT_TRUE(Verify(traj, options).complete);
  options.stop = StopCondition::Timeout(std::chrono::nanoseconds(0));
  const VerificationReport r = Verify(traj, options);
  EXPECT_FALSE(r.complete);
  EXPECT_FALSE(r.passed);
  EXPECT_THAT(r.violations.front(), ::testing::HasSubstr("not verified"));
}

TEST(VerifyTest, PerAxisLimitsCheckEachAxis) {
  // A diagonal line at 1 m/s per axis: sqrt(2) m/s in norm.
  PolynomialPiece line{2.0, CoeffMatrix::Zero(3, 2)};
  line.coeffs.col(1) = Vec3(1, 1, 0);
  VerifyOptions options;
  options.limits = {1.2, 1.0, 0.0};
  const VerificationReport norm = Verify(PiecewisePolynomial({line}), options);
  EXPECT_FALSE(norm.passed);
  EXPECT_NEAR(norm.max_speed_mps, std::sqrt(2.0), 1e-6);
  options.per_axis_limits = true;
  EXPECT_TRUE(Verify(PiecewisePolynomial({line}), options).passed);
  options.limits.max_speed_mps = 0.9;
  const VerificationReport axis = Verify(PiecewisePolynomial({line}), options);
  EXPECT_FALSE(axis.passed);
  ASSERT_EQ(axis.violations.size(), 1u);
  EXPECT_NE(axis.violations[0].find("per-axis speed"), std::string::npos);
}

TEST(VerifyTest, InvalidTrajectoryFailsWithAReason) {
  const VerificationReport r = Verify(PiecewisePolynomial(), VerifyOptions{});
  EXPECT_FALSE(r.passed);
  ASSERT_EQ(r.violations.size(), 1u);
  EXPECT_NE(r.violations[0].find("no pieces"), std::string::npos);
}

}  // namespace
}  // namespace aloft
