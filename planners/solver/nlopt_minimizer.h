// Thin wrapper of NLopt for smooth unconstrained or bound-constrained
// minimization, in the Options/Summary style of the conic solver. The NLopt
// header stays in the .cc.
#pragma once

#include <functional>
#include <string>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "planners/common/stop_condition.h"

namespace aloft::solver {

struct NloptOptions {
  enum class Algorithm {
    kLbfgs,    // NLOPT_LD_LBFGS: quasi-Newton, bounds supported
    kTnewton,  // NLOPT_LD_TNEWTON_PRECOND_RESTART: truncated Newton
    kMma,      // NLOPT_LD_MMA: method of moving asymptotes
    kSlsqp,    // NLOPT_LD_SLSQP: sequential quadratic programming
  };
  Algorithm algorithm = Algorithm::kLbfgs;
  double relative_cost_tolerance = 1e-12;  // stop when a step changes f by less (relative)
  double relative_x_tolerance = 1e-10;     // or x by less (relative)
  int max_evaluations = 10000;
  // Checked at every evaluation; when it fires the best point so far is kept.
  StopCondition stop;
};

enum class NloptStatus { kConverged, kMaxEvaluations, kStopped, kRoundoffLimited, kFailure };
const char* ToString(NloptStatus status);

struct NloptSummary {
  NloptStatus status = NloptStatus::kFailure;
  std::string message;
  int evaluations = 0;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  double seconds = 0.0;
  std::string BriefReport() const;
};

// f(x, grad): the cost at x; when grad is not null, also its gradient.
using SmoothObjective = std::function<double(const Eigen::VectorXd& x, Eigen::VectorXd* grad)>;

// Minimizes from x (updated in place). lower/upper may be empty (no bound)
// or of x's size. INVALID_ARGUMENT for sizes that do not match, a start
// outside the bounds, or a non-finite start.
absl::StatusOr<NloptSummary> MinimizeWithNlopt(const SmoothObjective& f, Eigen::VectorXd& x,
                                               const NloptOptions& options,
                                               const Eigen::VectorXd& lower = {},
                                               const Eigen::VectorXd& upper = {});

}  // namespace aloft::solver
