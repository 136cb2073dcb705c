#include "planners/optimize/time_grid.h"

#include <cmath>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/trajectory/bernstein.h"

namespace aloft::time_grid {

namespace {

// Second derivative in sigma, per row (0 for a polynomial of degree < 2).
void SecondDerivative(const Eigen::MatrixXd& p, Eigen::MatrixXd* out) {
  out->setZero();
  for (Eigen::Index i = 0; i + 2 < p.cols(); ++i) out->col(i) = static_cast<double>((i + 2) * (i + 1)) * p.col(i + 2);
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

CurveSample Sample(const PolynomialPiece& p, double s) {
  const double t = p.duration_s;
  return {t * p.Evaluate(t * s, 1), t * t * p.Evaluate(t * s, 2)};
}

CellBounder::CellBounder(const PolynomialPiece& p)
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

CellBounds CellBounder::Of(double s0, double ds) {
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


absl::StatusOr<Grid> MakeGrid(const PiecewisePolynomial& curve, const TimeOptimalOptions& o) {
  ALOFT_RETURN_IF_ERROR(curve.Validate());
  ALOFT_RETURN_IF_ERROR(ValidateLimits(o.limits));
  ALOFT_RETURN_IF_ERROR(CheckFinite("start_velocity_mps", o.start_velocity_mps));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal_velocity_mps", o.goal_velocity_mps));
  ALOFT_RETURN_IF_ERROR(CheckFinite("start_acceleration_mps2", o.start_acceleration_mps2));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal_acceleration_mps2", o.goal_acceleration_mps2));
  if (!(o.rho >= 0 && std::isfinite(o.rho))) return absl::InvalidArgumentError("rho must be finite and >= 0");
  if (!(o.lambda_a_mps2 > 0)) return absl::InvalidArgumentError("lambda_a_mps2 must be > 0 (infinity: off)");
  Grid g;
  g.cells_per_piece = o.cells_per_piece;
  if (o.cell_ds > 0) g.cells_per_piece = static_cast<int>(std::ceil(1.0 / o.cell_ds));
  if (g.cells_per_piece < 1 || g.cells_per_piece > 10000) {
    return absl::InvalidArgumentError(
        absl::StrFormat("cells per piece must be in [1, 10000], got %d", g.cells_per_piece));
  }
  g.ds = 1.0 / g.cells_per_piece;
  g.norm = o.limit_kind == TimeOptimalOptions::LimitKind::kNorm;
  const double vmax = o.limits.max_speed_mps;
  for (const auto& [what, v] : {std::pair<const char*, Vec3>{"start", o.start_velocity_mps}, {"goal", o.goal_velocity_mps}}) {
    const double speed = g.norm ? v.norm() : v.cwiseAbs().maxCoeff();
    if (speed > vmax * (1 + 1e-9)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s speed %.4f m/s exceeds the limit %.4f m/s", what, speed, vmax));
    }
  }
  // Boundary speeds, exact (eq. 6.47-6.48).
  ALOFT_ASSIGN_OR_RETURN(g.b_start, BoundaryB("start", o.start_velocity_mps, Sample(curve.pieces().front(), 0).d1));
  ALOFT_ASSIGN_OR_RETURN(g.b_goal, BoundaryB("goal", o.goal_velocity_mps, Sample(curve.pieces().back(), 1).d1));
  return g;
}

void ComposeProfile(const PiecewisePolynomial& curve, const Grid& grid, const StopCondition& stop,
                    const std::vector<Eigen::VectorXd>& b, TimeOptimalResult* result) {
  const int K = grid.cells_per_piece;
  const double ds = grid.ds;
  const auto& pieces = curve.pieces();
  std::vector<PolynomialPiece> out;
  out.reserve(pieces.size() * static_cast<std::size_t>(K));
  result->profile.clear();
  result->profile.reserve(out.capacity());
  result->total_time_s = 0.0;
  for (std::size_t i = 0; i < pieces.size(); ++i) {
    if (stop.ShouldStop()) {
      result->profile.clear();
      result->total_time_s = 0.0;
      result->solver.status = solver::ConicStatus::kStopped;
      result->solver.message = absl::StrFormat("stopped by %s while the profile was composed", aloft::ToString(stop.Check()));
      return;
    }
    const PolynomialPiece& p = pieces[i];
    const double T = p.duration_s;
    for (int k = 0; k < K; ++k) {
      const double sd0 = std::sqrt(std::max(0.0, b[i][k]));
      const double sd1 = std::sqrt(std::max(0.0, b[i][k + 1]));
      if (sd0 + sd1 <= 1e-12) {
        result->solver.message = absl::StrFormat("piece %d cell %d has zero speed at both ends", i, k);
        return;
      }
      const double dt = 2 * ds / (sd0 + sd1);
      const double sdd = (sd1 - sd0) / dt;
      TimeOptimalCell cell{static_cast<int>(i), k * ds, sd0, sdd, dt};
      result->profile.push_back(cell);
      result->total_time_s += dt;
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
  result->trajectory = PiecewisePolynomial(std::move(out));
  result->solved = true;
}

}  // namespace aloft::time_grid
