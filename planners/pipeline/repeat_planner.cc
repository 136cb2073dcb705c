#include "planners/pipeline/repeat_planner.h"

#include <chrono>
#include <string>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/corridor/taught_corridor.h"
#include "planners/optimize/time_heuristic.h"
#include "planners/solver/problem_builder.h"

namespace aloft {

namespace {

// A cap on the ball's radius, so that the LP is bounded for any input.
constexpr double kMaxBallRadius_m = 1e3;

absl::Status CheckPolytope(const Polytope& p, const char* which) {
  if (p.normals.rows() == 0 || p.normals.rows() != p.offsets_m.size()) {
    return absl::InvalidArgumentError(absl::StrFormat("%s polytope has no rows or mismatched offsets", which));
  }
  if (!p.normals.allFinite() || !p.offsets_m.allFinite()) {
    return absl::InvalidArgumentError(absl::StrFormat("%s polytope has non-finite rows", which));
  }
  for (Eigen::Index r = 0; r < p.normals.rows(); ++r) {
    if (!(p.normals.row(r).norm() > 0.0)) {
      return absl::InvalidArgumentError(absl::StrFormat("%s polytope's row %d has a zero normal", which, r));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<ChebyshevBall> IntersectionCentre(const Polytope& a, const Polytope& b) {
  ALOFT_RETURN_IF_ERROR(CheckPolytope(a, "the first"));
  ALOFT_RETURN_IF_ERROR(CheckPolytope(b, "the second"));
  // max t  s.t.  n_i . x + |n_i| t <= k_i for every row of both, t <= cap.
  solver::ProblemBuilder pb;
  const int x = pb.AddVariables(3), t = pb.AddVariable();
  pb.AddLinearCost(t, -1.0);
  for (const Polytope* p : {&a, &b}) {
    for (Eigen::Index r = 0; r < p->normals.rows(); ++r) {
      solver::Affine row = solver::Affine::Constant(-p->offsets_m(r));
      for (int axis = 0; axis < 3; ++axis) row.Add(x + axis, p->normals(r, axis));
      row.Add(t, p->normals.row(r).norm());
      pb.AddLessEqual(row);
    }
  }
  pb.AddLessEqual(solver::Affine::Variable(t).Plus(-kMaxBallRadius_m));
  ALOFT_ASSIGN_OR_RETURN(const solver::ConicProblem program, pb.Build());
  ALOFT_ASSIGN_OR_RETURN(const solver::ConicSolution solution, solver::SolveConic(program));
  // t is free below, so the LP is always feasible: apart polytopes give t < 0.
  ChebyshevBall ball;
  if (solution.summary.status != solver::ConicStatus::kSolved &&
      solution.summary.status != solver::ConicStatus::kSolvedInaccurate) {
    return absl::InternalError(absl::StrFormat("the Chebyshev LP ended %s", solution.summary.BriefReport()));
  }
  ball.center_m = solution.x.segment<3>(x);
  ball.radius_m = solution.x[t];
  return ball;
}

absl::StatusOr<RepeatPlan> PlanRepeatTrajectory(const std::vector<Polytope>& corridor, const State& start,
                                                const State& goal, const RepeatPlannerOptions& o) {
  ALOFT_RETURN_IF_ERROR(CheckFinite("start", start));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal", goal));
  ALOFT_RETURN_IF_ERROR(ValidateLimits(o.limits));
  if (corridor.empty()) return absl::InvalidArgumentError("the corridor has no polytopes");
  if (!PolytopeHolds(corridor.front(), start.position_m, 1e-9)) {
    return absl::FailedPreconditionError("the start is not inside the corridor's first polytope");
  }
  if (!PolytopeHolds(corridor.back(), goal.position_m, 1e-9)) {
    return absl::FailedPreconditionError("the goal is not inside the corridor's last polytope");
  }
  RepeatPlan plan;
  PlanResult& r = plan.result;
  const auto t0 = std::chrono::steady_clock::now();
  plan.waypoints_m.push_back(start.position_m);
  for (std::size_t k = 0; k + 1 < corridor.size(); ++k) {
    ALOFT_ASSIGN_OR_RETURN(const ChebyshevBall ball, IntersectionCentre(corridor[k], corridor[k + 1]));
    if (!(ball.radius_m > 0.0)) {
      r.outcome = Outcome::kInfeasible;
      r.reason = absl::StrFormat("polytopes %d and %d of the corridor do not overlap", k, k + 1);
      return plan;
    }
    plan.waypoints_m.push_back(ball.center_m);
    plan.joint_depth_m.push_back(ball.radius_m);
  }
  plan.waypoints_m.push_back(goal.position_m);
  std::vector<double> legs;
  for (std::size_t k = 0; k + 1 < plan.waypoints_m.size(); ++k) {
    legs.push_back((plan.waypoints_m[k + 1] - plan.waypoints_m[k]).norm());
  }
  r.timings.push_back({"joints", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()});
  BezierCorridorProblem problem;
  problem.regions.assign(corridor.begin(), corridor.end());
  problem.start = start;
  problem.goal = goal;
  problem.durations_s = TrapezoidalDurations(
      legs, ScaledLimits(o.limits, o.allocation_speed_fraction, o.allocation_acceleration_fraction),
      start.velocity_mps.norm(), goal.velocity_mps.norm(), kMinPieceDuration_s);
  CorridorTrajectoryOptions cto = BackEndOptions(o);
  cto.clearance_m = o.clearance_m;
  cto.bounds = o.bounds;
  ALOFT_ASSIGN_OR_RETURN(plan.bezier,
                         SolveAndVerifyCorridor(std::move(problem), cto,
                                                absl::StrFormat("%d polytopes", corridor.size()), &r));
  return plan;
}

}  // namespace aloft
