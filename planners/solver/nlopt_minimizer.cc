#include "planners/solver/nlopt_minimizer.h"

#include <chrono>
#include <cmath>

#include <nlopt.h>

#include "absl/strings/str_format.h"

namespace aloft::solver {

namespace {

struct CallbackData {
  const SmoothObjective* f;
  const StopCondition* stop;
  nlopt_opt opt;
  int n;
  int evaluations = 0;
  bool stopped = false;
  bool non_finite = false;
};

double Callback(unsigned n, const double* x, double* grad, void* data) {
  auto* d = static_cast<CallbackData*>(data);
  if (d->stop->ShouldStop(static_cast<std::uint64_t>(d->evaluations))) {
    d->stopped = true;
    nlopt_force_stop(d->opt);
    return HUGE_VAL;
  }
  ++d->evaluations;
  const Eigen::Map<const Eigen::VectorXd> xv(x, n);
  Eigen::VectorXd g;
  const double value = (*d->f)(xv, grad ? &g : nullptr);
  if (grad) {
    if (g.size() != static_cast<Eigen::Index>(n)) g = Eigen::VectorXd::Constant(n, std::nan(""));
    Eigen::Map<Eigen::VectorXd>(grad, n) = g;
  }
  if (!std::isfinite(value) || (grad && !g.allFinite())) {
    d->non_finite = true;
    nlopt_force_stop(d->opt);
  }
  return value;
}

nlopt_algorithm ToNlopt(NloptOptions::Algorithm a) {
  switch (a) {
    case NloptOptions::Algorithm::kLbfgs: return NLOPT_LD_LBFGS;
    case NloptOptions::Algorithm::kTnewton: return NLOPT_LD_TNEWTON_PRECOND_RESTART;
    case NloptOptions::Algorithm::kMma: return NLOPT_LD_MMA;
    case NloptOptions::Algorithm::kSlsqp: return NLOPT_LD_SLSQP;
  }
  return NLOPT_LD_LBFGS;
}

}  // namespace

const char* ToString(NloptStatus status) {
  switch (status) {
    case NloptStatus::kConverged: return "CONVERGED";
    case NloptStatus::kMaxEvaluations: return "MAX_EVALUATIONS";
    case NloptStatus::kStopped: return "STOPPED";
    case NloptStatus::kRoundoffLimited: return "ROUNDOFF_LIMITED";
    case NloptStatus::kFailure: return "FAILURE";
  }
  return "UNKNOWN";
}

std::string NloptSummary::BriefReport() const {
  return absl::StrFormat("%s after %d evaluations: cost %.9g -> %.9g, %.2f ms%s%s", ToString(status),
                         evaluations, initial_cost, final_cost, seconds * 1e3,
                         message.empty() ? "" : "; ", message);
}

absl::StatusOr<NloptSummary> MinimizeWithNlopt(const SmoothObjective& f, Eigen::VectorXd& x,
                                               const NloptOptions& options,
                                               const Eigen::VectorXd& lower,
                                               const Eigen::VectorXd& upper) {
  const int n = static_cast<int>(x.size());
  if (n == 0) return absl::InvalidArgumentError("nlopt: no variables");
  if (!x.allFinite()) return absl::InvalidArgumentError("nlopt: the start must be finite");
  if ((lower.size() != 0 && lower.size() != n) || (upper.size() != 0 && upper.size() != n)) {
    return absl::InvalidArgumentError("nlopt: bounds must be empty or of the variables' size");
  }
  if ((lower.size() && (x.array() < lower.array()).any()) || (upper.size() && (x.array() > upper.array()).any())) {
    return absl::InvalidArgumentError("nlopt: the start lies outside the bounds");
  }
  const auto t0 = std::chrono::steady_clock::now();
  nlopt_opt opt = nlopt_create(ToNlopt(options.algorithm), static_cast<unsigned>(n));
  if (opt == nullptr) return absl::InternalError("nlopt: cannot create the optimizer");
  CallbackData data{&f, &options.stop, opt, n};
  nlopt_set_min_objective(opt, Callback, &data);
  nlopt_set_ftol_rel(opt, options.relative_cost_tolerance);
  nlopt_set_xtol_rel(opt, options.relative_x_tolerance);
  nlopt_set_maxeval(opt, options.max_evaluations);
  if (lower.size()) nlopt_set_lower_bounds(opt, lower.data());
  if (upper.size()) nlopt_set_upper_bounds(opt, upper.data());

  NloptSummary summary;
  summary.initial_cost = f(x, nullptr);
  Eigen::VectorXd best = x;
  double cost = summary.initial_cost;
  const nlopt_result r = nlopt_optimize(opt, best.data(), &cost);
  nlopt_destroy(opt);
  summary.evaluations = data.evaluations;
  if (data.stopped) {
    summary.status = NloptStatus::kStopped;
    summary.message = "stop condition fired";
  } else if (data.non_finite) {
    summary.status = NloptStatus::kFailure;
    summary.message = "the objective or its gradient was not finite";
  } else if (r == NLOPT_MAXEVAL_REACHED) {
    summary.status = NloptStatus::kMaxEvaluations;
  } else if (r == NLOPT_ROUNDOFF_LIMITED) {
    summary.status = NloptStatus::kRoundoffLimited;
  } else if (r > 0) {
    summary.status = NloptStatus::kConverged;
  } else {
    summary.status = NloptStatus::kFailure;
    summary.message = absl::StrFormat("nlopt returned %d", static_cast<int>(r));
  }
  // Keep the result only if it is a finite improvement.
  if (best.allFinite() && std::isfinite(cost) && cost <= summary.initial_cost) {
    x = best;
    summary.final_cost = cost;
  } else {
    summary.final_cost = summary.initial_cost;
  }
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return summary;
}

}  // namespace aloft::solver
