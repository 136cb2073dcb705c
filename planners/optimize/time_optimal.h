// Time-optimal re-timing of a fixed spatial curve (thesis ch. 6), by one of
// two methods on the same grid and the same certified cell limits:
//  - SOCP: the thesis' program (below), solved by aloft's conic solver;
//    any rho and lambda_a.
//  - REACHABILITY: for rho = 0 and no lambda_a bound, the same limits by
//    reachability analysis (time-optimal path parameterization): a backward
//    pass of controllable sets of b and a greedy forward pass, each stage a
//    two-variable convex problem solved exactly, with the norm limits as
//    the second-order cones they are (time_reachability.cc).
//
// The curve's pieces are reparametrized on s in [0, 1] (f_i(s) = p_i(T_i s));
// the unknown is the speed profile b(s) = sdot^2 with a(s) = sddot, on a
// grid of K cells per piece. Minimizing total time plus rho * int sddot^2 is
// the SOCP of eq. 6.25-6.51: c_k <= sqrt(b_k) (eq. 6.36), d_k >= 1 /
// (c_k + c_k+1) (eq. 6.34), t >= |a|^2 / 2 (eq. 6.39), linear speed limits on
// b (eq. 6.42) and acceleration limits f' a + f'' b (eq. 6.45), per axis or
// as Euclidean norms (one cone each). Unlike the thesis, which constrains the
// grid points only, the limits hold over every cell: both cell ends are
// constrained, tightened by a bound on the deviation inside the cell
// (CellBounds in the .cc).
//
// The result is exact in the universal form: inside a cell s(t) is quadratic,
// so p_i(T_i s(t)) is a polynomial of twice the degree.
#pragma once

#include <limits>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/types.h"
#include "planners/solver/conic_solver.h"
#include "planners/trajectory/polynomial.h"

namespace aloft {

// The conic solver's options for the re-timing: its defaults with
// feasibility and gap tolerances of 1e-5 instead of 1e-8, and directions
// refined to 1e-2 mu instead of 1e-3 mu. The program's limits are the
// caller's tightened by 10x the tolerance, so that the solver's residuals
// stay inside them, and the answer is checked against the caller's limits
// (limit_excess below). Over 20 bench curves, K = 10-150, norm and per-axis
// limits, the trajectory stays 2.9e-5 or more below the limits everywhere,
// and the durations are 5e-5 (relative) above those of a 1e-7 solve without
// the margin. That 1e-7 solve exceeded the limits by up to 6e-7 (K = 80),
// took 17.4 iterations at K = 30 against 15.1, and ended at reduced
// accuracy on 8 of 20 curves at K = 150 (docs/benchmarks.md).
solver::ConicOptions TimeOptimalSolverOptions();

enum class TimeOptimalMethod {
  kSocp,
  kReachability,  // rho = 0 and lambda_a infinite only
};
const char* ToString(TimeOptimalMethod method);

struct TimeOptimalOptions {
  TimeOptimalMethod method = TimeOptimalMethod::kSocp;
  // SOCP at rho = 0 without a lambda_a bound: answer by reachability
  // instead above kSocpMaxCells cells in all or when the SOCP does not
  // solve or exceeds the limits. Its residuals, at its tolerance relative
  // to the program's scale, add up over the cells: a 36 m line whose
  // minimum is 19 s takes 19.003 s at 200 cells, 19.021 s at 1 000, 19.088
  // s at 5 000, and does not solve at 10 000 (reachability: 19.00213,
  // 19.000076, 19.000020, 19.000020 s; time_optimal_bench BM_FineGrid).
  // Off: the SOCP's own answer, whatever it is (benchmarks).
  bool socp_fallback = true;
  enum class LimitKind {
    kPerAxis,  // |v_x|, |v_y|, |v_z| <= max_speed (as the thesis writes them)
    kNorm,     // |v| <= max_speed, |a| <= max_acceleration (exact, what "max speed" means)
  };
  LimitKind limit_kind = LimitKind::kNorm;
  Limits limits;
  // Grid cells per piece (K). When cell_ds > 0, K = ceil(1 / cell_ds) instead.
  int cells_per_piece = 30;
  double cell_ds = 0.0;
  // Weight of int sddot^2 ds (eq. 6.11): trades time for smoothness.
  double rho = 0.0;
  // Bound on the change of acceleration between consecutive cells, within
  // and across pieces (eq. 6.45-6.46), and between the boundary
  // accelerations and the first / last cell (eq. 6.49-6.50). Infinity: none.
  double lambda_a_mps2 = std::numeric_limits<double>::infinity();
  // Boundary velocities (exact, eq. 6.47-6.48; they must lie along the
  // curve's tangent) and accelerations (within lambda_a).
  Vec3 start_velocity_mps = Vec3::Zero();
  Vec3 goal_velocity_mps = Vec3::Zero();
  Vec3 start_acceleration_mps2 = Vec3::Zero();
  Vec3 goal_acceleration_mps2 = Vec3::Zero();
  solver::ConicOptions solver = TimeOptimalSolverOptions();
};

// Above this many cells in all, SOCP at rho = 0 without lambda_a answers
// by reachability (TimeOptimalOptions::socp_fallback).
inline constexpr int kSocpMaxCells = 500;

// One grid cell of the profile.
struct TimeOptimalCell {
  int piece = 0;
  double s0 = 0.0;        // cell start on the piece's [0, 1]
  double sdot0 = 0.0;     // ds/dt at the start (1/s)
  double sddot = 0.0;     // constant d2s/dt2 in the cell (1/s^2)
  double duration_s = 0.0;
};

struct TimeOptimalResult {
  bool solved = false;  // false: the solver did not reach an answer (see summary)
  PiecewisePolynomial trajectory;
  std::vector<TimeOptimalCell> profile;
  double total_time_s = 0.0;
  // The largest excess over the caller's speed and acceleration limits that
  // the program's cell bounds allow for this profile, relative to the limit
  // (speed: of its square); <= 0 when they hold everywhere. The solver's
  // residuals are what could make it positive: then the program is solved
  // once more at a tenth of the tolerance, and this is the better answer's.
  double limit_excess = 0.0;
  TimeOptimalMethod method = TimeOptimalMethod::kSocp;  // the one that answered
  // SOCP: the conic solver's summary. REACHABILITY: status kSolved, or
  // kPrimalInfeasible (no profile meets the boundary speeds within the
  // limits; message: where), or kStopped; iterations = passes.
  solver::ConicSummary solver;
  // REACHABILITY: evaluations of the stages' two-variable problems, over
  // every pass.
  int reach_evaluations = 0;
  // Why a SOCP request was answered by reachability ("" when it was not).
  std::string fallback;
};

// INVALID_ARGUMENT for an invalid curve or limits, boundary velocities that
// do not lie along the curve's tangent or exceed the limits, and
// REACHABILITY with rho > 0 or a finite lambda_a. A solver that fails to
// converge, and boundary speeds that no profile within the limits meets,
// are reported in the result (solved = false), not as an error.
absl::StatusOr<TimeOptimalResult> OptimizeTime(const PiecewisePolynomial& curve,
                                               const TimeOptimalOptions& options);

// Composition of a polynomial (lowest order first) with a quadratic
// alpha + beta t + gamma t^2.
Eigen::VectorXd ComposeWithQuadratic(const Eigen::VectorXd& p, double alpha, double beta, double gamma);

}  // namespace aloft
