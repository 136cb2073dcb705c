#include "planners/optimize/space_time.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include <Eigen/Dense>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"

namespace aloft {

const char* ToString(SpaceTimeTermination termination) {
  switch (termination) {
    case SpaceTimeTermination::kConverged: return "converged";
    case SpaceTimeTermination::kIterationCap: return "iteration cap";
    case SpaceTimeTermination::kStopped: return "stopped";
    case SpaceTimeTermination::kNotSolved: return "not solved";
  }
  return "unknown";
}

namespace {

double TotalTime(const std::vector<double>& durations_s) {
  double total = 0.0;
  for (const double d : durations_s) total += d;
  return total;
}

}  // namespace

absl::StatusOr<SpaceTimeResult> OptimizeSpaceTime(BezierCorridorProblem problem, const BezierCorridorOptions& bezier,
                                                  const SpaceTimeOptions& o, const BezierCorridorResult* first) {
  if (!(o.time_weight >= 0.0) || !std::isfinite(o.time_weight)) {
    return absl::InvalidArgumentError(absl::StrFormat("time_weight must be finite and >= 0, got %g", o.time_weight));
  }
  if (!(o.initial_log_step > 0.0 && o.max_log_step >= o.initial_log_step && o.min_log_step > 0.0 &&
        o.min_duration_s > 0.0)) {
    return absl::InvalidArgumentError("space-time step sizes and min_duration_s must be > 0, max >= initial");
  }
  if (o.trial_max_solver_iterations < 1) {
    return absl::InvalidArgumentError(
        absl::StrFormat("trial_max_solver_iterations must be >= 1, got %d", o.trial_max_solver_iterations));
  }
  const StopCondition stop =
      o.budget_s > 0.0 ? o.stop | StopCondition::Timeout(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                      std::chrono::duration<double>(o.budget_s)))
                       : o.stop;
  BezierCorridorOptions bo = bezier;
  bo.duration_gradient = true;
  bo.solver.stop = bezier.solver.stop | stop;
  SpaceTimeResult r;
  if (first != nullptr && first->status == BezierCorridorStatus::kSolved &&
      first->objective_gradient.size() == problem.durations_s.size()) {
    r.curve = *first;
  } else {
    ALOFT_ASSIGN_OR_RETURN(r.curve, SolveBezierCorridor(problem, bo));
    r.solves = 1;
    r.solver_iterations = r.curve.summary.iterations;
  }
  r.durations_s = problem.durations_s;
  if (r.curve.status != BezierCorridorStatus::kSolved) return r;
  const auto objective = [&o](const BezierCorridorResult& c, const std::vector<double>& durations_s) {
    return c.objective + o.time_weight * TotalTime(durations_s);
  };
  r.objectives.push_back(objective(r.curve, r.durations_s));
  r.termination = SpaceTimeTermination::kIterationCap;
  const std::size_t n = problem.durations_s.size();
  const auto N = static_cast<Eigen::Index>(n);
  // Quasi-Newton (BFGS) on u = log T: the feasible durations of a corridor
  // form a curved band (a piece's time must match the distance the joints'
  // windows let it cover at the speed its neighbours fly), and near its edge
  // E* stays finite while the gradient points over it, so fixed-direction
  // gradient steps stall there. BFGS learns the band's curvature from the
  // change of the gradient between kept iterates. An infeasible trial is an
  // infinite J, and the step is halved.
  const auto log_gradient = [&](const BezierCorridorResult& c, const std::vector<double>& durations_s) {
    Eigen::VectorXd g(N);
    for (std::size_t s = 0; s < n; ++s) g[static_cast<Eigen::Index>(s)] = durations_s[s] * (c.objective_gradient[s] + o.time_weight);
    return g;
  };
  // The inverse Hessian a (re)start takes: a scaled identity whose step
  // changes the steepest duration by initial_log_step.
  const auto scaled_identity = [&](const Eigen::VectorXd& gradient) {
    const double largest = gradient.cwiseAbs().maxCoeff();
    return Eigen::MatrixXd(Eigen::MatrixXd::Identity(N, N) * (largest > 0.0 ? o.initial_log_step / largest : 1.0));
  };
  Eigen::VectorXd u(N), g = log_gradient(r.curve, r.durations_s);
  for (std::size_t s = 0; s < n; ++s) u[static_cast<Eigen::Index>(s)] = std::log(r.durations_s[s]);
  Eigen::MatrixXd h = scaled_identity(g);
  // The line search's first step (a fraction of the quasi-Newton step).
  double first_alpha = 1.0;
  BezierCorridorOptions trial_options = bo;
  trial_options.solver.max_iterations = std::min(bo.solver.max_iterations, o.trial_max_solver_iterations);
  while (r.iterations < o.max_iterations) {
    if (stop.ShouldStop()) {
      r.termination = SpaceTimeTermination::kStopped;
      break;
    }
    Eigen::VectorXd d = -h * g;
    // Durations at their floor stay there when pushed lower.
    for (Eigen::Index s = 0; s < N; ++s) {
      if (r.durations_s[static_cast<std::size_t>(s)] <= o.min_duration_s && d[s] < 0.0) d[s] = 0.0;
    }
    if (!(g.dot(d) < 0.0)) {  // not a descent direction: restart from the scaled gradient
      const double largest = g.cwiseAbs().maxCoeff();
      if (!(largest > 0.0) || !std::isfinite(largest)) {
        r.termination = SpaceTimeTermination::kConverged;
        break;
      }
      h = scaled_identity(g);
      d = -h * g;
    }
    // Cap the change of any duration per step.
    const double longest = d.cwiseAbs().maxCoeff();
    if (longest > o.max_log_step) d *= o.max_log_step / longest;
    ++r.iterations;
    problem.held_limits = r.curve.held_limits;  // the same corridor: its limit rows carry over
    bool kept = false;
    double previous = r.objectives.back(), j = previous;
    for (double alpha = first_alpha; alpha * d.cwiseAbs().maxCoeff() >= o.min_log_step; alpha *= 0.5) {
      if (stop.ShouldStop()) break;
      for (std::size_t s = 0; s < n; ++s) {
        problem.durations_s[s] = std::max(o.min_duration_s, std::exp(u[static_cast<Eigen::Index>(s)] + alpha * d[static_cast<Eigen::Index>(s)]));
      }
      absl::StatusOr<BezierCorridorResult> solved = SolveBezierCorridor(problem, trial_options);
      if (!solved.ok()) {
        // The budget or the caller's stop can fire inside the solver's
        // set-up, which reports it as an error: the last kept iterate stands.
        if (stop.ShouldStop() && (absl::IsDeadlineExceeded(solved.status()) || absl::IsCancelled(solved.status()))) {
          break;
        }
        return solved.status();
      }
      BezierCorridorResult trial = *std::move(solved);
      ++r.solves;
      r.solver_iterations += trial.summary.iterations;
      if (trial.status != BezierCorridorStatus::kSolved || trial.objective_gradient.size() != n) continue;
      j = objective(trial, problem.durations_s);
      if (!(j < previous)) continue;
      // Kept: the BFGS update of the inverse Hessian from the secant pair.
      Eigen::VectorXd u_new(N);
      for (std::size_t s = 0; s < n; ++s) u_new[static_cast<Eigen::Index>(s)] = std::log(problem.durations_s[s]);
      const Eigen::VectorXd g_new = log_gradient(trial, problem.durations_s);
      const Eigen::VectorXd sk = u_new - u, yk = g_new - g;
      const double sy = sk.dot(yk);
      if (sy > 1e-12 * sk.norm() * yk.norm()) {  // curvature condition; else keep h
        const double rho = 1.0 / sy;
        const Eigen::MatrixXd left = Eigen::MatrixXd::Identity(N, N) - rho * sk * yk.transpose();
        h = left * h * left.transpose() + rho * sk * sk.transpose();
      }
      u = u_new;
      g = g_new;
      r.curve = std::move(trial);
      r.durations_s = problem.durations_s;
      r.objectives.push_back(j);
      first_alpha = std::min(1.0, 2.0 * alpha);
      kept = true;
      break;
    }
    if (!kept) {
      // No step along d helps: restart from the gradient once, then stop.
      first_alpha = 1.0;
      const Eigen::MatrixXd fresh = scaled_identity(g);
      if (h.isApprox(fresh)) {
        r.termination = SpaceTimeTermination::kConverged;
        break;
      }
      h = fresh;
      continue;
    }
    if (previous - j < o.relative_tolerance * std::abs(previous)) {
      r.termination = SpaceTimeTermination::kConverged;
      break;
    }
  }
  if (r.termination != SpaceTimeTermination::kConverged && stop.ShouldStop()) {
    r.termination = SpaceTimeTermination::kStopped;
  }
  r.energy = r.curve.objective;
  return r;
}

absl::StatusOr<BezierCorridorResult> SolveWithStretches(BezierCorridorProblem* problem,
                                                        const BezierCorridorOptions& options, int max_stretches,
                                                        double stretch_factor, int* stretches,
                                                        const StretchObserver& each) {
  *stretches = 0;
  for (;;) {
    const auto t0 = std::chrono::steady_clock::now();
    ALOFT_ASSIGN_OR_RETURN(BezierCorridorResult curve, SolveBezierCorridor(*problem, options));
    if (each) each(*stretches, curve, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    // A solver failure (not a stop) on a barely feasible allocation is no
    // answer for it either: stretch as for a certified infeasibility.
    const bool retry = curve.status == BezierCorridorStatus::kInfeasible ||
                       (curve.status == BezierCorridorStatus::kSolverFailed &&
                        curve.summary.status != solver::ConicStatus::kStopped);
    if (!retry || *stretches >= max_stretches || options.solver.stop.ShouldStop()) return curve;
    for (double& d : problem->durations_s) d *= stretch_factor;
    // The limits that bound this attempt likely bound the next.
    problem->held_limits = curve.held_limits;
    ++*stretches;
  }
}

}  // namespace aloft
