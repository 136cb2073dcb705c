// Primal-dual interior-point solver for convex quadratic cone programs
//
//   minimize    1/2 x^T P x + q^T x
//   subject to  A x + s = b,   s in K = K_1 x ... x K_p
//
// with K_i zero cones (equalities), nonnegative orthants and second-order
// cones (rotated cones enter through ProblemBuilder). The method is that of
// ECOS and Clarabel: a homogeneous embedding (so infeasible and unbounded
// problems end with certificates), Nesterov-Todd scaling, Mehrotra
// predictor-corrector steps, Ruiz equilibration, and a quasi-definite KKT
// system solved by sparse LDL^T with static and dynamic regularization and
// iterative refinement. The symbolic factorization is computed once per
// sparsity pattern; Update() re-solves the same shape with new numbers.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "planners/common/stop_condition.h"
#include "planners/solver/cones.h"

namespace aloft::solver {

using SparseMatrix = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;

struct ConicProblem {
  // n x n, symmetric positive semidefinite; only the upper triangle is read.
  SparseMatrix P;
  Eigen::VectorXd q;
  // m x n.
  SparseMatrix A;
  Eigen::VectorXd b;
  // Consecutive blocks of the m rows, in order; dims add up to m.
  std::vector<Cone> cones;
};

struct ConicOptions {
  double eps_abs = 1e-8;          // absolute feasibility and gap tolerance
  double eps_rel = 1e-8;          // relative feasibility and gap tolerance
  double eps_infeasible = 1e-8;   // certificate tolerance
  // Tolerances of a reduced-accuracy answer (SOLVED_INACCURATE), given when
  // the full ones cannot be reached (stagnation, iteration cap, numerical
  // trouble on degenerate or badly scaled problems).
  double eps_abs_reduced = 5e-5;
  double eps_rel_reduced = 5e-5;
  int max_iterations = 200;
  double step_fraction = 0.99;    // of the distance to the cone boundary
  bool equilibrate = true;
  // Ruiz passes. Full equilibration (10 passes) scales the Bezier programs'
  // rows up by ~200 against their jerk-dominated columns, and the starting
  // point's mu with them; 2 passes: 15 -> 13 iterations on point-cloud
  // SOCPs, 7 -> 6 on the Bezier QP, the random sweep's reduced-accuracy
  // endings 14 -> 1 of 1000, the time-optimal re-timing unchanged
  // (docs/benchmarks.md).
  int equilibrate_iterations = 2;
  // Added to the KKT diagonal, plus eps^2 times its largest entry. On 1000
  // random degenerate problems with the other defaults: 1e-7 and 3e-8 no
  // failures, 1e-8 five (an earlier solver: 1e-8 43, 1e-7 19, 1e-6 30);
  // 1e-7 keeps the margin.
  double static_regularization = 1e-7;
  double dynamic_epsilon = 1e-13;        // pivots below this...
  double dynamic_delta = 2e-7;           // ...are replaced by this
  int refinement_steps = 10;
  // Refinement stops once the KKT residual is below this, relative to the
  // right-hand side...
  double refinement_tolerance = 1e-13;
  // ...or below this fraction of the iterate's mu (inexact Newton
  // directions: far from the solution the method needs the direction only
  // to an accuracy proportional to mu, and the termination tests use the
  // true residuals, so this never loosens the answer). 1000 random
  // degenerate problems: 1e-3, 1e-5 and 0 take the same iterations with no
  // failures; 1e-3 needs 40 % fewer triangular solves than 1e-5 on
  // point-cloud SOCPs and the time-optimal SOCP (docs/benchmarks.md).
  // 0 turns it off.
  double refinement_mu_fraction = 1e-3;
  // Refinement also stops after a round that reduces the residual by less
  // than this factor: it has reached the rounding floor (Clarabel stops
  // the same way). Without it the time-optimal SOCP's last iterations spent
  // all 10 rounds each creeping toward an unreachable 1e-13: K = 30 took
  // 116 triangular solves per program, 89 with it, in the same iterations.
  // On the 1000 random programs: 46.8 -> 40.6 solves, the same 3
  // reduced-accuracy endings (5: 4 of them, 20: 6). 0 turns it off.
  double refinement_stop_ratio = 2.0;
  StopCondition stop;
  bool verbose = false;                  // one line per iteration on stderr
};

enum class ConicStatus {
  kSolved,
  kSolvedInaccurate,  // met only the reduced tolerances
  kPrimalInfeasible,
  kDualInfeasible,
  kMaxIterations,
  kStopped,
  kNumericalError,
};
const char* ToString(ConicStatus status);

struct ConicSummary {
  ConicStatus status = ConicStatus::kNumericalError;
  std::string message;
  int iterations = 0;
  double primal_objective = 0.0;
  double dual_objective = 0.0;
  double primal_residual = 0.0;  // ||A x + s - b||_inf, unscaled
  double dual_residual = 0.0;    // ||P x + A^T z + q||_inf, unscaled
  double gap = 0.0;              // |primal - dual objective|
  int dynamic_regularizations = 0;
  int kkt_dimension = 0;          // rows of the KKT system
  int factor_nonzeros = 0;        // strictly lower nonzeros of its LDL^T factor
  int triangular_solves = 0;      // LDL^T solves, refinement included
  double setup_seconds = 0.0;    // equilibration, KKT assembly, symbolic analysis (the Setup or Update it used)
  double factor_seconds = 0.0;   // numeric factorizations
  double solve_seconds = 0.0;    // whole Solve()
  std::string BriefReport() const;
};

struct ConicSolution {
  // For kSolved: the optimum. For kPrimalInfeasible: z is a certificate
  // (A^T z = 0, b^T z < 0, z in K*). For kDualInfeasible: x is a
  // certificate (P x = 0, A x + s = 0 with s in K, q^T x < 0). Otherwise the
  // last iterate.
  Eigen::VectorXd x, s, z;
  ConicSummary summary;
};

class ConicSolver {
 public:
  explicit ConicSolver(ConicOptions options = {});
  ~ConicSolver();
  ConicSolver(ConicSolver&&) noexcept;
  ConicSolver& operator=(ConicSolver&&) noexcept;

  // Validates the problem and does the symbolic work. INVALID_ARGUMENT for
  // mismatched sizes, non-finite data or cone dims that do not add up.
  // Checks options().stop between its stages (the equilibration's passes,
  // the KKT system's analysis): DEADLINE_EXCEEDED or CANCELLED, naming
  // the stage, when it fired (large programs take a while to set up).
  absl::Status Setup(const ConicProblem& problem);
  // New numbers in the same sparsity pattern (P, A with identical
  // structure); symbolic work is reused. FAILED_PRECONDITION before Setup,
  // INVALID_ARGUMENT if the pattern differs.
  absl::Status Update(const ConicProblem& problem);

  ConicSolution Solve();

  const ConicOptions& options() const { return options_; }
  ConicOptions& mutable_options() { return options_; }

 private:
  struct Impl;
  ConicOptions options_;
  std::unique_ptr<Impl> impl_;
};

// One-shot convenience: Setup then Solve.
absl::StatusOr<ConicSolution> SolveConic(const ConicProblem& problem, const ConicOptions& options = {});

}  // namespace aloft::solver
