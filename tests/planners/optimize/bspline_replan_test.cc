#include "planners/optimize/bspline_replan.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "planners/common/rng.h"
#include "planners/optimize/min_snap.h"
#include "planners/trajectory/verify.h"

namespace aloft {
namespace {

// A sphere obstacle: distance to its surface and the gradient (smooth away
// from the centre, so the Jacobians can be checked anywhere else).
DistanceField SphereAt(const Vec3& c, double radius_m) {
  return [c, radius_m](const Vec3& p, Vec3* gradient) {
    const Vec3 d = p - c;
    if (gradient != nullptr) *gradient = d / d.norm();
    return d.norm() - radius_m;
  };
}

// A box obstacle's signed distance (negative inside) and its gradient:
// near a face, the face's normal alone, as a distance field on a grid has.
DistanceField BoxAt(const Vec3& c, const Vec3& half_m) {
  return [c, half_m](const Vec3& p, Vec3* gradient) {
    const Vec3 d = p - c;
    const Vec3 q = d.cwiseAbs() - half_m;
    const Vec3 sign = d.cwiseSign();
    if ((q.array() > 0).any()) {
      const Vec3 outside = q.cwiseMax(0.0);
      if (gradient != nullptr) *gradient = outside.cwiseProduct(sign) / outside.norm();
      return outside.norm();
    }
    Eigen::Index axis = 0;
    const double inside = q.maxCoeff(&axis);
    if (gradient != nullptr) *gradient = sign[axis] * Vec3::Unit(axis);
    return inside;
  };
}

// A rest-to-rest straight flight of 8 m in 8 s along x at z = 1.5.
PiecewisePolynomial Straight() {
  MinSnapProblem p;
  p.start.position_m = Vec3(0, 0, 1.5);
  p.goal.position_m = Vec3(8, 0, 1.5);
  p.waypoints_m = {Vec3(4, 0, 1.5)};
  p.durations_s = {4.0, 4.0};
  return SolveMinSnap(p)->trajectory;
}

TEST(BsplineReplanTest, TheFitKeepsTheEndStatesAndFollowsTheCurve) {
  const PiecewisePolynomial curve = Straight();
  auto fit = FitUniformBspline(curve, 1.0, 7.0, 0.25);
  ASSERT_TRUE(fit.ok()) << fit.status();
  EXPECT_EQ(fit->spans(), 24);
  const PiecewisePolynomial s = fit->ToPolynomial();
  EXPECT_NEAR(s.Duration(), 6.0, 1e-12);
  for (int order = 0; order <= 2; ++order) {
    EXPECT_LT((s.Evaluate(0.0, order) - curve.Evaluate(1.0, order)).norm(), 1e-9) << "start, order " << order;
    EXPECT_LT((s.Evaluate(6.0, order) - curve.Evaluate(7.0, order)).norm(), 1e-9) << "end, order " << order;
  }
  for (double t = 0.0; t <= 6.0; t += 0.05) EXPECT_LT((s.Evaluate(t) - curve.Evaluate(1.0 + t)).norm(), 2e-3) << t;
  // C2 at the knots: the polynomial pieces agree to the acceleration.
  for (int i = 1; i < fit->spans(); ++i) {
    for (int order = 0; order <= 2; ++order) {
      EXPECT_LT((s.Evaluate(i * fit->span_s - 1e-9, order) - s.Evaluate(i * fit->span_s + 1e-9, order)).norm(), 1e-6);
    }
  }
  EXPECT_EQ(FitUniformBspline(curve, 2.0, 1.0, 0.25).status().code(), absl::StatusCode::kInvalidArgument);
}

// The elastic band at control points some of which are near a sphere and
// some of whose velocities and accelerations are over the limits (the
// jerk blocks too). The collision blocks refer to `sphere`: the scene
// stays where it was made.
struct JacobianScene {
  JacobianScene() {
    Rng rng(5);
    s.span_s = 0.2;
    for (int i = 0; i < 14; ++i) {
      s.control_points_m.push_back(Vec3(0.5 * i, rng.Uniform(-0.4, 0.4), 1.5 + rng.Uniform(-0.4, 0.4)));
    }
    o.limits.max_speed_mps = 2.0;
    o.limits.max_acceleration_mps2 = 2.0;
    o.limits.max_jerk_mps3 = 5.0;
    o.expected_clearance_m = 1.0;
    problem = ElasticBandProblem(s, sphere, o, 10.0);
  }
  JacobianScene(const JacobianScene&) = delete;
  JacobianScene& operator=(const JacobianScene&) = delete;

  UniformBspline s;
  BsplineReplanOptions o;
  const DistanceField sphere = SphereAt(Vec3(3.2, 0.6, 1.4), 0.5);
  solver::BlockProblem problem;
};

// `block` with the Jacobian of its first parameter block off by `factor`:
// what a Jacobian check must catch.
solver::ResidualBlock Skewed(solver::ResidualBlock block, double factor) {
  const auto right = block.evaluate;
  const int entries = block.num_residuals * 3;
  block.evaluate = [right, entries, factor](const double* const* q, double* residual, double** jac) {
    if (!right(q, residual, jac)) return false;
    if (jac != nullptr && jac[0] != nullptr) {
      for (int i = 0; i < entries; ++i) jac[0][i] *= factor;
    }
    return true;
  };
  return block;
}

// Every residual block's analytic Jacobian against central differences.
TEST(BsplineReplanTest, ElasticBandJacobiansMatchNumericDifferentiation) {
  const JacobianScene scene;
  const UniformBspline& s = scene.s;
  const BsplineReplanOptions& o = scene.o;
  const DistanceField& sphere = scene.sphere;
  const solver::BlockProblem& problem = scene.problem;
  std::vector<Eigen::VectorXd> values;
  for (const Vec3& q : s.control_points_m) values.emplace_back(q);
  auto worst = solver::CheckBlockJacobians(problem, values);
  ASSERT_TRUE(worst.ok()) << worst.status();
  EXPECT_LT(*worst, 1e-5);
  // The check can fail: a smoothness block whose Jacobian is off by 10 %.
  solver::BlockProblem wrong = problem;
  wrong.residuals = {Skewed(problem.residuals.front(), 1.1)};
  EXPECT_GT(*solver::CheckBlockJacobians(wrong, values), 0.05);
  // The test exercises the active branches: some point is inside d0, and
  // some velocity control point is over the limit (2.5 m/s here).
  int near = 0;
  for (const Vec3& q : s.control_points_m) near += sphere(q, nullptr) < o.expected_clearance_m;
  EXPECT_GT(near, 0);
}

// An obstacle dropped on the straight flight: the replanned spline goes
// around it with the clearance asked for, within the limits, and keeps the
// window's end states, so it rejoins the global trajectory.
TEST(BsplineReplanTest, AnObstacleOnTheTrajectoryIsAvoidedAndTheEndsRejoin) {
  const PiecewisePolynomial curve = Straight();
  auto fit = FitUniformBspline(curve, 1.0, 7.0, 0.25);
  ASSERT_TRUE(fit.ok());
  const DistanceField sphere = SphereAt(Vec3(4.0, 0.05, 1.5), 0.4);
  BsplineReplanOptions o;
  o.limits.max_speed_mps = 2.0;
  o.limits.max_acceleration_mps2 = 3.0;
  o.expected_clearance_m = 0.6;
  o.min_clearance_m = 0.3;
  auto r = ReplanBspline(*fit, sphere, o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(r->collision_free) << "clearance " << r->min_clearance_m;
  EXPECT_TRUE(r->feasible) << r->max_speed_mps << " m/s, " << r->max_acceleration_mps2 << " m/s^2";
  EXPECT_GE(r->min_clearance_m, 0.3);
  const PiecewisePolynomial before = fit->ToPolynomial(), after = r->spline.ToPolynomial();
  // The straight line went through the sphere.
  double before_min = 1e9;
  for (double t = 0; t <= before.Duration(); t += 0.01) before_min = std::min(before_min, sphere(before.Evaluate(t), nullptr));
  EXPECT_LT(before_min, 0.0);
  // The independent verifier: C2, within the limits, clear of the sphere
  // by the clearance asked for.
  VerifyOptions v;
  v.limits = o.limits;
  v.continuity_order = 2;
  v.clearance_m = [&sphere](const Vec3& p) { return sphere(p, nullptr); };
  v.min_clearance_m = o.min_clearance_m;
  const VerificationReport report = Verify(after, v);
  EXPECT_TRUE(report.passed) << (report.violations.empty() ? "" : report.violations[0]);
  EXPECT_TRUE(report.clearance_checked);
  EXPECT_GE(report.min_clearance_m, o.min_clearance_m);
  for (int order = 0; order <= 2; ++order) {
    EXPECT_LT((after.Evaluate(0.0, order) - before.Evaluate(0.0, order)).norm(), 1e-9) << order;
    EXPECT_LT((after.Evaluate(after.Duration(), order) - before.Evaluate(before.Duration(), order)).norm(), 1e-9) << order;
  }
  std::printf("clearance %.3f -> %.3f m, %d refinements, %d Ceres iterations, %.2f ms, max %.2f m/s %.2f m/s^2\n",
              before_min, r->min_clearance_m, r->refinements, r->summary.iterations, 1e3 * r->summary.seconds,
              r->max_speed_mps, r->max_acceleration_mps2);
  EXPECT_EQ(r->retimes, 0);  // at half the limits the detour fits the window's time
  UniformBspline tiny;
  tiny.control_points_m.assign(5, Vec3::Zero());
  EXPECT_EQ(ReplanBspline(tiny, sphere, o).status().code(), absl::StatusCode::kInvalidArgument);
}

// The same Jacobians through ceres::GradientChecker (Ceres' own numeric
// differentiation): every block within its relative precision.
TEST(BsplineReplanTest, ElasticBandJacobiansPassCeresGradientChecker) {
  const JacobianScene scene;
  std::vector<Eigen::VectorXd> values;
  for (const Vec3& q : scene.s.control_points_m) values.emplace_back(q);
  auto check = solver::CheckBlockJacobiansWithCeres(scene.problem, values, 1e-5);
  ASSERT_TRUE(check.ok()) << check.status();
  EXPECT_EQ(check->failed, 0) << check->error_log;
  EXPECT_EQ(check->blocks, static_cast<int>(scene.problem.residuals.size()));
  EXPECT_LT(check->worst_relative_error, 1e-5);
  // It can fail: a smoothness block whose Jacobian is off by 10 %.
  solver::BlockProblem wrong = scene.problem;
  wrong.residuals = {Skewed(scene.problem.residuals.front(), 1.1)};
  auto caught = solver::CheckBlockJacobiansWithCeres(wrong, values, 1e-5);
  ASSERT_TRUE(caught.ok()) << caught.status();
  EXPECT_EQ(caught->failed, 1);
  std::printf("%d blocks, worst relative error %.2e\n", check->blocks, check->worst_relative_error);
}

// An obstacle centred on the line: its field pushes the control points
// along the line, never round it, and no weight on it changes that. The
// escape initialization chooses a side, and the band clears it at once.
TEST(BsplineReplanTest, AnObstacleOnTheLineIsLeftBySideTheGradientCannotChoose) {
  const PiecewisePolynomial curve = Straight();
  auto fit = FitUniformBspline(curve, 1.0, 7.0, 0.25);
  ASSERT_TRUE(fit.ok());
  // A column 0.4 x 0.6 m across the line, floor to ceiling.
  const DistanceField column = BoxAt(Vec3(4.0, 0.0, 1.5), Vec3(0.2, 0.3, 10.0));
  BsplineReplanOptions o;
  o.limits.max_speed_mps = 2.5;
  o.limits.max_acceleration_mps2 = 3.0;
  o.escape_step_m = 0.0;
  auto stuck = ReplanBspline(*fit, column, o);
  ASSERT_TRUE(stuck.ok()) << stuck.status();
  EXPECT_FALSE(stuck->collision_free) << stuck->min_clearance_m;
  o.escape_step_m = 0.2;
  auto escaped = ReplanBspline(*fit, column, o);
  ASSERT_TRUE(escaped.ok()) << escaped.status();
  EXPECT_EQ(escaped->escaped_runs, 1);
  EXPECT_TRUE(escaped->collision_free) << escaped->min_clearance_m;
  EXPECT_TRUE(escaped->feasible);
  EXPECT_EQ(escaped->refinements, 0);
  // The first side tried: the travel direction's right-hand normal (-y
  // for travel along +x), level.
  const PiecewisePolynomial after = escaped->spline.ToPolynomial();
  const Vec3 middle = after.Evaluate(0.5 * after.Duration());
  EXPECT_LT(middle.y(), -0.4);
  EXPECT_NEAR(middle.z(), 1.5, 0.05);
  std::printf("stuck at clearance %.3f m after %d refinements; escaped to y = %.2f m\n", stuck->min_clearance_m,
              stuck->refinements, middle.y());
}

// A retimed spline (every span grown) starts and ends in the same states,
// and flies slower in between.
TEST(BsplineReplanTest, RetimingKeepsTheEndStates) {
  const PiecewisePolynomial curve = Straight();
  auto fit = FitUniformBspline(curve, 1.5, 6.0, 0.2);
  ASSERT_TRUE(fit.ok());
  const UniformBspline longer = Retimed(*fit, 1.3);
  EXPECT_NEAR(longer.duration_s(), 1.3 * fit->duration_s(), 1e-12);
  const PiecewisePolynomial a = fit->ToPolynomial(), b = longer.ToPolynomial();
  for (int order = 0; order <= 2; ++order) {
    EXPECT_LT((b.Evaluate(0.0, order) - a.Evaluate(0.0, order)).norm(), 1e-9) << order;
    EXPECT_LT((b.Evaluate(b.Duration(), order) - a.Evaluate(a.Duration(), order)).norm(), 1e-9) << order;
  }
  EXPECT_LT(CertifiedMaxDerivativeNorm(b, 1, 1e-6), CertifiedMaxDerivativeNorm(a, 1, 1e-6));
}

// The detour around an obstacle on a flight at the speed limit is longer
// than the straight line, in the same time: over the limit. The spans grow
// (eq. 7.19) until it is within the limits, and it still rejoins the
// trajectory in its state there.
TEST(BsplineReplanTest, AFastDetourIsRetimedWithinTheLimits) {
  PolynomialPiece line{8.0, CoeffMatrix::Zero(3, 2)};
  line.coeffs.col(0) = Vec3(0, 0, 1.5);
  line.coeffs.col(1) = Vec3(2, 0, 0);  // 2 m/s along x
  const PiecewisePolynomial curve({line});
  const double peak_mps = 2.0;
  auto fit = FitUniformBspline(curve, 2.5, 5.5, 0.2);
  ASSERT_TRUE(fit.ok());
  BsplineReplanOptions o;
  o.limits.max_speed_mps = peak_mps;
  o.limits.max_acceleration_mps2 = 3.0;
  const DistanceField sphere = SphereAt(Vec3(8.0, 0.05, 1.5), 0.5);
  auto r = ReplanBspline(*fit, sphere, o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(r->collision_free) << r->min_clearance_m;
  EXPECT_TRUE(r->feasible) << r->max_speed_mps << " m/s over " << o.limits.max_speed_mps;
  EXPECT_GT(r->retimes, 0);
  EXPECT_GT(r->spline.span_s, fit->span_s);
  const PiecewisePolynomial after = r->spline.ToPolynomial();
  VerifyOptions v;
  v.limits = o.limits;
  v.clearance_m = [&sphere](const Vec3& p) { return sphere(p, nullptr); };
  v.min_clearance_m = o.min_clearance_m;
  const VerificationReport report = Verify(after, v);
  EXPECT_TRUE(report.passed) << (report.violations.empty() ? "" : report.violations[0]);
  for (int order = 0; order <= 2; ++order) {
    EXPECT_LT((after.Evaluate(0.0, order) - curve.Evaluate(2.5, order)).norm(), 1e-9) << order;
    EXPECT_LT((after.Evaluate(after.Duration(), order) - curve.Evaluate(5.5, order)).norm(), 1e-9) << order;
  }
  std::printf("peak %.2f m/s: %d retimes, %.2f -> %.2f s, %d refinements, %d Ceres iterations\n", peak_mps,
              r->retimes, fit->duration_s(), r->spline.duration_s(), r->refinements, r->solver_iterations);
}

}  // namespace
}  // namespace aloft
