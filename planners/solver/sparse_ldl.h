// Sparse LDL^T factorization of symmetric quasi-definite matrices (the KKT
// systems of the interior-point solver), up-looking as in QDLDL: elimination
// tree and column counts once per sparsity pattern (with an AMD fill-reducing
// order), then numeric factorizations with new values as often as needed.
//
// Quasi-definite matrices [H A^T; A -G] (H, G positive definite) have an
// LDL^T factorization for every symmetric permutation, so no pivoting is
// needed. Dynamic regularization guards against pivots that rounding pushes
// to the wrong sign: a pivot with sign[k] * d_k < epsilon is replaced by
// sign[k] * delta.
#pragma once

#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "absl/status/status.h"

namespace aloft::solver {

class SparseLdl {
 public:
  using SparseMatrix = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;

  // Symbolic analysis of the upper triangle of `upper` (compressed, square,
  // every diagonal entry present). Later calls to Factor must pass values in
  // the same pattern. The elimination order is AMD's on the full pattern,
  // or `order` when given: order[k] is the row eliminated k-th (a
  // permutation; INVALID_ARGUMENT otherwise).
  absl::Status Analyze(const SparseMatrix& upper, const std::vector<int>* order = nullptr);

  // Numeric factorization. `values` are in the storage order of the matrix
  // given to Analyze; `signs` (+1 / -1 per row) the expected pivot signs.
  // Returns the number of pivots that dynamic regularization replaced.
  int Factor(const double* values, const std::vector<int>& signs, double epsilon, double delta);

  // Solves (L D L^T) x = b in place, in the original (unpermuted) ordering.
  void Solve(Eigen::VectorXd& b) const;
  // Two right-hand sides in one pass (as two Solve calls, bit for bit).
  void Solve(Eigen::VectorXd& b1, Eigen::VectorXd& b2) const;

  // Solves M x = b for the matrix M = (values given to Factor) minus
  // diag(regularization) (original ordering): the factor is of a
  // regularized matrix, and iterative refinement against M recovers the
  // unregularized solution.
  // Refinement stops when ||b - M x||_inf <= max(tolerance (1 + ||b||_inf),
  // floor), after `max_rounds`, when a round does not reduce the residual (the
  // round is discarded), or when it reduces it by less than `stop_ratio` (the
  // round is kept).
  // Works in the permuted ordering throughout; returns the triangular
  // solves made.
  struct RefineOptions {
    // None when null. Read once per factorization: the shift that
    // factorization was given, unchanged until the next Factor.
    const Eigen::VectorXd* regularization = nullptr;
    int max_rounds = 0;
    double tolerance = 0.0;
    double floor = 0.0;  // absolute
    double stop_ratio = 0.0;
  };
  int SolveRefined(const Eigen::VectorXd& b, const RefineOptions& options, Eigen::VectorXd* x) const;
  // Two right-hand sides with the same regularization and tolerance (b2
  // with its own round cap): the same results as two SolveRefined calls,
  // bit for bit, with the triangular solves and residuals of both done in
  // shared passes while both refine. Returns the triangular solves.
  int SolveRefinedPair(const Eigen::VectorXd& b1, const RefineOptions& options1, const Eigen::VectorXd& b2,
                       int max_rounds2, Eigen::VectorXd* x1, Eigen::VectorXd* x2) const;

  int size() const { return n_; }
  int factor_nonzeros() const { return static_cast<int>(l_index_.size()); }

 private:
  int n_ = 0;
  // Permutation: permuted index of original row i.
  std::vector<int> new_index_;
  // Elimination tree and factor structure.
  std::vector<int> parent_, l_count_, l_ptr_;
  std::vector<int> l_index_;
  std::vector<double> l_value_, d_, d_inv_;
  // L again by rows (the forward solve's gather form, and Factor's fixed
  // row patterns, ascending), with each entry's position in its column.
  std::vector<int> row_ptr_, row_index_, col_pos_;
  std::vector<double> row_value_;
  // Permuted strict upper triangle (by columns: row indices and, for each
  // entry, the position of its value in the original storage) and diagonal.
  std::vector<int> off_ptr_, off_index_, off_source_, diag_source_;
  std::vector<double> off_value_, a_diag_;
  // Work space for Factor (mutable state of one factorization).
  std::vector<double> y_;
  std::vector<int> permuted_sign_;
  int last_dynamic_ = 0;  // pivots the last Factor regularized
  // One right-hand side's refinement state, in the permuted ordering.
  struct Refinement {
    Eigen::VectorXd b, x, r, dx, x_new;
    double target = 0.0, r_norm = 0.0, stop_ratio = 0.0;
    int rounds_left = 0, solves = 0;
    bool active = false;
  };
  // Solve and refinement work space (permuted ordering).
  mutable Eigen::VectorXd work_, work2_, ref_shift_;
  mutable bool ref_has_shift_ = false;
  // ref_shift_ is the permuted copy of this vector as of this
  // factorization (Factor counts them).
  mutable const Eigen::VectorXd* ref_shift_source_ = nullptr;
  mutable long ref_shift_factorization_ = -1;
  long factorizations_ = 0;
  mutable Refinement refinement_[2];

  // The triangular solves, in place, and the residuals
  // r = b - (A - diag(shift)) x (returning ||r||_inf) of K right-hand sides
  // in one pass, all in the permuted ordering; each right-hand side gets
  // the same operations, bit for bit, as in a pass of its own.
  template <int K>
  void SolvePermutedK(double* const (&x)[K]) const;
  template <int K>
  void ResidualK(const double* const (&b)[K], const double* const (&x)[K], const double* shift, double* const (&r)[K],
                 double (&norm)[K]) const;
  void ShiftFrom(const RefineOptions& options) const;
  void StartRefinement(const Eigen::VectorXd& b, const RefineOptions& options, Refinement* state) const;
  void Refine(Refinement* const* states, int count) const;
};

}  // namespace aloft::solver
