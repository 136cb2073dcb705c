#include "planners/optimize/time_optimal.h"

#include <cmath>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/solver/problem_builder.h"
#include "planners/trajectory/bernstein.h"

namespace aloft {

namespace {

using solver::Affine;
using solver::ProblemBuilder;

// Grid variables of one piece.
struct PieceVars {
  int b = 0, a = 0, c = 0, d = 0;  // first index of each block
};

// f'(s), f''(s) of piece i on s in [0, 1]: f(s) = p(T s).
struct CurveSample {
  Vec3 d1, d2;
};
CurveSample Sample(const PolynomialPiece& p, double s) {
  const double t = p.duration_s;
  return {t * p.Evaluate(t * s, 1), t * t * p.Evaluate(t * s, 2)};
}

// Bernstein coefficients, over one cell [s0, s0 + ds] of piece p, of the
// polynomials (in sigma in [0, 1]) that multiply a_k and b_k in the
// acceleration and in the squared speed.
struct CellBasis {
  Eigen::MatrixXd accel_a, accel_b;            // 3 x (D+1): f' + 2 ds sigma f'', and f''
  Eigen::MatrixXd speed2_b, speed2_a;          // 1 x (E+1): |f'|^2, and 2 ds sigma |f'|^2
  Eigen::MatrixXd axis_speed2_b, axis_speed2_a;  // 3 x (E+1): the same per axis
};

// Coefficients in sigma of q(alpha + beta sigma).
Eigen::VectorXd ComposeLinear(const Eigen::VectorXd& q, double alpha, double beta) {
  const Eigen::VectorXd full = ComposeWithQuadratic(q, alpha, beta, 0.0);
  return full.head(q.size());
}

Eigen::VectorXd Multiply(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  Eigen::VectorXd r = Eigen::VectorXd::Zero(a.size() + b.size() - 1);
  for (Eigen::Index i = 0; i < a.size(); ++i) r.segment(i, b.size()) += a[i] * b;
  return r;
}

// Rows of monomial coefficients (padded to a common degree) to Bernstein.
// Coefficients below 1e-12 of their row's largest are rounding residue (near
// a rest end f' ~ s^3) and would only add near-empty constraint rows: they
// are set to zero.
Eigen::MatrixXd Bernstein(const std::vector<Eigen::VectorXd>& rows) {
  Eigen::Index n = 1;
  for (const auto& r : rows) n = std::max(n, r.size());
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(rows.size()), n);
  for (std::size_t i = 0; i < rows.size(); ++i) m.row(static_cast<Eigen::Index>(i)).head(rows[i].size()) = rows[i].transpose();
  Eigen::MatrixXd b = MonomialToBernstein(m);
  for (Eigen::Index i = 0; i < b.rows(); ++i) {
    const double scale = b.row(i).cwiseAbs().maxCoeff();
    for (Eigen::Index j = 0; j < b.cols(); ++j) {
      if (std::abs(b(i, j)) < 1e-12 * scale) b(i, j) = 0.0;
    }
  }
  return b;
}

CellBasis CellBernstein(const PolynomialPiece& p, double s0, double ds) {
  const double T = p.duration_s;
  const CoeffMatrix d1 = p.DerivativeCoeffs(1), d2 = p.DerivativeCoeffs(2);
  std::vector<Eigen::VectorXd> ga, gb, speed_axis_b, speed_axis_a;
  Eigen::VectorXd speed_b = Eigen::VectorXd::Zero(1);
  const Eigen::Vector2d sigma_times(0.0, 2.0 * ds);  // 2 ds sigma
  for (int axis = 0; axis < 3; ++axis) {
    // f'(s) = T p'(T s), f''(s) = T^2 p''(T s), s = s0 + ds sigma.
    const Eigen::VectorXd f1 = T * ComposeLinear(d1.row(axis).transpose(), T * s0, T * ds);
    const Eigen::VectorXd f2 = T * T * ComposeLinear(d2.row(axis).transpose(), T * s0, T * ds);
    Eigen::VectorXd a_coeff = Multiply(f2, sigma_times);
    a_coeff.head(f1.size()) += f1;
    ga.push_back(a_coeff);
    gb.push_back(f2);
    const Eigen::VectorXd sq = Multiply(f1, f1);
    speed_axis_b.push_back(sq);
    speed_axis_a.push_back(Multiply(sq, sigma_times));
    if (speed_b.size() < sq.size()) {
      Eigen::VectorXd grown = Eigen::VectorXd::Zero(sq.size());
      grown.head(speed_b.size()) = speed_b;
      speed_b = grown;
    }
    speed_b.head(sq.size()) += sq;
  }
  CellBasis c;
  std::vector<Eigen::VectorXd> accel_rows = ga;  // one common degree for both factors
  accel_rows.insert(accel_rows.end(), gb.begin(), gb.end());
  const Eigen::MatrixXd both = Bernstein(accel_rows);
  c.accel_a = both.topRows(3);
  c.accel_b = both.bottomRows(3);
  std::vector<Eigen::VectorXd> speed_rows = {speed_b, Multiply(speed_b, sigma_times)};
  const Eigen::MatrixXd sp = Bernstein(speed_rows);
  c.speed2_b = sp.row(0);
  c.speed2_a = sp.row(1);
  std::vector<Eigen::VectorXd> axis_rows = speed_axis_b;
  axis_rows.insert(axis_rows.end(), speed_axis_a.begin(), speed_axis_a.end());
  const Eigen::MatrixXd ax = Bernstein(axis_rows);
  c.axis_speed2_b = ax.topRows(3);
  c.axis_speed2_a = ax.bottomRows(3);
  return c;
}

// f'(s) a + f''(s) b(s) per axis, with b(s) = w0 b_k + w1 b_k+1.
std::vector<Affine> Acceleration(const CurveSample& f, int a_var, int b0, int b1, double w0, double w1) {
  std::vector<Affine> out;
  for (int axis = 0; axis < 3; ++axis) {
    Affine e;
    if (f.d1[axis] != 0) e.Add(a_var, f.d1[axis]);
    if (f.d2[axis] != 0) {
      if (w0 != 0) e.Add(b0, f.d2[axis] * w0);
      if (w1 != 0) e.Add(b1, f.d2[axis] * w1);
    }
    out.push_back(e);
  }
  return out;
}

// b at the boundary from a velocity that must lie along the tangent f'.
// Returns -1 when b is free (the curve is at rest there and so is v).
absl::StatusOr<double> BoundaryB(const char* what, const Vec3& v, const Vec3& tangent) {
  const double t2 = tangent.squaredNorm();
  if (t2 < 1e-18) {
    if (v.norm() > 1e-9) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s velocity (%g, %g, %g) is impossible: the curve has zero tangent there", what, v.x(), v.y(), v.z()));
    }
    return -1.0;
  }
  const double sigma = v.dot(tangent) / t2;  // v = sigma f', sigma = sqrt(b)
  if (sigma < -1e-12 || (v - sigma * tangent).norm() > 1e-6 * (1 + v.norm())) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s velocity (%g, %g, %g) does not point along the curve's tangent (%g, %g, %g)", what, v.x(),
        v.y(), v.z(), tangent.x(), tangent.y(), tangent.z()));
  }
  return std::max(sigma, 0.0) * std::max(sigma, 0.0);
}

}  // namespace

Eigen::VectorXd ComposeWithQuadratic(const Eigen::VectorXd& p, double alpha, double beta, double gamma) {
  // Horner: r = (((c_n) u + c_n-1) u + ...) with u = alpha + beta t + gamma t^2.
  const Eigen::Index n = p.size() - 1;
  Eigen::VectorXd r = Eigen::VectorXd::Zero(2 * n + 1);
  r[0] = p[n];
  Eigen::Index deg = 0;
  for (Eigen::Index j = n - 1; j >= 0; --j) {
    Eigen::VectorXd next = Eigen::VectorXd::Zero(2 * n + 1);
    for (Eigen::Index k = 0; k <= deg; ++k) {
      next[k] += alpha * r[k];
      next[k + 1] += beta * r[k];
      next[k + 2] += gamma * r[k];
    }
    next[0] += p[j];
    r = next;
    deg += 2;
  }
  return r;
}

absl::StatusOr<TimeOptimalResult> OptimizeTime(const PiecewisePolynomial& curve,
                                               const TimeOptimalOptions& o) {
  ALOFT_RETURN_IF_ERROR(curve.Validate());
  ALOFT_RETURN_IF_ERROR(ValidateLimits(o.limits));
  ALOFT_RETURN_IF_ERROR(CheckFinite("start_velocity_mps", o.start_velocity_mps));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal_velocity_mps", o.goal_velocity_mps));
  ALOFT_RETURN_IF_ERROR(CheckFinite("start_acceleration_mps2", o.start_acceleration_mps2));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal_acceleration_mps2", o.goal_acceleration_mps2));
  if (!(o.rho >= 0 && std::isfinite(o.rho))) return absl::InvalidArgumentError("rho must be finite and >= 0");
  if (!(o.lambda_a_mps2 > 0)) return absl::InvalidArgumentError("lambda_a_mps2 must be > 0 (infinity: off)");
  int K = o.cells_per_piece;
  if (o.cell_ds > 0) K = static_cast<int>(std::ceil(1.0 / o.cell_ds));
  if (K < 1 || K > 10000) return absl::InvalidArgumentError(absl::StrFormat("cells per piece must be in [1, 10000], got %d", K));
  const double vmax = o.limits.max_speed_mps, amax = o.limits.max_acceleration_mps2;
  const bool norm = o.limit_kind == TimeOptimalOptions::LimitKind::kNorm;
  for (const auto& [what, v] : {std::pair<const char*, Vec3>{"start", o.start_velocity_mps}, {"goal", o.goal_velocity_mps}}) {
    const double speed = norm ? v.norm() : v.cwiseAbs().maxCoeff();
    if (speed > vmax * (1 + 1e-9)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s speed %.4f m/s exceeds the limit %.4f m/s", what, speed, vmax));
    }
  }
  const auto& pieces = curve.pieces();
  const int m = static_cast<int>(pieces.size());
  const double ds = 1.0 / K;

  // Boundary speeds, exact (eq. 6.47-6.48).
  ALOFT_ASSIGN_OR_RETURN(const double b_start, BoundaryB("start", o.start_velocity_mps, Sample(pieces.front(), 0).d1));
  ALOFT_ASSIGN_OR_RETURN(const double b_goal, BoundaryB("goal", o.goal_velocity_mps, Sample(pieces.back(), 1).d1));

  ProblemBuilder pb;
  std::vector<PieceVars> vars(m);
  for (auto& v : vars) {
    v.b = pb.AddVariables(K + 1);
    v.a = pb.AddVariables(K);
    v.c = pb.AddVariables(K + 1);
    v.d = pb.AddVariables(K);
  }
  const auto add_accel_limit = [&](const std::vector<Affine>& acc) {
    if (norm) {
      pb.AddSecondOrderCone({Affine::Constant(amax), acc[0], acc[1], acc[2]});
    } else {
      for (const Affine& e : acc) {
        if (e.terms.empty()) continue;
        pb.AddLessEqual(e + Affine::Constant(-amax));
        pb.AddLessEqual(-e + Affine::Constant(-amax));
      }
    }
  };
  std::vector<std::vector<Affine>> mid_accel;  // representative acceleration per cell, in order
  for (int i = 0; i < m; ++i) {
    const PieceVars& v = vars[i];
    for (int k = 0; k < K; ++k) {
      pb.AddLinearCost(v.d + k, 2 * ds);                                                       // eq. 6.37
      pb.AddEquality(Affine::Variable(v.b + k + 1).Add(v.b + k, -1).Add(v.a + k, -2 * ds));    // eq. 6.27
      pb.AddRotatedCone({Affine::Variable(v.d + k), Affine::Variable(v.c + k).Add(v.c + k + 1, 1),
                         Affine::Constant(std::sqrt(2.0))});                                    // eq. 6.34
      // Acceleration (eq. 6.45) and speed (eq. 6.42) over the whole cell,
      // certified: with sigma in [0, 1] and b(s) = b_k + 2 a_k (s - s_k),
      //   acceleration = sum_j B_j(sigma) (Ga_j a_k + Gb_j b_k),
      //   |f'|^2 b     = sum_j B_j(sigma) (Hb_j b_k + Ha_j a_k),
      // with fixed Bernstein coefficients. Bounding every control point bounds
      // the cell (convex hull), so the limits hold between grid points too.
      const double s0 = k * ds;
      const CellBasis basis = CellBernstein(pieces[i], s0, ds);
      for (Eigen::Index j = 0; j < basis.accel_a.cols(); ++j) {
        // Equal neighbouring control points (low-degree curves) add nothing.
        if (j > 0 && basis.accel_a.col(j).isApprox(basis.accel_a.col(j - 1), 1e-14) &&
            basis.accel_b.col(j).isApprox(basis.accel_b.col(j - 1), 1e-14)) {
          continue;
        }
        std::vector<Affine> acc(3);
        for (int axis = 0; axis < 3; ++axis) {
          if (basis.accel_a(axis, j) != 0) acc[axis].Add(v.a + k, basis.accel_a(axis, j));
          if (basis.accel_b(axis, j) != 0) acc[axis].Add(v.b + k, basis.accel_b(axis, j));
        }
        add_accel_limit(acc);
      }
      for (int row = 0; row < (norm ? 1 : 3); ++row) {
        const Eigen::MatrixXd& hb = norm ? basis.speed2_b : basis.axis_speed2_b;
        const Eigen::MatrixXd& ha = norm ? basis.speed2_a : basis.axis_speed2_a;
        for (Eigen::Index j = 0; j < hb.cols(); ++j) {
          if (hb(row, j) == 0 && ha(row, j) == 0) continue;
          if (j > 0 && hb(row, j) == hb(row, j - 1) && ha(row, j) == ha(row, j - 1)) continue;
          pb.AddLessEqual(Affine{{{v.b + k, hb(row, j)}, {v.a + k, ha(row, j)}}, -vmax * vmax});
        }
      }
      mid_accel.push_back(Acceleration(Sample(pieces[i], s0 + 0.5 * ds), v.a + k, v.b + k, v.b + k + 1, 0.5, 0.5));
    }
    for (int k = 0; k <= K; ++k) {
      // A boundary b fixed to beta makes c <= sqrt(beta) tight at the optimum;
      // writing c = sqrt(beta) instead of the cone keeps a strictly feasible
      // point (for beta = 0 the cone would be pinned to its apex).
      const double fixed_b = (i == 0 && k == 0) ? b_start : (i == m - 1 && k == K) ? b_goal : -1.0;
      if (fixed_b >= 0) {
        pb.AddEquality(Affine::Variable(v.c + k).Plus(-std::sqrt(fixed_b)));
        continue;
      }
      pb.AddSecondOrderCone({Affine::Variable(v.b + k).Plus(1), Affine::Variable(v.b + k).Plus(-1),
                             Affine::Variable(v.c + k, 2)});                                    // eq. 6.36
    }
    if (i + 1 < m) {
      // Velocity continuity across pieces (eq. 6.44) for f_i(s) = p_i(T_i s).
      const double t0 = pieces[i].duration_s, t1 = pieces[i + 1].duration_s;
      pb.AddEquality(Affine::Variable(v.b + K, t0 * t0).Add(vars[i + 1].b, -t1 * t1));
    }
  }
  // Acceleration changes between consecutive cells and at the ends (eq. 6.45-6.50).
  if (std::isfinite(o.lambda_a_mps2)) {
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
      for (int k = 0; k < K; ++k) cone.push_back(Affine::Variable(v.a + k));
    }
    pb.AddRotatedCone(cone);
  }

  ALOFT_ASSIGN_OR_RETURN(const solver::ConicProblem problem, pb.Build());
  const auto solution = solver::SolveConic(problem, o.solver);
  if (!solution.ok()) return solution.status();
  TimeOptimalResult result;
  result.solver = solution->summary;
  if (solution->summary.status != solver::ConicStatus::kSolved &&
      solution->summary.status != solver::ConicStatus::kSolvedInaccurate) {
    return result;
  }

  // The profile: sdot from b, cell times by constant sddot (exact: the mean
  // speed of a cell is the mean of its end speeds), and the consistent sddot.
  std::vector<PolynomialPiece> out;
  out.reserve(static_cast<std::size_t>(m * K));
  for (int i = 0; i < m; ++i) {
    const PolynomialPiece& p = pieces[i];
    const double T = p.duration_s;
    for (int k = 0; k < K; ++k) {
      const double sd0 = std::sqrt(std::max(0.0, solution->x[vars[i].b + k]));
      const double sd1 = std::sqrt(std::max(0.0, solution->x[vars[i].b + k + 1]));
      if (sd0 + sd1 <= 1e-12) {
        result.solver.message = absl::StrFormat("piece %d cell %d has zero speed at both ends", i, k);
        return result;
      }
      const double dt = 2 * ds / (sd0 + sd1);
      const double sdd = (sd1 - sd0) / dt;
      TimeOptimalCell cell{i, k * ds, sd0, sdd, dt};
      result.profile.push_back(cell);
      result.total_time_s += dt;
      // p(T (s0 + sd0 t + sdd t^2 / 2)).
      PolynomialPiece q;
      q.duration_s = dt;
      q.coeffs = CoeffMatrix(3, 2 * p.degree() + 1);
      for (int axis = 0; axis < 3; ++axis) {
        q.coeffs.row(axis) =
            ComposeWithQuadratic(p.coeffs.row(axis).transpose(), T * cell.s0, T * sd0, 0.5 * T * sdd).transpose();
      }
      out.push_back(std::move(q));
    }
  }
  result.trajectory = PiecewisePolynomial(std::move(out));
  result.solved = true;
  return result;
}

}  // namespace aloft
