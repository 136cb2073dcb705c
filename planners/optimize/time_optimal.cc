#include "planners/optimize/time_optimal.h"

#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/optimize/time_grid.h"
#include "planners/solver/problem_builder.h"

namespace aloft {

namespace {

using solver::Affine;
using solver::ProblemBuilder;
using time_grid::CellBounder;
using time_grid::CellBounds;
using time_grid::ComposeInto;
using time_grid::CurveSample;
using time_grid::kInf;
using time_grid::PlaneTriangle;
using time_grid::Sample;
using time_grid::Triangle;

// Grid variables of one piece: b = sdot^2 and c <= sqrt(b) at the K + 1
// grid points, d >= 1 / (c_k + c_k+1) per cell. The cell's sddot is not a
// variable of its own: a_k = (b_k+1 - b_k) / (2 ds) (eq. 6.27) is
// substituted wherever it appears, which keeps the program smaller (no
// equality row and no column per cell).
struct PieceVars {
  int b = 0, c = 0, d = 0;  // first index of each block
};

// e + coeff * a_k of a piece, a_k = (b_k+1 - b_k) / (2 ds) (eq. 6.27).
Affine AddA(Affine e, const PieceVars& v, int k, double ds, double coeff) {
  if (coeff != 0) e.Add(v.b + k + 1, coeff / (2 * ds)).Add(v.b + k, -coeff / (2 * ds));
  return e;
}

// The program's limits are the caller's tightened by this multiple of the
// solver's tolerance: the solver ends with constraint residuals up to about
// its tolerance relative to the problem's scale, and the margin keeps the
// answer inside the caller's limits. The answer is checked against them
// (OptimizeTime's profile_of) and solved again at a tenth of the tolerance
// when it is not. Over 20 bench curves at K = 10-80, both limit kinds, 10x
// needs no second solve (at 1e-6, 4x needed one in 1 of 5 programs); at
// K = 150, 10 of 40 do. It lengthens the optimum by about half the margin
// (docs/benchmarks.md).
constexpr double kResidualMargin = 10.0;

// Largest share of a_max the cell tightening may spend on a constant bound
// of |a_k| instead of a variable. On the bench's curves at K = 30, 1e-2
// leaves the variable in ~20 % of the cells (near rest ends, where the
// tangent vanishes and the bound grows), lengthens the optimum by 0.03 %
// and takes 12 % off the solve (docs/benchmarks.md); 1e-3 leaves it in
// 80-95 % of them.
constexpr double kFixedTightening = 1e-2;

// An upper bound on |a_k| that every feasible point of the program obeys:
// at each end of the cell A = g_a a_k + g_b b_k is within a_max (as a
// norm, or per axis), so |g_a| |a_k| <= a_max + |g_b| b_k, with b_k <=
// b_max from the cell's speed bound. Infinite where the tangent vanishes.
// The bound holds with the constant tightening too, since that program's
// cells are only tighter.
double SddotBound(const CellBounds& c, bool norm, double amax, double b_max) {
  double bound = kInf;
  for (int end = 0; end < 2; ++end) {
    if (norm) {
      const double ga = c.a_ends.col(end).norm();
      if (ga > 0) bound = std::min(bound, (amax + c.b_ends.col(end).norm() * b_max) / ga);
    } else {
      for (int axis = 0; axis < 3; ++axis) {
        const double ga = std::abs(c.a_ends(axis, end));
        if (ga > 0) bound = std::min(bound, (amax + std::abs(c.b_ends(axis, end)) * b_max) / ga);
      }
    }
  }
  return bound;
}

// f'(s) a_k + f''(s) b(s) per axis at the middle of cell k, where
// b(s) = (b_k + b_k+1) / 2.
std::vector<Affine> MidAcceleration(const CurveSample& f, const PieceVars& v, int k, double ds) {
  std::vector<Affine> out;
  for (int axis = 0; axis < 3; ++axis) {
    Affine e = AddA(Affine(), v, k, ds, f.d1[axis]);
    if (f.d2[axis] != 0) e.Add(v.b + k, 0.5 * f.d2[axis]).Add(v.b + k + 1, 0.5 * f.d2[axis]);
    out.push_back(e);
  }
  return out;
}

}  // namespace

Eigen::VectorXd ComposeWithQuadratic(const Eigen::VectorXd& p, double alpha, double beta, double gamma) {
  Eigen::VectorXd r(2 * p.size() - 1);
  ComposeInto(p, alpha, beta, gamma, r);
  return r;
}

solver::ConicOptions TimeOptimalSolverOptions() {
  solver::ConicOptions o;
  o.eps_abs = o.eps_rel = 1e-5;
  o.refinement_mu_fraction = 1e-2;
  return o;
}

const char* ToString(TimeOptimalMethod method) {
  switch (method) {
    case TimeOptimalMethod::kSocp: return "SOCP";
    case TimeOptimalMethod::kReachability: return "REACHABILITY";
  }
  return "?";
}

absl::StatusOr<TimeOptimalResult> OptimizeTime(const PiecewisePolynomial& curve, const TimeOptimalOptions& o) {
  ALOFT_ASSIGN_OR_RETURN(const time_grid::Grid grid, time_grid::MakeGrid(curve, o));
  if (o.method == TimeOptimalMethod::kReachability) return time_grid::SolveByReachability(curve, grid, o);
  const bool can_fall_back = o.socp_fallback && o.rho == 0 && !std::isfinite(o.lambda_a_mps2);
  const long cells = static_cast<long>(curve.pieces().size()) * grid.cells_per_piece;
  std::string why;
  if (can_fall_back && cells > kSocpMaxCells) {
    why = absl::StrFormat("%d cells: more than the SOCP's %d", cells, kSocpMaxCells);
  } else {
    ALOFT_ASSIGN_OR_RETURN(TimeOptimalResult socp, time_grid::SolveBySocp(curve, grid, o));
    if (!can_fall_back || (socp.solved && socp.limit_excess <= 0) ||
        socp.solver.status == solver::ConicStatus::kStopped) {
      return socp;
    }
    why = socp.solved ? absl::StrFormat("the SOCP's answer exceeded the limits by %.2g", socp.limit_excess)
                      : absl::StrCat("the SOCP did not solve: ", socp.solver.BriefReport());
  }
  ALOFT_ASSIGN_OR_RETURN(TimeOptimalResult reach, time_grid::SolveByReachability(curve, grid, o));
  reach.fallback = why;
  return reach;
}

namespace time_grid {

absl::StatusOr<TimeOptimalResult> SolveBySocp(const PiecewisePolynomial& curve, const Grid& grid,
                                              const TimeOptimalOptions& o) {
  const int K = grid.cells_per_piece;
  const double vmax = o.limits.max_speed_mps;
  const bool norm = grid.norm;
  const double margin = kResidualMargin * std::max(o.solver.eps_abs, o.solver.eps_rel);
  const double amax = o.limits.max_acceleration_mps2 * (1 - margin);
  const double vmax2 = vmax * vmax * (1 - margin);
  const auto& pieces = curve.pieces();
  const int m = static_cast<int>(pieces.size());
  const double ds = grid.ds;
  const double b_start = grid.b_start, b_goal = grid.b_goal;
  // b at grid point k of piece i where a boundary velocity fixes it, else -1.
  const auto fixed_b = [&](int i, int k) {
    return (i == 0 && k == 0) ? b_start : (i == m - 1 && k == K) ? b_goal : -1.0;
  };

  // The program for a fine grid takes as long to build as to solve, so the
  // caller's stop condition is checked while it is built and between the
  // solves, not only in the solver's iterations: a deadline is then met on
  // any grid.
  const StopCondition& stop = o.solver.stop;
  const auto stopped = [&stop](const char* where) {
    TimeOptimalResult r;
    r.solver.status = solver::ConicStatus::kStopped;
    r.solver.message = absl::StrFormat("stopped by %s %s", aloft::ToString(stop.Check()), where);
    return r;
  };

  ProblemBuilder pb;
  std::vector<PieceVars> vars(m);
  // The speed and acceleration constraints, for the check of the answer
  // against the caller's limits: each one's tightening by the margin and
  // the limit it is relative to.
  struct LimitRow {
    int handle;
    double margin, limit;
  };
  std::vector<LimitRow> limit_rows;
  const double amax_user = o.limits.max_acceleration_mps2;
  // Cells with a variable u >= |a_k|: (u, piece, cell).
  struct BoundVar {
    int u, piece, k;
  };
  std::vector<BoundVar> bound_vars;
  for (auto& v : vars) {
    v.b = pb.AddVariables(K + 1);
    v.c = pb.AddVariables(K + 1);
    v.d = pb.AddVariables(K);
  }
  // Representative acceleration per cell, in order (for the bounds on its
  // changes, eq. 6.45-6.50, when there are any).
  const bool lambda_bounded = std::isfinite(o.lambda_a_mps2);
  std::vector<std::vector<Affine>> mid_accel;
  for (int i = 0; i < m; ++i) {
    const PieceVars& v = vars[i];
    CellBounder bounder(pieces[i]);
    // Largest |f'|^2 bound of the cells on either side of each grid point.
    std::vector<double> speed2(static_cast<std::size_t>(K + 1), 0.0);
    for (int k = 0; k < K; ++k) {
      if (stop.ShouldStop()) return stopped("while the program was built");
      pb.AddLinearCost(v.d + k, 2 * ds);                                                       // eq. 6.37
      pb.AddRotatedCone(solver::Exprs(Affine::Variable(v.d + k), Affine::Variable(v.c + k).Add(v.c + k + 1, 1),
                                      Affine::Constant(std::sqrt(2.0))));                      // eq. 6.34
      // Acceleration (eq. 6.45) and speed (eq. 6.42) certified over the
      // whole cell (see CellBounds): both ends of the cell within the
      // tightened limit.
      const double s0 = k * ds;
      const CellBounds cell = bounder.Of(s0, ds);
      const double cell_speed2 = norm ? cell.speed2_norm : cell.speed2_axis.maxCoeff();
      // |a_k| enters the tightening through a variable u_k >= |a_k|, or,
      // where an a-priori bound U >= |a_k| (SddotBound) keeps alpha U / 8
      // within kFixedTightening of a_max, as that constant: no variable and
      // no rows for the cell.
      const double a_bound = SddotBound(cell, norm, amax, cell_speed2 > 0 ? vmax * vmax / cell_speed2 : kInf);
      const double alpha_max = norm ? cell.alpha_norm : cell.alpha_axis.maxCoeff();
      const bool fixed = alpha_max * a_bound / 8 <= kFixedTightening * amax;
      int u = -1;
      if (!fixed) {
        u = pb.AddVariable();
        bound_vars.push_back({u, i, k});
        pb.AddLessEqual(AddA(Affine::Variable(u, -1), v, k, ds, 1.0));
        pb.AddLessEqual(AddA(Affine::Variable(u, -1), v, k, ds, -1.0));
      }
      for (int end = 0; end < 2; ++end) {
        if (norm) {
          // a_max - (alpha u + beta b_k) / 8 >= |A(end)|, with
          // A(end) = g_a a_k + g_b b_k in the plane of g_a and g_b: its norm
          // is that of R (a_k, b_k), R the 2x2 triangle of the QR
          // factorization of [g_a g_b]. The same constraint, as a cone of
          // dimension 3 instead of 4.
          Affine head = Affine::Constant(amax);
          if (fixed) {
            head.Plus(-cell.alpha_norm * a_bound / 8);
          } else if (cell.alpha_norm > 0) {
            head.Add(u, -cell.alpha_norm / 8);
          }
          if (cell.beta_norm > 0) head.Add(v.b + k, -cell.beta_norm / 8);
          std::vector<Affine> cone = solver::Exprs(std::move(head));
          const PlaneTriangle r = Triangle(cell.a_ends.col(end), cell.b_ends.col(end));
          Affine first = AddA(Affine(), v, k, ds, r.r11);
          if (r.r12 != 0) first.Add(v.b + k, r.r12);
          if (!first.terms.empty()) cone.push_back(std::move(first));
          if (r.r22 != 0) cone.push_back(Affine::Variable(v.b + k, r.r22));
          const int handle = cone.size() == 1 ? pb.AddLessEqual(-cone[0])  // no acceleration at this end
                                              : pb.AddSecondOrderCone(std::move(cone));
          limit_rows.push_back({handle, amax_user - amax, amax_user});
        } else {
          std::vector<Affine> acc(3);
          for (int axis = 0; axis < 3; ++axis) {
            acc[axis] = AddA(acc[axis], v, k, ds, cell.a_ends(axis, end));
            if (cell.b_ends(axis, end) != 0) acc[axis].Add(v.b + k, cell.b_ends(axis, end));
          }
          for (int axis = 0; axis < 3; ++axis) {
            Affine slack;
            if (fixed) {
              slack.Plus(cell.alpha_axis[axis] * a_bound / 8);
            } else if (cell.alpha_axis[axis] > 0) {
              slack.Add(u, cell.alpha_axis[axis] / 8);
            }
            if (cell.beta_axis[axis] > 0) slack.Add(v.b + k, cell.beta_axis[axis] / 8);
            limit_rows.push_back({pb.AddLessEqual(acc[axis] + slack + Affine::Constant(-amax)), amax_user - amax, amax_user});
            limit_rows.push_back({pb.AddLessEqual(-acc[axis] + slack + Affine::Constant(-amax)), amax_user - amax, amax_user});
          }
        }
      }
      speed2[k] = std::max(speed2[k], cell_speed2);
      speed2[k + 1] = std::max(speed2[k + 1], cell_speed2);
      if (lambda_bounded) mid_accel.push_back(MidAcceleration(Sample(pieces[i], s0 + 0.5 * ds), v, k, ds));
    }
    // b at both ends of each cell (b is linear in between) within the
    // speed bound of the cells either side: one row per grid point. A b
    // fixed by a boundary velocity keeps the user's limit (no residual to
    // cover: the velocity is the caller's).
    for (int k = 0; k <= K; ++k) {
      if (speed2[k] > 0) {
        const double limit = fixed_b(i, k) >= 0 ? vmax * vmax : vmax2;
        limit_rows.push_back({pb.AddLessEqual(Affine::Variable(v.b + k, speed2[k]).Plus(-limit)), vmax * vmax - limit, vmax * vmax});
      }
    }
    for (int k = 0; k <= K; ++k) {
      // A boundary b fixed to beta makes c <= sqrt(beta) tight at the optimum;
      // writing c = sqrt(beta) instead of the cone keeps a strictly feasible
      // point (for beta = 0 the cone would be pinned to its apex).
      const double b_fixed = fixed_b(i, k);
      if (b_fixed >= 0) {
        pb.AddEquality(Affine::Variable(v.c + k).Plus(-std::sqrt(b_fixed)));
        continue;
      }
      pb.AddSecondOrderCone(solver::Exprs(Affine::Variable(v.b + k).Plus(1), Affine::Variable(v.b + k).Plus(-1),
                                          Affine::Variable(v.c + k, 2)));                      // eq. 6.36
    }
    if (i + 1 < m) {
      // Velocity continuity across pieces (eq. 6.44) for f_i(s) = p_i(T_i s).
      const double t0 = pieces[i].duration_s, t1 = pieces[i + 1].duration_s;
      pb.AddEquality(Affine::Variable(v.b + K, t0 * t0).Add(vars[i + 1].b, -t1 * t1));
    }
  }
  // Acceleration changes between consecutive cells and at the ends (eq. 6.45-6.50).
  if (lambda_bounded) {
    const double lam = o.lambda_a_mps2;
    const auto bound = [&](const Affine& e) {
      pb.AddLessEqual(e + Affine::Constant(-lam));
      pb.AddLessEqual(-e + Affine::Constant(-lam));
    };
    for (std::size_t c = 0; c + 1 < mid_accel.size(); ++c) {
      for (int axis = 0; axis < 3; ++axis) bound(mid_accel[c + 1][axis] - mid_accel[c][axis]);
    }
    for (int axis = 0; axis < 3; ++axis) {
      bound(mid_accel.front()[axis] + Affine::Constant(-o.start_acceleration_mps2[axis]));
      bound(mid_accel.back()[axis] + Affine::Constant(-o.goal_acceleration_mps2[axis]));
    }
  }
  if (b_start >= 0) pb.AddEquality(Affine::Variable(vars.front().b).Plus(-b_start));
  if (b_goal >= 0) pb.AddEquality(Affine::Variable(vars.back().b + K).Plus(-b_goal));
  // Smoothness (eq. 6.38-6.39): t >= sum a^2, objective rho ds t.
  if (o.rho > 0) {
    const int t = pb.AddVariable();
    pb.AddLinearCost(t, o.rho * ds);
    std::vector<Affine> cone = {Affine::Variable(t), Affine::Constant(0.5)};
    for (const auto& v : vars) {
      for (int k = 0; k < K; ++k) cone.push_back(AddA(Affine(), v, k, ds, 1.0));
    }
    pb.AddRotatedCone(std::move(cone));
  }

  ALOFT_ASSIGN_OR_RETURN(const solver::ConicProblem problem, pb.Build());
  const auto answered = [](const solver::ConicSummary& s) {
    return s.status == solver::ConicStatus::kSolved || s.status == solver::ConicStatus::kSolvedInaccurate;
  };
  // The profile the answer x stands for, with its equalities made exact
  // (the solver meets them only to its tolerance): the same speed on both
  // sides of each joint (eq. 6.44, the mean of the two) and the caller's
  // boundary b (sqrt(b) turns a residual of 1e-8 into a speed of 1e-4);
  // b >= 0, and u >= |a_k| so that the cell bounds it enters hold. Returns
  // it with its largest excess over the caller's limits.
  const auto profile_of = [&](Eigen::VectorXd x) {
    for (int i = 0; i < m; ++i) {
      for (int k = 0; k <= K; ++k) x[vars[i].b + k] = std::max(0.0, x[vars[i].b + k]);
    }
    for (int i = 0; i + 1 < m; ++i) {
      const double t0 = pieces[i].duration_s, t1 = pieces[i + 1].duration_s;
      const double speed2 = 0.5 * (x[vars[i].b + K] * t0 * t0 + x[vars[i + 1].b] * t1 * t1);
      x[vars[i].b + K] = speed2 / (t0 * t0);
      x[vars[i + 1].b] = speed2 / (t1 * t1);
    }
    if (b_start >= 0) x[vars.front().b] = b_start;
    if (b_goal >= 0) x[vars.back().b + K] = b_goal;
    for (const BoundVar& u : bound_vars) {
      const int b = vars[static_cast<std::size_t>(u.piece)].b + u.k;
      x[u.u] = std::max(x[u.u], std::abs(x[b + 1] - x[b]) / (2 * ds));
    }
    double excess = -kInf;
    for (const LimitRow& r : limit_rows) excess = std::max(excess, (pb.Violation(r.handle, x) - r.margin) / r.limit);
    return std::pair<Eigen::VectorXd, double>(std::move(x), excess);
  };
  if (stop.ShouldStop()) return stopped("before the solver's set-up");
  solver::ConicSolver conic(o.solver);
  if (absl::Status s = conic.Setup(problem); !s.ok()) {
    if (s.code() == absl::StatusCode::kDeadlineExceeded || s.code() == absl::StatusCode::kCancelled) {
      return stopped("during the solver's set-up");
    }
    return s;
  }
  const solver::ConicSolution solution = conic.Solve();
  TimeOptimalResult result;
  result.solver = solution.summary;
  if (!answered(solution.summary)) return result;
  auto [x, excess] = profile_of(solution.x);
  if (excess > 0) {
    // The same program at a tenth of the tolerance, on the same symbolic
    // analysis.
    conic.mutable_options().eps_abs /= 10;
    conic.mutable_options().eps_rel /= 10;
    const solver::ConicSolution again = conic.Solve();
    if (answered(again.summary)) {
      auto [x2, excess2] = profile_of(again.x);
      if (excess2 < excess) {
        const std::string why = absl::StrFormat("re-solved at a tenth of the tolerance: the first answer exceeded the limits by %.2g", excess);
        result.solver = again.summary;
        result.solver.message = result.solver.message.empty() ? why : result.solver.message + "; " + why;
        x = std::move(x2);
        excess = excess2;
      }
    }
  }
  result.limit_excess = excess;

  std::vector<Eigen::VectorXd> b(static_cast<std::size_t>(m));
  for (int i = 0; i < m; ++i) b[i] = x.segment(vars[i].b, K + 1);
  const int iterations = result.solver.iterations;
  time_grid::ComposeProfile(curve, grid, stop, b, &result);
  if (result.solver.status == solver::ConicStatus::kStopped) result.solver.iterations = iterations;
  return result;
}

}  // namespace time_grid

}  // namespace aloft
