#include "planners/trajectory/verify.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_format.h"
#include "planners/trajectory/bezier.h"

namespace aloft {

namespace {

double Tol(double tolerance, double value) { return tolerance * std::max(1.0, std::abs(value)); }

// Halvings of a clearance interval whose bound falls short (2^-8 of the
// sample spacing at the deepest: 0.2 mm at the default 5 cm).
constexpr int kClearanceBisections = 8;

double NormOf(const Eigen::VectorXd& v) { return v.norm(); }

// A derivative of a piece as Bernstein control points (one column each),
// computed once for every bound taken on it, with the floating-point error
// of their computation: in unit time the derivative has monomial
// coefficients u_k = d_k T^k, and each Bernstein coefficient is a sum of at
// most n + 1 of them with weights in [0, 1], so its error is below
// 2 (n + 2) eps sum_k |u_k| on each axis (the powers of T and the weights
// rounded too). A few hundred eps of the coefficients' size: small against
// any tolerance the verifier is given, and added anyway.
struct ControlPoints {
  ControlPoints(const PolynomialPiece& piece, int order) : points(DerivativeControlPoints(piece, order)) {
    const CoeffMatrix d = piece.DerivativeCoeffs(order);
    double worst_sum = 0.0;
    for (Eigen::Index axis = 0; axis < d.rows(); ++axis) {
      double sum = 0.0, power = 1.0;
      for (Eigen::Index k = 0; k < d.cols(); ++k, power *= piece.duration_s) sum += std::abs(d(axis, k)) * power;
      worst_sum = std::max(worst_sum, sum);
    }
    axis_rounding = 2.0 * (static_cast<double>(d.cols()) + 1.0) * std::numeric_limits<double>::epsilon() * worst_sum;
  }
  Eigen::MatrixXd points;
  double axis_rounding = 0.0;  // bound of each coordinate's error
};

// The certified maxima of one Verify call: each bound is the subdivision's
// upper bound plus the rounding of its control points (the functions
// bounded here are 1-Lipschitz in the points, which move by at most
// sqrt(dimension) times the per-coordinate error). A search stopped by its
// split cap before the tolerance is counted: its bound holds, but is
// looser than stated.
struct Certifier {
  int capped = 0;

  double Max(const Eigen::MatrixXd& points, double axis_rounding,
             const std::function<double(const Eigen::VectorXd&)>& f, double tolerance_abs) {
    const CertifiedMax m = MaxOfConvexOnCurve(points, f, tolerance_abs);
    if (m.capped) ++capped;
    return m.upper + std::sqrt(static_cast<double>(points.rows())) * axis_rounding;
  }
};

// Certified max of the Euclidean norm of a derivative.
double MaxNorm(Certifier& c, const ControlPoints& cp, double tolerance) {
  const double scale = cp.points.colwise().norm().maxCoeff();
  return c.Max(cp.points, cp.axis_rounding, NormOf, Tol(tolerance, scale));
}

// Certified max of |axis component| of a derivative, per axis.
Vec3 MaxAbsPerAxis(Certifier& c, const ControlPoints& cp, double tolerance) {
  Vec3 out;
  for (int axis = 0; axis < 3; ++axis) {
    const Eigen::MatrixXd row = cp.points.row(axis);
    const double scale = row.cwiseAbs().maxCoeff();
    out[axis] = c.Max(row, cp.axis_rounding, [](const Eigen::VectorXd& x) { return std::abs(x[0]); },
                      Tol(tolerance, scale));
  }
  return out;
}

// Largest signed distance outside `region` along the piece (<= 0: inside).
double RegionViolation(Certifier& c, const PolynomialPiece& piece, const Region& region, double tolerance) {
  const ControlPoints cp(piece, 0);
  if (const auto* sphere = std::get_if<Sphere>(&region)) {
    const Vec3 centre = sphere->center_m;
    const double r = sphere->radius_m;
    return c.Max(
        cp.points, cp.axis_rounding, [&](const Eigen::VectorXd& p) { return (p - centre).norm() - r; },
        Tol(tolerance, r));
  }
  const auto& poly = std::get<Polytope>(region);
  const Eigen::VectorXd norms = poly.normals.rowwise().norm();
  // Max over faces of the normalized signed distance: convex in p.
  return c.Max(
      cp.points, cp.axis_rounding,
      [&](const Eigen::VectorXd& p) {
        double worst = -std::numeric_limits<double>::infinity();
        for (Eigen::Index i = 0; i < poly.normals.rows(); ++i) {
          const double n = norms[i] > 0 ? norms[i] : 1.0;
          worst = std::max(worst, (poly.normals.row(i).dot(p.head<3>()) - poly.offsets_m[i]) / n);
        }
        return worst;
      },
      Tol(tolerance, cp.points.cwiseAbs().maxCoeff()));
}

// Coordinates are compared to the bounds' own scale (as a polytope
// corridor's faces are, above).
double BoundsTol(const Box& bounds, double tolerance) {
  return Tol(tolerance, std::max(bounds.min_m.cwiseAbs().maxCoeff(), bounds.max_m.cwiseAbs().maxCoeff()));
}

// Largest signed distance of the piece outside `bounds` (<= 0: inside): the
// max over the six faces of the distance beyond each, convex in p.
double BoundsViolation(Certifier& c, const PolynomialPiece& piece, const Box& bounds, double tolerance) {
  const ControlPoints cp(piece, 0);
  return c.Max(
      cp.points, cp.axis_rounding,
      [&](const Eigen::VectorXd& p) {
        const Vec3 x = p.head<3>();
        return std::max((bounds.min_m - x).maxCoeff(), (x - bounds.max_m).maxCoeff());
      },
      BoundsTol(bounds, tolerance));
}

void Fail(VerificationReport* report, std::string message) {
  report->passed = false;
  report->violations.push_back(std::move(message));
}

}  // namespace

double CertifiedMaxDerivativeNorm(const PiecewisePolynomial& trajectory, int order,
                                  double tolerance) {
  Certifier c;
  double best = 0.0;
  for (const auto& piece : trajectory.pieces()) best = std::max(best, MaxNorm(c, ControlPoints(piece, order), tolerance));
  return best;
}

VerificationReport Verify(const PiecewisePolynomial& trajectory, const VerifyOptions& options) {
  VerificationReport report;
  report.tolerance = options.tolerance;
  if (const absl::Status valid = trajectory.Validate(); !valid.ok()) {
    Fail(&report, std::string(valid.message()));
    return report;
  }
  const double tol = options.tolerance;
  report.duration_s = trajectory.Duration();
  report.length_m = trajectory.ArcLength();
  report.jerk_energy = trajectory.JerkEnergy();

  // Certified maxima of the derivatives, piece by piece.
  Certifier certifier;
  const auto stopped = [&options, &report] {
    const StopCondition::Reason why = options.stop.Check();
    if (why != StopCondition::Reason::kDeadline && why != StopCondition::Reason::kCancelled) return false;
    report.complete = false;
    Fail(&report, absl::StrFormat("verification stopped by %s before it finished: the trajectory is not verified",
                                  ToString(why)));
    return true;
  };
  for (const auto& piece : trajectory.pieces()) {
    if (stopped()) return report;
    const ControlPoints vel(piece, 1), acc(piece, 2), jerk(piece, 3);
    report.max_speed_mps = std::max(report.max_speed_mps, MaxNorm(certifier, vel, tol));
    report.max_acceleration_mps2 = std::max(report.max_acceleration_mps2, MaxNorm(certifier, acc, tol));
    report.max_jerk_mps3 = std::max(report.max_jerk_mps3, MaxNorm(certifier, jerk, tol));
    report.max_abs_velocity_mps = report.max_abs_velocity_mps.cwiseMax(MaxAbsPerAxis(certifier, vel, tol));
    report.max_abs_acceleration_mps2 = report.max_abs_acceleration_mps2.cwiseMax(MaxAbsPerAxis(certifier, acc, tol));
  }

  if (options.check_limits) {
    const Limits& lim = options.limits;
    const char* kind = options.per_axis_limits ? "per-axis " : "";
    const double speed = options.per_axis_limits ? report.max_abs_velocity_mps.maxCoeff() : report.max_speed_mps;
    const double accel = options.per_axis_limits ? report.max_abs_acceleration_mps2.maxCoeff()
                                                 : report.max_acceleration_mps2;
    if (speed > lim.max_speed_mps * (1 + tol)) {
      Fail(&report, absl::StrFormat("%sspeed %.4f m/s exceeds limit %.4f m/s", kind, speed, lim.max_speed_mps));
    }
    if (accel > lim.max_acceleration_mps2 * (1 + tol)) {
      Fail(&report, absl::StrFormat("%sacceleration %.4f m/s^2 exceeds limit %.4f m/s^2", kind, accel,
                                    lim.max_acceleration_mps2));
    }
    if (lim.max_jerk_mps3 > 0 && report.max_jerk_mps3 > lim.max_jerk_mps3 * (1 + tol)) {
      Fail(&report, absl::StrFormat("jerk %.4f m/s^3 exceeds limit %.4f m/s^3",
                                    report.max_jerk_mps3, lim.max_jerk_mps3));
    }
  }

  // Continuity at joints.
  report.continuity_error.assign(static_cast<std::size_t>(options.continuity_order) + 1, 0.0);
  const auto& pieces = trajectory.pieces();
  for (std::size_t i = 0; i + 1 < pieces.size(); ++i) {
    for (int k = 0; k <= options.continuity_order; ++k) {
      const Vec3 end = pieces[i].Evaluate(pieces[i].duration_s, k);
      const Vec3 begin = pieces[i + 1].Evaluate(0.0, k);
      double& err = report.continuity_error[static_cast<std::size_t>(k)];
      err = std::max(err, (end - begin).norm());
    }
  }
  for (int k = 0; k <= options.continuity_order; ++k) {
    const double err = report.continuity_error[static_cast<std::size_t>(k)];
    // Each derivative's jump is judged against that derivative's own size.
    const double scale = k == 0   ? report.length_m
                         : k == 1 ? report.max_speed_mps
                         : k == 2 ? report.max_acceleration_mps2
                                  : report.max_jerk_mps3;
    if (err > Tol(tol, scale)) {
      Fail(&report, absl::StrFormat("derivative %d jumps by %.3g at a joint", k, err));
    }
  }

  // Clearance: samples spaced so that the vehicle moves at most
  // clearance_spacing_m between them; between samples t_k, t_k+1 the true
  // distance d, 1-Lipschitz, obeys d(p(t)) >= (c_k + c_k+1 - v_max dt) / 2
  // for any lower bounds c of it at the samples (the clearance function may
  // be a bound, as the ESDF's is). Where that falls below the requirement,
  // the interval is halved, up to kClearanceBisections times, so that the
  // certificate is tight where it matters.
  if (options.clearance_m) {
    report.clearance_checked = true;
    double certified = std::numeric_limits<double>::infinity();
    for (const auto& piece : pieces) {
      if (stopped()) return report;
      const Eigen::MatrixXd vel = DerivativeControlPoints(piece, 1);
      const double v_bound = vel.colwise().norm().maxCoeff();  // hull bound, no subdivision needed
      const int steps = std::max(
          1, static_cast<int>(std::ceil(v_bound * piece.duration_s / options.clearance_spacing_m)));
      const double dt = piece.duration_s / steps;
      const auto at = [&](double t) { return options.clearance_m(piece.Evaluate(t)); };
      // The certified lower bound over [t0, t1] with c0, c1 at its ends.
      const std::function<double(double, double, double, double, int)> over = [&](double t0, double t1, double c0,
                                                                                   double c1, int depth) {
        const double bound = std::min({c0, c1, 0.5 * (c0 + c1 - v_bound * (t1 - t0))});
        if (bound >= options.min_clearance_m || depth >= kClearanceBisections) return bound;
        const double tm = 0.5 * (t0 + t1);
        const double cm = at(tm);
        return std::min(over(t0, tm, c0, cm, depth + 1), over(tm, t1, cm, c1, depth + 1));
      };
      double prev = at(0.0);
      for (int s = 1; s <= steps; ++s) {
        const double next = at(s * dt);
        certified = std::min(certified, over((s - 1) * dt, s * dt, prev, next, 0));
        prev = next;
      }
    }
    report.min_clearance_m = certified;
    if (certified < options.min_clearance_m) {
      Fail(&report, absl::StrFormat("clearance falls to %.3f m (required %.3f m)", certified,
                                    options.min_clearance_m));
    }
  }

  if (!options.corridor.empty()) {
    report.corridor_checked = true;
    if (options.corridor.size() != pieces.size()) {
      Fail(&report, absl::StrFormat("corridor has %d regions for %d pieces", options.corridor.size(),
                                    pieces.size()));
    } else {
      double worst = -std::numeric_limits<double>::infinity();
      for (std::size_t i = 0; i < pieces.size(); ++i) {
        worst = std::max(worst, RegionViolation(certifier, pieces[i], options.corridor[i], tol));
      }
      report.max_corridor_violation_m = worst;
      if (worst > Tol(tol, 1.0)) {
        Fail(&report, absl::StrFormat("trajectory leaves its corridor by %.3g m", worst));
      }
    }
  }
  if (options.bounds) {
    report.bounds_checked = true;
    double worst = -std::numeric_limits<double>::infinity();
    for (const auto& piece : pieces) worst = std::max(worst, BoundsViolation(certifier, piece, *options.bounds, tol));
    report.max_bounds_violation_m = worst;
    if (worst > options.allowed_bounds_violation_m + BoundsTol(*options.bounds, tol)) {
      const Box& b = *options.bounds;
      Fail(&report, absl::StrFormat("trajectory leaves the map bounds [%g, %g] x [%g, %g] x [%g, %g] by %.3g m",
                                    b.min_m.x(), b.max_m.x(), b.min_m.y(), b.max_m.y(), b.min_m.z(), b.max_m.z(),
                                    worst));
    }
  }
  report.loose_bounds = certifier.capped;
  return report;
}

}  // namespace aloft
