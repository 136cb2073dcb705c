// Newton's method with a Levenberg-Marquardt trust region (thesis eq. 3.12,
// after Nocedal & Wright ch. 4): each step solves
//   (H + lambda D) dx = -g,  D = diag(max(|diag H|, floor)),
// and the damping lambda plays the part of an inverse trust radius. A step
// is accepted only when it lowers f, so accepted costs never increase; the
// ratio of actual to predicted decrease adapts lambda (shrink it on a good
// model, grow it on a poor one or a rejected step). An indefinite H + lambda D
// (Cholesky fails) also grows lambda. Marquardt's diagonal scaling makes the
// damping independent of the variables' units (metres, m/s, m/s^3 mix here).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "planners/common/stop_condition.h"

namespace aloft::solver {

struct NewtonTrustRegionOptions {
  int max_iterations = 50;  // accepted or rejected steps, i.e. Hessian solves
  // "Initialized with a large value to ensure convergence" (§3.2.2): the
  // first steps are short, gradient-like ones.
  double initial_lambda = 1.0;
  double min_lambda = 1e-10;
  double max_lambda = 1e12;
  double good_ratio = 0.75;   // ratio above: lambda /= shrink
  double poor_ratio = 0.25;   // ratio below (or rejected): lambda *= grow
  double shrink = 3.0;
  double grow = 4.0;
  // Converged when max |g_i| falls below this, or an accepted step lowers f
  // by less than relative_cost_tolerance * max(1, |f|).
  double gradient_tolerance = 1e-9;
  double relative_cost_tolerance = 1e-10;
  StopCondition stop;  // checked before every step; the best point is kept
  // H is banded: H(i, j) = 0 whenever |i - j| > bandwidth (< 0: dense).
  // The damped system is then factored by banded Cholesky in
  // O(n bandwidth^2) instead of O(n^3): piecewise polynomials couple only
  // the variables of neighbouring joints.
  int bandwidth = -1;
};

enum class NewtonStatus { kConverged, kMaxIterations, kStopped, kStalled, kNonFinite };
const char* ToString(NewtonStatus status);

struct NewtonIteration {
  double cost = 0.0;         // after the step (unchanged when rejected)
  double trial_cost = 0.0;   // f at x + dx
  double predicted_decrease = 0.0;
  double ratio = 0.0;        // actual / predicted decrease
  double lambda = 0.0;       // damping the step was solved with
  double step_norm = 0.0;
  bool accepted = false;
};

struct NewtonSummary {
  NewtonStatus status = NewtonStatus::kMaxIterations;
  int iterations = 0;
  int evaluations = 0;       // cost evaluations (with or without derivatives)
  double initial_cost = 0.0;
  double final_cost = 0.0;
  double seconds = 0.0;
  std::vector<NewtonIteration> history;
  std::string BriefReport() const;
};

// f(x, g, H): the cost at x; fills the gradient and Hessian when the pointers
// are not null (H symmetric, possibly indefinite).
using TwiceDifferentiableObjective =
    std::function<double(const Eigen::VectorXd& x, Eigen::VectorXd* gradient, Eigen::MatrixXd* hessian)>;

// Minimizes from x (updated in place to the best point found).
// INVALID_ARGUMENT for an empty or non-finite start or a non-finite cost,
// gradient or Hessian at the start.
absl::StatusOr<NewtonSummary> MinimizeNewtonTrustRegion(const TwiceDifferentiableObjective& f, Eigen::VectorXd& x,
                                                        const NewtonTrustRegionOptions& options);

}  // namespace aloft::solver
