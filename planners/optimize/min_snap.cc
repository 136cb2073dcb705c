#include "planners/optimize/min_snap.h"

#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"

namespace aloft {

namespace {

constexpr int kD = kMinSnapJointDerivatives;  // derivatives per joint
constexpr int kN = kMinSnapDegree + 1;        // coefficients per piece

// k! / (k - r)!, zero when r > k.
double Falling(int k, int r) {
  if (r > k) return 0.0;
  double f = 1.0;
  for (int j = 0; j < r; ++j) f *= static_cast<double>(k - j);
  return f;
}

}  // namespace

Eigen::MatrixXd SnapCostMatrix(double duration_s) { return DerivativeCostMatrix(duration_s, 4); }

Eigen::MatrixXd DerivativeCostMatrix(double duration_s, int r) {
  Eigen::MatrixXd q = Eigen::MatrixXd::Zero(kN, kN);
  for (int a = r; a < kN; ++a) {
    for (int b = r; b < kN; ++b) {
      const double e = static_cast<double>(a + b - 2 * r + 1);
      q(a, b) = Falling(a, r) * Falling(b, r) * std::pow(duration_s, e) / e;
    }
  }
  return q;
}

Eigen::MatrixXd EndpointMapping(double duration_s) {
  Eigen::MatrixXd m = Eigen::MatrixXd::Zero(kN, kN);
  for (int k = 0; k < kD; ++k) {
    m(k, k) = Falling(k, k);  // derivative k at t = 0 is k! eta_k
    for (int j = k; j < kN; ++j) {
      m(kD + k, j) = Falling(j, k) * std::pow(duration_s, j - k);
    }
  }
  return m;
}

PiecewisePolynomial TrajectoryFromJointDerivatives(
    const Eigen::Matrix<double, Eigen::Dynamic, 3>& joint_derivatives,
    const std::vector<double>& durations_s) {
  std::vector<PolynomialPiece> pieces;
  pieces.reserve(durations_s.size());
  for (std::size_t i = 0; i < durations_s.size(); ++i) {
    const Eigen::MatrixXd m_inv = EndpointMapping(durations_s[i]).inverse();
    Eigen::Matrix<double, kN, 3> d;
    d.topRows<kD>() = joint_derivatives.middleRows<kD>(static_cast<Eigen::Index>(kD * i));
    d.bottomRows<kD>() = joint_derivatives.middleRows<kD>(static_cast<Eigen::Index>(kD * (i + 1)));
    PolynomialPiece piece;
    piece.duration_s = durations_s[i];
    piece.coeffs = (m_inv * d).transpose();  // eq. 3.3: eta = M^-1 C d
    pieces.push_back(std::move(piece));
  }
  return PiecewisePolynomial(std::move(pieces));
}

absl::StatusOr<MinSnapSolution> SolveMinSnap(const MinSnapProblem& problem) {
  const std::size_t pieces = problem.durations_s.size();
  if (pieces == 0) return absl::InvalidArgumentError("min-snap needs at least one piece");
  if (problem.waypoints_m.size() + 1 != pieces) {
    return absl::InvalidArgumentError(
        absl::StrFormat("min-snap: %d waypoints need %d durations, got %d",
                        problem.waypoints_m.size(), problem.waypoints_m.size() + 1, pieces));
  }
  ALOFT_RETURN_IF_ERROR(CheckFinite("start", problem.start));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal", problem.goal));
  for (std::size_t i = 0; i < pieces; ++i) {
    const double t = problem.durations_s[i];
    if (!(std::isfinite(t) && t > 0)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("min-snap: duration %d must be finite and > 0, got %g", i, t));
    }
    if (i + 1 < pieces) {
      ALOFT_RETURN_IF_ERROR(CheckFinite(absl::StrFormat("waypoint %d", i), problem.waypoints_m[i]));
    }
  }

  // R = C^T M^-T Q M^-1 C (eq. 3.4), assembled over joints: piece i couples
  // joint i and joint i + 1, so R is block tridiagonal.
  const Eigen::Index joints = static_cast<Eigen::Index>(pieces) + 1;
  const Eigen::Index n = kD * joints;
  Eigen::MatrixXd r = Eigen::MatrixXd::Zero(n, n);
  for (std::size_t i = 0; i < pieces; ++i) {
    const Eigen::MatrixXd m_inv = EndpointMapping(problem.durations_s[i]).inverse();
    const Eigen::MatrixXd local = m_inv.transpose() * SnapCostMatrix(problem.durations_s[i]) * m_inv;
    r.block<kN, kN>(static_cast<Eigen::Index>(kD * i), static_cast<Eigen::Index>(kD * i)) += local;
  }

  // Fixed: all four derivatives at the two ends, position at inner joints.
  std::vector<Eigen::Index> fixed, free;
  for (Eigen::Index j = 0; j < joints; ++j) {
    for (Eigen::Index k = 0; k < kD; ++k) {
      const bool end = (j == 0 || j == joints - 1);
      (end || k == 0 ? fixed : free).push_back(kD * j + k);
    }
  }
  Eigen::Matrix<double, Eigen::Dynamic, 3> d(n, 3);
  const auto set_state = [&](Eigen::Index joint, const State& s) {
    d.row(kD * joint + 0) = s.position_m.transpose();
    d.row(kD * joint + 1) = s.velocity_mps.transpose();
    d.row(kD * joint + 2) = s.acceleration_mps2.transpose();
    d.row(kD * joint + 3) = s.jerk_mps3.transpose();
  };
  set_state(0, problem.start);
  set_state(joints - 1, problem.goal);
  for (Eigen::Index j = 1; j + 1 < joints; ++j) {
    d.row(kD * j) = problem.waypoints_m[static_cast<std::size_t>(j - 1)].transpose();
  }

  if (!free.empty()) {
    const Eigen::Index nf = static_cast<Eigen::Index>(fixed.size());
    const Eigen::Index np = static_cast<Eigen::Index>(free.size());
    Eigen::MatrixXd r_pp(np, np), r_pf(np, nf);
    Eigen::Matrix<double, Eigen::Dynamic, 3> d_f(nf, 3);
    for (Eigen::Index a = 0; a < np; ++a) {
      for (Eigen::Index b = 0; b < np; ++b) r_pp(a, b) = r(free[a], free[b]);
      for (Eigen::Index b = 0; b < nf; ++b) r_pf(a, b) = r(free[a], fixed[b]);
    }
    for (Eigen::Index b = 0; b < nf; ++b) d_f.row(b) = d.row(fixed[b]);
    // eq. 3.5 minimised over d_P: R_PP d_P = -R_PF d_F (R_PP is positive
    // definite: snap energy is strictly convex in the free derivatives).
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(r_pp);
    if (ldlt.info() != Eigen::Success) {
      return absl::InternalError("min-snap: R_PP factorization failed");
    }
    const Eigen::Matrix<double, Eigen::Dynamic, 3> d_p = ldlt.solve(-r_pf * d_f);
    if (!d_p.allFinite()) {
      return absl::InvalidArgumentError(
          "min-snap: ill-conditioned problem (durations too far apart in scale)");
    }
    for (Eigen::Index a = 0; a < np; ++a) d.row(free[a]) = d_p.row(a);
  }

  MinSnapSolution solution;
  solution.joint_derivatives = d;
  solution.trajectory = TrajectoryFromJointDerivatives(d, problem.durations_s);
  solution.snap_energy = solution.trajectory.DerivativeEnergy(4);
  return solution;
}

absl::StatusOr<MinSnapSolution> RefineSegmentTimes(MinSnapProblem& problem,
                                                   const TimeRefinementOptions& options) {
  ALOFT_ASSIGN_OR_RETURN(MinSnapSolution best, SolveMinSnap(problem));
  const std::size_t n = problem.durations_s.size();
  if (n < 2) return best;
  const std::vector<double> initial = problem.durations_s;
  const auto energy = [&](const std::vector<double>& t) -> absl::StatusOr<double> {
    MinSnapProblem trial = problem;
    trial.durations_s = t;
    ALOFT_ASSIGN_OR_RETURN(MinSnapSolution s, SolveMinSnap(trial));
    return s.snap_energy;
  };
  double step = 0.1;  // fraction of the mean duration moved per iteration
  double total = 0.0;
  for (double t : initial) total += t;
  for (int it = 0; it < options.max_iterations; ++it) {
    // Central-difference gradient in log-duration (scale-free).
    Eigen::VectorXd g(static_cast<Eigen::Index>(n));
    for (std::size_t i = 0; i < n; ++i) {
      const double h = 1e-4 * problem.durations_s[i];
      std::vector<double> up = problem.durations_s, down = problem.durations_s;
      up[i] += h;
      down[i] -= h;
      ALOFT_ASSIGN_OR_RETURN(double e_up, energy(up));
      ALOFT_ASSIGN_OR_RETURN(double e_down, energy(down));
      g[static_cast<Eigen::Index>(i)] = (e_up - e_down) / (2 * h) * problem.durations_s[i];
    }
    // Keep the total time: move along the gradient's projection on sum(dT) = 0.
    Eigen::VectorXd dt(static_cast<Eigen::Index>(n));
    for (std::size_t i = 0; i < n; ++i) dt[static_cast<Eigen::Index>(i)] = -g[static_cast<Eigen::Index>(i)] * problem.durations_s[i];
    dt.array() -= dt.mean();
    if (dt.norm() == 0.0) break;
    dt *= step * total / static_cast<double>(n) / dt.cwiseAbs().maxCoeff();
    bool improved = false;
    for (int backtrack = 0; backtrack < 12 && !improved; ++backtrack, dt *= 0.5) {
      std::vector<double> trial = problem.durations_s;
      bool valid = true;
      for (std::size_t i = 0; i < n; ++i) {
        trial[i] += dt[static_cast<Eigen::Index>(i)];
        valid = valid && trial[i] >= options.min_fraction * initial[i];
      }
      if (!valid) continue;
      ALOFT_ASSIGN_OR_RETURN(double e, energy(trial));
      if (e < best.snap_energy) {
        const double gain = (best.snap_energy - e) / best.snap_energy;
        problem.durations_s = trial;
        ALOFT_ASSIGN_OR_RETURN(best, SolveMinSnap(problem));
        improved = true;
        if (gain < options.relative_tolerance) return best;
      }
    }
    if (!improved) break;
  }
  return best;
}

}  // namespace aloft
