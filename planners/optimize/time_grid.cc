#include "planners/optimize/time_grid.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/trajectory/bernstein.h"

namespace aloft::time_grid {

namespace {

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

void ComposeRaw(const double* p, int n, double alpha, double beta, double gamma, double* r) {
  r[0] = p[n];
  int deg = 0;
  if (gamma == 0) {
    for (int j = n - 1; j >= 0; --j) {
      r[deg + 1] = beta * r[deg];
      for (int k = deg; k >= 1; --k) r[k] = alpha * r[k] + beta * r[k - 1];
      r[0] = alpha * r[0] + p[j];
      ++deg;
    }
    return;
  }
  for (int j = n - 1; j >= 0; --j) {
    r[deg + 2] = gamma * r[deg];
    r[deg + 1] = beta * r[deg] + (deg >= 1 ? gamma * r[deg - 1] : 0.0);
    for (int k = deg; k >= 2; --k) r[k] = alpha * r[k] + beta * r[k - 1] + gamma * r[k - 2];
    if (deg >= 1) r[1] = alpha * r[1] + beta * r[0];
    r[0] = alpha * r[0] + p[j];
    deg += 2;
  }
}

CurveSample Sample(const PolynomialPiece& p, double s) {
  const double t = p.duration_s;
  return {t * p.Evaluate(t * s, 1), t * t * p.Evaluate(t * s, 2)};
}

CellBounder::CellBounder(const PolynomialPiece& p)
    : T_(p.duration_s), d1_(p.DerivativeCoeffs(1)), d2_(p.DerivativeCoeffs(2)) {
  n1_ = static_cast<int>(d1_.cols());
  n2_ = static_cast<int>(d2_.cols());
  na_ = std::max(n1_, n2_ + 1);
  na2_ = std::max(na_ - 2, 0);
  nb2_ = std::max(n2_ - 2, 0);
  to_b1_ = ToBernstein(n1_);
  to_ba_ = ToBernstein(std::max(na2_, 1));
  to_bb_ = ToBernstein(std::max(nb2_, 1));
  const int d = n1_ - 1;
  product_.resize(static_cast<std::size_t>(n1_ * n1_));
  for (int i = 0; i <= d; ++i) {
    for (int j = 0; j <= d; ++j) product_[i * n1_ + j] = Binomial(d, i) * Binomial(d, j) / Binomial(2 * d, i + j);
  }
  f1_.resize(3 * static_cast<std::size_t>(n1_));
  f2_.resize(3 * static_cast<std::size_t>(n2_));
  d1_rows_ = CoefficientRows(d1_);
  d2_rows_ = CoefficientRows(d2_);
  ga_.resize(3 * static_cast<std::size_t>(na_));
  sec_.resize(std::max(na2_, nb2_) + 1);
  bern_a_.resize(3 * static_cast<std::size_t>(na2_) + 1);
  bern_b_.resize(3 * static_cast<std::size_t>(nb2_) + 1);
  bern1_.resize(3 * static_cast<std::size_t>(n1_));
  speed2_.resize(3 * static_cast<std::size_t>(2 * n1_ - 1));
}

std::vector<double> CoefficientRows(const CoeffMatrix& coeffs) {
  std::vector<double> rows(static_cast<std::size_t>(coeffs.size()));
  for (int axis = 0; axis < 3; ++axis) {
    for (Eigen::Index i = 0; i < coeffs.cols(); ++i) rows[axis * coeffs.cols() + i] = coeffs(axis, i);
  }
  return rows;
}

std::vector<double> CellBounder::ToBernstein(int n) {
  std::vector<double> m(static_cast<std::size_t>(n * n), 0.0);
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k <= i; ++k) m[i * n + k] = Binomial(i, k) / Binomial(n - 1, k);
  }
  return m;
}

void CellBounder::Transform(const std::vector<double>& m, int n, const double* in, double* out) {
  for (int i = 0; i < n; ++i) {
    double v = 0.0;
    for (int k = 0; k <= i; ++k) v += m[i * n + k] * in[k];
    out[i] = v;
  }
}

CellBounds CellBounder::Of(double s0, double ds) {
  CellBounds c;
  const int n1 = n1_, n2 = n2_, na = na_, ns = 2 * n1_ - 1;
  for (int axis = 0; axis < 3; ++axis) {
    // f'(s) = T p'(T s), f''(s) = T^2 p''(T s), s = s0 + ds sigma: monomials in sigma.
    double* f1 = &f1_[axis * n1];
    double* f2 = &f2_[axis * n2];
    ComposeRaw(&d1_rows_[axis * n1], n1 - 1, T_ * s0, T_ * ds, 0.0, f1);
    ComposeRaw(&d2_rows_[axis * n2], n2 - 1, T_ * s0, T_ * ds, 0.0, f2);
    double sum1 = 0.0, sum2 = 0.0;
    for (int i = 0; i < n1; ++i) sum1 += (f1[i] *= T_);
    for (int i = 0; i < n2; ++i) sum2 += (f2[i] *= T_ * T_);
    // g_a = f' + 2 ds sigma f''.
    double* ga = &ga_[axis * na];
    for (int i = 0; i < na; ++i) ga[i] = (i < n1 ? f1[i] : 0.0) + (i >= 1 && i - 1 < n2 ? 2.0 * ds * f2[i - 1] : 0.0);
    c.a_ends(axis, 0) = ga[0];
    c.a_ends(axis, 1) = sum1 + 2.0 * ds * sum2;  // g_a at sigma = 1
    c.b_ends(axis, 0) = f2[0];
    c.b_ends(axis, 1) = sum2;
    // Control points of g_a'' and g_b'' (second derivatives in sigma).
    if (na2_ > 0) {
      for (int i = 0; i < na2_; ++i) sec_[i] = static_cast<double>((i + 2) * (i + 1)) * ga[i + 2];
      Transform(to_ba_, na2_, sec_.data(), &bern_a_[axis * na2_]);
    }
    if (nb2_ > 0) {
      for (int i = 0; i < nb2_; ++i) sec_[i] = static_cast<double>((i + 2) * (i + 1)) * f2[i + 2];
      Transform(to_bb_, nb2_, sec_.data(), &bern_b_[axis * nb2_]);
    }
    // |f'|^2's control points per axis: the Bernstein product of f''s.
    double* b1 = &bern1_[axis * n1];
    Transform(to_b1_, n1, f1, b1);
    double* sq = &speed2_[axis * ns];
    for (int k = 0; k < ns; ++k) sq[k] = 0.0;
    for (int i = 0; i < n1; ++i) {
      for (int j = 0; j < n1; ++j) sq[i + j] += product_[i * n1 + j] * b1[i] * b1[j];
    }
  }
  for (int axis = 0; axis < 3; ++axis) {
    for (int i = 0; i < na2_; ++i) c.alpha_axis[axis] = std::max(c.alpha_axis[axis], std::abs(bern_a_[axis * na2_ + i]));
    for (int i = 0; i < nb2_; ++i) c.beta_axis[axis] = std::max(c.beta_axis[axis], std::abs(bern_b_[axis * nb2_ + i]));
    c.speed2_axis[axis] = *std::max_element(&speed2_[axis * ns], &speed2_[axis * ns] + ns);
  }
  for (int i = 0; i < na2_; ++i) {
    c.alpha_norm = std::max(c.alpha_norm, std::sqrt(std::pow(bern_a_[i], 2) + std::pow(bern_a_[na2_ + i], 2) +
                                                    std::pow(bern_a_[2 * na2_ + i], 2)));
  }
  for (int i = 0; i < nb2_; ++i) {
    c.beta_norm = std::max(c.beta_norm, std::sqrt(std::pow(bern_b_[i], 2) + std::pow(bern_b_[nb2_ + i], 2) +
                                                  std::pow(bern_b_[2 * nb2_ + i], 2)));
  }
  for (int k = 0; k < ns; ++k) c.speed2_norm = std::max(c.speed2_norm, speed2_[k] + speed2_[ns + k] + speed2_[2 * ns + k]);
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
    const int d = p.degree();
    const std::vector<double> rows = CoefficientRows(p.coeffs);
    std::vector<double> composed(2 * static_cast<std::size_t>(d) + 1);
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
      q.coeffs = CoeffMatrix::Zero(3, 2 * d + 1);
      const double gamma = 0.5 * T * sdd;
      const int written = gamma != 0 ? 2 * d + 1 : d + 1;  // what ComposeRaw writes
      for (int axis = 0; axis < 3; ++axis) {
        ComposeRaw(&rows[axis * (d + 1)], d, T * cell.s0, T * sd0, gamma, composed.data());
        for (int j = 0; j < written; ++j) q.coeffs(axis, j) = composed[j];
      }
      out.push_back(std::move(q));
    }
  }
  result->trajectory = PiecewisePolynomial(std::move(out));
  result->solved = true;
}

}  // namespace aloft::time_grid
