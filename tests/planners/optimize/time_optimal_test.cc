#include "planners/optimize/time_optimal.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "absl/strings/str_format.h"

#include "planners/common/rng.h"
#include "planners/optimize/min_snap.h"
#include "planners/optimize/time_grid.h"
#include "planners/pipeline/min_snap_planner.h"
#include "tests/planners/optimize/time_optimal_curves.h"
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

// --- Reachability (REACHABILITY) against the SOCP, the two methods being
// independent solutions of the same program at rho = 0.

TimeOptimalOptions Reachability(TimeOptimalOptions o) {
  o.method = TimeOptimalMethod::kReachability;
  return o;
}

// The verifier's certified maxima of a re-timed trajectory, as the limit
// kind measures them.
std::pair<double, double> Maxima(const PiecewisePolynomial& t, Kind kind) {
  const VerificationReport rep = Check(t);
  return kind == Kind::kNorm ? std::pair{rep.max_speed_mps, rep.max_acceleration_mps2}
                             : std::pair{rep.max_abs_velocity_mps.maxCoeff(), rep.max_abs_acceleration_mps2.maxCoeff()};
}

// Both methods on one curve and grid: within 1e-3 of each other (the
// SOCP's margin makes it up to ~4e-4 longer), reachability within the
// limits everywhere by the verifier and by its own check, at rest at both
// ends exactly.
void ExpectSameOptimum(const PiecewisePolynomial& curve, Kind kind, int k, const std::string& what) {
  SCOPED_TRACE(what);
  TimeOptimalOptions o = Options(kind, 2.0, 2.0, k);
  o.socp_fallback = false;
  const auto socp = OptimizeTime(curve, o);
  const auto reach = OptimizeTime(curve, Reachability(o));
  ASSERT_TRUE(socp.ok() && reach.ok());
  ASSERT_TRUE(socp->solved) << socp->solver.BriefReport();
  ASSERT_TRUE(reach->solved) << reach->solver.message;
  EXPECT_EQ(reach->method, TimeOptimalMethod::kReachability);
  EXPECT_LE(reach->total_time_s, socp->total_time_s * (1 + 1e-3));
  EXPECT_GE(reach->total_time_s, socp->total_time_s * (1 - 1e-3));
  EXPECT_LE(reach->limit_excess, 0.0);
  const auto [speed, accel] = Maxima(reach->trajectory, kind);
  EXPECT_LE(speed, 2.0 * (1 + 1e-9)) << speed / 2 - 1;
  EXPECT_LE(accel, 2.0 * (1 + 1e-9)) << accel / 2 - 1;
  EXPECT_NEAR(reach->trajectory.Duration(), reach->total_time_s, 1e-9 * reach->total_time_s);
  EXPECT_LT(reach->trajectory.Evaluate(0, 1).norm(), 1e-9);
  EXPECT_LT(reach->trajectory.Evaluate(reach->total_time_s, 1).norm(), 1e-9);
  EXPECT_LT((reach->trajectory.Evaluate(reach->total_time_s) - curve.Evaluate(curve.Duration())).norm(), 1e-6);
}

TEST(ReachabilityTest, MatchesTheSocpOnTheBenchCurves) {
  for (const Kind kind : {Kind::kNorm, Kind::kPerAxis}) {
    for (const int k : {10, 30, 100}) {
      for (int c = 0; c < 20; ++c) {
        ExpectSameOptimum(testing_curves::TimeOptimalBenchCurve(100 + static_cast<std::uint64_t>(c)), kind, k,
                          absl::StrFormat("%s K %d curve %d", kind == Kind::kNorm ? "norm" : "axis", k, c));
      }
    }
  }
}

TEST(ReachabilityTest, MatchesTheSocpOnRandomCurvesAndFineGrids) {
  // Random waypoint curves (the bench's construction, other seeds), and
  // K = 300 on a few of them.
  for (const Kind kind : {Kind::kNorm, Kind::kPerAxis}) {
    for (int c = 0; c < 6; ++c) {
      const PiecewisePolynomial curve = testing_curves::TimeOptimalBenchCurve(500 + static_cast<std::uint64_t>(c));
      ExpectSameOptimum(curve, kind, c < 2 ? 300 : 17 + 11 * c, absl::StrFormat("random curve %d", c));
    }
    ExpectSameOptimum(ZigZag(), kind, 10, "zig-zag");
  }
}

TEST(ReachabilityTest, StraightLinesReachTheBangBangTimeAndRefinementNeverLengthens) {
  // 36 m, 2 m/s, 2 m/s^2, rest to rest: 36 / 2 + 2 / 2 = 19 s exactly.
  // Nested grids (each contains the one before) never take longer; the
  // finest is within 1e-6 of the optimum.
  double previous = std::numeric_limits<double>::infinity();
  for (const int k : {10, 50, 200, 1000, 5000, 10000}) {
    const auto r = OptimizeTime(StraightLine(36), Reachability(Options(Kind::kNorm, 2, 2, k)));
    ASSERT_TRUE(r.ok() && r->solved) << k;
    EXPECT_GE(r->total_time_s, 19.0 - 1e-9) << k;
    EXPECT_LE(r->total_time_s, previous * (1 + 1e-12)) << k;
    EXPECT_LE(r->limit_excess, 0.0);
    previous = r->total_time_s;
  }
  EXPECT_LT(previous - 19.0, 19.0 * 3e-6);  // 1e-6 of it the verifier's room
  // A SOCP request on the same grids answers by reachability where the
  // SOCP's residuals would lengthen it (more than kSocpMaxCells cells):
  // its durations never grow either, and it never fails.
  previous = std::numeric_limits<double>::infinity();
  for (const int k : {200, 1000, 5000, 10000}) {
    const auto r = OptimizeTime(StraightLine(36), Options(Kind::kNorm, 2, 2, k));
    ASSERT_TRUE(r.ok() && r->solved) << k << ": " << r->solver.BriefReport();
    EXPECT_EQ(r->method, k > kSocpMaxCells ? TimeOptimalMethod::kReachability : TimeOptimalMethod::kSocp);
    EXPECT_EQ(r->fallback.empty(), k <= kSocpMaxCells) << r->fallback;
    EXPECT_GE(r->total_time_s, 19.0 - 1e-9) << k;
    EXPECT_LE(r->total_time_s, previous * (1 + 1e-3)) << k;
    previous = r->total_time_s;
  }
  EXPECT_LT(previous - 19.0, 19.0 * 3e-6);  // 1e-6 of it the verifier's room
}

TEST(ReachabilityTest, FineGridsOfAMinimumSnapCurveStayWithinTheLimits) {
  // The grids that ended VERIFICATION_FAILED by the SOCP (acceleration
  // 2.0001 against 2): reachability, and SOCP requests answered by it.
  MinSnapProblem p;
  p.start.position_m = Vec3(0, 0, 1);
  p.goal.position_m = Vec3(30, 0, 1);
  p.waypoints_m = {Vec3(5, 3, 1.5), Vec3(10, -3, 2.0), Vec3(15, 3, 1.5), Vec3(20, -3, 2.0), Vec3(25, 3, 1.5)};
  p.durations_s = std::vector<double>(6, 3.0);
  const PiecewisePolynomial curve = SolveMinSnap(p).value().trajectory;
  double previous = std::numeric_limits<double>::infinity();
  for (const int k : {500, 1500, 3000}) {  // nested: 1500 in 3000
    for (const TimeOptimalMethod method : {TimeOptimalMethod::kReachability, TimeOptimalMethod::kSocp}) {
      TimeOptimalOptions o = Options(Kind::kNorm, 2, 2, k);
      o.method = method;
      const auto r = OptimizeTime(curve, o);
      ASSERT_TRUE(r.ok() && r->solved) << k;
      EXPECT_EQ(r->method, TimeOptimalMethod::kReachability);  // 6 K > kSocpMaxCells
      EXPECT_LE(r->limit_excess, 0.0);
      const auto [speed, accel] = Maxima(r->trajectory, Kind::kNorm);
      EXPECT_LE(speed, 2.0 * (1 + 1e-9)) << k;
      EXPECT_LE(accel, 2.0 * (1 + 1e-9)) << k;
      if (k != 1500) {
        EXPECT_LE(r->total_time_s, previous * (1 + 1e-6)) << k;
      }
      if (k == 1500) previous = r->total_time_s;
    }
  }
}

TEST(ReachabilityTest, BoundarySpeedsAreExactAndImpossibleOnesAreInfeasible) {
  // 10 m at 2 m/s and 1 m/s^2 from 1 m/s to 0.5 m/s: 1 s up to 2 m/s
  // (1.5 m), 1.5 s down to 0.5 m/s (1.875 m), the rest at 2 m/s: 5.8125 s.
  for (const Kind kind : {Kind::kNorm, Kind::kPerAxis}) {
    TimeOptimalOptions o = Reachability(Options(kind, 2, 1, 2000));
    o.start_velocity_mps = Vec3(1, 0, 0);
    o.goal_velocity_mps = Vec3(0.5, 0, 0);
    const auto r = OptimizeTime(StraightLine(10), o);
    ASSERT_TRUE(r.ok() && r->solved) << r->solver.message;
    EXPECT_GE(r->total_time_s, 5.8125 - 1e-9);
    EXPECT_LT(r->total_time_s - 5.8125, 1e-3);
    EXPECT_NEAR(r->trajectory.Evaluate(0, 1).x(), 1.0, 1e-12);
    EXPECT_NEAR(r->trajectory.Evaluate(r->total_time_s, 1).x(), 0.5, 1e-12);
    // At the speed limit everywhere: 10 m at 2 m/s is 5 s (plus the 1e-6
    // that keeps the verifier's bounds inside the limit).
    o.start_velocity_mps = o.goal_velocity_mps = Vec3(2, 0, 0);
    const auto cruise = OptimizeTime(StraightLine(10), o);
    ASSERT_TRUE(cruise.ok() && cruise->solved) << cruise->solver.message;
    EXPECT_GE(cruise->total_time_s, 5.0 - 1e-9);
    EXPECT_LT(cruise->total_time_s - 5.0, 5.0 * 2e-6);
    // From rest to 2 m/s within 1 m at 1 m/s^2 (it takes 2 m): infeasible,
    // by both methods, not a wrong answer.
    o.start_velocity_mps = Vec3::Zero();
    for (const TimeOptimalMethod method : {TimeOptimalMethod::kReachability, TimeOptimalMethod::kSocp}) {
      o.method = method;
      const auto impossible = OptimizeTime(StraightLine(1), o);
      ASSERT_TRUE(impossible.ok());
      EXPECT_FALSE(impossible->solved);
      EXPECT_EQ(impossible->method, TimeOptimalMethod::kReachability);  // 2000 cells: the SOCP's fallback
      EXPECT_EQ(impossible->solver.status, solver::ConicStatus::kPrimalInfeasible) << impossible->solver.message;
    }
  }
  // REACHABILITY is minimum time only.
  TimeOptimalOptions smooth = Reachability(Options(Kind::kNorm, 2, 1, 30));
  smooth.rho = 0.1;
  EXPECT_EQ(OptimizeTime(StraightLine(10), smooth).status().code(), absl::StatusCode::kInvalidArgument);
  smooth.rho = 0;
  smooth.lambda_a_mps2 = 1.0;
  EXPECT_EQ(OptimizeTime(StraightLine(10), smooth).status().code(), absl::StatusCode::kInvalidArgument);
}

// Rest-to-rest quintic from a to b over one second (zero velocity and
// acceleration at both ends).
PolynomialPiece RestToRest(const Vec3& a, const Vec3& b) {
  PolynomialPiece p{1.0, CoeffMatrix::Zero(3, 6)};
  p.coeffs.col(0) = a;
  p.coeffs.col(3) = 10 * (b - a);
  p.coeffs.col(4) = -15 * (b - a);
  p.coeffs.col(5) = 6 * (b - a);
  return p;
}

TEST(ReachabilityTest, DegeneratePaths) {
  // A piece of zero length between two rest-to-rest pieces: it takes no
  // time, and the others take what they take alone.
  const Vec3 a(0, 0, 1), b(5, 0, 1), c(10, 0, 1);
  PolynomialPiece still{1.0, CoeffMatrix::Zero(3, 6)};
  still.coeffs.col(0) = b;
  const auto alone = OptimizeTime(PiecewisePolynomial({RestToRest(a, b)}), Reachability(Options(Kind::kNorm, 2, 2, 40)));
  const auto three = OptimizeTime(PiecewisePolynomial({RestToRest(a, b), still, RestToRest(b, c)}),
                                  Reachability(Options(Kind::kNorm, 2, 2, 40)));
  ASSERT_TRUE(alone.ok() && alone->solved) << alone->solver.message;
  ASSERT_TRUE(three.ok() && three->solved) << three->solver.message;
  EXPECT_NEAR(three->total_time_s, 2 * alone->total_time_s, 1e-6 * alone->total_time_s);
  EXPECT_LE(three->limit_excess, 0.0);
  const auto [speed, accel] = Maxima(three->trajectory, Kind::kNorm);
  EXPECT_LE(speed, 2.0 * (1 + 1e-9));
  EXPECT_LE(accel, 2.0 * (1 + 1e-9));

  // A cusp: out 1 m and back along x within one piece, f' = 0 at its
  // middle. Each leg from rest to rest at 1 m/s^2 (peak 1 m/s, under the
  // 2 m/s limit) takes 2 s: 4 s at least, approached as the grid refines.
  PolynomialPiece cusp{1.0, CoeffMatrix::Zero(3, 3)};
  cusp.coeffs(0, 1) = 4;
  cusp.coeffs(0, 2) = -4;
  double previous = std::numeric_limits<double>::infinity();
  for (const int k : {20, 100, 500, 2500}) {
    const auto r = OptimizeTime(PiecewisePolynomial({cusp}), Reachability(Options(Kind::kNorm, 2, 1, k)));
    ASSERT_TRUE(r.ok() && r->solved) << r->solver.message;
    EXPECT_GE(r->total_time_s, 4.0 - 1e-9) << k;
    EXPECT_LE(r->total_time_s, previous * (1 + 1e-9)) << k;
    const auto [s, acc] = Maxima(r->trajectory, Kind::kNorm);
    EXPECT_LE(acc, 1.0 * (1 + 1e-9)) << k;
    previous = r->total_time_s;
  }
  EXPECT_LT(previous, 4.0 * 1.01);
}

// The barrier polish's gradient and tridiagonal Hessian against central
// differences of its objective, inside the limits (the reachability
// profile scaled by 0.9: strictly feasible, since b = 0 is), both limit
// kinds, over the whole grid and over a window.
TEST(ReachabilityTest, BarrierDerivativesMatchFiniteDifferences) {
  for (const Kind kind : {Kind::kNorm, Kind::kPerAxis}) {
    SCOPED_TRACE(kind == Kind::kNorm ? "norm" : "axis");
    const PiecewisePolynomial curve = ZigZag();
    const TimeOptimalOptions o = Reachability(Options(kind, 2, 2, 10));
    const auto r = OptimizeTime(curve, o);
    ASSERT_TRUE(r.ok() && r->solved);
    std::vector<double> x;
    for (const TimeOptimalCell& c : r->profile) x.push_back(0.9 * c.sdot0 * c.sdot0);
    const TimeOptimalCell& last = r->profile.back();
    x.push_back(0.9 * std::pow(last.sdot0 + last.sddot * last.duration_s, 2));
    const auto grid = time_grid::MakeGrid(curve, o);
    ASSERT_TRUE(grid.ok());
    const int N = static_cast<int>(x.size()) - 1;
    for (const auto& [lo, hi] : {std::pair{0, N}, std::pair{12, 20}}) {
      const double mu = 1e-3;
      const time_grid::BarrierProbe at = time_grid::ProbeReachabilityBarrier(curve, *grid, o, x, lo, hi, mu);
      ASSERT_TRUE(at.inside);
      for (int g = lo; g <= hi; ++g) {
        const double h = 1e-6 * x[g];
        std::vector<double> up(x), down(x);
        up[g] += h;
        down[g] -= h;
        const time_grid::BarrierProbe pu = time_grid::ProbeReachabilityBarrier(curve, *grid, o, up, lo, hi, mu);
        const time_grid::BarrierProbe pd = time_grid::ProbeReachabilityBarrier(curve, *grid, o, down, lo, hi, mu);
        ASSERT_TRUE(pu.inside && pd.inside) << g;
        const int k = g - lo;
        const double fd_grad = (pu.value - pd.value) / (2 * h);
        EXPECT_NEAR(at.gradient[k], fd_grad, 1e-5 * (1 + std::abs(fd_grad))) << g;
        const double fd_diag = (pu.gradient[k] - pd.gradient[k]) / (2 * h);
        EXPECT_NEAR(at.diagonal[k], fd_diag, 1e-4 * (1 + std::abs(fd_diag))) << g;
        if (k > 0) {
          const double fd_off = (pu.gradient[k - 1] - pd.gradient[k - 1]) / (2 * h);
          EXPECT_NEAR(at.super_diagonal[k - 1], fd_off, 1e-4 * (1 + std::abs(fd_off))) << g;
        }
      }
    }
  }
}

}  // namespace
}  // namespace aloft
