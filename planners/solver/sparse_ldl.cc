#include "planners/solver/sparse_ldl.h"

#include <algorithm>
#include <cmath>

#include <Eigen/OrderingMethods>

#include "absl/strings/str_format.h"

namespace aloft::solver {

absl::Status SparseLdl::Analyze(const SparseMatrix& upper, const std::vector<int>* order) {
  if (upper.rows() != upper.cols()) return absl::InvalidArgumentError("LDL: matrix is not square");
  if (!upper.isCompressed()) return absl::InvalidArgumentError("LDL: matrix is not compressed");
  n_ = static_cast<int>(upper.rows());
  ref_shift_source_ = nullptr;

  if (order != nullptr) {
    if (static_cast<int>(order->size()) != n_) return absl::InvalidArgumentError("LDL: order has the wrong size");
    new_index_.assign(n_, -1);
    for (int k = 0; k < n_; ++k) {
      const int i = (*order)[k];
      if (i < 0 || i >= n_ || new_index_[i] != -1) return absl::InvalidArgumentError("LDL: order is not a permutation");
      new_index_[i] = k;
    }
  } else {
    // Fill-reducing order on the pattern of the full symmetric matrix
    // (AMD symmetrizes the upper triangle itself).
    Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> p_inv;
    Eigen::AMDOrdering<int> amd;
    amd(upper, p_inv);
    const Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> p = p_inv.inverse();
    new_index_.assign(p.indices().data(), p.indices().data() + n_);
  }

  // Permuted upper triangle, remembering where each value comes from.
  std::vector<int> count(n_, 0);
  bool diag_missing = false;
  std::vector<int> has_diag(n_, 0);
  for (int j = 0; j < n_; ++j) {
    for (int k = upper.outerIndexPtr()[j]; k < upper.outerIndexPtr()[j + 1]; ++k) {
      const int i = upper.innerIndexPtr()[k];
      if (i > j) return absl::InvalidArgumentError("LDL: entry below the diagonal");
      if (i == j) has_diag[i] = 1;
      ++count[std::max(new_index_[i], new_index_[j])];
    }
  }
  for (int c : has_diag) diag_missing = diag_missing || c == 0;
  if (diag_missing) return absl::InvalidArgumentError("LDL: a diagonal entry is missing");
  std::vector<int> a_ptr(n_ + 1, 0);
  for (int j = 0; j < n_; ++j) a_ptr[j + 1] = a_ptr[j] + count[j];
  std::vector<int> a_index(static_cast<std::size_t>(a_ptr[n_]), 0), a_source(a_index.size(), 0);
  std::vector<int> next(a_ptr.begin(), a_ptr.end() - 1);
  for (int j = 0; j < n_; ++j) {
    for (int k = upper.outerIndexPtr()[j]; k < upper.outerIndexPtr()[j + 1]; ++k) {
      const int i = upper.innerIndexPtr()[k];
      const int pi = new_index_[i], pj = new_index_[j];
      const int col = std::max(pi, pj);
      const int pos = next[col]++;
      a_index[pos] = std::min(pi, pj);
      a_source[pos] = k;
    }
  }

  // Elimination tree, column counts and row patterns of L in one pass:
  // row j of L is the elimination-tree reach of row j's entries of the
  // upper triangle, walked up to j (each node once, by `visited`).
  parent_.assign(n_, -1);
  l_count_.assign(n_, 0);
  row_ptr_.assign(n_ + 1, 0);
  row_index_.clear();
  row_index_.reserve(static_cast<std::size_t>(2 * a_ptr[n_]));
  std::vector<int> visited(n_, -1);
  for (int j = 0; j < n_; ++j) {
    visited[j] = j;
    for (int k = a_ptr[j]; k < a_ptr[j + 1]; ++k) {
      for (int i = a_index[k]; visited[i] != j; i = parent_[i]) {
        if (parent_[i] == -1) parent_[i] = j;
        ++l_count_[i];
        row_index_.push_back(i);  // L(j, i) != 0
        visited[i] = j;
      }
    }
    row_ptr_[j + 1] = static_cast<int>(row_index_.size());
  }
  l_ptr_.assign(n_ + 1, 0);
  for (int j = 0; j < n_; ++j) l_ptr_[j + 1] = l_ptr_[j] + l_count_[j];
  l_index_.assign(static_cast<std::size_t>(l_ptr_[n_]), 0);
  l_value_.assign(l_index_.size(), 0.0);
  row_value_.assign(l_index_.size(), 0.0);
  col_pos_.assign(l_index_.size(), 0);
  // Each row's pattern sorted: ascending order is a valid order for the
  // row's triangular solve in Factor, and the pattern is the same for
  // every factorization, so Factor does no symbolic work. For each entry
  // L(k, c), its position in column c (filled in order of k, so every
  // column's rows come out sorted).
  {
    std::vector<int> col_next(l_ptr_.begin(), l_ptr_.end() - 1);
    for (int k = 0; k < n_; ++k) {
      int* row = row_index_.data() + row_ptr_[k];
      const int count_k = row_ptr_[k + 1] - row_ptr_[k];
      std::sort(row, row + count_k);
      for (int t = 0; t < count_k; ++t) {
        const int pos = col_next[row[t]]++;
        l_index_[pos] = k;
        col_pos_[row_ptr_[k] + t] = pos;
      }
    }
  }

  // The strict upper triangle and the diagonal apart (the factorization
  // reads them by columns, the residuals by entries).
  off_ptr_.assign(n_ + 1, 0);
  off_index_.clear();
  off_source_.clear();
  diag_source_.assign(n_, 0);
  for (int j = 0; j < n_; ++j) {
    for (int k = a_ptr[j]; k < a_ptr[j + 1]; ++k) {
      if (a_index[k] == j) {
        diag_source_[j] = a_source[k];
      } else {
        off_index_.push_back(a_index[k]);
        off_source_.push_back(a_source[k]);
      }
    }
    off_ptr_[j + 1] = static_cast<int>(off_index_.size());
  }
  off_value_.assign(off_index_.size(), 0.0);
  a_diag_.assign(n_, 0.0);
  d_.assign(n_, 0.0);
  d_inv_.assign(n_, 0.0);
  y_.assign(n_, 0.0);
  permuted_sign_.assign(n_, 1);
  work_.resize(n_);
  work2_.resize(n_);
  return absl::OkStatus();
}

int SparseLdl::Factor(const double* values, const std::vector<int>& signs, double epsilon,
                      double delta) {
  for (std::size_t k = 0; k < off_source_.size(); ++k) off_value_[k] = values[off_source_[k]];
  for (int i = 0; i < n_; ++i) a_diag_[i] = values[diag_source_[i]];
  for (int i = 0; i < n_; ++i) permuted_sign_[new_index_[i]] = signs[i] >= 0 ? 1 : -1;
  int regularized = 0;
  for (int k = 0; k < n_; ++k) {
    // Row k of L from the triangular solve L(0:k, 0:k) y = A(0:k, k), over
    // the row's precomputed pattern (Analyze) in ascending order.
    for (int p = off_ptr_[k]; p < off_ptr_[k + 1]; ++p) y_[off_index_[p]] = off_value_[p];
    double diag = a_diag_[k];
    for (int t = row_ptr_[k]; t < row_ptr_[k + 1]; ++t) {
      const int c = row_index_[t];
      const int end = col_pos_[t];  // L(k, c); the entries above it are rows < k
      const double yc = y_[c];
      for (int q = l_ptr_[c]; q < end; ++q) y_[l_index_[q]] -= l_value_[q] * yc;
      const double l_kc = yc * d_inv_[c];
      l_value_[end] = l_kc;
      row_value_[t] = l_kc;
      diag -= yc * l_kc;
      y_[c] = 0.0;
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
  last_dynamic_ = regularized;
  ++factorizations_;
  return regularized;
}

template <int K>
void SparseLdl::SolvePermutedK(double* const (&x)[K]) const {
  // L y = b row by row (gather form: no stores in the inner loop), then
  // L^T x = D^-1 y column by column, with the diagonal folded in. The K
  // right-hand sides are independent chains of multiply-adds: the solve is
  // latency-bound along the elimination tree, so a second comes nearly for
  // free, and each gets the operations of a pass of its own.
  double v[K];
  for (int i = 0; i < n_; ++i) {
    for (int k = 0; k < K; ++k) v[k] = x[k][i];
    for (int q = row_ptr_[i]; q < row_ptr_[i + 1]; ++q) {
      const int j = row_index_[q];
      for (int k = 0; k < K; ++k) v[k] -= row_value_[q] * x[k][j];
    }
    for (int k = 0; k < K; ++k) x[k][i] = v[k];
  }
  for (int i = n_ - 1; i >= 0; --i) {
    for (int k = 0; k < K; ++k) v[k] = x[k][i] * d_inv_[i];
    for (int q = l_ptr_[i]; q < l_ptr_[i + 1]; ++q) {
      const int j = l_index_[q];
      for (int k = 0; k < K; ++k) v[k] -= l_value_[q] * x[k][j];
    }
    for (int k = 0; k < K; ++k) x[k][i] = v[k];
  }
}

void SparseLdl::Solve(Eigen::VectorXd& b) const {
  for (int i = 0; i < n_; ++i) work_[new_index_[i]] = b[i];
  double* const x[1] = {work_.data()};
  SolvePermutedK(x);
  for (int i = 0; i < n_; ++i) b[i] = work_[new_index_[i]];
}

void SparseLdl::Solve(Eigen::VectorXd& b1, Eigen::VectorXd& b2) const {
  for (int i = 0; i < n_; ++i) {
    work_[new_index_[i]] = b1[i];
    work2_[new_index_[i]] = b2[i];
  }
  double* const x[2] = {work_.data(), work2_.data()};
  SolvePermutedK(x);
  for (int i = 0; i < n_; ++i) {
    b1[i] = work_[new_index_[i]];
    b2[i] = work2_[new_index_[i]];
  }
}

template <int K>
void SparseLdl::ResidualK(const double* const (&b)[K], const double* const (&x)[K], const double* shift,
                          double* const (&r)[K], double (&norm)[K]) const {
  // Symmetric product from the strict upper triangle: entry (i, j), i < j,
  // contributes A(i,j) x_j to row i and A(i,j) x_i to row j.
  for (int i = 0; i < n_; ++i) {
    const double d = a_diag_[i] - shift[i];
    for (int k = 0; k < K; ++k) r[k][i] = b[k][i] - d * x[k][i];
  }
  for (int j = 0; j < n_; ++j) {
    double xj[K], acc[K];
    for (int k = 0; k < K; ++k) {
      xj[k] = x[k][j];
      acc[k] = 0.0;
    }
    for (int p = off_ptr_[j]; p < off_ptr_[j + 1]; ++p) {
      const int i = off_index_[p];
      const double v = off_value_[p];
      for (int k = 0; k < K; ++k) {
        acc[k] += v * x[k][i];
        r[k][i] -= v * xj[k];
      }
    }
    for (int k = 0; k < K; ++k) r[k][j] -= acc[k];
  }
  for (int k = 0; k < K; ++k) norm[k] = 0.0;
  for (int i = 0; i < n_; ++i) {
    for (int k = 0; k < K; ++k) norm[k] = std::max(norm[k], std::abs(r[k][i]));
  }
}

void SparseLdl::StartRefinement(const Eigen::VectorXd& b, const RefineOptions& options, Refinement* s) const {
  // The state's vectors keep their size from call to call: no allocation
  // once the first solve has run.
  s->b.resize(n_);
  s->x.resize(n_);
  double b_norm = 0.0;
  for (int i = 0; i < n_; ++i) {
    const int p = new_index_[i];
    s->b[p] = b[i];
    s->x[p] = b[i];
    b_norm = std::max(b_norm, std::abs(b[i]));
  }
  s->r.resize(n_);
  s->dx.resize(n_);
  s->x_new.resize(n_);
  s->target = std::max(options.tolerance * (1.0 + b_norm), options.floor);
  s->rounds_left = options.max_rounds;
  s->stop_ratio = options.stop_ratio;
  s->solves = 1;
}

void SparseLdl::ShiftFrom(const RefineOptions& options) const {
  // The callers' shift is that of the factorization (the KKT matrix's
  // regularization): permuted once per factorization, not per solve.
  if (options.regularization == ref_shift_source_ && ref_shift_factorization_ == factorizations_ &&
      ref_shift_.size() == n_) {
    return;
  }
  ref_shift_source_ = options.regularization;
  ref_shift_factorization_ = factorizations_;
  ref_shift_.setZero(n_);
  ref_has_shift_ = options.regularization != nullptr;
  if (options.regularization != nullptr) {
    for (int i = 0; i < n_; ++i) ref_shift_[new_index_[i]] = (*options.regularization)[i];
  }
}

// Refinement (see SolveRefined) of up to two right-hand sides at once: while
// both need a round, they share the pair kernels; each stops on its own.
void SparseLdl::Refine(Refinement* const* states, int count) const {
  const double* shift = ref_shift_.data();
  const bool options_have_shift = ref_has_shift_;
  // The kernels on the vectors `of` picks from up to two states, in one
  // pass when there are two.
  const auto solve = [&](Refinement* const* v, int v_n, auto&& of) {
    if (v_n == 2) {
      double* const x[2] = {of(v[0]), of(v[1])};
      SolvePermutedK(x);
    } else {
      double* const x[1] = {of(v[0])};
      SolvePermutedK(x);
    }
  };
  const auto residuals = [&](Refinement* const* v, int v_n, auto&& x_of, auto&& r_of, double* norms) {
    if (v_n == 2) {
      const double* const b[2] = {v[0]->b.data(), v[1]->b.data()};
      const double* const x[2] = {x_of(v[0]), x_of(v[1])};
      double* const r[2] = {r_of(v[0]), r_of(v[1])};
      double out[2];
      ResidualK(b, x, shift, r, out);
      norms[0] = out[0];
      norms[1] = out[1];
    } else if (v_n == 1) {
      const double* const b[1] = {v[0]->b.data()};
      const double* const x[1] = {x_of(v[0])};
      double* const r[1] = {r_of(v[0])};
      double out[1];
      ResidualK(b, x, shift, r, out);
      norms[0] = out[0];
    }
  };
  // The first solves, and the residuals of those that will refine.
  solve(states, count, [](Refinement* s) { return s->x.data(); });
  Refinement* live[2];
  int live_n = 0;
  for (int k = 0; k < count; ++k) {
    Refinement* st = states[k];
    if (st->rounds_left <= 0) continue;
    // Without dynamic regularization the factor is of M + diag(shift), so
    // the first residual b - M x is shift o x up to the solve's rounding:
    // when that is well below the target, the residual pass is skipped.
    if (options_have_shift && last_dynamic_ == 0) {
      double estimate = 0.0;
      for (int i = 0; i < n_; ++i) estimate = std::max(estimate, std::abs(shift[i] * st->x[i]));
      if (estimate <= 0.1 * st->target) continue;
    }
    live[live_n++] = st;
  }
  double norms[2] = {0.0, 0.0};
  residuals(live, live_n, [](Refinement* s) { return s->x.data(); }, [](Refinement* s) { return s->r.data(); }, norms);
  for (int k = 0; k < live_n; ++k) {
    live[k]->r_norm = norms[k];
    live[k]->active = live[k]->r_norm > live[k]->target;
  }
  while (true) {
    Refinement* round[2];
    int round_n = 0;
    for (int k = 0; k < live_n; ++k) {
      if (live[k]->active && live[k]->rounds_left > 0) round[round_n++] = live[k];
    }
    if (round_n == 0) break;
    for (int k = 0; k < round_n; ++k) round[k]->dx = round[k]->r;
    solve(round, round_n, [](Refinement* s) { return s->dx.data(); });
    for (int k = 0; k < round_n; ++k) {
      Refinement* s = round[k];
      ++s->solves;
      --s->rounds_left;
      s->x_new = s->x + s->dx;
    }
    // The new residuals go to dx (no longer needed) until accepted.
    residuals(round, round_n, [](Refinement* s) { return s->x_new.data(); },
              [](Refinement* s) { return s->dx.data(); }, norms);
    for (int k = 0; k < round_n; ++k) {
      Refinement* s = round[k];
      if (!(norms[k] < s->r_norm)) {  // stalled: keep the previous iterate
        s->active = false;
        continue;
      }
      // A round that gains less than the stop ratio has reached the
      // rounding floor: keep it, but do not pay for another.
      const bool slow = norms[k] * s->stop_ratio > s->r_norm;
      s->x.swap(s->x_new);
      s->r.swap(s->dx);
      s->r_norm = norms[k];
      s->active = s->r_norm > s->target && !slow;
    }
  }
}

int SparseLdl::SolveRefined(const Eigen::VectorXd& b, const RefineOptions& options,
                            Eigen::VectorXd* x) const {
  ShiftFrom(options);
  Refinement& s = refinement_[0];
  StartRefinement(b, options, &s);
  Refinement* states[1] = {&s};
  Refine(states, 1);
  x->resize(n_);
  for (int i = 0; i < n_; ++i) (*x)[i] = s.x[new_index_[i]];
  return s.solves;
}

int SparseLdl::SolveRefinedPair(const Eigen::VectorXd& b1, const RefineOptions& options1, const Eigen::VectorXd& b2,
                                int max_rounds2, Eigen::VectorXd* x1, Eigen::VectorXd* x2) const {
  ShiftFrom(options1);
  Refinement& s1 = refinement_[0];
  Refinement& s2 = refinement_[1];
  StartRefinement(b1, options1, &s1);
  RefineOptions options2 = options1;
  options2.max_rounds = max_rounds2;
  StartRefinement(b2, options2, &s2);
  Refinement* states[2] = {&s1, &s2};
  Refine(states, 2);
  x1->resize(n_);
  x2->resize(n_);
  for (int i = 0; i < n_; ++i) {
    (*x1)[i] = s1.x[new_index_[i]];
    (*x2)[i] = s2.x[new_index_[i]];
  }
  return s1.solves + s2.solves;
}

}  // namespace aloft::solver
