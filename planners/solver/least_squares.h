// Thin wrapper of Ceres for nonlinear least squares, min 1/2 |r|^2, in the
// Options/Summary style of the conic solver: one dense residual function of
// one vector, or a sparse problem of residual blocks over parameter blocks
// (each residual depends on a few blocks: Ceres' sparse normal Cholesky
// then exploits the banded structure of, say, a B-spline's control points).
// Ceres headers stay in the .cc (they are slow to compile).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "planners/common/stop_condition.h"

namespace aloft::solver {

struct LeastSquaresOptions {
  int max_iterations = 100;
  double function_tolerance = 1e-12;
  double gradient_tolerance = 1e-12;
  double parameter_tolerance = 1e-12;
  // When the residual function gives no Jacobian, central differences are
  // used with this relative step.
  double numeric_step = 1e-6;
  // Checked after every iteration.
  StopCondition stop;
};

enum class LeastSquaresStatus { kConverged, kMaxIterations, kStopped, kFailure };
const char* ToString(LeastSquaresStatus status);

struct LeastSquaresSummary {
  LeastSquaresStatus status = LeastSquaresStatus::kFailure;
  std::string message;
  int iterations = 0;
  double initial_cost = 0.0;  // 1/2 |r|^2
  double final_cost = 0.0;
  double seconds = 0.0;
  std::string BriefReport() const;
};

// r(x, residuals, jacobian): fills residuals (num_residuals) and, when
// jacobian is not null, the num_residuals x n Jacobian. Returns false where
// r is undefined (the step is rejected).
using ResidualFunction =
    std::function<bool(const Eigen::VectorXd& x, Eigen::VectorXd* residuals, Eigen::MatrixXd* jacobian)>;

// x is the start and receives the result. `analytic_jacobian` false makes
// the wrapper difference r numerically instead of asking for the Jacobian.
absl::StatusOr<LeastSquaresSummary> SolveLeastSquares(const ResidualFunction& r, int num_residuals,
                                                      bool analytic_jacobian, Eigen::VectorXd& x,
                                                      const LeastSquaresOptions& options);

// A residual block: `num_residuals` residuals of the parameter blocks
// listed in `blocks`. evaluate(params, residuals, jacobians): params[k] is
// block blocks[k]'s values; jacobians is null, or jacobians[k] is null or
// the num_residuals x size(blocks[k]) Jacobian, row-major. Returns false
// where the residuals are undefined (the step is rejected).
struct ResidualBlock {
  std::vector<int> blocks;
  int num_residuals = 0;
  std::function<bool(const double* const* params, double* residuals, double** jacobians)> evaluate;
};

struct BlockProblem {
  std::vector<int> block_sizes;
  std::vector<bool> constant;  // per block: held fixed (empty: none)
  std::vector<ResidualBlock> residuals;
};

// Levenberg-Marquardt on the blocks (sparse normal Cholesky), from and into
// `values` (one vector per block, sized as block_sizes). INVALID_ARGUMENT
// for mismatched sizes, unknown block indices or a non-finite start.
absl::StatusOr<LeastSquaresSummary> SolveBlockLeastSquares(const BlockProblem& problem,
                                                           std::vector<Eigen::VectorXd>* values,
                                                           const LeastSquaresOptions& options);

// The largest error of every residual block's analytic Jacobians against
// central differences at `values` (relative step 1e-6): each entry's
// difference over the larger of the two entries, or over 1 where both are
// below 1.
absl::StatusOr<double> CheckBlockJacobians(const BlockProblem& problem, const std::vector<Eigen::VectorXd>& values);

// The same blocks, as Ceres sees them in SolveBlockLeastSquares, through
// ceres::GradientChecker (Ceres' own numeric differentiation) at `values`:
// the worst relative error over the blocks and how many exceed
// relative_precision (the first one's report in error_log). The checker's
// Ridders extrapolation starts from a step of 1e-6 of each parameter: its
// default, 1e-2, is 5 cm for a coordinate 5 m out, across the kinks where
// a penalty starts, and reports errors that are not there.
struct CeresJacobianCheck {
  int blocks = 0;
  int failed = 0;
  double worst_relative_error = 0.0;
  std::string error_log;
};
absl::StatusOr<CeresJacobianCheck> CheckBlockJacobiansWithCeres(const BlockProblem& problem,
                                                                const std::vector<Eigen::VectorXd>& values,
                                                                double relative_precision);

}  // namespace aloft::solver
