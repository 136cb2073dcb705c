#include "planners/solver/least_squares.h"

#include <chrono>
#include <cmath>

#include <ceres/ceres.h>
#include <ceres/gradient_checker.h>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"

namespace aloft::solver {

namespace {

class FunctionCost final : public ceres::CostFunction {
 public:
  FunctionCost(const ResidualFunction& r, int m, int n, bool analytic, double step)
      : r_(r), n_(n), analytic_(analytic), step_(step) {
    set_num_residuals(m);
    mutable_parameter_block_sizes()->push_back(n);
  }

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const Eigen::Map<const Eigen::VectorXd> x(parameters[0], n_);
    Eigen::VectorXd res;
    Eigen::MatrixXd jac;
    const bool want_jacobian = jacobians != nullptr && jacobians[0] != nullptr;
    if (!r_(x, &res, want_jacobian && analytic_ ? &jac : nullptr)) return false;
    if (res.size() != num_residuals() || !res.allFinite()) return false;
    Eigen::Map<Eigen::VectorXd>(residuals, num_residuals()) = res;
    if (!want_jacobian) return true;
    if (!analytic_) {
      // Central differences, column by column.
      jac.resize(num_residuals(), n_);
      Eigen::VectorXd xp = x, rp, rm;
      for (int j = 0; j < n_; ++j) {
        const double h = step_ * std::max(1.0, std::abs(x[j]));
        xp[j] = x[j] + h;
        if (!r_(xp, &rp, nullptr)) return false;
        xp[j] = x[j] - h;
        if (!r_(xp, &rm, nullptr)) return false;
        xp[j] = x[j];
        jac.col(j) = (rp - rm) / (2 * h);
      }
    }
    if (jac.rows() != num_residuals() || jac.cols() != n_ || !jac.allFinite()) return false;
    // Ceres wants row-major Jacobians.
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
        jacobians[0], num_residuals(), n_) = jac;
    return true;
  }

 private:
  const ResidualFunction& r_;
  int n_;
  bool analytic_;
  double step_;
};

// A ResidualBlock as Ceres sees it.
class BlockCost final : public ceres::CostFunction {
 public:
  BlockCost(const ResidualBlock& block, const std::vector<int>& block_sizes) : block_(block) {
    set_num_residuals(block.num_residuals);
    for (const int b : block.blocks) mutable_parameter_block_sizes()->push_back(block_sizes[static_cast<std::size_t>(b)]);
  }
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    return block_.evaluate(parameters, residuals, jacobians);
  }

 private:
  const ResidualBlock& block_;
};

absl::Status CheckBlockProblem(const BlockProblem& p, const std::vector<Eigen::VectorXd>& values) {
  if (values.size() != p.block_sizes.size() || (!p.constant.empty() && p.constant.size() != p.block_sizes.size())) {
    return absl::InvalidArgumentError("block least squares: one value vector (and constant flag) per block");
  }
  for (std::size_t b = 0; b < values.size(); ++b) {
    if (p.block_sizes[b] <= 0 || values[b].size() != p.block_sizes[b] || !values[b].allFinite()) {
      return absl::InvalidArgumentError(absl::StrFormat("block least squares: block %d is empty, mis-sized or not finite", b));
    }
  }
  for (const ResidualBlock& r : p.residuals) {
    if (r.num_residuals <= 0 || r.blocks.empty() || !r.evaluate) {
      return absl::InvalidArgumentError("block least squares: a residual block without residuals, blocks or function");
    }
    for (const int b : r.blocks) {
      if (b < 0 || b >= static_cast<int>(values.size())) {
        return absl::InvalidArgumentError(absl::StrFormat("block least squares: unknown block %d", b));
      }
    }
  }
  return absl::OkStatus();
}

class StopCallback final : public ceres::IterationCallback {
 public:
  explicit StopCallback(const StopCondition& stop) : stop_(stop) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    if (stop_.ShouldStop(static_cast<std::uint64_t>(s.iteration))) {
      fired = true;
      return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
    }
    return ceres::SOLVER_CONTINUE;
  }
  bool fired = false;

 private:
  const StopCondition& stop_;
};

// Solves a built problem with the options' tolerances and stop condition
// and reports it; t0 is when the caller began (its set-up is timed too).
LeastSquaresSummary Run(ceres::Problem& problem, ceres::LinearSolverType linear_solver,
                        const LeastSquaresOptions& options, std::chrono::steady_clock::time_point t0) {
  ceres::Solver::Options o;
  o.max_num_iterations = options.max_iterations;
  o.function_tolerance = options.function_tolerance;
  o.gradient_tolerance = options.gradient_tolerance;
  o.parameter_tolerance = options.parameter_tolerance;
  o.linear_solver_type = linear_solver;
  o.logging_type = ceres::SILENT;
  o.minimizer_progress_to_stdout = false;
  o.num_threads = 1;  // the server runs many sessions; no nested thread pools
  StopCallback callback(options.stop);
  o.callbacks.push_back(&callback);
  ceres::Solver::Summary s;
  ceres::Solve(o, &problem, &s);
  LeastSquaresSummary summary;
  summary.iterations = static_cast<int>(s.iterations.size());
  summary.initial_cost = s.initial_cost;
  summary.final_cost = s.final_cost;
  summary.message = s.message;
  if (callback.fired) {
    summary.status = LeastSquaresStatus::kStopped;
  } else if (s.termination_type == ceres::CONVERGENCE) {
    summary.status = LeastSquaresStatus::kConverged;
  } else if (s.termination_type == ceres::NO_CONVERGENCE) {
    summary.status = LeastSquaresStatus::kMaxIterations;
  } else {
    summary.status = LeastSquaresStatus::kFailure;
  }
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return summary;
}

}  // namespace

const char* ToString(LeastSquaresStatus status) {
  switch (status) {
    case LeastSquaresStatus::kConverged: return "CONVERGED";
    case LeastSquaresStatus::kMaxIterations: return "MAX_ITERATIONS";
    case LeastSquaresStatus::kStopped: return "STOPPED";
    case LeastSquaresStatus::kFailure: return "FAILURE";
  }
  return "UNKNOWN";
}

std::string LeastSquaresSummary::BriefReport() const {
  return absl::StrFormat("%s after %d iterations: cost %.9g -> %.9g, %.2f ms%s%s", ToString(status),
                         iterations, initial_cost, final_cost, seconds * 1e3,
                         message.empty() ? "" : "; ", message);
}

absl::StatusOr<LeastSquaresSummary> SolveLeastSquares(const ResidualFunction& r, int num_residuals,
                                                      bool analytic_jacobian, Eigen::VectorXd& x,
                                                      const LeastSquaresOptions& options) {
  const int n = static_cast<int>(x.size());
  if (n == 0 || num_residuals <= 0) {
    return absl::InvalidArgumentError("least squares: need at least one variable and one residual");
  }
  if (!x.allFinite()) return absl::InvalidArgumentError("least squares: the start must be finite");
  const auto t0 = std::chrono::steady_clock::now();
  ceres::Problem::Options problem_options;
  problem_options.cost_function_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  problem.AddResidualBlock(new FunctionCost(r, num_residuals, n, analytic_jacobian, options.numeric_step),
                           nullptr, x.data());
  return Run(problem, ceres::DENSE_QR, options, t0);
}

absl::StatusOr<LeastSquaresSummary> SolveBlockLeastSquares(const BlockProblem& p, std::vector<Eigen::VectorXd>* values,
                                                           const LeastSquaresOptions& options) {
  ALOFT_RETURN_IF_ERROR(CheckBlockProblem(p, *values));
  const auto t0 = std::chrono::steady_clock::now();
  ceres::Problem::Options problem_options;
  problem_options.cost_function_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  for (std::size_t b = 0; b < values->size(); ++b) problem.AddParameterBlock((*values)[b].data(), p.block_sizes[b]);
  for (const ResidualBlock& r : p.residuals) {
    std::vector<double*> blocks;
    for (const int b : r.blocks) blocks.push_back((*values)[static_cast<std::size_t>(b)].data());
    problem.AddResidualBlock(new BlockCost(r, p.block_sizes), nullptr, blocks);
  }
  for (std::size_t b = 0; b < p.constant.size(); ++b) {
    if (p.constant[b]) problem.SetParameterBlockConstant((*values)[b].data());
  }
  return Run(problem, ceres::SPARSE_NORMAL_CHOLESKY, options, t0);
}

absl::StatusOr<double> CheckBlockJacobians(const BlockProblem& p, const std::vector<Eigen::VectorXd>& values) {
  ALOFT_RETURN_IF_ERROR(CheckBlockProblem(p, values));
  double worst = 0.0;
  for (const ResidualBlock& r : p.residuals) {
    std::vector<Eigen::VectorXd> x;
    for (const int b : r.blocks) x.push_back(values[static_cast<std::size_t>(b)]);
    const auto evaluate = [&](Eigen::VectorXd* residuals, std::vector<Eigen::MatrixXd>* jacobians) {
      std::vector<const double*> params;
      for (const Eigen::VectorXd& v : x) params.push_back(v.data());
      residuals->resize(r.num_residuals);
      std::vector<std::vector<double>> rows;
      std::vector<double*> out;
      if (jacobians != nullptr) {
        for (const Eigen::VectorXd& v : x) rows.emplace_back(static_cast<std::size_t>(r.num_residuals * v.size()));
        for (auto& row : rows) out.push_back(row.data());
      }
      if (!r.evaluate(params.data(), residuals->data(), jacobians != nullptr ? out.data() : nullptr)) return false;
      if (jacobians != nullptr) {
        jacobians->clear();
        for (std::size_t k = 0; k < x.size(); ++k) {
          jacobians->push_back(Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
              rows[k].data(), r.num_residuals, x[k].size()));
        }
      }
      return true;
    };
    Eigen::VectorXd r0, rp, rm;
    std::vector<Eigen::MatrixXd> analytic;
    if (!evaluate(&r0, &analytic)) return absl::InvalidArgumentError("a residual block failed to evaluate");
    // Central differences, entry by entry; each entry's difference relative
    // to the larger of the two, or to 1 where both are below 1.
    for (std::size_t k = 0; k < x.size(); ++k) {
      for (Eigen::Index j = 0; j < x[k].size(); ++j) {
        const double x0 = x[k][j], h = 1e-6 * std::max(1.0, std::abs(x0));
        x[k][j] = x0 + h;
        const bool up = evaluate(&rp, nullptr);
        x[k][j] = x0 - h;
        const bool down = evaluate(&rm, nullptr);
        x[k][j] = x0;
        if (!up || !down) return absl::InvalidArgumentError("a residual block failed to evaluate near the point");
        const Eigen::VectorXd numeric = (rp - rm) / (2.0 * h);
        const Eigen::VectorXd a = analytic[k].col(j);
        const Eigen::ArrayXd scale = a.cwiseAbs().cwiseMax(numeric.cwiseAbs()).cwiseMax(1.0).array();
        worst = std::max(worst, ((a - numeric).cwiseAbs().array() / scale).maxCoeff());
      }
    }
  }
  return worst;
}

absl::StatusOr<CeresJacobianCheck> CheckBlockJacobiansWithCeres(const BlockProblem& p,
                                                                const std::vector<Eigen::VectorXd>& values,
                                                                double relative_precision) {
  ALOFT_RETURN_IF_ERROR(CheckBlockProblem(p, values));
  ceres::NumericDiffOptions numeric;
  numeric.ridders_relative_initial_step_size = 1e-6;
  CeresJacobianCheck out;
  for (const ResidualBlock& r : p.residuals) {
    const BlockCost cost(r, p.block_sizes);
    const ceres::GradientChecker checker(&cost, static_cast<const std::vector<const ceres::Manifold*>*>(nullptr),
                                         numeric);
    std::vector<const double*> parameters;
    for (const int b : r.blocks) parameters.push_back(values[static_cast<std::size_t>(b)].data());
    ceres::GradientChecker::ProbeResults results;
    if (!checker.Probe(parameters.data(), relative_precision, &results)) {
      if (out.failed == 0) out.error_log = results.error_log;
      ++out.failed;
    }
    out.worst_relative_error = std::max(out.worst_relative_error, results.maximum_relative_error);
    ++out.blocks;
  }
  return out;
}

}  // namespace aloft::solver
