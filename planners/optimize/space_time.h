// Joint improvement of a corridor trajectory's shape and timing (thesis
// §7.2.3, §7.4): coordinate descent on
//
//   J(T) = E*(T) + rho_T * sum_s T_s,
//
// E*(T) the optimal value of the Bézier program in the corridor at the
// piece durations T (minimum-jerk energy, eq. 4.6 / 7.9, under the
// corridor and hodograph limits of eq. 4.11-4.12). The spatial step solves
// that program at fixed T; the temporal step moves T along the negative
// gradient of J, whose energy part is the program's sensitivity
// (BezierCorridorResult::objective_gradient), in log T so that every step
// keeps the durations positive and scales with them. A step is kept only
// when its spatial solve succeeds and J falls; otherwise it is halved, and
// the next iteration's line search starts at twice the step last kept (at
// most the full step): near the edge of the feasible durations, where the
// optimum lies when time is worth much more than energy, full steps
// overshoot again and again. The
// thesis' temporal step (the time-optimal profile of eq. 7.13 for the
// current curve) re-times the curve without re-shaping it and returns a
// re-timed curve with acceleration steps at its grid cells; here every
// iterate, and so the answer, is the last spatial solve's polynomial at its
// own durations: C^k at the joints as the program states, inside the
// corridor and within the limits by construction.
//
// Works on any convex corridor the program takes (boxes and polytopes,
// spheres).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/stop_condition.h"
#include "planners/optimize/bezier_corridor.h"
#include "planners/optimize/time_heuristic.h"

namespace aloft {

struct SpaceTimeOptions {
  // rho_T: the energy (m^2/s^5, int |d^k p/dt^k|^2 dt for minimum jerk) one
  // second of flight is worth. Larger flies faster, up to the limits. On
  // the forest benchmark's tuning runs (docs/benchmarks.md, History) 5
  // took the median flight from 33.0 s (rho_T = 1) to 29.8 s for a jerk
  // energy of 9.5 (3.0).
  double time_weight = 5.0;
  int max_iterations = 30;
  // Converged when an iteration lowers J by less than this fraction of J.
  double relative_tolerance = 1e-3;
  // A (re)started quasi-Newton direction changes the duration with the
  // largest log-gradient by this factor's log (e^0.3 = 1.35).
  double initial_log_step = 0.3;
  // No step changes a duration by more than this factor's log.
  double max_log_step = 1.0;
  // The line search halves a step until it lowers J, down to this largest
  // log change; below it the direction is given up.
  double min_log_step = 1e-3;
  // A duration never goes below this.
  double min_duration_s = 0.02;
  // A trial's program is given up (as infeasible: the step is halved) after
  // this many interior-point iterations a round. On limits_bench's first 3
  // maps at 0.2 m, trials that ended as solver failures took 99 iterations
  // on average and up to 350 (30-60 ms each, a third of the budget), while
  // 99 % of the solved and infeasible ones took under 50.
  int trial_max_solver_iterations = 50;
  // Wall-time budget from the call's start (<= 0: none), and cancellation
  // or a deadline: the last kept iterate is returned when either fires (a
  // spatial solve it interrupts is discarded).
  double budget_s = 0.1;
  StopCondition stop;
};

enum class SpaceTimeTermination { kConverged, kIterationCap, kStopped, kNotSolved };
const char* ToString(SpaceTimeTermination termination);

struct SpaceTimeResult {
  // The last kept spatial solve (at durations_s); when the first solve
  // failed, that solve (status not kSolved) and termination kNotSolved.
  BezierCorridorResult curve;
  std::vector<double> durations_s;
  // J after the first solve and after every kept iteration: never rising.
  std::vector<double> objectives;
  double energy = 0.0;  // E* of the answer
  int iterations = 0;   // temporal steps taken (kept or not)
  int solves = 0;       // spatial programs solved, the first included
  int solver_iterations = 0;  // interior-point iterations over all of them
  SpaceTimeTermination termination = SpaceTimeTermination::kNotSolved;
};

// INVALID_ARGUMENT as SolveBezierCorridor, or for a negative time weight
// or non-positive step sizes. `first`, when given, is the caller's solve of
// `problem` at its durations with duration_gradient (skips that solve).
absl::StatusOr<SpaceTimeResult> OptimizeSpaceTime(BezierCorridorProblem problem, const BezierCorridorOptions& bezier,
                                                  const SpaceTimeOptions& options,
                                                  const BezierCorridorResult* first = nullptr);

// Solves `problem` at its durations and, while the program is infeasible
// (or the solver fails for a reason other than its stop condition),
// multiplies them all by stretch_factor and solves again, at most
// max_stretches times; the durations solved last stay in `problem`, the
// number of stretches in `stretches`. Each re-solve starts from the limit
// rows the previous one held. `each`, when set, sees every solve (its
// attempt number from 0, the result, its wall time).
using StretchObserver = std::function<void(int attempt, const BezierCorridorResult& curve, double seconds)>;
absl::StatusOr<BezierCorridorResult> SolveWithStretches(BezierCorridorProblem* problem,
                                                        const BezierCorridorOptions& options, int max_stretches,
                                                        double stretch_factor, int* stretches,
                                                        const StretchObserver& each = nullptr);

}  // namespace aloft
