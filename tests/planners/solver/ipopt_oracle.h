// Ipopt as an independent oracle for the conic solver (tests only): the same
// problem as a smooth NLP, each second-order cone written as s0 >= 0 and
// |s1|^2 - s0^2 <= 0 with s = b - A x.
#pragma once

#include <Eigen/Core>

#include "planners/solver/conic_solver.h"

namespace aloft::solver::testing {

struct OracleResult {
  bool converged = false;
  double objective = 0.0;
  Eigen::VectorXd x;
  double seconds = 0.0;
};

OracleResult SolveWithIpopt(const ConicProblem& problem, double tolerance = 1e-10);

}  // namespace aloft::solver::testing
