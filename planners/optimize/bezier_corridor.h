// Piecewise Bézier trajectories in a corridor, solved by the conic solver:
// the minimum-jerk QP of thesis §4.3 (boxes, eq. 4.3-4.13) and, with spheres,
// the SOCP of §5.4 (eq. 5.11-5.19). One region per segment; every control
// point of a segment lies in its region, which by the convex hull property
// keeps the whole segment there.
//
// Variables are the control points in metres, each relative to its
// segment's reference point (sphere centre, or the point nearest a
// polytope's planes), which keeps the program's constants corridor-sized.
// The thesis scales each
// segment's control points by its duration (eq. 4.5) to condition the
// problem; that is a diagonal change of variables, which the solver's Ruiz
// equilibration applies anyway, so the unscaled form is kept.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/regions.h"
#include "planners/common/types.h"
#include "planners/solver/conic_solver.h"
#include "planners/solver/problem_builder.h"
#include "planners/trajectory/bezier.h"

namespace aloft {

// Which hodograph control points' limit rows a program holds (constraint
// generation, BezierCorridorOptions::lazy_limits): held[segment][l][i] for
// derivative l (1 velocity, 2 acceleration, 3 jerk) and point i.
using LimitMask = std::vector<std::array<std::vector<char>, 4>>;

struct BezierCorridorProblem {
  std::vector<Region> regions;      // one per segment (Polytope or Sphere)
  std::vector<double> durations_s;  // one per segment, > 0
  State start;                      // position, velocity, acceleration
  State goal;
  // Order of each segment (thesis §5.4.3: high for long segments in large
  // free volumes, low for short ones, so fewer variables); empty: every
  // segment takes BezierCorridorOptions::order.
  std::vector<int> orders;
  // Limit rows held from the first round of constraint generation, e.g.
  // those a solve of the same corridor with other times ended with
  // (BezierCorridorResult::held_limits). Any subset gives the same answer;
  // the right one saves rounds. Empty, or shaped for other orders: none.
  LimitMask held_limits;
};

// The conic solver's options for curve programs:
// - tolerances of 1e-7 instead of the solver's 1e-8. The verifier passes a
//   limit within a relative 1e-6 (VerifyOptions::tolerance), so 1e-7 keeps
//   a tenfold margin, and the positions are still exact to micrometres. On
//   the point-cloud benchmark's SOCPs it saves 0.8 of 13.3 iterations a
//   program with the same verdicts and objectives to five digits.
// - at most 3 refinement rounds a KKT solve instead of 10. The box QPs of
//   the fast-marching planner refine slowly (the jerk Hessian leaves
//   directions whose curvature is near the static regularization) and
//   used ~11 triangular solves an iteration; with 3 rounds, 40 dumped
//   programs take the same iterations (17.3) and verdicts with 39 % fewer
//   solves, 31 % less time. The termination tests use the true residuals,
//   so this never loosens the answer. (docs/benchmarks.md)
// - static regularization 1e-9 instead of 1e-7. A corridor flown at the
//   limits has pieces from 0.4 to 5 s, so the jerk Hessian's diagonal
//   spans 1 to 4e6 (T^-5); 1e-7 on that diagonal left a dual residual
//   floor of ~5e-2 that the iterations could not get under: 45-160
//   iterations ending at reduced accuracy. With 1e-9 the same programs
//   solve to full accuracy in 15-20 (limits_bench, docs/benchmarks.md).
//   A round that ends in NUMERICAL_ERROR (slack programs, whose KKT
//   system 1e-9 leaves nearly singular: 4 of 100 forest plans) is solved
//   again at the solver's default.
solver::ConicOptions CurveSolverOptions();

struct BezierCorridorOptions {
  int order = 6;                   // 3..15
  int minimize_derivative = 3;     // k of eq. 4.6: 3 jerk, 4 snap; <= order
  // Derivatives 0..continuity_order are continuous at joints (eq. 4.10);
  // -1: k - 1 (position to acceleration for minimum jerk), capped at order - 1.
  int continuity_order = -1;
  Limits limits;
  // Eq. 4.12: each axis of every velocity / acceleration (/ jerk, when
  // limited) control point within +-limit.
  bool per_axis_limits = true;
  // Beyond the thesis: ||v_i|| <= max_speed, ||a_i|| <= max_acceleration on
  // every hodograph control point, a second-order cone each (what a user
  // means by "max speed"; exact for the curve by the convex hull property).
  bool norm_limits = false;
  // The limits hold on the control points of each hodograph split into
  // this many equal parts (de Casteljau), in [1, 8]: still a guarantee for
  // the curve (each part lies in its points' hull) that gives away less of
  // the limits than the whole hodograph's points (1, eq. 4.12 as the thesis
  // states it).
  int limit_subdivisions = 1;
  // Constraint generation for the limits: solve without them, add the
  // hodograph points that come near or over their limit, solve again, up
  // to max_limit_rounds (the last holds every limit). The answer is the
  // full program's optimum; most corridors need one or two rounds of a
  // program much smaller than the full one.
  bool lazy_limits = true;
  int max_limit_rounds = 4;
  // Fill BezierCorridorResult::objective_gradient (space-time
  // optimization's temporal step): two more program builds, no solve.
  bool duration_gradient = false;
  solver::ConicOptions solver = CurveSolverOptions();
};

enum class BezierCorridorStatus { kSolved, kInfeasible, kSolverFailed };

struct BezierCorridorResult {
  BezierCorridorStatus status = BezierCorridorStatus::kSolverFailed;
  std::string reason;
  std::vector<BezierPiece> pieces;
  double objective = 0.0;  // sum over axes and segments of int (d^k p)^2 dt
  // The last solve's summary, with iterations and solve_seconds summed over
  // the limit rounds.
  solver::ConicSummary summary;
  int limit_rounds = 0;  // programs solved (lazy_limits)
  // The limit rows the last program held (with lazy_limits), to start a
  // re-solve of the same corridor from.
  LimitMask held_limits;
  // With duration_gradient, when solved: d objective / d durations_s[s],
  // the sensitivity of the optimal value to each segment's duration
  // (DurationGradient in the .cc); empty otherwise.
  std::vector<double> objective_gradient;
};

// The conic program, for inspection (tests check its KKT conditions).
// INVALID_ARGUMENT for mismatched sizes, non-positive durations, an order
// outside 3..15, k outside [1, order], or non-finite input. Boundary states
// fix position, velocity and acceleration (orders 3 and 4: position and
// velocity, which is all one segment of them can take at both ends); a
// joint between segments of different orders is continuous up to the
// derivative both can carry (order - 1 of the lower).
absl::StatusOr<solver::ProblemBuilder> BuildBezierCorridorProgram(const BezierCorridorProblem& problem,
                                                                  const BezierCorridorOptions& options);

absl::StatusOr<BezierCorridorResult> SolveBezierCorridor(const BezierCorridorProblem& problem,
                                                         const BezierCorridorOptions& options);

// Index of control point i of axis `axis` of segment `segment` in the
// program's variables (relative to the segment's reference point), when
// every segment has the same order.
inline int BezierVariable(int order, int segment, int axis, int i) { return (segment * 3 + axis) * (order + 1) + i; }

}  // namespace aloft
