#include "planners/solver/newton_trust_region.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <Eigen/Cholesky>

#include "absl/strings/str_format.h"

namespace aloft::solver {

const char* ToString(NewtonStatus status) {
  switch (status) {
    case NewtonStatus::kConverged: return "CONVERGED";
    case NewtonStatus::kMaxIterations: return "MAX_ITERATIONS";
    case NewtonStatus::kStopped: return "STOPPED";
    case NewtonStatus::kStalled: return "STALLED";
    case NewtonStatus::kNonFinite: return "NON_FINITE";
  }
  return "UNKNOWN";
}

std::string NewtonSummary::BriefReport() const {
  return absl::StrFormat("newton-tr %s: %d iterations, %d evaluations, cost %.6g -> %.6g, %.3f ms", ToString(status),
                         iterations, evaluations, initial_cost, final_cost, 1e3 * seconds);
}

namespace {

// Cholesky factor of a symmetric positive definite matrix with half
// bandwidth w, and solves with it. Only the band of `l` is used.
class BandedCholesky {
 public:
  // False when the matrix is not (numerically) positive definite.
  bool Compute(const Eigen::MatrixXd& a, Eigen::Index w) {
    const Eigen::Index n = a.rows();
    w_ = w;
    l_.resize(n, n);
    for (Eigen::Index j = 0; j < n; ++j) {
      const Eigen::Index k0 = std::max<Eigen::Index>(0, j - w);
      double d = a(j, j);
      for (Eigen::Index k = k0; k < j; ++k) d -= l_(j, k) * l_(j, k);
      if (!(d > 0.0) || !std::isfinite(d)) return false;
      const double ljj = std::sqrt(d);
      l_(j, j) = ljj;
      const Eigen::Index i_end = std::min(n, j + w + 1);
      for (Eigen::Index i = j + 1; i < i_end; ++i) {
        double v = a(i, j);
        for (Eigen::Index k = std::max<Eigen::Index>(0, i - w); k < j; ++k) v -= l_(i, k) * l_(j, k);
        l_(i, j) = v / ljj;
      }
    }
    return true;
  }
  Eigen::VectorXd Solve(const Eigen::VectorXd& b) const {
    const Eigen::Index n = b.size();
    Eigen::VectorXd y = b;
    for (Eigen::Index i = 0; i < n; ++i) {  // L y = b
      for (Eigen::Index k = std::max<Eigen::Index>(0, i - w_); k < i; ++k) y(i) -= l_(i, k) * y(k);
      y(i) /= l_(i, i);
    }
    for (Eigen::Index i = n - 1; i >= 0; --i) {  // L^T x = y
      for (Eigen::Index k = i + 1; k < std::min(n, i + w_ + 1); ++k) y(i) -= l_(k, i) * y(k);
      y(i) /= l_(i, i);
    }
    return y;
  }

 private:
  Eigen::MatrixXd l_;
  Eigen::Index w_ = 0;
};

}  // namespace

absl::StatusOr<NewtonSummary> MinimizeNewtonTrustRegion(const TwiceDifferentiableObjective& f, Eigen::VectorXd& x,
                                                        const NewtonTrustRegionOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  if (x.size() == 0) return absl::InvalidArgumentError("newton-tr: no variables");
  if (!x.allFinite()) return absl::InvalidArgumentError("newton-tr: non-finite start");
  const Eigen::Index n = x.size();

  NewtonSummary summary;
  Eigen::VectorXd g(n);
  Eigen::MatrixXd h(n, n);
  double cost = f(x, &g, &h);
  ++summary.evaluations;
  if (!std::isfinite(cost) || !g.allFinite() || !h.allFinite()) {
    return absl::InvalidArgumentError("newton-tr: non-finite cost or derivatives at the start");
  }
  summary.initial_cost = cost;
  double lambda = options.initial_lambda;
  Eigen::VectorXd trial(n), dx(n);
  Eigen::MatrixXd damped(n, n);
  Eigen::LLT<Eigen::MatrixXd> llt(n);
  BandedCholesky banded;
  const bool use_band = options.bandwidth >= 0 && options.bandwidth < n - 1;
  bool have_derivatives = true;  // g and h belong to x
  summary.status = NewtonStatus::kMaxIterations;

  for (int it = 0; it < options.max_iterations; ++it) {
    if (options.stop.ShouldStop(static_cast<std::uint64_t>(it))) {
      summary.status = NewtonStatus::kStopped;
      break;
    }
    if (!have_derivatives) {
      cost = f(x, &g, &h);
      ++summary.evaluations;
      have_derivatives = true;
    }
    if (g.lpNorm<Eigen::Infinity>() <= options.gradient_tolerance) {
      summary.status = NewtonStatus::kConverged;
      break;
    }
    // Marquardt scaling: damping proportional to each variable's curvature.
    const double diag_floor = 1e-12 * std::max(1.0, h.diagonal().cwiseAbs().maxCoeff());
    const Eigen::VectorXd scale = h.diagonal().cwiseAbs().cwiseMax(diag_floor);

    NewtonIteration record;
    // Grow lambda until H + lambda D is positive definite.
    bool solved = false;
    while (lambda <= options.max_lambda) {
      damped = h;
      damped.diagonal() += lambda * scale;
      if (use_band ? banded.Compute(damped, options.bandwidth) : (llt.compute(damped), llt.info() == Eigen::Success)) {
        solved = true;
        break;
      }
      lambda = std::max(lambda * options.grow, options.min_lambda);
    }
    if (!solved) {
      summary.status = NewtonStatus::kStalled;
      break;
    }
    dx = use_band ? banded.Solve(-g) : Eigen::VectorXd(llt.solve(-g));
    record.lambda = lambda;
    record.step_norm = dx.norm();
    // Decrease the quadratic model predicts: -(g.dx + dx.H.dx / 2).
    record.predicted_decrease = -(g.dot(dx) + 0.5 * dx.dot(h * dx));
    trial = x + dx;
    const double trial_cost = f(trial, nullptr, nullptr);
    ++summary.evaluations;
    ++summary.iterations;
    record.trial_cost = trial_cost;
    const double actual = cost - trial_cost;
    record.ratio = record.predicted_decrease > 0.0 ? actual / record.predicted_decrease : -1.0;
    record.accepted = std::isfinite(trial_cost) && trial_cost < cost;
    if (record.accepted) {
      x = trial;
      cost = trial_cost;
      have_derivatives = false;
    }
    record.cost = cost;
    if (record.accepted && record.ratio > options.good_ratio) {
      lambda = std::max(lambda / options.shrink, options.min_lambda);
    } else if (!record.accepted || record.ratio < options.poor_ratio) {
      lambda = std::min(lambda * options.grow, options.max_lambda);
    }
    summary.history.push_back(record);
    if (record.accepted && actual <= options.relative_cost_tolerance * std::max(1.0, std::abs(cost))) {
      summary.status = NewtonStatus::kConverged;
      break;
    }
    if (!record.accepted && lambda >= options.max_lambda) {
      summary.status = NewtonStatus::kStalled;
      break;
    }
  }
  summary.final_cost = cost;
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return summary;
}

}  // namespace aloft::solver
