#include "planners/pipeline/corridor_trajectory.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/common/timing.h"

namespace aloft {

Limits ScaledLimits(const Limits& limits, double speed_fraction, double acceleration_fraction) {
  Limits scaled = limits;
  scaled.max_speed_mps *= speed_fraction;
  scaled.max_acceleration_mps2 *= acceleration_fraction;
  return scaled;
}

void FloorSegmentTimes(const std::vector<double>& lengths_m, const Limits& limits, double speed_fraction,
                       double accel_fraction, std::vector<double>* durations_s) {
  for (std::size_t j = 0; j < durations_s->size() && j < lengths_m.size(); ++j) {
    double& d = (*durations_s)[j];
    if (speed_fraction > 0.0) d = std::max(d, lengths_m[j] / (speed_fraction * limits.max_speed_mps));
    if (accel_fraction > 0.0) {
      d = std::max(d, 2.0 * std::sqrt(lengths_m[j] / (accel_fraction * limits.max_acceleration_mps2)));
    }
  }
}

absl::StatusOr<std::vector<BezierPiece>> SolveAndVerifyCorridor(BezierCorridorProblem problem,
                                                                const CorridorTrajectoryOptions& o,
                                                                const std::string& what, PlanResult* result) {
  PlanResult& r = *result;
  BezierCorridorOptions bo = o.bezier;
  bo.limits = o.limits;
  bo.solver.stop = o.stop;  // the deadline reaches the solver's iterations
  bo.duration_gradient = o.space_time.has_value();
  int stretches = 0;
  ALOFT_ASSIGN_OR_RETURN(
      BezierCorridorResult curve,
      SolveWithStretches(&problem, bo, o.max_time_stretches, o.stretch_factor, &stretches,
                         [&r](int attempt, const BezierCorridorResult& c, double seconds) {
                           r.timings.push_back(
                               {attempt == 0 ? "bezier_qp" : absl::StrFormat("bezier_qp_stretch_%d", attempt), seconds});
                           r.solver.push_back({"conic", solver::ToString(c.summary.status), c.summary.iterations,
                                               c.summary.primal_objective, c.summary.solve_seconds});
                         }));
  if (curve.status == BezierCorridorStatus::kInfeasible) {
    r.outcome = Outcome::kInfeasible;
    r.reason = absl::StrFormat("%s; %d time stretches of x%.2f did not help", curve.reason, o.max_time_stretches,
                               o.stretch_factor);
    return std::vector<BezierPiece>{};
  }
  if (curve.status != BezierCorridorStatus::kSolved) {
    r.outcome = curve.summary.status == solver::ConicStatus::kStopped ? Outcome::kBestEffortTimeout
                                                                       : Outcome::kInfeasible;
    r.reason = curve.reason;
    return std::vector<BezierPiece>{};
  }
  std::string space_time;
  if (o.space_time) {
    const auto t0 = std::chrono::steady_clock::now();
    SpaceTimeOptions st = *o.space_time;
    st.stop = st.stop | o.stop;
    ALOFT_ASSIGN_OR_RETURN(SpaceTimeResult joint, OptimizeSpaceTime(problem, bo, st, &curve));
    r.timings.push_back({"space_time", SecondsSince(t0)});
    // Its iterations: the programs it solved.
    r.solver.push_back({"space_time", ToString(joint.termination), joint.solves, joint.objectives.back(),
                        SecondsSince(t0)});
    space_time = absl::StrFormat(", space-time %d steps %.2f -> %.2f s", joint.iterations,
                                 std::accumulate(problem.durations_s.begin(), problem.durations_s.end(), 0.0),
                                 std::accumulate(joint.durations_s.begin(), joint.durations_s.end(), 0.0));
    curve = std::move(joint.curve);
    problem.durations_s = std::move(joint.durations_s);
  }
  if (stretches > 0) space_time = absl::StrFormat(", %d time stretches", stretches) + space_time;
  r.trajectory = ToPolynomial(curve.pieces);
  const auto t0 = std::chrono::steady_clock::now();
  VerifyOptions v;
  v.limits = o.limits;
  v.per_axis_limits = bo.per_axis_limits && !bo.norm_limits;
  v.continuity_order =
      std::min(bo.continuity_order < 0 ? bo.minimize_derivative - 1 : bo.continuity_order, bo.order - 1);
  v.corridor = problem.regions;
  v.clearance_m = o.clearance_m;
  v.bounds = o.bounds;
  r.verification = Verify(r.trajectory, v);
  r.timings.push_back({"verify", SecondsSince(t0)});
  if (r.verification.passed) {
    r.outcome = Outcome::kSuccess;
    r.reason = absl::StrFormat("verified: %s, %.2f s, %.2f m%s", what, r.verification.duration_s,
                               r.verification.length_m, space_time);
  } else {
    r.outcome = Outcome::kVerificationFailed;
    r.reason = r.verification.violations.empty() ? "verification failed" : r.verification.violations.front();
  }
  return curve.pieces;
}

}  // namespace aloft
