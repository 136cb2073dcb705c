#include "planners/solver/sparse_ldl.h"

#include <algorithm>
#include <cmath>

#include <Eigen/OrderingMethods>

#include "absl/strings/str_format.h"

namespace aloft::solver {

absl::Status SparseLdl::Analyze(const SparseMatrix& upper) {
  if (upper.rows() != upper.cols()) return absl::InvalidArgumentError("LDL: matrix is not square");
  if (!upper.isCompressed()) return absl::InvalidArgumentError("LDL: matrix is not compressed");
  n_ = static_cast<int>(upper.rows());

  // Fill-reducing order on the pattern of the full symmetric matrix.
  SparseMatrix full = upper.selfadjointView<Eigen::Upper>();
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> p_inv;
  Eigen::AMDOrdering<int> amd;
  amd(full, p_inv);
  const Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> p = p_inv.inverse();
  new_index_.assign(p.indices().data(), p.indices().data() + n_);

  // Permuted upper triangle, remembering where each value comes from.
  std::vector<int> count(n_, 0);
  bool diag_missing = false;
  std::vector<char> has_diag(n_, 0);
  for (int j = 0; j < n_; ++j) {
    for (int k = upper.outerIndexPtr()[j]; k < upper.outerIndexPtr()[j + 1]; ++k) {
      const int i = upper.innerIndexPtr()[k];
      if (i > j) return absl::InvalidArgumentError("LDL: entry below the diagonal");
      if (i == j) has_diag[i] = 1;
      ++count[std::max(new_index_[i], new_index_[j])];
    }
  }
  for (char c : has_diag) diag_missing = diag_missing || !c;
  if (diag_missing) return absl::InvalidArgumentError("LDL: a diagonal entry is missing");
  a_ptr_.assign(n_ + 1, 0);
  for (int j = 0; j < n_; ++j) a_ptr_[j + 1] = a_ptr_[j] + count[j];
  a_index_.assign(static_cast<std::size_t>(a_ptr_[n_]), 0);
  a_source_.assign(a_index_.size(), 0);
  std::vector<int> next(a_ptr_.begin(), a_ptr_.end() - 1);
  for (int j = 0; j < n_; ++j) {
    for (int k = upper.outerIndexPtr()[j]; k < upper.outerIndexPtr()[j + 1]; ++k) {
      const int i = upper.innerIndexPtr()[k];
      const int pi = new_index_[i], pj = new_index_[j];
      const int col = std::max(pi, pj);
      const int pos = next[col]++;
      a_index_[pos] = std::min(pi, pj);
      a_source_[pos] = k;
    }
  }

  // Elimination tree and column counts of L.
  parent_.assign(n_, -1);
  l_count_.assign(n_, 0);
  row_ptr_.assign(n_ + 1, 0);
  std::vector<int> visited(n_, -1);
  for (int j = 0; j < n_; ++j) {
    visited[j] = j;
    for (int k = a_ptr_[j]; k < a_ptr_[j + 1]; ++k) {
      int i = a_index_[k];
      while (visited[i] != j) {
        if (parent_[i] == -1) parent_[i] = j;
        ++l_count_[i];
        ++row_ptr_[j + 1];  // L(j, i) != 0
        visited[i] = j;
        i = parent_[i];
      }
    }
  }
  l_ptr_.assign(n_ + 1, 0);
  for (int j = 0; j < n_; ++j) {
    l_ptr_[j + 1] = l_ptr_[j] + l_count_[j];
    row_ptr_[j + 1] += row_ptr_[j];
  }
  l_index_.assign(static_cast<std::size_t>(l_ptr_[n_]), 0);
  l_value_.assign(l_index_.size(), 0.0);
  row_index_.assign(l_index_.size(), 0);
  row_value_.assign(l_index_.size(), 0.0);

  // The strict upper triangle and the diagonal apart, for the residuals.
  off_ptr_.assign(n_ + 1, 0);
  off_index_.clear();
  off_source_.clear();
  diag_source_.assign(n_, 0);
  for (int j = 0; j < n_; ++j) {
    for (int k = a_ptr_[j]; k < a_ptr_[j + 1]; ++k) {
      if (a_index_[k] == j) {
        diag_source_[j] = a_source_[k];
      } else {
        off_index_.push_back(a_index_[k]);
        off_source_.push_back(a_source_[k]);
      }
    }
    off_ptr_[j + 1] = static_cast<int>(off_index_.size());
  }
  off_value_.assign(off_index_.size(), 0.0);
  a_diag_.assign(n_, 0.0);
  d_.assign(n_, 0.0);
  d_inv_.assign(n_, 0.0);
  a_value_.assign(a_index_.size(), 0.0);
  y_.assign(n_, 0.0);
  y_pattern_.assign(n_, 0);
  elim_buffer_.assign(n_, 0);
  next_in_col_.assign(n_, 0);
  y_mark_.assign(n_, 0);
  permuted_sign_.assign(n_, 1);
  work_.resize(n_);
  return absl::OkStatus();
}

int SparseLdl::Factor(const double* values, const std::vector<int>& signs, double epsilon,
                      double delta) {
  for (std::size_t k = 0; k < a_source_.size(); ++k) a_value_[k] = values[a_source_[k]];
  for (std::size_t k = 0; k < off_source_.size(); ++k) off_value_[k] = values[off_source_[k]];
  for (int i = 0; i < n_; ++i) a_diag_[i] = values[diag_source_[i]];
  for (int i = 0; i < n_; ++i) permuted_sign_[new_index_[i]] = signs[i] >= 0 ? 1 : -1;
  int regularized = 0;
  for (int j = 0; j < n_; ++j) next_in_col_[j] = l_ptr_[j];
  for (int k = 0; k < n_; ++k) {
    // Pattern of row k of L: the elimination-tree reach of column k's entries,
    // collected so that every node comes after its descendants when read
    // backwards.
    int nnz_y = 0;
    double diag = 0.0;
    for (int p = a_ptr_[k]; p < a_ptr_[k + 1]; ++p) {
      const int i = a_index_[p];
      if (i == k) {
        diag = a_value_[p];
        continue;
      }
      y_[i] = a_value_[p];
      if (y_mark_[i]) continue;
      int chain = 0;
      for (int node = i; node != -1 && node < k && !y_mark_[node];
           node = parent_[node]) {
        y_mark_[node] = 1;
        elim_buffer_[chain++] = node;
      }
      while (chain > 0) y_pattern_[nnz_y++] = elim_buffer_[--chain];
    }
    int row_pos = row_ptr_[k];
    for (int t = nnz_y - 1; t >= 0; --t) {
      const int c = y_pattern_[t];
      const double yc = y_[c];
      const int end = next_in_col_[c];
      for (int q = l_ptr_[c]; q < end; ++q) {
        y_[l_index_[q]] -= l_value_[q] * yc;
      }
      const double l_kc = yc * d_inv_[c];
      l_index_[end] = k;
      l_value_[end] = l_kc;
      row_index_[row_pos] = c;
      row_value_[row_pos++] = l_kc;
      diag -= yc * l_kc;
      ++next_in_col_[c];
      y_[c] = 0.0;
      y_mark_[c] = 0;
    }
    // Dynamic regularization: a pivot of the wrong sign or too small.
    const int sign = permuted_sign_[k];
    if (sign * diag < epsilon) {
      diag = sign * delta;
      ++regularized;
    }
    d_[k] = diag;
    d_inv_[k] = 1.0 / diag;
  }
  return regularized;
}

void SparseLdl::SolvePermuted(double* x) const {
  // L y = b row by row (gather form: no stores in the inner loop), then
  // L^T x = D^-1 y column by column, with the diagonal folded in.
  for (int i = 0; i < n_; ++i) {
    double yi = x[i];
    for (int q = row_ptr_[i]; q < row_ptr_[i + 1]; ++q) yi -= row_value_[q] * x[row_index_[q]];
    x[i] = yi;
  }
  for (int i = n_ - 1; i >= 0; --i) {
    double xi = x[i] * d_inv_[i];
    for (int q = l_ptr_[i]; q < l_ptr_[i + 1]; ++q) xi -= l_value_[q] * x[l_index_[q]];
    x[i] = xi;
  }
}

void SparseLdl::Solve(Eigen::VectorXd& b) const {
  for (int i = 0; i < n_; ++i) work_[new_index_[i]] = b[i];
  SolvePermuted(work_.data());
  for (int i = 0; i < n_; ++i) b[i] = work_[new_index_[i]];
}

double SparseLdl::Residual(const double* b, const double* x, const double* shift,
                           double* r) const {
  // Symmetric product from the strict upper triangle: entry (i, j), i < j,
  // contributes A(i,j) x_j to row i and A(i,j) x_i to row j.
  for (int i = 0; i < n_; ++i) r[i] = b[i] - (a_diag_[i] - shift[i]) * x[i];
  for (int j = 0; j < n_; ++j) {
    const double xj = x[j];
    double acc = 0.0;
    for (int p = off_ptr_[j]; p < off_ptr_[j + 1]; ++p) {
      const int i = off_index_[p];
      const double v = off_value_[p];
      acc += v * x[i];
      r[i] -= v * xj;
    }
    r[j] -= acc;
  }
  double norm = 0.0;
  for (int i = 0; i < n_; ++i) norm = std::max(norm, std::abs(r[i]));
  return norm;
}

int SparseLdl::SolveRefined(const Eigen::VectorXd& b, const RefineOptions& options,
                            Eigen::VectorXd* x) const {
  ref_b_.resize(n_);
  ref_r_.resize(n_);
  ref_dx_.resize(n_);
  ref_x_.resize(n_);
  ref_shift_.setZero(n_);
  if (options.regularization != nullptr) {
    for (int i = 0; i < n_; ++i) ref_shift_[new_index_[i]] = (*options.regularization)[i];
  }
  double b_norm = 0.0;
  for (int i = 0; i < n_; ++i) {
    ref_b_[new_index_[i]] = b[i];
    b_norm = std::max(b_norm, std::abs(b[i]));
  }
  double* xp = work_.data();
  std::copy(ref_b_.data(), ref_b_.data() + n_, xp);
  SolvePermuted(xp);
  int solves = 1;
  const double target = options.tolerance * (1.0 + b_norm);
  double r_norm = options.max_rounds > 0 ? Residual(ref_b_.data(), xp, ref_shift_.data(), ref_r_.data())
                                         : 0.0;
  for (int round = 0; round < options.max_rounds && r_norm > target; ++round) {
    std::copy(ref_r_.data(), ref_r_.data() + n_, ref_dx_.data());
    SolvePermuted(ref_dx_.data());
    ++solves;
    for (int i = 0; i < n_; ++i) ref_x_[i] = xp[i] + ref_dx_[i];
    // The new residual goes to ref_dx_ (no longer needed) until accepted.
    const double new_norm = Residual(ref_b_.data(), ref_x_.data(), ref_shift_.data(), ref_dx_.data());
    if (!(new_norm < r_norm)) break;  // stalled: keep the previous iterate
    std::copy(ref_x_.data(), ref_x_.data() + n_, xp);
    ref_r_.swap(ref_dx_);
    r_norm = new_norm;
  }
  x->resize(n_);
  for (int i = 0; i < n_; ++i) (*x)[i] = xp[new_index_[i]];
  return solves;
}

}  // namespace aloft::solver
