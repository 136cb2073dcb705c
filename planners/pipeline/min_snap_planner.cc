#include "planners/pipeline/min_snap_planner.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/common/timing.h"
#include "planners/optimize/min_snap.h"
#include "planners/optimize/time_heuristic.h"

namespace aloft {

namespace {

constexpr double kMinSegmentLength_m = 1e-3;

}  // namespace

absl::StatusOr<PlanResult> PlanMinSnap(const MinSnapPlannerInput& input,
                                       const MinSnapPlannerOptions& options,
                                       const StopCondition& stop) {
  ALOFT_RETURN_IF_ERROR(ValidateLimits(options.limits));
  ALOFT_RETURN_IF_ERROR(CheckFinite("start", input.start));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal", input.goal));
  std::vector<Vec3> points = {input.start.position_m};
  for (std::size_t i = 0; i < input.waypoints_m.size(); ++i) {
    ALOFT_RETURN_IF_ERROR(CheckFinite(absl::StrFormat("waypoints_m[%d]", i), input.waypoints_m[i]));
    points.push_back(input.waypoints_m[i]);
  }
  points.push_back(input.goal.position_m);
  for (std::size_t i = 0; i + 1 < points.size(); ++i) {
    if ((points[i + 1] - points[i]).norm() < kMinSegmentLength_m) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "points %d and %d of the route (start, waypoints..., goal) coincide; remove one", i,
          i + 1));
    }
  }

  PlanResult result;
  const Limits& lim = options.limits;
  for (const auto& [name, s] : {std::pair<const char*, const State*>{"start", &input.start},
                                {"goal", &input.goal}}) {
    if (s->velocity_mps.norm() > lim.max_speed_mps ||
        s->acceleration_mps2.norm() > lim.max_acceleration_mps2) {
      result.outcome = Outcome::kInfeasible;
      result.reason = absl::StrFormat(
          "%s state (|v| = %.3f m/s, |a| = %.3f m/s^2) already exceeds the limits "
          "(%.3f m/s, %.3f m/s^2)",
          name, s->velocity_mps.norm(), s->acceleration_mps2.norm(), lim.max_speed_mps,
          lim.max_acceleration_mps2);
      return result;
    }
  }

  MinSnapProblem problem;
  problem.start = input.start;
  problem.goal = input.goal;
  problem.waypoints_m = input.waypoints_m;
  problem.durations_s = TrapezoidalSegmentTimes(points, lim);
  const auto t_refine = std::chrono::steady_clock::now();
  if (options.refine_times) {
    ALOFT_RETURN_IF_ERROR(RefineSegmentTimes(problem).status());
  }
  result.timings.push_back({"time_refinement", SecondsSince(t_refine)});

  VerifyOptions verify = options.verify;
  verify.check_limits = true;
  verify.limits = lim;

  const auto t_solve = std::chrono::steady_clock::now();
  double verify_s = 0.0;
  int iteration = 0;
  for (;; ++iteration) {
    ALOFT_ASSIGN_OR_RETURN(MinSnapSolution solution, SolveMinSnap(problem));
    // Limits first, cheaply; clearance only once the timing is final.
    VerifyOptions limits_only = verify;
    limits_only.clearance_m = nullptr;
    const auto t_verify = std::chrono::steady_clock::now();
    const VerificationReport report = Verify(solution.trajectory, limits_only);
    verify_s += SecondsSince(t_verify);
    result.trajectory = std::move(solution.trajectory);
    result.solver = {{"closed-form min-snap (LDLT)", "SOLVED", iteration + 1,
                      solution.snap_energy, 0.0}};
    // Speed scales as 1/k, acceleration 1/k^2, jerk 1/k^3 under t -> k t.
    double k = std::max({1.0, report.max_speed_mps / lim.max_speed_mps,
                         std::sqrt(report.max_acceleration_mps2 / lim.max_acceleration_mps2)});
    if (lim.max_jerk_mps3 > 0) k = std::max(k, std::cbrt(report.max_jerk_mps3 / lim.max_jerk_mps3));
    if (report.passed) {
      result.outcome = Outcome::kSuccess;
      break;
    }
    if (iteration + 1 >= options.max_stretch_iterations) {
      result.outcome = Outcome::kInfeasible;
      result.reason = absl::StrFormat(
          "limits still violated after %d time stretches: %s", iteration + 1,
          report.violations.empty() ? "" : report.violations.front());
      break;
    }
    if (const auto why = stop.Check(static_cast<std::uint64_t>(iteration)); why != StopCondition::Reason::kNone) {
      result.outcome = Outcome::kBestEffortTimeout;
      result.reason = absl::StrFormat("stopped (%s) before the limits were met", ToString(why));
      break;
    }
    for (double& t : problem.durations_s) t *= k * options.stretch_margin;
  }
  result.solver.front().seconds = SecondsSince(t_solve) - verify_s;
  result.timings.push_back({"min_snap", result.solver.front().seconds});

  const auto t_verify = std::chrono::steady_clock::now();
  result.verification = Verify(result.trajectory, verify);
  result.timings.push_back({"verify", verify_s + SecondsSince(t_verify)});
  if (result.outcome == Outcome::kSuccess && !result.verification.passed) {
    result.outcome = Outcome::kVerificationFailed;
    result.reason = absl::StrFormat(
        "%s (min-snap through waypoints does not avoid obstacles: add waypoints around them, or "
        "use a map-aware planner)",
        result.verification.violations.front());
  }
  if (result.outcome == Outcome::kSuccess) {
    result.reason = absl::StrFormat("verified after %d time stretch(es)", iteration);
  }
  return result;
}

}  // namespace aloft
