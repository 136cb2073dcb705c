#include "planners/optimize/time_optimal.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "planners/common/rng.h"
#include "planners/optimize/min_snap.h"
#include "planners/trajectory/verify.h"

namespace aloft {
namespace {

using Kind = TimeOptimalOptions::LimitKind;

PiecewisePolynomial StraightLine(double length_m) {
  PolynomialPiece p{1.0, CoeffMatrix::Zero(3, 2)};
  p.coeffs(0, 1) = length_m;
  return PiecewisePolynomial({p});
}

// A rest-to-rest minimum-snap curve through a zig-zag of waypoints.
PiecewisePolynomial ZigZag() {
  MinSnapProblem p;
  p.start.position_m = Vec3(0, 0, 1);
  p.goal.position_m = Vec3(20, 0, 1);
  p.waypoints_m = {Vec3(5, 3, 1.5), Vec3(10, -3, 2.0), Vec3(15, 3, 1.5)};
  p.durations_s = {3.0, 3.0, 3.0, 3.0};
  return SolveMinSnap(p).value().trajectory;
}

TimeOptimalOptions Options(Kind kind, double v, double a, int k) {
  TimeOptimalOptions o;
  o.limit_kind = kind;
  o.limits = {v, a, 0.0};
  o.cells_per_piece = k;
  return o;
}

VerificationReport Check(const PiecewisePolynomial& t) {
  VerifyOptions v;
  v.check_limits = false;
  return Verify(t, v);
}

TEST(ComposeWithQuadraticTest, MatchesDirectEvaluation) {
  Rng rng(3);
  Eigen::VectorXd p(6);
  for (int i = 0; i < 6; ++i) p[i] = rng.Normal();
  const double a = 0.3, b = -1.2;
  // c = 0 is a linear map (the cell bounds' case): degree 5, the top
  // coefficients zero.
  for (const double c : {0.7, 0.0}) {
    const Eigen::VectorXd r = ComposeWithQuadratic(p, a, b, c);
    ASSERT_EQ(r.size(), 11);
    if (c == 0) {
      EXPECT_EQ(r.tail(5).norm(), 0.0);
    }
    for (double t = -1; t <= 1; t += 0.25) {
      const double u = a + b * t + c * t * t;
      double direct = 0, composed = 0;
      for (int j = 5; j >= 0; --j) direct = direct * u + p[j];
      for (int j = 10; j >= 0; --j) composed = composed * t + r[j];
      EXPECT_NEAR(composed, direct, 1e-10 * (1 + std::abs(direct))) << "c = " << c;
    }
  }
}

TEST(TimeOptimalTest, StraightLineRestToRestApproachesTheBangBangTime) {
  // 10 m, 2 m/s, 1 m/s^2: L / v + v / a = 7 s, per axis and as norms (the
  // line runs along x). With f'' = 0 the norm form's acceleration cones
  // are of dimension 2 (|f'| |a_k| <= a_max).
  for (const Kind kind : {Kind::kPerAxis, Kind::kNorm}) {
    SCOPED_TRACE(kind == Kind::kNorm ? "norm" : "axis");
    double previous_error = 1e9;
    for (int k : {10, 30, 80}) {
      const auto r = OptimizeTime(StraightLine(10), Options(kind, 2, 1, k));
      ASSERT_TRUE(r.ok()) << r.status();
      ASSERT_TRUE(r->solved) << r->solver.BriefReport();
      EXPECT_EQ(r->solver.status, solver::ConicStatus::kSolved) << r->solver.BriefReport();
      // Never faster than the bang-bang time: that would take a limit
      // exceeded somewhere (or a boundary speed that is not the caller's:
      // b = 1e-8 where it should be 0 is a start at 1e-3 m/s here).
      EXPECT_GE(r->total_time_s, 7.0 - 1e-9) << "K = " << k;
      EXPECT_LE(r->limit_excess, 0.0) << "K = " << k;
      const double error = std::abs(r->total_time_s - 7.0);
      EXPECT_LT(error, 0.6 / k + 5e-3) << "K = " << k << ": " << r->total_time_s;
      if (k == 10) previous_error = error;
      if (k == 80) {
        EXPECT_LE(error, previous_error + 1e-3);
      }
      EXPECT_NEAR(r->trajectory.Duration(), r->total_time_s, 1e-9);
      EXPECT_LT((r->trajectory.Evaluate(r->total_time_s) - Vec3(10, 0, 0)).norm(), 1e-6);
    }
  }
}

TEST(TimeOptimalTest, TheAnswerIsCheckedAgainstTheCallersLimits) {
  // At loose solver tolerances the residuals are large enough to matter:
  // the margin scales with the tolerance, and an answer the cell bounds
  // find over the caller's limits is solved again at a tenth of it (on this
  // line, norm limits at K = 80 and 1e-4 need that). Whichever path was
  // taken, the answer is never over the limits and never faster than the
  // bang-bang time.
  int resolved = 0;
  for (const double eps : {1e-3, 1e-4, 1e-5}) {
    for (const Kind kind : {Kind::kPerAxis, Kind::kNorm}) {
      for (int k : {10, 30, 80}) {
        auto o = Options(kind, 2, 1, k);
        o.solver.eps_abs = o.solver.eps_rel = eps;
        const auto r = OptimizeTime(StraightLine(10), o);
        ASSERT_TRUE(r.ok()) << r.status();
        ASSERT_TRUE(r->solved) << r->solver.BriefReport();
        EXPECT_LE(r->limit_excess, 0.0) << "eps " << eps << " K " << k;
        EXPECT_GE(r->total_time_s, 7.0 - 1e-9) << "eps " << eps << " K " << k;
        const VerificationReport rep = Check(r->trajectory);
        const double speed = kind == Kind::kNorm ? rep.max_speed_mps : rep.max_abs_velocity_mps.maxCoeff();
        const double accel = kind == Kind::kNorm ? rep.max_acceleration_mps2 : rep.max_abs_acceleration_mps2.maxCoeff();
        EXPECT_LE(speed, 2.0 * (1 + 1e-9)) << "eps " << eps << " K " << k;
        EXPECT_LE(accel, 1.0 * (1 + 1e-9)) << "eps " << eps << " K " << k;
        resolved += r->solver.message.find("re-solved") != std::string::npos;
      }
    }
  }
  EXPECT_GE(resolved, 1) << "the second solve was not exercised";
}

TEST(TimeOptimalTest, LimitsHoldBetweenGridPointsAndJointsAreContinuous) {
  const PiecewisePolynomial curve = ZigZag();
  for (const Kind kind : {Kind::kNorm, Kind::kPerAxis}) {
    double previous = 1e9;  // total time at the previous K
    for (int k : {10, 30, 60}) {
      const auto r = OptimizeTime(curve, Options(kind, 2.0, 2.0, k));
      ASSERT_TRUE(r.ok()) << r.status();
      ASSERT_TRUE(r->solved) << r->solver.BriefReport();
      const VerificationReport rep = Check(r->trajectory);
      const double speed = kind == Kind::kNorm ? rep.max_speed_mps : rep.max_abs_velocity_mps.maxCoeff();
      const double accel =
          kind == Kind::kNorm ? rep.max_acceleration_mps2 : rep.max_abs_acceleration_mps2.maxCoeff();
      // The verifier's certified maxima over the whole trajectory, between
      // grid points included: the Bernstein constraints make the limits hold
      // everywhere, and the program's margin keeps the solver's residuals
      // inside them.
      const double excess = std::max(speed / 2.0, accel / 2.0) - 1.0;
      RecordProperty("excess_K" + std::to_string(k), std::to_string(excess));
      std::printf("%s K=%d: T=%.3f s, speed %.4f, accel %.4f, excess %.2e, C0 %.1e C1 %.1e C2 %.2f\n",
                  kind == Kind::kNorm ? "norm" : "axis", k, r->total_time_s, speed, accel, excess,
                  rep.continuity_error[0], rep.continuity_error[1], rep.continuity_error[2]);
      EXPECT_LE(excess, 0.0) << "K = " << k;
      EXPECT_LE(r->limit_excess, 0.0) << "K = " << k;
      // Finer grids are never slower beyond the discretization error.
      EXPECT_LE(r->total_time_s, previous * (1 + 1e-3));
      previous = r->total_time_s;
      // Rest-to-rest curves (zero tangent at both ends) leave b there bounded
      // only through the acceleration, which the solver may resolve only to
      // reduced accuracy; the output stays exact (sddot is recomputed from b)
      // and is certified above.
      EXPECT_TRUE(r->solver.status == solver::ConicStatus::kSolved ||
                  r->solver.status == solver::ConicStatus::kSolvedInaccurate)
          << r->solver.BriefReport();
      EXPECT_LT(rep.continuity_error[0], 1e-6);
      EXPECT_LT(rep.continuity_error[1], 1e-9);  // the joint speeds are made equal, not left to the solver
      EXPECT_LT((r->trajectory.Evaluate(r->total_time_s) - Vec3(20, 0, 1)).norm(), 1e-6);
    }
  }
}

TEST(TimeOptimalTest, LambdaBoundsAccelerationJumps) {
  auto o = Options(Kind::kNorm, 2.0, 2.0, 30);
  const auto free = OptimizeTime(ZigZag(), o);
  o.lambda_a_mps2 = 0.2;
  const auto bounded = OptimizeTime(ZigZag(), o);
  ASSERT_TRUE(free.ok() && bounded.ok());
  ASSERT_TRUE(free->solved && bounded->solved);
  const double jump_free = Check(free->trajectory).continuity_error[2];
  const double jump_bounded = Check(bounded->trajectory).continuity_error[2];
  std::printf("acceleration jump: %.3f free, %.3f with lambda_a 0.2\n", jump_free, jump_bounded);
  EXPECT_LT(jump_bounded, jump_free);
  EXPECT_LT(jump_bounded, 0.2 * 1.5);
  EXPECT_GE(bounded->total_time_s, free->total_time_s - 1e-6);
}

TEST(TimeOptimalTest, RhoNeverShortensAndLargerKNeverLengthens) {
  const PiecewisePolynomial curve = ZigZag();
  const auto base = OptimizeTime(curve, Options(Kind::kNorm, 2, 2, 30));
  auto smooth_options = Options(Kind::kNorm, 2, 2, 30);
  smooth_options.rho = 1.0;
  const auto smooth = OptimizeTime(curve, smooth_options);
  ASSERT_TRUE(base.ok() && smooth.ok() && base->solved && smooth->solved);
  EXPECT_GE(smooth->total_time_s, base->total_time_s - 1e-6);
  const auto sddot_energy = [](const TimeOptimalResult& r) {
    double e = 0;
    for (const auto& c : r.profile) e += c.sddot * c.sddot * c.duration_s;
    return e;
  };
  EXPECT_LT(sddot_energy(*smooth), sddot_energy(*base));
  const auto fine = OptimizeTime(curve, Options(Kind::kNorm, 2, 2, 60));
  ASSERT_TRUE(fine.ok() && fine->solved);
  EXPECT_LE(fine->total_time_s, base->total_time_s * 1.02);
  // Faster than the same curve stretched uniformly until it meets the limits
  // (speed scales as 1/k, acceleration as 1/k^2).
  const VerificationReport original = Check(curve);
  const double stretch = std::max(original.max_speed_mps / 2.0, std::sqrt(original.max_acceleration_mps2 / 2.0));
  EXPECT_LT(base->total_time_s, curve.Duration() * stretch);
  std::printf("time-optimal %.3f s vs uniformly stretched %.3f s\n", base->total_time_s, curve.Duration() * stretch);
}

TEST(TimeOptimalTest, BoundaryVelocitiesAreExactAndChecked) {
  auto o = Options(Kind::kNorm, 2, 1, 30);
  o.start_velocity_mps = Vec3(1.0, 0, 0);
  o.goal_velocity_mps = Vec3(0.5, 0, 0);
  const auto r = OptimizeTime(StraightLine(10), o);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_TRUE(r->solved);
  EXPECT_LT((r->trajectory.Evaluate(0, 1) - Vec3(1.0, 0, 0)).norm(), 1e-6);
  EXPECT_LT((r->trajectory.Evaluate(r->total_time_s, 1) - Vec3(0.5, 0, 0)).norm(), 1e-6);
  // At the limit, at both ends: feasible (the program's margin applies to
  // the speeds it chooses, not to the caller's).
  o.start_velocity_mps = Vec3(2.0, 0, 0);
  o.goal_velocity_mps = Vec3(2.0, 0, 0);
  const auto at_limit = OptimizeTime(StraightLine(10), o);
  ASSERT_TRUE(at_limit.ok()) << at_limit.status();
  ASSERT_TRUE(at_limit->solved) << at_limit->solver.BriefReport();
  EXPECT_NEAR(at_limit->total_time_s, 5.0, 1e-3);
  EXPECT_LT((at_limit->trajectory.Evaluate(0, 1) - Vec3(2.0, 0, 0)).norm(), 1e-6);
  o.goal_velocity_mps = Vec3(0.5, 0, 0);
  o.start_velocity_mps = Vec3(3, 0, 0);  // above the limit
  EXPECT_THAT(OptimizeTime(StraightLine(10), o).status().message(), ::testing::HasSubstr("exceeds"));
  o.start_velocity_mps = Vec3(0, 1, 0);  // not along the tangent
  EXPECT_THAT(OptimizeTime(StraightLine(10), o).status().message(), ::testing::HasSubstr("tangent"));
  o.start_velocity_mps = Vec3(0.5, 0, 0);
  EXPECT_THAT(OptimizeTime(ZigZag(), o).status().message(), ::testing::HasSubstr("zero tangent"));
  o.start_velocity_mps = Vec3::Zero();
  o.cells_per_piece = 0;
  EXPECT_EQ(OptimizeTime(ZigZag(), o).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(OptimizeTime(PiecewisePolynomial(), Options(Kind::kNorm, 2, 1, 30)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace aloft
