#include "planners/optimize/bspline_replan.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <Eigen/Dense>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/trajectory/verify.h"

namespace aloft {

namespace {

// The uniform cubic basis of eq. 7.14: P(u) = [1 u u² u³] M [Q_i .. Q_i+3].
Eigen::Matrix4d CubicBasis() {
  Eigen::Matrix4d m;
  m << 1, 4, 1, 0,  //
      -3, 0, 3, 0,  //
      3, -6, 3, 0,  //
      -1, 3, -3, 1;
  return m / 6.0;
}

// The three control points that give a uniform cubic B-spline position p,
// velocity v and acceleration a at a knot: from P = (Q0 + 4 Q1 + Q2) / 6,
// V = (Q2 - Q0) / (2 dt), A = (Q0 - 2 Q1 + Q2) / dt².
std::array<Vec3, 3> EndPoints(const Vec3& p, const Vec3& v, const Vec3& a, double dt) {
  const Vec3 q1 = p - a * dt * dt / 6.0;
  const Vec3 sum = a * dt * dt + 2.0 * q1, diff = 2.0 * v * dt;
  return {0.5 * (sum - diff), q1, 0.5 * (sum + diff)};
}

// The verifier's default relative tolerance on certified maxima.
constexpr double kCertifyTolerance = 1e-6;

Eigen::Map<const Vec3> Point(const double* p) { return Eigen::Map<const Vec3>(p); }

// Writes c * I (3 x 3, row-major) into a Jacobian block when asked for.
void Diagonal(double** jacobians, int k, double c) {
  if (jacobians == nullptr || jacobians[k] == nullptr) return;
  Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>> block(jacobians[k]);
  block = c * Eigen::Matrix3d::Identity();
}

// A limit residual on a difference of control points D = Σ c_k Q_k / scale:
// r = sqrt(w) max(0, |D|² - L²) / L², dr/dQ_k = sqrt(w) 2 D c_k / (scale L²).
solver::ResidualBlock LimitResidual(std::vector<int> blocks, std::vector<double> coeffs, double scale, double limit,
                                    double weight) {
  solver::ResidualBlock r;
  r.blocks = std::move(blocks);
  r.num_residuals = 1;
  const double w = std::sqrt(weight), l2 = limit * limit;
  r.evaluate = [coeffs = std::move(coeffs), scale, l2, w](const double* const* q, double* residual, double** jac) {
    Vec3 d = Vec3::Zero();
    for (std::size_t k = 0; k < coeffs.size(); ++k) d += coeffs[k] * Point(q[k]);
    d /= scale;
    const double excess = d.squaredNorm() - l2;
    residual[0] = excess > 0.0 ? w * excess / l2 : 0.0;
    if (jac != nullptr) {
      for (std::size_t k = 0; k < coeffs.size(); ++k) {
        if (jac[k] == nullptr) continue;
        const Vec3 g = excess > 0.0 ? Vec3(w * 2.0 * d * coeffs[k] / (scale * l2)) : Vec3::Zero();
        Eigen::Map<Eigen::Matrix<double, 1, 3, Eigen::RowMajor>> row(jac[k]);
        row = g.transpose();
      }
    }
    return true;
  };
  return r;
}

// Sampled clearance; certified maxima of speed, acceleration and jerk
// (the verifier's bounds: what it will find).
void Measure(const UniformBspline& s, const DistanceField& distance, const BsplineReplanOptions& o,
             BsplineReplanResult* out) {
  const double sample_s = o.sample_s;
  const PiecewisePolynomial curve = s.ToPolynomial();
  out->min_clearance_m = std::numeric_limits<double>::infinity();
  const double total = curve.Duration();
  const int n = std::max(1, static_cast<int>(std::ceil(total / sample_s)));
  for (int i = 0; i <= n; ++i) {
    const Vec3 p = curve.Evaluate(total * i / n);
    const double c = o.check_clearance_m ? o.check_clearance_m(p) : distance(p, nullptr);
    out->min_clearance_m = std::min(out->min_clearance_m, c);
  }
  out->max_speed_mps = CertifiedMaxDerivativeNorm(curve, 1, kCertifyTolerance);
  out->max_acceleration_mps2 = CertifiedMaxDerivativeNorm(curve, 2, kCertifyTolerance);
  out->max_jerk_mps3 = CertifiedMaxDerivativeNorm(curve, 3, kCertifyTolerance);
}

// Position, velocity and acceleration at the knot between Q0, Q1, Q2.
std::array<Vec3, 3> EndState(const Vec3& q0, const Vec3& q1, const Vec3& q2, double dt) {
  return {(q0 + 4.0 * q1 + q2) / 6.0, (q2 - q0) / (2.0 * dt), (q0 - 2.0 * q1 + q2) / (dt * dt)};
}

}  // namespace

int EscapeInitialization(const DistanceField& distance, const BsplineReplanOptions& o, bool on_check,
                         UniformBspline* spline) {
  std::vector<Vec3>& q = spline->control_points_m;
  const int count = static_cast<int>(q.size());
  // A run is the control points nearer than halfway between d0 and the
  // clearance the result needs (d0 itself may be more than a gap between
  // obstacles offers), on the field.
  const double needed_m = 0.5 * (o.expected_clearance_m + o.min_clearance_m);
  const auto field = [&](const Vec3& p) { return distance(p, nullptr); };
  const auto clear = [&](const Vec3& p) { return field(p) >= needed_m; };
  int runs = 0;
  for (int a = 3; a + 3 < count; ++a) {
    if (clear(q[static_cast<std::size_t>(a)])) continue;
    int b = a;
    while (b + 4 < count && !clear(q[static_cast<std::size_t>(b + 1)])) ++b;
    // The run's direction of travel, and the sides to leave it by: the
    // horizontal normals first (a pillar's way round), then up and down.
    Vec3 along = q[static_cast<std::size_t>(b + 1)] - q[static_cast<std::size_t>(a - 1)];
    if (along.norm() < 1e-9) along = Vec3::UnitX();
    along.normalize();
    Vec3 side = along.cross(Vec3::UnitZ());
    if (side.norm() < 1e-6) side = Vec3::UnitY();
    side.normalize();
    const Vec3 directions[4] = {side, -side, Vec3::UnitZ(), -Vec3::UnitZ()};
    // The run shifted by delta, its free neighbours within escape_taper_s
    // by a raised cosine (a gentle way off and back, not a kink), the fixed
    // end points not at all.
    const int taper = std::max(1, static_cast<int>(std::lround(o.escape_taper_s / spline->span_s)));
    const int lo = std::max(3, a - taper), hi = std::min(count - 4, b + taper);
    const auto shifted = [&](int i, const Vec3& offset) {
      const int gap = i < a ? a - i : i > b ? i - b : 0;
      const double w = 0.5 * (1.0 + std::cos(M_PI * gap / (taper + 1)));
      return Vec3(q[static_cast<std::size_t>(i)] + w * offset);
    };
    // The least shift that clears the moved points, on the checked
    // clearance (what the result is judged by) or on the field; failing
    // that, on the field, the least that gains three quarters of what the
    // best shift gains for their nearest point (a larger one is a more
    // violent detour).
    const bool checked = on_check && o.check_clearance_m;
    const auto worst = [&](const Vec3& offset) {
      double m = std::numeric_limits<double>::infinity();
      for (int i = lo; i <= hi; ++i) {
        const Vec3 p = shifted(i, offset);
        m = std::min(m, checked ? o.check_clearance_m(p) : field(p));
      }
      return m;
    };
    std::optional<Vec3> best;
    std::vector<std::pair<Vec3, double>> tried;  // by growing shift
    for (double delta = o.escape_step_m; delta <= o.max_escape_m + 1e-9 && !best; delta += o.escape_step_m) {
      for (const Vec3& d : directions) {
        const double w = worst(delta * d);
        if (w >= needed_m) {
          best = delta * d;
          break;
        }
        tried.emplace_back(delta * d, w);
      }
    }
    if (!best && !checked) {
      const double unmoved = worst(Vec3::Zero());
      double most = unmoved;
      for (const auto& t : tried) most = std::max(most, t.second);
      for (const auto& t : tried) {
        if (most > unmoved && t.second >= unmoved + 0.75 * (most - unmoved)) {
          best = t.first;
          break;
        }
      }
    }
    if (best) {
      // shifted(i) reads only Q_i: each point moves in place.
      for (int i = lo; i <= hi; ++i) q[static_cast<std::size_t>(i)] = shifted(i, *best);
      ++runs;
    }
    a = b + 2;
  }
  return runs;
}

UniformBspline Retimed(const UniformBspline& spline, double factor) {
  UniformBspline out = spline;
  out.span_s = spline.span_s * factor;
  std::vector<Vec3>& q = out.control_points_m;
  const std::size_t n = q.size();
  const auto head = EndState(q[0], q[1], q[2], spline.span_s);
  const auto tail = EndState(q[n - 3], q[n - 2], q[n - 1], spline.span_s);
  const auto new_head = EndPoints(head[0], head[1], head[2], out.span_s);
  const auto new_tail = EndPoints(tail[0], tail[1], tail[2], out.span_s);
  for (std::size_t k = 0; k < 3; ++k) {
    q[k] = new_head[k];
    q[n - 3 + k] = new_tail[k];
  }
  return out;
}

PiecewisePolynomial UniformBspline::ToPolynomial() const {
  const Eigen::Matrix4d m = CubicBasis();
  std::vector<PolynomialPiece> pieces;
  for (int i = 0; i < spans(); ++i) {
    Eigen::Matrix<double, 4, 3> q;
    for (int k = 0; k < 4; ++k) q.row(k) = control_points_m[static_cast<std::size_t>(i + k)].transpose();
    const Eigen::Matrix<double, 4, 3> u = m * q;  // coefficients in u = t / span
    PolynomialPiece piece;
    piece.duration_s = span_s;
    piece.coeffs = CoeffMatrix(3, 4);
    for (int k = 0; k < 4; ++k) piece.coeffs.col(k) = u.row(k).transpose() / std::pow(span_s, k);
    pieces.push_back(std::move(piece));
  }
  return PiecewisePolynomial(std::move(pieces));
}

absl::StatusOr<UniformBspline> FitUniformBspline(const PiecewisePolynomial& trajectory, double t0_s, double t1_s,
                                                 double span_s, const std::optional<State>& start) {
  if (!(span_s > 0.0) || !std::isfinite(span_s) || !(t1_s > t0_s) || !std::isfinite(t0_s) || !std::isfinite(t1_s)) {
    return absl::InvalidArgumentError("B-spline fit: need t1 > t0 and span_s > 0, all finite");
  }
  if (start) ALOFT_RETURN_IF_ERROR(CheckFinite("B-spline fit start", *start));
  const int n = std::max(4, static_cast<int>(std::lround((t1_s - t0_s) / span_s)));  // spans; >= 4 leaves a free point
  UniformBspline s;
  s.span_s = (t1_s - t0_s) / n;
  const double dt = s.span_s;
  s.control_points_m.assign(static_cast<std::size_t>(n + 3), Vec3::Zero());
  const auto head = start ? EndPoints(start->position_m, start->velocity_mps, start->acceleration_mps2, dt)
                           : EndPoints(trajectory.Evaluate(t0_s), trajectory.Evaluate(t0_s, 1),
                                       trajectory.Evaluate(t0_s, 2), dt);
  const auto tail =
      EndPoints(trajectory.Evaluate(t1_s), trajectory.Evaluate(t1_s, 1), trajectory.Evaluate(t1_s, 2), dt);
  for (int k = 0; k < 3; ++k) {
    s.control_points_m[static_cast<std::size_t>(k)] = head[static_cast<std::size_t>(k)];
    s.control_points_m[static_cast<std::size_t>(n + k)] = tail[static_cast<std::size_t>(k)];
  }
  // Free points Q_3 .. Q_{n-1}: the positions at the inner knots 1 .. n-1,
  // (Q_k + 4 Q_k+1 + Q_k+2) / 6 = P(t_k), in least squares.
  const int free = n - 3, first_free = 3;
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(n - 1, free);
  Eigen::MatrixXd b(n - 1, 3);
  for (int k = 1; k <= n - 1; ++k) {
    Vec3 rhs = 6.0 * trajectory.Evaluate(t0_s + k * dt);
    const int idx[3] = {k, k + 1, k + 2};
    const double w[3] = {1.0, 4.0, 1.0};
    for (int j = 0; j < 3; ++j) {
      const int q = idx[j];
      if (q >= first_free && q < first_free + free) {
        a(k - 1, q - first_free) += w[j];
      } else {
        rhs -= w[j] * s.control_points_m[static_cast<std::size_t>(q)];
      }
    }
    b.row(k - 1) = rhs.transpose();
  }
  const Eigen::MatrixXd x = a.colPivHouseholderQr().solve(b);
  for (int j = 0; j < free; ++j) s.control_points_m[static_cast<std::size_t>(first_free + j)] = x.row(j).transpose();
  return s;
}

solver::BlockProblem ElasticBandProblem(const UniformBspline& spline, const DistanceField& distance,
                                        const BsplineReplanOptions& o, double collision_weight) {
  solver::BlockProblem p;
  const int count = static_cast<int>(spline.control_points_m.size());
  p.block_sizes.assign(static_cast<std::size_t>(count), 3);
  p.constant.assign(static_cast<std::size_t>(count), false);
  for (int k = 0; k < 3; ++k) {
    p.constant[static_cast<std::size_t>(k)] = true;
    p.constant[static_cast<std::size_t>(count - 1 - k)] = true;
  }
  // Smoothness (eq. 7.15): the jerk of the control polygon.
  const double ws = std::sqrt(o.smoothness_weight);
  for (int i = 1; i + 2 < count; ++i) {
    solver::ResidualBlock r;
    r.blocks = {i - 1, i, i + 1, i + 2};
    r.num_residuals = 3;
    r.evaluate = [ws](const double* const* q, double* residual, double** jac) {
      Eigen::Map<Vec3> out(residual);
      out = ws * (Point(q[3]) - 3.0 * Point(q[2]) + 3.0 * Point(q[1]) - Point(q[0]));
      Diagonal(jac, 0, -ws);
      Diagonal(jac, 1, 3.0 * ws);
      Diagonal(jac, 2, -3.0 * ws);
      Diagonal(jac, 3, ws);
      return true;
    };
    p.residuals.push_back(std::move(r));
  }
  // Collision (eq. 7.16-7.17) on the free control points.
  const double wc = std::sqrt(collision_weight), d0 = o.expected_clearance_m;
  for (int i = 3; i + 3 < count; ++i) {
    solver::ResidualBlock r;
    r.blocks = {i};
    r.num_residuals = 1;
    r.evaluate = [wc, d0, &distance](const double* const* q, double* residual, double** jac) {
      Vec3 g = Vec3::Zero();
      const double d = distance(Point(q[0]), &g);
      if (!std::isfinite(d)) return false;
      residual[0] = d < d0 ? wc * (d0 - d) : 0.0;
      if (jac != nullptr && jac[0] != nullptr) {
        const Vec3 grad = d < d0 ? Vec3(-wc * g) : Vec3::Zero();
        Eigen::Map<Eigen::Matrix<double, 1, 3, Eigen::RowMajor>> row(jac[0]);
        row = grad.transpose();
      }
      return true;
    };
    p.residuals.push_back(std::move(r));
  }
  // Feasibility: the velocity (Q_i+1 - Q_i) / dt and acceleration
  // (Q_i+2 - 2 Q_i+1 + Q_i) / dt² control points within the limits.
  const double dt = spline.span_s;
  const double speed = o.limit_margin * o.limits.max_speed_mps;
  const double acceleration = o.limit_margin * o.limits.max_acceleration_mps2;
  for (int i = 0; i + 1 < count; ++i) {
    p.residuals.push_back(LimitResidual({i, i + 1}, {-1.0, 1.0}, dt, speed, o.feasibility_weight));
  }
  for (int i = 0; i + 2 < count; ++i) {
    p.residuals.push_back(
        LimitResidual({i, i + 1, i + 2}, {1.0, -2.0, 1.0}, dt * dt, acceleration, o.feasibility_weight));
  }
  // The jerk of span i, constant on it: (Q_i+3 - 3 Q_i+2 + 3 Q_i+1 - Q_i) / dt³.
  if (o.limits.max_jerk_mps3 > 0.0) {
    for (int i = 0; i + 3 < count; ++i) {
      p.residuals.push_back(LimitResidual({i, i + 1, i + 2, i + 3}, {-1.0, 3.0, -3.0, 1.0}, dt * dt * dt,
                                          o.limit_margin * o.limits.max_jerk_mps3, o.feasibility_weight));
    }
  }
  return p;
}

namespace {

// Solves the band from `start` with iterative refinement (see the header).
absl::StatusOr<BsplineReplanResult> Refine(const UniformBspline& start, int escaped_runs, const DistanceField& distance,
                                          const BsplineReplanOptions& o) {
  BsplineReplanResult out;
  out.spline = start;
  out.initial_span_s = start.span_s;
  out.escaped_runs = escaped_runs;
  BsplineReplanOptions weights = o;
  double last_ratio = std::numeric_limits<double>::infinity();  // of the last retime
  for (int round = 0;; ++round) {
    const solver::BlockProblem problem = ElasticBandProblem(out.spline, distance, weights, weights.collision_weight);
    std::vector<Eigen::VectorXd> values;
    for (const Vec3& q : out.spline.control_points_m) values.emplace_back(q);
    ALOFT_ASSIGN_OR_RETURN(out.summary, solver::SolveBlockLeastSquares(problem, &values, o.solver));
    for (std::size_t k = 0; k < values.size(); ++k) out.spline.control_points_m[k] = values[k];
    out.solver_iterations += out.summary.iterations;
    Measure(out.spline, distance, o, &out);
    out.collision_free = out.min_clearance_m >= o.min_clearance_m;
    // As the verifier judges: a certified maximum within its tolerance.
    const double pass = 1.0 + kCertifyTolerance;
    out.feasible = out.max_speed_mps <= o.limits.max_speed_mps * pass &&
                   out.max_acceleration_mps2 <= o.limits.max_acceleration_mps2 * pass &&
                   (o.limits.max_jerk_mps3 <= 0.0 || out.max_jerk_mps3 <= o.limits.max_jerk_mps3 * pass);
    if ((out.collision_free && out.feasible) || round >= o.max_refinements || o.solver.stop.ShouldStop()) break;
    // Iterative refinement: the weight of what still fails grows, or the
    // time to fly it (eq. 7.19).
    if (!out.collision_free) {
      // The checked clearance can lie below the field the residuals see
      // (a certified bound under the trilinear distance): a curve that
      // meets d0 in the field may still fail the check, and no weight
      // helps. d0 grows by the deficit too.
      weights.collision_weight *= o.collision_growth;
      weights.expected_clearance_m = std::min(o.expected_clearance_m + o.max_clearance_growth_m,
                                              weights.expected_clearance_m + (o.min_clearance_m - out.min_clearance_m));
    } else {
      const Limits& l = o.limits;
      double ratio = std::max(out.max_speed_mps / l.max_speed_mps,
                              std::sqrt(out.max_acceleration_mps2 / l.max_acceleration_mps2));
      if (l.max_jerk_mps3 > 0.0) ratio = std::max(ratio, std::cbrt(out.max_jerk_mps3 / l.max_jerk_mps3));
      // Time first, while it helps: a retime that left the excess where it
      // was (by the fixed end points, whose states time cannot change)
      // hands it to the feasibility weight.
      if (out.retimes < o.max_retimes && ratio < last_ratio - 1e-3) {
        out.spline = Retimed(out.spline, std::clamp(ratio, o.min_retime_ratio, o.retime_alpha));
        ++out.retimes;
        last_ratio = ratio;
      } else {
        weights.feasibility_weight = std::max(weights.feasibility_weight, 1.0) * o.collision_growth;
      }
    }
    ++out.refinements;
  }
  return out;
}

}  // namespace

absl::StatusOr<BsplineReplanResult> ReplanBspline(const UniformBspline& initial, const DistanceField& distance,
                                                  const BsplineReplanOptions& o) {
  if (initial.control_points_m.size() < 7 || !(initial.span_s > 0.0) || !std::isfinite(initial.span_s)) {
    return absl::InvalidArgumentError("B-spline replan: need at least 7 control points and a span > 0");
  }
  for (const Vec3& q : initial.control_points_m) ALOFT_RETURN_IF_ERROR(CheckFinite("control point", q));
  ALOFT_RETURN_IF_ERROR(ValidateLimits(o.limits));
  if (!(o.expected_clearance_m >= o.min_clearance_m) || !(o.collision_growth > 1.0) || !(o.sample_s > 0.0) ||
      o.smoothness_weight < 0.0 || !(o.collision_weight > 0.0) || o.feasibility_weight < 0.0 ||
      !(o.retime_alpha > 1.0) || !(o.min_retime_ratio >= 1.0) || !(o.limit_margin > 0.0 && o.limit_margin <= 1.0) ||
      o.max_retimes < 0 || o.max_refinements < 0) {
    return absl::InvalidArgumentError(
        "B-spline replan: need expected >= min clearance, growths and alpha > 1, sample_s > 0, weights >= 0 "
        "(collision > 0), counts >= 0");
  }
  // The band from the escape on the checked clearance, and, when that
  // fails and the escape on the field differs (on a coarse map the
  // checked bound lies far below the field, and a gap the field finds may
  // be all there is), from that one too; the better result is kept.
  UniformBspline start = initial;
  const int runs = o.escape_step_m > 0.0 ? EscapeInitialization(distance, o, true, &start) : 0;
  ALOFT_ASSIGN_OR_RETURN(BsplineReplanResult out, Refine(start, runs, distance, o));
  if ((out.collision_free && out.feasible) || o.escape_step_m <= 0.0 || !o.check_clearance_m ||
      o.solver.stop.ShouldStop()) {
    return out;
  }
  UniformBspline other = initial;
  const int other_runs = EscapeInitialization(distance, o, false, &other);
  if (other.control_points_m == start.control_points_m) return out;
  ALOFT_ASSIGN_OR_RETURN(BsplineReplanResult second, Refine(other, other_runs, distance, o));
  second.solver_iterations += out.solver_iterations;
  const auto score = [](const BsplineReplanResult& r) { return 2 * int{r.collision_free} + int{r.feasible}; };
  if (score(second) > score(out)) return second;
  out.solver_iterations = second.solver_iterations;
  return out;
}

}  // namespace aloft
