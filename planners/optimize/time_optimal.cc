#include "planners/optimize/time_optimal.h"

#include <cmath>
#include <limits>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/solver/problem_builder.h"
#include "planners/trajectory/bernstein.h"

namespace aloft {

namespace {

using solver::Affine;
using solver::ProblemBuilder;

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

// f'(s), f''(s) of piece i on s in [0, 1]: f(s) = p(T s).
struct CurveSample {
  Vec3 d1, d2;
};
CurveSample Sample(const PolynomialPiece& p, double s) {
  const double t = p.duration_s;
  return {t * p.Evaluate(t * s, 1), t * t * p.Evaluate(t * s, 2)};
}

// Over one cell [s0, s0 + ds] of a piece, with sigma in [0, 1] and
// b(s) = b_k + 2 a_k (s - s0), the acceleration is
//   A(sigma) = f'(s) a_k + f''(s) b(s) = g_a(sigma) a_k + g_b(sigma) b_k,
//   g_a = f' + 2 ds sigma f'',  g_b = f'',
// and the squared speed |f'(s)|^2 b(s). The limits are certified over the
// whole cell, not only at the grid points, by two bounds:
//  - speed: |f'|^2 b <= M max(b_k, b_k+1), M the largest Bernstein
//    coefficient of |f'|^2 on the cell (convex hull), since b is linear;
//  - acceleration: A deviates from the chord between its end values by at
//    most sigma (1 - sigma) / 2 max |A''| <= (alpha |a_k| + beta b_k) / 8
//    (Green's function of the second derivative; b_k >= 0), with alpha and
//    beta the largest Bernstein coefficients of |g_a''| and |g_b''|, so
//    |A(0)|, |A(1)| <= a_max - (alpha |a_k| + beta b_k) / 8 bounds the cell.
// The tightening is O(ds^2) of the curve's higher derivatives; the thesis
// constrains the grid points only, and lets the limits be exceeded between
// them.
struct CellBounds {
  Eigen::Matrix<double, 3, 2> a_ends, b_ends;  // g_a, g_b at sigma = 0 and 1
  // Bounds on |g_a''|, |g_b''|: per axis, and of the Euclidean norm.
  Vec3 alpha_axis = Vec3::Zero(), beta_axis = Vec3::Zero();
  double alpha_norm = 0.0, beta_norm = 0.0;
  // Bounds on |f'|^2 over the cell: per axis, and of the Euclidean norm.
  Vec3 speed2_axis = Vec3::Zero();
  double speed2_norm = 0.0;
};

constexpr double kInf = std::numeric_limits<double>::infinity();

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

// r(t) = p(alpha + beta t + gamma t^2), coefficients lowest first, r of
// size 2 deg(p) + 1, or deg(p) + 1 when gamma = 0 (a linear map). Horner in
// place: r <- r u + p_j, where multiplying by u = alpha + beta t + gamma t^2
// runs from the highest coefficient down so that each r_k is read before
// it is overwritten.
template <typename In, typename Out>
void ComposeInto(const In& p, double alpha, double beta, double gamma, Out&& r) {
  const Eigen::Index n = p.size() - 1;
  const Eigen::Index step = gamma != 0 ? 2 : 1;  // the degree u adds
  r.setZero();
  r[0] = p[n];
  Eigen::Index deg = 0;
  for (Eigen::Index j = n - 1; j >= 0; --j) {
    for (Eigen::Index k = deg; k >= 0; --k) {
      const double v = r[k];
      r[k] = alpha * v;
      r[k + 1] += beta * v;
      if (step == 2) r[k + 2] += gamma * v;
    }
    r[0] += p[j];
    deg += step;
  }
}

// CellBounds of every cell of one piece. The piece's derivative
// polynomials, the monomial-to-Bernstein matrices and the work space are
// shared by its cells, so a cell costs a few small products and no
// allocation.
class CellBounder {
 public:
  explicit CellBounder(const PolynomialPiece& p)
      : T_(p.duration_s), d1_(p.DerivativeCoeffs(1)), d2_(p.DerivativeCoeffs(2)) {
    const int n1 = static_cast<int>(d1_.cols()), n2 = static_cast<int>(d2_.cols());
    f1_.resize(3, n1);
    f2_.resize(3, n2);
    ga_.resize(3, std::max(n1, n2 + 1));
    ga2_.resize(3, std::max<Eigen::Index>(ga_.cols() - 2, 1));
    gb2_.resize(3, std::max(n2 - 2, 1));
    v2_.resize(3, 2 * n1 - 1);
    to_bernstein_a_ = MonomialToBernsteinMatrix(static_cast<int>(ga2_.cols()) - 1);
    to_bernstein_b_ = MonomialToBernsteinMatrix(static_cast<int>(gb2_.cols()) - 1);
    to_bernstein_v_ = MonomialToBernsteinMatrix(static_cast<int>(v2_.cols()) - 1);
  }

  CellBounds Of(double s0, double ds) {
    CellBounds c;
    for (int axis = 0; axis < 3; ++axis) {
      // f'(s) = T p'(T s), f''(s) = T^2 p''(T s), s = s0 + ds sigma.
      ComposeInto(d1_.row(axis), T_ * s0, T_ * ds, 0.0, f1_.row(axis));
      ComposeInto(d2_.row(axis), T_ * s0, T_ * ds, 0.0, f2_.row(axis));
    }
    f1_ *= T_;
    f2_ *= T_ * T_;
    // g_a = f' + 2 ds sigma f''.
    ga_.setZero();
    ga_.leftCols(f1_.cols()) = f1_;
    ga_.middleCols(1, f2_.cols()) += (2.0 * ds) * f2_;
    c.a_ends.col(0) = ga_.col(0);
    c.a_ends.col(1) = ga_.rowwise().sum();  // the value at sigma = 1
    c.b_ends.col(0) = f2_.col(0);
    c.b_ends.col(1) = f2_.rowwise().sum();
    SecondDerivative(ga_, &ga2_);
    SecondDerivative(f2_, &gb2_);
    v2_.setZero();
    for (Eigen::Index i = 0; i < f1_.cols(); ++i) {
      for (Eigen::Index j = 0; j < f1_.cols(); ++j) v2_.col(i + j) += f1_.col(i).cwiseProduct(f1_.col(j));
    }
    // Control points (columns) of the three curves.
    a2_.noalias() = ga2_ * to_bernstein_a_.transpose();
    b2_.noalias() = gb2_ * to_bernstein_b_.transpose();
    v2b_.noalias() = v2_ * to_bernstein_v_.transpose();
    for (int axis = 0; axis < 3; ++axis) {
      c.alpha_axis[axis] = a2_.row(axis).cwiseAbs().maxCoeff();
      c.beta_axis[axis] = b2_.row(axis).cwiseAbs().maxCoeff();
      c.speed2_axis[axis] = v2b_.row(axis).maxCoeff();
    }
    c.alpha_norm = a2_.colwise().norm().maxCoeff();
    c.beta_norm = b2_.colwise().norm().maxCoeff();
    c.speed2_norm = v2b_.colwise().sum().maxCoeff();
    return c;
  }

 private:
  // Second derivative in sigma, per row (0 for a polynomial of degree < 2).
  static void SecondDerivative(const Eigen::MatrixXd& p, Eigen::MatrixXd* out) {
    out->setZero();
    for (Eigen::Index i = 0; i + 2 < p.cols(); ++i) out->col(i) = static_cast<double>((i + 2) * (i + 1)) * p.col(i + 2);
  }

  double T_;
  CoeffMatrix d1_, d2_;
  Eigen::MatrixXd to_bernstein_a_, to_bernstein_b_, to_bernstein_v_;
  Eigen::MatrixXd f1_, f2_, ga_, ga2_, gb2_, v2_, a2_, b2_, v2b_;
};

// R = [r11 r12; 0 r22] with [g_a g_b] = Q R, Q orthonormal (3x2): for all
// y, |g_a y_0 + g_b y_1| = |R y|. Gram-Schmidt on two columns; r11 = 0
// where the tangent vanishes (then r12 = 0 and r22 = |g_b|).
struct PlaneTriangle {
  double r11 = 0.0, r12 = 0.0, r22 = 0.0;
};
PlaneTriangle Triangle(const Vec3& ga, const Vec3& gb) {
  PlaneTriangle r;
  r.r11 = ga.norm();
  if (r.r11 == 0) {
    r.r22 = gb.norm();
    return r;
  }
  const Vec3 q1 = ga / r.r11;
  r.r12 = q1.dot(gb);
  r.r22 = (gb - r.r12 * q1).norm();
  return r;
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
  const double vmax = o.limits.max_speed_mps;
  const bool norm = o.limit_kind == TimeOptimalOptions::LimitKind::kNorm;
  for (const auto& [what, v] : {std::pair<const char*, Vec3>{"start", o.start_velocity_mps}, {"goal", o.goal_velocity_mps}}) {
    const double speed = norm ? v.norm() : v.cwiseAbs().maxCoeff();
    if (speed > vmax * (1 + 1e-9)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s speed %.4f m/s exceeds the limit %.4f m/s", what, speed, vmax));
    }
  }
  const double margin = kResidualMargin * std::max(o.solver.eps_abs, o.solver.eps_rel);
  const double amax = o.limits.max_acceleration_mps2 * (1 - margin);
  const double vmax2 = vmax * vmax * (1 - margin);
  const auto& pieces = curve.pieces();
  const int m = static_cast<int>(pieces.size());
  const double ds = 1.0 / K;

  // Boundary speeds, exact (eq. 6.47-6.48).
  ALOFT_ASSIGN_OR_RETURN(const double b_start, BoundaryB("start", o.start_velocity_mps, Sample(pieces.front(), 0).d1));
  ALOFT_ASSIGN_OR_RETURN(const double b_goal, BoundaryB("goal", o.goal_velocity_mps, Sample(pieces.back(), 1).d1));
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

  // The profile: sdot from b, cell times by constant sddot (exact: the mean
  // speed of a cell is the mean of its end speeds), and the consistent sddot.
  std::vector<PolynomialPiece> out;
  out.reserve(static_cast<std::size_t>(m * K));
  for (int i = 0; i < m; ++i) {
    if (stop.ShouldStop()) {
      TimeOptimalResult r = stopped("while the profile was composed");
      r.solver.iterations = result.solver.iterations;
      return r;
    }
    const PolynomialPiece& p = pieces[i];
    const double T = p.duration_s;
    for (int k = 0; k < K; ++k) {
      const double sd0 = std::sqrt(x[vars[i].b + k]);
      const double sd1 = std::sqrt(x[vars[i].b + k + 1]);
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
        ComposeInto(p.coeffs.row(axis), T * cell.s0, T * sd0, 0.5 * T * sdd, q.coeffs.row(axis));
      }
      out.push_back(std::move(q));
    }
  }
  result.trajectory = PiecewisePolynomial(std::move(out));
  result.solved = true;
  return result;
}

}  // namespace aloft
