// Thin wrapper of Ceres for dense nonlinear least squares,
// min_x 1/2 |r(x)|^2, in the Options/Summary style of the conic solver.
// Ceres headers stay in the .cc (they are slow to compile).
#pragma once

#include <functional>
#include <string>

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

}  // namespace aloft::solver
