#include "planners/optimize/bezier_corridor.h"

#include <cmath>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "planners/trajectory/verify.h"
#include "tests/planners/corridor_problems.h"

namespace aloft {
namespace {

using testing::ZigZag;

VerificationReport VerifyAgainst(const BezierCorridorProblem& p, const BezierCorridorResult& r,
                                 const BezierCorridorOptions& o) {
  VerifyOptions v;
  v.limits = o.limits;
  v.per_axis_limits = !o.norm_limits;
  v.continuity_order = 2;
  v.corridor = p.regions;
  return Verify(ToPolynomial(r.pieces), v);
}

TEST(BezierCorridorTest, MinimumJerkInBoxesPassesTheVerifier) {
  const BezierCorridorProblem p = ZigZag(6, 2.0);
  BezierCorridorOptions o;
  o.limits.max_speed_mps = 2.0;
  o.limits.max_acceleration_mps2 = 3.0;
  auto r = SolveBezierCorridor(p, o);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->status, BezierCorridorStatus::kSolved) << r->reason;
  ASSERT_EQ(r->pieces.size(), 6u);
  const VerificationReport rep = VerifyAgainst(p, *r, o);
  EXPECT_TRUE(rep.passed) << (rep.violations.empty() ? "" : rep.violations[0]);
  EXPECT_LE(rep.max_corridor_violation_m, 1e-6);
  EXPECT_LE(rep.max_abs_velocity_mps.maxCoeff(), 2.0 * (1 + 1e-6));
  EXPECT_LE(rep.max_abs_acceleration_mps2.maxCoeff(), 3.0 * (1 + 1e-6));
  for (int d = 0; d <= 2; ++d) EXPECT_LE(rep.continuity_error[static_cast<std::size_t>(d)], 1e-6) << d;
  // Boundary states, and the objective is the jerk energy of the curve.
  const PiecewisePolynomial traj = ToPolynomial(r->pieces);
  EXPECT_LE((traj.Evaluate(0.0, 0) - p.start.position_m).norm(), 1e-7);
  EXPECT_LE(traj.Evaluate(0.0, 1).norm(), 1e-7);
  EXPECT_LE(traj.Evaluate(0.0, 2).norm(), 1e-6);
  EXPECT_LE((traj.Evaluate(traj.Duration(), 0) - p.goal.position_m).norm(), 1e-7);
  EXPECT_LE(traj.Evaluate(traj.Duration(), 1).norm(), 1e-7);
  EXPECT_NEAR(r->objective, rep.jerk_energy, 1e-6 * std::max(1.0, rep.jerk_energy));
}

TEST(BezierCorridorTest, SolutionSatisfiesTheKktConditions) {
  const BezierCorridorProblem p = ZigZag(5, 2.5);
  BezierCorridorOptions o;
  o.limits.max_speed_mps = 2.5;
  o.limits.max_acceleration_mps2 = 2.5;
  o.norm_limits = true;
  auto builder = BuildBezierCorridorProgram(p, o);
  ASSERT_TRUE(builder.ok()) << builder.status();
  auto program = builder->Build();
  ASSERT_TRUE(program.ok());
  auto sol = solver::SolveConic(*program, o.solver);
  ASSERT_TRUE(sol.ok());
  // Full accuracy, or the reduced one when the gap stagnates a hair above
  // 1e-8 relative; either way the conditions below must hold.
  ASSERT_TRUE(sol->summary.status == solver::ConicStatus::kSolved ||
              sol->summary.status == solver::ConicStatus::kSolvedInaccurate)
      << sol->summary.BriefReport();
  const Eigen::MatrixXd P = Eigen::MatrixXd(program->P).selfadjointView<Eigen::Upper>();
  const Eigen::MatrixXd A(program->A);
  const Eigen::VectorXd& x = sol->x;
  const Eigen::VectorXd& s = sol->s;
  const Eigen::VectorXd& z = sol->z;
  const double scale = 1.0 + program->q.cwiseAbs().maxCoeff() + program->b.cwiseAbs().maxCoeff();
  // Stationarity and primal feasibility.
  EXPECT_LE((P * x + program->q + A.transpose() * z).cwiseAbs().maxCoeff(), 1e-6 * scale);
  EXPECT_LE((A * x + s - program->b).cwiseAbs().maxCoeff(), 1e-6 * scale);
  // Cone membership of s and z, and complementarity, block by block.
  int row = 0;
  double gap = 0.0;
  for (const solver::Cone& cone : program->cones) {
    const Eigen::VectorXd sb = s.segment(row, cone.dim), zb = z.segment(row, cone.dim);
    switch (cone.type) {
      case solver::ConeType::kZero:
        EXPECT_LE(sb.cwiseAbs().maxCoeff(), 1e-8);
        break;
      case solver::ConeType::kNonnegative:
        EXPECT_GE(sb.minCoeff(), -1e-9);
        EXPECT_GE(zb.minCoeff(), -1e-9);
        gap += sb.dot(zb);
        break;
      case solver::ConeType::kSecondOrder:
        EXPECT_GE(sb(0) - sb.tail(cone.dim - 1).norm(), -1e-9);
        EXPECT_GE(zb(0) - zb.tail(cone.dim - 1).norm(), -1e-9);
        gap += sb.dot(zb);
        break;
    }
    row += cone.dim;
  }
  EXPECT_LE(std::abs(gap), 1e-6 * scale);
}

TEST(BezierCorridorTest, NormLimitsBoundTheSpeedWherePerAxisLimitsDoNot) {
  // 17.3 m along the diagonal in 12 s, rest to rest: the unconstrained
  // minimum-jerk curve peaks at 1.875 x 1.44 = 2.7 m/s, 1.56 m/s per axis.
  // A limit of 2.5 per axis is inactive and lets the speed reach 2.7; the
  // same limit as a norm holds it to 2.5.
  BezierCorridorProblem p;
  p.regions = {Polytope::FromBox({Vec3(-0.5, -0.5, -0.5), Vec3(10.5, 10.5, 10.5)})};
  p.durations_s = {12.0};
  p.start.position_m = Vec3::Zero();
  p.goal.position_m = Vec3(10, 10, 10);
  BezierCorridorOptions axis;
  axis.order = 10;
  axis.limits.max_speed_mps = 2.5;
  axis.limits.max_acceleration_mps2 = 5.0;
  BezierCorridorOptions norm = axis;
  norm.norm_limits = true;
  norm.per_axis_limits = false;
  auto by_axis = SolveBezierCorridor(p, axis);
  auto by_norm = SolveBezierCorridor(p, norm);
  ASSERT_TRUE(by_axis.ok() && by_norm.ok());
  ASSERT_EQ(by_axis->status, BezierCorridorStatus::kSolved) << by_axis->reason;
  ASSERT_EQ(by_norm->status, BezierCorridorStatus::kSolved) << by_norm->reason;
  const VerificationReport ra = VerifyAgainst(p, *by_axis, axis);
  const VerificationReport rn = VerifyAgainst(p, *by_norm, norm);
  EXPECT_TRUE(ra.passed);
  EXPECT_TRUE(rn.passed);
  EXPECT_GT(ra.max_speed_mps, 2.6);
  EXPECT_LE(rn.max_speed_mps, 2.5 * (1 + 1e-6));
}

TEST(BezierCorridorTest, SpheresKeepEveryPointInside) {
  BezierCorridorProblem p;
  const std::vector<Vec3> centers = {Vec3(0, 0, 1), Vec3(1.5, 0.8, 1), Vec3(3, 0, 1.2), Vec3(4.5, -0.8, 1)};
  for (const Vec3& c : centers) p.regions.push_back(Sphere{c, 1.0});
  p.durations_s = {1.5, 1.5, 1.5, 1.5};
  p.start.position_m = centers.front();
  p.goal.position_m = centers.back();
  BezierCorridorOptions o;
  o.limits.max_speed_mps = 3.0;
  o.limits.max_acceleration_mps2 = 4.0;
  auto r = SolveBezierCorridor(p, o);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->status, BezierCorridorStatus::kSolved) << r->reason;
  for (std::size_t s = 0; s < r->pieces.size(); ++s) {
    for (int i = 0; i <= o.order; ++i) {
      EXPECT_LE((r->pieces[s].control_points_m.col(i) - centers[s]).norm(), 1.0 + 1e-7);
    }
  }
  EXPECT_TRUE(VerifyAgainst(p, *r, o).passed);
}

TEST(BezierCorridorTest, EveryOrderFromThreeToFifteenSolvesExactly) {
  const BezierCorridorProblem p = ZigZag(4, 2.5);
  for (int order = 3; order <= 15; ++order) {
    BezierCorridorOptions o;
    o.order = order;
    o.limits.max_speed_mps = 3.0;
    o.limits.max_acceleration_mps2 = 4.0;
    auto r = SolveBezierCorridor(p, o);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->status, BezierCorridorStatus::kSolved) << "order " << order << ": " << r->reason;
    VerifyOptions v;
    v.limits = o.limits;
    v.per_axis_limits = true;
    v.continuity_order = std::min(2, order - 1);
    v.corridor = p.regions;
    const VerificationReport rep = Verify(ToPolynomial(r->pieces), v);
    EXPECT_TRUE(rep.passed) << "order " << order << ": " << (rep.violations.empty() ? "" : rep.violations[0]);
  }
}

TEST(BezierCorridorTest, PerSegmentOrdersSolveBetweenTheUniformOnes) {
  // §5.4.3: orders by segment. Any degree-5 piece is also a degree-8 piece
  // with control points in the hull of its own (degree elevation), so the
  // mixed optimum lies between the uniform order-8 and order-5 optima.
  const BezierCorridorProblem uniform = ZigZag(4, 2.5);
  BezierCorridorOptions o;
  o.limits.max_speed_mps = 3.0;
  o.limits.max_acceleration_mps2 = 4.0;
  auto objective = [&](const std::vector<int>& orders) {
    BezierCorridorProblem p = uniform;
    p.orders = orders;
    auto r = SolveBezierCorridor(p, o);
    EXPECT_TRUE(r.ok() && r->status == BezierCorridorStatus::kSolved);
    if (!r.ok() || r->status != BezierCorridorStatus::kSolved) return std::nan("");
    for (std::size_t s = 0; s < orders.size(); ++s) EXPECT_EQ(r->pieces[s].control_points_m.cols(), orders[s] + 1);
    VerifyOptions v;
    v.limits = o.limits;
    v.per_axis_limits = true;
    v.continuity_order = 2;  // min jerk: C2 at every joint, whatever the orders
    v.corridor = p.regions;
    const VerificationReport rep = Verify(ToPolynomial(r->pieces), v);
    EXPECT_TRUE(rep.passed) << (rep.violations.empty() ? "" : rep.violations[0]);
    return r->objective;
  };
  const double low = objective({5, 5, 5, 5});
  const double mixed = objective({5, 8, 6, 7});
  const double high = objective({8, 8, 8, 8});
  EXPECT_LE(high, mixed * (1 + 1e-6) + 1e-9);
  EXPECT_LE(mixed, low * (1 + 1e-6) + 1e-9);
  BezierCorridorProblem bad = uniform;
  bad.orders = {5, 5};  // not one per segment
  EXPECT_EQ(SolveBezierCorridor(bad, o).status().code(), absl::StatusCode::kInvalidArgument);
  bad.orders = {5, 5, 16, 5};
  EXPECT_EQ(SolveBezierCorridor(bad, o).status().code(), absl::StatusCode::kInvalidArgument);
}

// Constraint generation for the limits returns the full program's optimum:
// with the limits inactive in one round, with active limits in more.
TEST(BezierCorridorTest, LazyLimitsGiveTheFullProgramsOptimum) {
  for (const bool norm : {false, true}) {
    for (const double seconds : {4.0, 1.8}) {  // 2.5 m legs: slack, then tight
      const BezierCorridorProblem p = ZigZag(6, seconds);
      BezierCorridorOptions full;
      full.order = 7;
      full.limits.max_speed_mps = 2.0;
      full.limits.max_acceleration_mps2 = 3.0;
      full.per_axis_limits = !norm;
      full.norm_limits = norm;
      full.lazy_limits = false;
      BezierCorridorOptions lazy = full;
      lazy.lazy_limits = true;
      const auto a = SolveBezierCorridor(p, full);
      const auto b = SolveBezierCorridor(p, lazy);
      ASSERT_TRUE(a.ok() && b.ok());
      ASSERT_EQ(a->status, BezierCorridorStatus::kSolved) << a->reason;
      ASSERT_EQ(b->status, BezierCorridorStatus::kSolved) << b->reason;
      EXPECT_EQ(a->limit_rounds, 1);
      if (seconds > 3.0) {
        EXPECT_EQ(b->limit_rounds, 1) << "the limits are slack: one round";
      } else {
        EXPECT_GE(b->limit_rounds, 2) << "the limits are active: the first round violates them";
      }
      EXPECT_NEAR(b->objective, a->objective, 1e-6 * (1 + std::abs(a->objective)));
      double worst_m = 0.0;
      for (std::size_t s = 0; s < a->pieces.size(); ++s) {
        worst_m = std::max(worst_m, (a->pieces[s].control_points_m - b->pieces[s].control_points_m).cwiseAbs().maxCoeff());
      }
      EXPECT_LT(worst_m, 1e-4) << "norm " << norm << ", " << seconds << " s";
      const VerificationReport rep = VerifyAgainst(p, *b, lazy);
      EXPECT_TRUE(rep.passed) << "norm " << norm << ", " << seconds << " s";
    }
  }
}

// Limits on the parts of a subdivided hodograph: each refinement's points
// are convex combinations of the coarser ones', so its program holds every
// coarser solution and its optimum is never worse; the curve still meets
// the limits everywhere (the verifier samples it densely), and the tight
// optimum gains from the room where the hodograph's inner points bind: 10 m
// rest to rest in 9 s, where the unconstrained minimum-jerk curve would
// peak at 1.875 x 10 / 9 = 2.08 m/s against 2.
TEST(BezierCorridorTest, SubdividedLimitsGiveRoomAndStillHold) {
  BezierCorridorProblem p;
  p.regions = {Polytope::FromBox({Vec3(-0.5, -0.5, -0.5), Vec3(10.5, 0.5, 0.5)})};
  p.durations_s = {9.0};
  p.start.position_m = Vec3::Zero();
  p.goal.position_m = Vec3(10, 0, 0);
  for (const bool norm : {false, true}) {
    double previous = std::numeric_limits<double>::infinity(), whole = 0.0;
    for (const int parts : {1, 2, 4}) {
      BezierCorridorOptions o;
      o.order = 10;
      o.limits.max_speed_mps = 2.0;
      o.limits.max_acceleration_mps2 = 3.0;
      o.per_axis_limits = !norm;
      o.norm_limits = norm;
      o.limit_subdivisions = parts;
      const auto r = SolveBezierCorridor(p, o);
      ASSERT_TRUE(r.ok()) << r.status();
      ASSERT_EQ(r->status, BezierCorridorStatus::kSolved) << r->reason;
      const VerificationReport rep = VerifyAgainst(p, *r, o);
      EXPECT_TRUE(rep.passed) << "norm " << norm << ", " << parts << " parts: "
                              << (rep.violations.empty() ? "" : rep.violations[0]);
      EXPECT_LE(r->objective, previous * (1 + 1e-6)) << "norm " << norm << ", " << parts << " parts";
      previous = r->objective;
      if (parts == 1) whole = r->objective;
    }
    EXPECT_LT(previous, 0.99 * whole) << "norm " << norm << ": the active limits give way";
  }
  BezierCorridorOptions bad;
  bad.limit_subdivisions = 0;
  EXPECT_EQ(SolveBezierCorridor(ZigZag(2, 2.0), bad).status().code(), absl::StatusCode::kInvalidArgument);
}

// A re-solve that starts from the limit rows a previous solve ended with
// needs one round and gives the same optimum; a mask shaped for other
// orders is ignored.
TEST(BezierCorridorTest, HeldLimitsStartConstraintGenerationWhereTheLastSolveEnded) {
  BezierCorridorProblem p = ZigZag(6, 1.8);  // active limits (see above)
  BezierCorridorOptions o;
  o.order = 7;
  o.limits.max_speed_mps = 2.0;
  o.limits.max_acceleration_mps2 = 3.0;
  const auto first = SolveBezierCorridor(p, o);
  ASSERT_TRUE(first.ok());
  ASSERT_EQ(first->status, BezierCorridorStatus::kSolved) << first->reason;
  ASSERT_GE(first->limit_rounds, 2);
  p.held_limits = first->held_limits;
  const auto again = SolveBezierCorridor(p, o);
  ASSERT_TRUE(again.ok());
  ASSERT_EQ(again->status, BezierCorridorStatus::kSolved) << again->reason;
  EXPECT_EQ(again->limit_rounds, 1);
  EXPECT_NEAR(again->objective, first->objective, 1e-6 * (1 + std::abs(first->objective)));
  EXPECT_TRUE(VerifyAgainst(p, *again, o).passed);
  BezierCorridorOptions other = o;
  other.order = 6;
  const auto fresh = SolveBezierCorridor(p, other);  // the mask does not fit order 6
  ASSERT_TRUE(fresh.ok());
  p.held_limits.clear();
  const auto cleared = SolveBezierCorridor(p, other);
  ASSERT_TRUE(cleared.ok());
  EXPECT_EQ(fresh->limit_rounds, cleared->limit_rounds);
  EXPECT_EQ(fresh->objective, cleared->objective);
}

TEST(BezierCorridorTest, OverTightLimitsAreReportedInfeasible) {
  const BezierCorridorProblem p = ZigZag(4, 0.5);  // 2.5 m legs in 0.5 s
  BezierCorridorOptions o;
  o.limits.max_speed_mps = 1.0;
  auto r = SolveBezierCorridor(p, o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->status, BezierCorridorStatus::kInfeasible);
  EXPECT_NE(r->reason.find("infeasib"), std::string::npos);
  EXPECT_TRUE(r->pieces.empty());
}

TEST(BezierCorridorTest, RejectsMalformedProblems) {
  BezierCorridorProblem p = ZigZag(3, 1.0);
  BezierCorridorOptions o;
  o.order = 16;
  EXPECT_EQ(SolveBezierCorridor(p, o).status().code(), absl::StatusCode::kInvalidArgument);
  o.order = 6;
  o.minimize_derivative = 7;
  EXPECT_EQ(SolveBezierCorridor(p, o).status().code(), absl::StatusCode::kInvalidArgument);
  o.minimize_derivative = 3;
  p.durations_s[1] = 0.0;
  EXPECT_EQ(SolveBezierCorridor(p, o).status().code(), absl::StatusCode::kInvalidArgument);
  p = ZigZag(3, 1.0);
  p.durations_s.pop_back();
  EXPECT_EQ(SolveBezierCorridor(p, o).status().code(), absl::StatusCode::kInvalidArgument);
  p = ZigZag(3, 1.0);
  p.goal.velocity_mps.x() = std::nan("");
  EXPECT_EQ(SolveBezierCorridor(p, o).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace aloft
