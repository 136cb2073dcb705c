// Gradient-based B-spline local replanning (thesis §7.4.4): a uniform cubic
// B-spline (eq. 7.14) fitted to a window of the global trajectory, its
// control points moved on the elastic-band cost (eq. 7.18)
//
//   J = λ1 J_s + λ2 J_c + λ3 (J_v + J_a),
//
// smoothness J_s = Σ |Q_{i+2} - 3 Q_{i+1} + 3 Q_i - Q_{i-1}|² (eq. 7.15),
// collision J_c = Σ F_c(d(Q_i)), F_c(d) = (d - d0)² below the expected
// clearance d0 (eq. 7.16-7.17), and the velocity and acceleration (and,
// with a jerk limit, jerk) control points' excess over the limits, all sums of squared residuals per
// control point: Levenberg-Marquardt on residual blocks with analytic
// Jacobians (solver::SolveBlockLeastSquares, Ceres with a sparse solver).
// The first and last three control points are fixed, so the spline keeps
// the window's end states and rejoins the global trajectory.
//
// Iterative refinement: while the curve (sampled) comes nearer than
// min_clearance_m to an obstacle, λ2 is raised and the problem solved
// again. Then, while its velocity or acceleration control points exceed
// the limits, the knot spans grow by eq. 7.19's factor (all of them: the
// spline stays uniform) and the problem is solved again; the first and
// last three control points are recomputed for the new span from the end
// states they gave (eq. 7.14's derivatives at the end knots), so the
// longer spline still starts and ends in exactly those states: it rejoins
// the global trajectory at the same point, later. After max_retimes
// growths, or when a growth did not lower the excess (where it lies by
// the fixed end points, whose states time cannot change), λ3 is raised
// instead.
#pragma once

#include <functional>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/types.h"
#include "planners/solver/least_squares.h"
#include "planners/trajectory/polynomial.h"

namespace aloft {

struct UniformBspline {
  std::vector<Vec3> control_points_m;  // N + 1 >= 4
  double span_s = 0.1;                 // every knot span
  int spans() const { return static_cast<int>(control_points_m.size()) - 3; }
  double duration_s() const { return spans() * span_s; }
  // One cubic piece per span (eq. 7.14 with the uniform cubic basis).
  PiecewisePolynomial ToPolynomial() const;
};

// The uniform cubic B-spline through `trajectory` on [t0_s, t1_s]: knots
// every span_s (the last span shortened to fit is rounded to whole spans
// of the same length over the window), control points by least squares
// on the positions at the knots plus the end velocities and
// accelerations. With `start`, the spline begins at that state (position,
// velocity, acceleration) instead of the trajectory's at t0_s: a vehicle
// off the trajectory is led back to it. INVALID_ARGUMENT for an empty
// window, span <= 0 or a non-finite start.
absl::StatusOr<UniformBspline> FitUniformBspline(const PiecewisePolynomial& trajectory, double t0_s, double t1_s,
                                                 double span_s, const std::optional<State>& start = std::nullopt);

// Distance to the nearest obstacle at p (m) and its gradient, e.g. the
// ESDF's trilinear query.
using DistanceField = std::function<double(const Vec3& p_m, Vec3* gradient)>;

struct BsplineReplanOptions {
  Limits limits;
  double expected_clearance_m = 0.6;  // d0 of eq. 7.17
  double min_clearance_m = 0.3;       // a sampled curve nearer than this is a collision
  // The clearance sampled for that check; unset: the distance field. A
  // certified lower bound (EsdfMap::ClearanceLowerBound) here makes a
  // collision-free result one the verifier passes, while the residuals
  // keep the smooth field's gradients.
  std::function<double(const Vec3&)> check_clearance_m;
  double smoothness_weight = 1.0;     // λ1
  double collision_weight = 10.0;     // λ2, times collision_growth per refinement
  double collision_growth = 4.0;
  // ... and d0 grows by the check's deficit, at most by this much.
  double max_clearance_growth_m = 1.0;
  double feasibility_weight = 1.0;    // λ3 (raised like λ2 after the retimes)
  int max_refinements = 24;
  // Eq. 7.19: span growth min(α, max(v_m / v_max, (a_m / a_max)^½,
  // (j_m / j_max)^⅓)) per retime, at most max_retimes times.
  // The feasibility residuals penalize the excess over this fraction of
  // the limits: a penalty's minimum lies a little beyond the bound it
  // penalizes, so aiming under the limit lands within it.
  double limit_margin = 0.97;
  // EscapeInitialization's steps (0: none), and how long before and after
  // the run its neighbours are moved part of the way.
  double escape_step_m = 0.2;
  double max_escape_m = 3.0;
  double escape_taper_s = 1.0;
  // Each retime grows the spans by at least min_retime_ratio; one that
  // did not lower the excess hands it to λ3.
  double retime_alpha = 1.25;
  double min_retime_ratio = 1.02;
  int max_retimes = 12;
  double sample_s = 0.025;            // curve checks every this much time (5 cm at 2 m/s, the verifier's spacing)
  // The trilinear field's gradient jumps across voxel faces, and a replan
  // has milliseconds: a relative cost change of 1e-4 ends a solve (1e-6:
  // 12.1 ms p50 per replan in BM_LocalReplan for the same verified share).
  solver::LeastSquaresOptions solver = [] {
    solver::LeastSquaresOptions s;
    s.max_iterations = 50;
    s.function_tolerance = 1e-4;
    s.parameter_tolerance = 1e-8;
    s.gradient_tolerance = 1e-10;
    return s;
  }();
};

struct BsplineReplanResult {
  UniformBspline spline;
  bool collision_free = false;
  bool feasible = false;
  int refinements = 0;  // extra solves (λ2 or λ3 raised, or retimed)
  int retimes = 0;      // of those, span growths (eq. 7.19)
  int escaped_runs = 0;  // control point runs EscapeInitialization moved
  double initial_span_s = 0.0;
  double min_clearance_m = 0.0;  // sampled, of the result
  // Certified maxima of the curve (as the verifier bounds them).
  double max_speed_mps = 0.0;
  double max_acceleration_mps2 = 0.0;
  double max_jerk_mps3 = 0.0;
  solver::LeastSquaresSummary summary;  // of the last solve
  int solver_iterations = 0;            // of all solves
};

// The residual blocks of eq. 7.18 for `spline` with collision weight λ2
// (one parameter block per control point, the first and last three
// constant). The collision blocks call `distance`, which must outlive the
// problem.
solver::BlockProblem ElasticBandProblem(const UniformBspline& spline, const DistanceField& distance,
                                        const BsplineReplanOptions& options, double collision_weight);

// Moves each run of free control points nearer than d0 to an obstacle
// sideways (the travel direction's horizontal normals, then up, then down)
// by the least multiple of escape_step_m, up to max_escape_m, that clears
// the run and its neighbours (moved part of the way, over escape_taper_s)
// by halfway between d0 and min_clearance_m, on check_clearance_m (when
// on_check and set) or on the field; on the field, when no shift clears
// them, by the least that gains three quarters of what the best gains for
// their nearest point. Returns the runs moved. The
// collision gradient alone cannot choose a side where the trajectory runs
// through an obstacle's middle (a column on the path: the field pushes the
// points back and forth along it, not round), so the side is chosen here
// and the elastic band refines from there.
int EscapeInitialization(const DistanceField& distance, const BsplineReplanOptions& options, bool on_check,
                         UniformBspline* spline);

// The same curve's end states at span_s * factor: every knot span grown,
// the first and last three control points recomputed so that the spline
// starts and ends in the same position, velocity and acceleration.
UniformBspline Retimed(const UniformBspline& spline, double factor);

// The band starts from EscapeInitialization on the checked clearance;
// when that result fails and the escape on the field starts elsewhere, the
// band is solved from there too and the better result kept.
// INVALID_ARGUMENT for fewer than 7 control points (no free one), a span
// <= 0 or non-finite points or options out of range.
absl::StatusOr<BsplineReplanResult> ReplanBspline(const UniformBspline& initial, const DistanceField& distance,
                                                  const BsplineReplanOptions& options);

}  // namespace aloft
