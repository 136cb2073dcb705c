#include "planners/solver/conic_solver.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <type_traits>

#include <Eigen/OrderingMethods>

#include "absl/strings/str_format.h"
#include "planners/solver/sparse_ldl.h"

namespace aloft::solver {

namespace {

using Clock = std::chrono::steady_clock;
using Vec = Eigen::VectorXd;

double Seconds(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Machine epsilon squared, as the proportional part of the static
// regularization (the choice of Clarabel).
constexpr double kProportionalRegularization = 4.93e-32;
// Iterations without halving the distance to "solved" before a stagnating
// solve that is already accurate to the reduced tolerances ends.
constexpr int kStagnationIterations = 8;
// Bounds of the accumulated Ruiz scaling of each row and column. Rows of
// tiny coefficients are nearly vacuous constraints (the time-optimal
// SOCP's speed rows where the curve is at rest: |f'|^2 ~ 1e-8); scaling
// them up by as much as 1e4 put their right-hand sides at ~1e4 and cost
// the starting point. Capped at 3e2: the re-timing at K = 30 and 100 takes
// 1.8 fewer iterations (19.5 -> 17.7, 21.3 -> 19.5), the random sweep
// 9.64 -> 9.62 with 2 reduced-accuracy endings instead of 3, and the curve
// programs are unchanged (docs/benchmarks.md).
constexpr double kMinScaling = 1e-4;
constexpr double kMaxScaling = 3e2;
// Second-order cones above this dimension enter the KKT matrix through the
// sparse expansion of W^2 (two extra rows) instead of a dense block.
constexpr int kDenseSocMaxDim = 16;

double InfNorm(const Vec& v) { return v.size() ? v.cwiseAbs().maxCoeff() : 0.0; }

// Symmetric product with a matrix stored as its upper triangle.
Vec SymMul(const SparseMatrix& upper, const Vec& x) { return upper.selfadjointView<Eigen::Upper>() * x; }

bool SamePattern(const SparseMatrix& a, const SparseMatrix& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols() || a.nonZeros() != b.nonZeros()) return false;
  return std::equal(a.outerIndexPtr(), a.outerIndexPtr() + a.outerSize() + 1, b.outerIndexPtr()) &&
         std::equal(a.innerIndexPtr(), a.innerIndexPtr() + a.nonZeros(), b.innerIndexPtr());
}

}  // namespace

const char* ToString(ConicStatus status) {
  switch (status) {
    case ConicStatus::kSolved: return "SOLVED";
    case ConicStatus::kSolvedInaccurate: return "SOLVED_INACCURATE";
    case ConicStatus::kPrimalInfeasible: return "PRIMAL_INFEASIBLE";
    case ConicStatus::kDualInfeasible: return "DUAL_INFEASIBLE";
    case ConicStatus::kMaxIterations: return "MAX_ITERATIONS";
    case ConicStatus::kStopped: return "STOPPED";
    case ConicStatus::kNumericalError: return "NUMERICAL_ERROR";
  }
  return "UNKNOWN";
}

std::string ConicSummary::BriefReport() const {
  return absl::StrFormat(
      "%s after %d iterations: objective %.9g (dual %.9g), residuals primal %.2e dual %.2e, gap "
      "%.2e, %.2f ms%s%s",
      ToString(status), iterations, primal_objective, dual_objective, primal_residual,
      dual_residual, gap, solve_seconds * 1e3, message.empty() ? "" : "; ", message);
}

struct ConicSolver::Impl {
  // Problem as given (upper triangle of P) and its equilibrated copy.
  ConicProblem original;
  SparseMatrix P, A, At;  // scaled; At = A^T kept for the KKT columns
  Vec q, b;
  Vec D, E;               // column and row scaling
  Vec D_inv, E_inv;       // and their inverses
  double c = 1.0;         // cost scaling
  int n = 0, m = 0, degree = 0;
  std::vector<int> cone_start;
  // Per cone: index of its expansion pair, or -1 (dense or diagonal block).
  std::vector<int> expansion;
  int kkt_dim = 0;  // n + m + 2 * (number of expanded cones)
  double setup_seconds = 0.0;  // of the last Setup or Update

  // KKT matrix (upper triangle) and where each piece's values go.
  SparseMatrix kkt;
  std::vector<int> p_pos, at_pos, diag_pos;
  std::vector<std::vector<int>> h_pos;  // per cone: upper triangle of its block, column-major
  std::vector<int> signs;
  SparseLdl ldl;
  mutable int solves = 0;  // triangular solves in this Solve()
  double static_base = 1e-8;
  double eps_static = 1e-8;  // in effect for the current factorization
  Vec static_shift;          // eps_static * sign per KKT row

  double refine_floor = 0.0;  // absolute refinement target (0 for the starting point)

  // Iterate (scaled space).
  Vec x, s, z;
  double tau = 1.0, kappa = 1.0;
  // Nesterov-Todd scaling of every cone in flat arrays (row-indexed w and
  // lambda; eta per cone, second-order cones only): the iteration's cone
  // passes below run over thousands of small cones without per-cone
  // objects. Zero-cone rows are unused.
  Vec nt_w, nt_lambda;
  std::vector<double> nt_eta;
  // The iteration's cone operations, each one pass over the cones
  // (ForEachCone) that does all its per-cone work at once.
  void ComputeScalings();
  // lambda o lambda (the affine step's complementarity term).
  void LambdaSquared(Vec* out) const;
  // The KKT right-hand side's cone rows, W (lambda \ ds) - dz (-dz on
  // equality rows), and w_ds = W (lambda \ ds) (0 on equality rows) for
  // the slack direction after the solve.
  void ConeRhs(const Vec& ds, const Vec& dz, double* out, Vec* w_ds) const;
  // Ds = -(w_ds + W^2 Dz) = -W (lambda \ ds + W Dz) (0 on equality rows).
  void SlackDirection(const Vec& w_ds, const Vec& Dz, Vec* Ds) const;
  // ds += (W^-1 Dsa) o (W Dza) - shift e: Mehrotra's second-order term and
  // the centring shift.
  void AddCorrector(const Vec& dsa, const Vec& dza, double shift, Vec* ds) const;
  // Largest alpha <= cap with s + alpha Ds and z + alpha Dz in the cones.
  double MaxConeStep(const Vec& Ds, const Vec& Dz, double cap) const;
  // zero(r0, dim), orthant(r0, dim) and soc(k, r0, dim) for each cone.
  // Second-order cones of dimension 3 and 4 (the thesis programs' cones)
  // get dim as a compile-time constant, which unrolls the inline kernels.
  template <typename Zero, typename Orthant, typename Soc>
  void ForEachCone(Zero&& zero, Orthant&& orthant, Soc&& soc) const;
  mutable Vec work1, work2;  // per-cone intermediate results, at the cone's rows

  absl::Status Validate(const ConicProblem& p) const;
  // False when o.stop fired between two passes (the scaling is then that
  // of the passes done, still valid).
  bool Equilibrate(const ConicOptions& o);
  absl::Status BuildKkt();
  std::vector<int> KktOrder() const;
  void FillKkt(bool initial);
  int Factor(const ConicOptions& o);
  SparseLdl::RefineOptions Refinement(const ConicOptions& o, int max_rounds) const;
  // Both return a buffer of the Impl, overwritten by the next call.
  const Vec& SolveKkt(const Vec& rhs, const ConicOptions& o, int max_rounds) const;
  // The direction's right-hand side, and W (lambda \ ds) for its
  // FinishDirection (in rhs_w_ds).
  const Vec& DirectionRhs(const Vec& dx, const Vec& dz, const Vec& ds) const;
  mutable Vec rhs_w_ds;
  mutable Vec kkt_rhs, kkt_sol;
  void FinishDirection(const Vec& sol, const Vec& x1, const Vec& z1, double dtau, const Vec& w_ds, double dkappa,
                       Vec* Dx, Vec* Ds, Vec* Dz, double* Dtau, double* Dkappa) const;
  void Direction(const ConicOptions& o, int refinement_rounds, const Vec& x1, const Vec& z1,
                 const Vec& dx, const Vec& dz, double dtau, const Vec& ds, double dkappa, Vec* Dx,
                 Vec* Ds, Vec* Dz, double* Dtau, double* Dkappa) const;
  double MaxStep(const Vec& Ds, const Vec& Dz, double Dtau, double Dkappa, double cap) const;
  void PrepareTauRow(const Vec& px, const Vec& x1, const Vec& z1);
  Vec tau_row_g;  // of the current iteration (PrepareTauRow)
  double tau_row_denom = -1.0;
};

absl::Status ConicSolver::Impl::Validate(const ConicProblem& p) const {
  const Eigen::Index nn = p.q.size();
  const Eigen::Index mm = p.b.size();
  if (p.P.rows() != nn || p.P.cols() != nn) {
    return absl::InvalidArgumentError(absl::StrFormat("P is %dx%d; q has %d entries", p.P.rows(), p.P.cols(), nn));
  }
  if (p.A.rows() != mm || p.A.cols() != nn) {
    return absl::InvalidArgumentError(
        absl::StrFormat("A is %dx%d; expected %dx%d from b and q", p.A.rows(), p.A.cols(), mm, nn));
  }
  Eigen::Index total = 0;
  for (const Cone& cone : p.cones) {
    if (cone.dim < 1) return absl::InvalidArgumentError("every cone needs dim >= 1");
    total += cone.dim;
  }
  if (total != mm) {
    return absl::InvalidArgumentError(absl::StrFormat("cone dims add up to %d, A has %d rows", total, mm));
  }
  const auto finite = [](const SparseMatrix& mat) {
    for (Eigen::Index k = 0; k < mat.nonZeros(); ++k) {
      if (!std::isfinite(mat.valuePtr()[k])) return false;
    }
    return true;
  };
  if (!finite(p.P) || !finite(p.A) || !p.q.allFinite() || !p.b.allFinite()) {
    return absl::InvalidArgumentError("problem data must be finite");
  }
  return absl::OkStatus();
}

bool ConicSolver::Impl::Equilibrate(const ConicOptions& o) {
  P = original.P;
  A = original.A;
  D = Vec::Ones(n);
  E = Vec::Ones(m);
  c = 1.0;
  const auto clamp_scale = [](double norm) {
    if (norm < 1e-8) return 1.0;
    return 1.0 / std::sqrt(std::clamp(norm, 1e-8, 1e8));
  };
  bool finished = true;
  for (int it = 0; o.equilibrate && it < o.equilibrate_iterations; ++it) {
    const StopCondition::Reason why = o.stop.Check();
    if (why == StopCondition::Reason::kDeadline || why == StopCondition::Reason::kCancelled) {
      finished = false;
      break;
    }
    Vec col = Vec::Zero(n), row = Vec::Zero(m);
    for (int j = 0; j < n; ++j) {
      for (SparseMatrix::InnerIterator e(P, j); e; ++e) {
        col[j] = std::max(col[j], std::abs(e.value()));
        col[e.row()] = std::max(col[e.row()], std::abs(e.value()));
      }
      for (SparseMatrix::InnerIterator e(A, j); e; ++e) {
        col[j] = std::max(col[j], std::abs(e.value()));
        row[e.row()] = std::max(row[e.row()], std::abs(e.value()));
      }
    }
    Vec dcol(n), erow(m);
    for (int j = 0; j < n; ++j) dcol[j] = clamp_scale(col[j]);
    for (int i = 0; i < m; ++i) erow[i] = clamp_scale(row[i]);
    // A second-order cone must be scaled uniformly to stay a cone.
    for (std::size_t k = 0; k < original.cones.size(); ++k) {
      const Cone& cone = original.cones[k];
      if (cone.type != ConeType::kSecondOrder) continue;
      const double mean = row.segment(cone_start[k], cone.dim).mean();
      erow.segment(cone_start[k], cone.dim).setConstant(clamp_scale(mean));
    }
    // Keep the accumulated scaling within [kMinScaling, kMaxScaling] (a row
    // or column of tiny entries is not scaled up without bound).
    for (int j = 0; j < n; ++j) dcol[j] = std::clamp(D[j] * dcol[j], kMinScaling, kMaxScaling) / D[j];
    for (int i = 0; i < m; ++i) erow[i] = std::clamp(E[i] * erow[i], kMinScaling, kMaxScaling) / E[i];
    for (int j = 0; j < n; ++j) {
      for (SparseMatrix::InnerIterator e(P, j); e; ++e) e.valueRef() *= dcol[e.row()] * dcol[j];
      for (SparseMatrix::InnerIterator e(A, j); e; ++e) e.valueRef() *= erow[e.row()] * dcol[j];
    }
    D = D.cwiseProduct(dcol);
    E = E.cwiseProduct(erow);
  }
  q = D.cwiseProduct(original.q);
  b = E.cwiseProduct(original.b);
  if (o.equilibrate) {
    // Cost scaling: bring the objective's gradient and curvature to O(1).
    Vec col = Vec::Zero(n);
    for (int j = 0; j < n; ++j) {
      for (SparseMatrix::InnerIterator e(P, j); e; ++e) {
        col[j] = std::max(col[j], std::abs(e.value()));
        col[e.row()] = std::max(col[e.row()], std::abs(e.value()));
      }
    }
    const double scale = std::max(n > 0 ? col.mean() : 0.0, InfNorm(q));
    c = scale < 1e-8 ? 1.0 : std::clamp(1.0 / scale, 1e-4, 1e4);
    P *= c;
    q *= c;
  }
  At = A.transpose();
  D_inv = D.cwiseInverse();
  E_inv = E.cwiseInverse();
  return finished;
}

absl::Status ConicSolver::Impl::BuildKkt() {
  expansion.assign(original.cones.size(), -1);
  int expanded = 0;
  for (std::size_t k = 0; k < original.cones.size(); ++k) {
    if (original.cones[k].type == ConeType::kSecondOrder && original.cones[k].dim > kDenseSocMaxDim) {
      expansion[k] = expanded++;
    }
  }
  kkt_dim = n + m + 2 * expanded;
  const int dim = kkt_dim;
  // Column layout, built explicitly so that every piece's positions are
  // known. The rows of each column, emitted in ascending order (P's and
  // A^T's columns are sorted, and each cone's block lies below A^T's rows):
  // once to count them, once to fill the pattern.
  const auto for_each_entry = [&](auto&& emit) {
    for (int j = 0; j < n; ++j) {
      bool has_diag = false;
      for (SparseMatrix::InnerIterator e(P, j); e; ++e) {
        emit(j, static_cast<int>(e.row()));
        has_diag = has_diag || e.row() == j;
      }
      if (!has_diag) emit(j, j);
    }
    for (std::size_t k = 0; k < original.cones.size(); ++k) {
      const Cone& cone = original.cones[k];
      const int r0 = cone_start[k];
      for (int a = 0; a < cone.dim; ++a) {
        const int col = n + r0 + a;
        for (SparseMatrix::InnerIterator e(At, r0 + a); e; ++e) emit(col, static_cast<int>(e.row()));
        if (cone.type == ConeType::kSecondOrder && expansion[k] < 0) {
          for (int r = 0; r <= a; ++r) emit(col, n + r0 + r);
        } else {
          emit(col, col);
        }
      }
      if (expansion[k] >= 0) {
        for (int e = 0; e < 2; ++e) {
          const int col = n + m + 2 * expansion[k] + e;
          for (int a = 0; a < cone.dim; ++a) emit(col, n + r0 + a);
          emit(col, col);
        }
      }
    }
  };
  std::vector<int> col_ptr(dim + 1, 0);
  for_each_entry([&](int col, int) { ++col_ptr[col + 1]; });
  for (int j = 0; j < dim; ++j) col_ptr[j + 1] += col_ptr[j];
  kkt.resize(dim, dim);
  kkt.resizeNonZeros(col_ptr[dim]);
  std::copy(col_ptr.begin(), col_ptr.end(), kkt.outerIndexPtr());
  {
    std::vector<int> next(col_ptr.begin(), col_ptr.end() - 1);
    int* rows = kkt.innerIndexPtr();
    for_each_entry([&](int col, int row) { rows[next[col]++] = row; });
    for (int j = 0; j < dim; ++j) {
      // Unsorted input columns (Eigen does not promise sorted ones).
      if (!std::is_sorted(rows + col_ptr[j], rows + col_ptr[j + 1])) std::sort(rows + col_ptr[j], rows + col_ptr[j + 1]);
    }
  }
  std::fill(kkt.valuePtr(), kkt.valuePtr() + kkt.nonZeros(), 0.0);
  const auto position = [&](int row, int col) {
    const int* begin = kkt.innerIndexPtr() + col_ptr[col];
    const int* end = kkt.innerIndexPtr() + col_ptr[col + 1];
    return static_cast<int>(std::lower_bound(begin, end, row) - kkt.innerIndexPtr());
  };
  p_pos.clear();
  for (int j = 0; j < n; ++j) {
    for (SparseMatrix::InnerIterator e(P, j); e; ++e) p_pos.push_back(position(static_cast<int>(e.row()), j));
  }
  at_pos.clear();
  for (int i = 0; i < m; ++i) {
    for (SparseMatrix::InnerIterator e(At, i); e; ++e) at_pos.push_back(position(static_cast<int>(e.row()), n + i));
  }
  diag_pos.assign(dim, 0);
  for (int j = 0; j < dim; ++j) diag_pos[j] = position(j, j);
  h_pos.assign(original.cones.size(), {});
  for (std::size_t k = 0; k < original.cones.size(); ++k) {
    const Cone& cone = original.cones[k];
    const int r0 = cone_start[k];
    if (expansion[k] >= 0) {
      // [diagonal (dim) | y1 column (dim) | y2 column (dim) | y1 diag | y2 diag]
      const int y1 = n + m + 2 * expansion[k], y2 = y1 + 1;
      for (int a = 0; a < cone.dim; ++a) h_pos[k].push_back(position(n + r0 + a, n + r0 + a));
      for (int a = 0; a < cone.dim; ++a) h_pos[k].push_back(position(n + r0 + a, y1));
      for (int a = 0; a < cone.dim; ++a) h_pos[k].push_back(position(n + r0 + a, y2));
      h_pos[k].push_back(position(y1, y1));
      h_pos[k].push_back(position(y2, y2));
      continue;
    }
    for (int a = 0; a < cone.dim; ++a) {
      if (cone.type == ConeType::kSecondOrder) {
        for (int r = 0; r <= a; ++r) h_pos[k].push_back(position(n + r0 + r, n + r0 + a));
      } else {
        h_pos[k].push_back(position(n + r0 + a, n + r0 + a));
      }
    }
  }
  // Pivot signs: + for x and each expansion's first row, - for the rest.
  signs.assign(dim, -1);
  for (int j = 0; j < n; ++j) signs[j] = 1;
  for (int j = n + m; j < dim; j += 2) signs[j] = 1;
  const std::vector<int> order = KktOrder();
  return ldl.Analyze(kkt, &order);
}

// Elimination order of the KKT matrix. The rows of the inequality cones go
// first, in "leaves" — each orthant row, each small second-order cone's
// block, each row of an expanded cone — and then what remains (x, the
// equality rows and the expansion rows) in AMD's order for the pattern that
// eliminating the leaves leaves behind: each leaf joins its neighbours into
// a clique, the pattern of P + A^T W^-2 A. That is the order AMD itself
// picks on the whole KKT pattern for these programs (leaves have the least
// degree), the same fill, at a fraction of the cost: AMD's graph has
// n + (equality rows) nodes instead of n + m; on the time-optimal SOCP at
// K = 30 the symbolic analysis 1.8 -> 0.5 ms (docs/benchmarks.md). A leaf
// with more than kMaxLeafNeighbours neighbours (a dense row) would make a
// large clique; its rows stay with the rest and AMD places them.
std::vector<int> ConicSolver::Impl::KktOrder() const {
  constexpr int kMaxLeafNeighbours = 32;
  const int dim = kkt_dim;
  // Leaves: first KKT row and row count, with their neighbours outside
  // their own block (the variables of their rows, and the expansion rows of
  // an expanded cone), sorted and unique, in one flat array.
  std::vector<int> leaf_first, leaf_rows, leaf_ptr = {0}, neighbours;
  std::vector<char> is_leaf(static_cast<std::size_t>(dim), 0);
  for (std::size_t k = 0; k < original.cones.size(); ++k) {
    const Cone& cone = original.cones[k];
    if (cone.type == ConeType::kZero) continue;
    const int r0 = cone_start[k];
    const bool block = cone.type == ConeType::kSecondOrder && expansion[k] < 0;
    const int rows = block ? cone.dim : 1;
    for (int a = 0; a < cone.dim; a += rows) {
      const std::size_t begin = neighbours.size();
      for (int r = r0 + a; r < r0 + a + rows; ++r) {
        for (SparseMatrix::InnerIterator e(At, r); e; ++e) neighbours.push_back(static_cast<int>(e.row()));
      }
      if (expansion[k] >= 0) {
        neighbours.push_back(n + m + 2 * expansion[k]);
        neighbours.push_back(n + m + 2 * expansion[k] + 1);
      }
      const auto first = neighbours.begin() + static_cast<std::ptrdiff_t>(begin);
      std::sort(first, neighbours.end());
      neighbours.erase(std::unique(first, neighbours.end()), neighbours.end());
      if (static_cast<int>(neighbours.size() - begin) > kMaxLeafNeighbours) {
        neighbours.resize(begin);
        continue;
      }
      for (int r = 0; r < rows; ++r) is_leaf[static_cast<std::size_t>(n + r0 + a + r)] = 1;
      leaf_first.push_back(n + r0 + a);
      leaf_rows.push_back(rows);
      leaf_ptr.push_back(static_cast<int>(neighbours.size()));
    }
  }
  // The remaining nodes, numbered compactly, and the upper triangle of
  // their pattern: the KKT's own entries between them plus each leaf's
  // clique (AMD symmetrizes it).
  std::vector<int> compact(static_cast<std::size_t>(dim), -1), node;
  for (int j = 0; j < dim; ++j) {
    if (!is_leaf[static_cast<std::size_t>(j)]) {
      compact[static_cast<std::size_t>(j)] = static_cast<int>(node.size());
      node.push_back(j);
    }
  }
  std::vector<Eigen::Triplet<double, int>> pattern;
  pattern.reserve(kkt.nonZeros() + 3 * neighbours.size());
  for (int j = 0; j < dim; ++j) {
    const int cj = compact[static_cast<std::size_t>(j)];
    if (cj < 0) continue;
    for (SparseMatrix::InnerIterator e(kkt, j); e; ++e) {
      const int ci = compact[static_cast<std::size_t>(e.row())];
      if (ci >= 0) pattern.emplace_back(ci, cj, 1.0);
    }
  }
  for (std::size_t l = 0; l + 1 < leaf_ptr.size(); ++l) {
    for (int u = leaf_ptr[l]; u < leaf_ptr[l + 1]; ++u) {
      for (int w = u; w < leaf_ptr[l + 1]; ++w) {
        // Sorted neighbours keep the compact indices ascending: (u, w) is upper.
        pattern.emplace_back(compact[static_cast<std::size_t>(neighbours[u])],
                             compact[static_cast<std::size_t>(neighbours[w])], 1.0);
      }
    }
  }
  const int kept = static_cast<int>(node.size());
  SparseMatrix reduced(kept, kept);
  reduced.setFromTriplets(pattern.begin(), pattern.end());
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> p_inv;
  Eigen::AMDOrdering<int> amd;
  amd(reduced, p_inv);
  std::vector<int> order;
  order.reserve(static_cast<std::size_t>(dim));
  for (std::size_t l = 0; l < leaf_first.size(); ++l) {
    for (int r = 0; r < leaf_rows[l]; ++r) order.push_back(leaf_first[l] + r);
  }
  for (int k = 0; k < kept; ++k) order.push_back(node[static_cast<std::size_t>(p_inv.indices()[k])]);
  return order;
}

// KKT values: [P + eps I, A^T; A, -(W^2 + eps I)]; `initial` uses W = I
// (zero cones: 0) for the starting point.
void ConicSolver::Impl::FillKkt(bool initial) {
  double* v = kkt.valuePtr();
  std::fill(v, v + kkt.nonZeros(), 0.0);
  for (std::size_t k = 0; k < p_pos.size(); ++k) v[p_pos[k]] += P.valuePtr()[k];
  for (std::size_t k = 0; k < at_pos.size(); ++k) v[at_pos[k]] = At.valuePtr()[k];
  for (std::size_t k = 0; k < original.cones.size(); ++k) {
    const Cone& cone = original.cones[k];
    if (cone.type == ConeType::kZero) continue;
    if (expansion[k] >= 0) {
      const std::vector<int>& pos = h_pos[k];
      const int dim = cone.dim;
      if (initial) {  // W = I: D = I, u = v = 0
        for (int a = 0; a < dim; ++a) v[pos[a]] = -1.0;
      } else {
        const cone::SocExpansion e = cone::ExpandWSquared(cone.dim, nt_w.data() + cone_start[k], nt_eta[k]);
        const double eta = std::sqrt(e.eta2);
        v[pos[0]] = -e.eta2 * e.d;
        for (int a = 1; a < dim; ++a) v[pos[a]] = -e.eta2;
        for (int a = 0; a < dim; ++a) v[pos[dim + a]] = eta * e.u[a];
        for (int a = 0; a < dim; ++a) v[pos[2 * dim + a]] = eta * e.v[a];
      }
      v[pos[3 * dim]] = 1.0;
      v[pos[3 * dim + 1]] = -1.0;
      continue;
    }
    if (initial) {
      for (int a = 0; a < cone.dim; ++a) {
        const int diag_index = cone.type == ConeType::kSecondOrder ? (a + 1) * (a + 2) / 2 - 1 : a;
        v[h_pos[k][diag_index]] = -1.0;
      }
      continue;
    }
    if (cone.type == ConeType::kNonnegative) {
      // Diagonal W^2 = s / z, written directly (no dense block).
      const double* w = nt_w.data() + cone_start[k];
      for (int a = 0; a < cone.dim; ++a) v[h_pos[k][a]] = -w[a] * w[a];
      continue;
    }
    const double* w = nt_w.data() + cone_start[k];
    int t = 0;
    for (int a = 0; a < cone.dim; ++a) {
      for (int r = 0; r <= a; ++r) v[h_pos[k][t++]] = -soc::WSquaredEntry(w, nt_eta[k], r, a);
    }
  }
  // Static regularization, proportional to the largest diagonal entry so
  // that it keeps its effect as the scaling W^2 spreads over many orders.
  double max_diag = 0.0;
  for (int j = 0; j < kkt_dim; ++j) max_diag = std::max(max_diag, std::abs(v[diag_pos[j]]));
  eps_static = static_base + kProportionalRegularization * max_diag;
  static_shift.setZero(kkt_dim);
  for (int j = 0; j < kkt_dim; ++j) {
    static_shift[j] = eps_static * signs[j];
    v[diag_pos[j]] += static_shift[j];
  }
}

int ConicSolver::Impl::Factor(const ConicOptions& o) {
  return ldl.Factor(kkt.valuePtr(), signs, o.dynamic_epsilon, o.dynamic_delta);
}

// Solves the unregularized system with the regularized factor, refining
// against the true matrix.
SparseLdl::RefineOptions ConicSolver::Impl::Refinement(const ConicOptions& o, int max_rounds) const {
  SparseLdl::RefineOptions refine;
  refine.regularization = &static_shift;
  refine.max_rounds = max_rounds;
  refine.tolerance = o.refinement_tolerance;
  refine.floor = refine_floor;
  refine.stop_ratio = o.refinement_stop_ratio;
  return refine;
}

const Vec& ConicSolver::Impl::SolveKkt(const Vec& rhs, const ConicOptions& o, int max_rounds) const {
  solves += ldl.SolveRefined(rhs, Refinement(o, max_rounds), &kkt_sol);
  return kkt_sol;
}

// Right-hand side of the KKT system for the Newton direction with
// residuals (dx, dz) and complementarity term ds: [-dx; -dz + W (lambda \ ds)].
const Vec& ConicSolver::Impl::DirectionRhs(const Vec& dx, const Vec& dz, const Vec& ds) const {
  Vec& rhs = kkt_rhs;
  rhs.resize(kkt_dim);
  rhs.head(n) = -dx;
  ConeRhs(ds, dz, rhs.data() + n, &rhs_w_ds);
  rhs.tail(kkt_dim - n - m).setZero();
  return rhs;
}

// The Newton direction of the homogeneous embedding from the KKT solution
// `sol` of DirectionRhs and the W (lambda \ ds) it computed (w_ds), given
// [x1; z1] = K^-1 [-q; b].
void ConicSolver::Impl::FinishDirection(const Vec& sol, const Vec& x1, const Vec& z1, double dtau, const Vec& w_ds,
                                        double dkappa, Vec* Dx, Vec* Ds, Vec* Dz, double* Dtau,
                                        double* Dkappa) const {
  const auto x2 = sol.head(n);
  const auto z2 = sol.segment(n, m);
  const double num = -dtau + dkappa / tau - tau_row_g.dot(x2) - b.dot(z2);
  *Dtau = num / tau_row_denom;
  *Dx = x2 + *Dtau * x1;
  *Dz = z2 + *Dtau * z1;
  SlackDirection(w_ds, *Dz, Ds);
  *Dkappa = -(dkappa + kappa * *Dtau) / tau;
}

// The tau row of the Newton system after eliminating the rest, shared by
// the iteration's directions: g = q + 2 P x / tau, and the denominator in
// the direct form g'x1 + b'z1 - kappa/tau - x'Px/tau^2. It equals
// -((x1-xi)'P(x1-xi) + |W z1|^2 + kappa/tau) < 0 when [x1; z1] is exact;
// the direct form stays consistent with the computed [x1; z1] when the KKT
// solve is inexact (degenerate problems), which keeps the step's residual
// reduction intact. `px` = P x.
void ConicSolver::Impl::PrepareTauRow(const Vec& px, const Vec& x1, const Vec& z1) {
  const double inv_tau = 1.0 / tau;
  tau_row_g = q + (2.0 * inv_tau) * px;
  tau_row_denom = tau_row_g.dot(x1) + b.dot(z1) - kappa * inv_tau - x.dot(px) * inv_tau * inv_tau;
}

// Newton direction of the homogeneous embedding for right-hand sides
// (dx, dz, dtau, ds, dkappa), given [x1; z1] = K^-1 [-q; b].
void ConicSolver::Impl::Direction(const ConicOptions& o, int refinement_rounds, const Vec& x1,
                                  const Vec& z1, const Vec& dx, const Vec& dz, double dtau,
                                  const Vec& ds, double dkappa, Vec* Dx, Vec* Ds, Vec* Dz,
                                  double* Dtau, double* Dkappa) const {
  const Vec& sol = SolveKkt(DirectionRhs(dx, dz, ds), o, refinement_rounds);
  FinishDirection(sol, x1, z1, dtau, rhs_w_ds, dkappa, Dx, Ds, Dz, Dtau, Dkappa);
}

double ConicSolver::Impl::MaxStep(const Vec& Ds, const Vec& Dz, double Dtau, double Dkappa,
                                  double cap) const {
  double alpha = cap;
  if (Dtau < 0) alpha = std::min(alpha, -tau / Dtau);
  if (Dkappa < 0) alpha = std::min(alpha, -kappa / Dkappa);
  return std::max(MaxConeStep(Ds, Dz, alpha), 0.0);
}

template <typename Zero, typename Orthant, typename Soc>
void ConicSolver::Impl::ForEachCone(Zero&& zero, Orthant&& orthant, Soc&& soc) const {
  for (std::size_t k = 0; k < original.cones.size(); ++k) {
    const Cone& cone = original.cones[k];
    const int r0 = cone_start[k];
    switch (cone.type) {
      case ConeType::kZero: zero(r0, cone.dim); break;
      case ConeType::kNonnegative: orthant(r0, cone.dim); break;
      case ConeType::kSecondOrder:
        if (cone.dim == 3) {
          soc(k, r0, std::integral_constant<int, 3>());
        } else if (cone.dim == 4) {
          soc(k, r0, std::integral_constant<int, 4>());
        } else {
          soc(k, r0, cone.dim);
        }
        break;
    }
  }
}

void ConicSolver::Impl::ComputeScalings() {
  ForEachCone(
      [](int, int) {},
      [&](int r0, int dim) {
        for (int i = r0; i < r0 + dim; ++i) {
          nt_w[i] = std::sqrt(s[i] / z[i]);
          nt_lambda[i] = std::sqrt(s[i] * z[i]);
        }
      },
      [&](std::size_t k, int r0, auto dim) {
        soc::Scaling(dim, s.data() + r0, z.data() + r0, nt_w.data() + r0, &nt_eta[k], nt_lambda.data() + r0);
      });
}

void ConicSolver::Impl::LambdaSquared(Vec* out) const {
  out->resize(m);
  double* o = out->data();
  const double* l = nt_lambda.data();
  ForEachCone([&](int r0, int dim) { std::fill(o + r0, o + r0 + dim, 0.0); },
              [&](int r0, int dim) {
                for (int i = r0; i < r0 + dim; ++i) o[i] = l[i] * l[i];
              },
              [&](std::size_t, int r0, auto dim) { soc::JordanProduct(dim, l + r0, l + r0, o + r0); });
}

void ConicSolver::Impl::ConeRhs(const Vec& ds, const Vec& dz, double* out, Vec* w_ds_out) const {
  w_ds_out->resize(m);
  double* wd = w_ds_out->data();
  const double* w = nt_w.data();
  const double* l = nt_lambda.data();
  double* t = work1.data();
  ForEachCone(
      [&](int r0, int dim) {
        for (int i = r0; i < r0 + dim; ++i) {
          wd[i] = 0.0;
          out[i] = -dz[i];
        }
      },
      [&](int r0, int dim) {
        for (int i = r0; i < r0 + dim; ++i) {
          wd[i] = w[i] * (ds[i] / l[i]);
          out[i] = wd[i] - dz[i];
        }
      },
      [&](std::size_t k, int r0, auto dim) {
        soc::JordanDivide(dim, l + r0, ds.data() + r0, t + r0);
        soc::MulW(dim, w + r0, nt_eta[k], t + r0, wd + r0);
        for (int i = r0; i < r0 + dim; ++i) out[i] = wd[i] - dz[i];
      });
}

void ConicSolver::Impl::SlackDirection(const Vec& w_ds_in, const Vec& Dz, Vec* Ds) const {
  Ds->resize(m);
  double* out = Ds->data();
  const double* wd = w_ds_in.data();
  const double* w = nt_w.data();
  double* t1 = work1.data();
  double* t2 = work2.data();
  ForEachCone([&](int r0, int dim) { std::fill(out + r0, out + r0 + dim, 0.0); },
              [&](int r0, int dim) {
                for (int i = r0; i < r0 + dim; ++i) out[i] = -(wd[i] + w[i] * w[i] * Dz[i]);
              },
              [&](std::size_t k, int r0, auto dim) {
                soc::MulW(dim, w + r0, nt_eta[k], Dz.data() + r0, t1 + r0);
                soc::MulW(dim, w + r0, nt_eta[k], t1 + r0, t2 + r0);
                for (int i = r0; i < r0 + dim; ++i) out[i] = -(wd[i] + t2[i]);
              });
}

void ConicSolver::Impl::AddCorrector(const Vec& dsa, const Vec& dza, double shift, Vec* ds) const {
  double* out = ds->data();
  const double* w = nt_w.data();
  double* t1 = work1.data();
  double* t2 = work2.data();
  ForEachCone([](int, int) {},
              [&](int r0, int dim) {
                // (W^-1 Dsa) o (W Dza) = Dsa Dza for the orthant.
                for (int i = r0; i < r0 + dim; ++i) out[i] += dsa[i] * dza[i] - shift;
              },
              [&](std::size_t k, int r0, auto dim) {
                soc::MulWInv(dim, w + r0, nt_eta[k], dsa.data() + r0, t1 + r0);
                soc::MulW(dim, w + r0, nt_eta[k], dza.data() + r0, t2 + r0);
                const double head = soc::Dot(dim, t1 + r0, t2 + r0);
                for (int i = 1; i < dim; ++i) out[r0 + i] += t1[r0] * t2[r0 + i] + t2[r0] * t1[r0 + i];
                out[r0] += head - shift;
              });
}

double ConicSolver::Impl::MaxConeStep(const Vec& Ds, const Vec& Dz, double cap) const {
  double alpha = cap;
  ForEachCone(
      [](int, int) {},
      [&](int r0, int dim) {
        for (int i = r0; i < r0 + dim; ++i) {
          if (Ds[i] < 0) alpha = std::min(alpha, -s[i] / Ds[i]);
          if (Dz[i] < 0) alpha = std::min(alpha, -z[i] / Dz[i]);
        }
      },
      [&](std::size_t, int r0, auto dim) {
        alpha = soc::MaxStep(dim, s.data() + r0, Ds.data() + r0, alpha);
        alpha = soc::MaxStep(dim, z.data() + r0, Dz.data() + r0, alpha);
      });
  return alpha;
}

ConicSolver::ConicSolver(ConicOptions options) : options_(std::move(options)) {}
ConicSolver::~ConicSolver() = default;
ConicSolver::ConicSolver(ConicSolver&&) noexcept = default;
ConicSolver& ConicSolver::operator=(ConicSolver&&) noexcept = default;

absl::Status ConicSolver::Setup(const ConicProblem& problem) {
  const auto t0 = Clock::now();
  auto impl = std::make_unique<Impl>();
  if (absl::Status s = impl->Validate(problem); !s.ok()) return s;
  impl->original = problem;
  impl->original.P = problem.P.triangularView<Eigen::Upper>();
  impl->original.P.makeCompressed();
  impl->original.A.makeCompressed();
  impl->n = static_cast<int>(problem.q.size());
  impl->m = static_cast<int>(problem.b.size());
  int start = 0;
  for (const Cone& cone : problem.cones) {
    impl->cone_start.push_back(start);
    start += cone.dim;
    impl->degree += cone::Degree(cone);
  }
  // A deadline or cancel (not an iteration cap: that counts iterations)
  // stops the set-up between its stages.
  const auto fired = [this] {
    const StopCondition::Reason why = options_.stop.Check();
    return why == StopCondition::Reason::kDeadline || why == StopCondition::Reason::kCancelled;
  };
  const auto stopped = [this](const char* stage) {
    const StopCondition::Reason why = options_.stop.Check();
    const std::string message = absl::StrFormat("stopped by %s %s", aloft::ToString(why), stage);
    return why == StopCondition::Reason::kCancelled ? absl::CancelledError(message)
                                                    : absl::DeadlineExceededError(message);
  };
  if (fired() || !impl->Equilibrate(options_)) return stopped("during the solver's set-up (equilibration)");
  if (fired()) return stopped("during the solver's set-up (before the KKT analysis)");
  if (absl::Status s = impl->BuildKkt(); !s.ok()) return s;
  impl->setup_seconds = Seconds(t0);
  impl_ = std::move(impl);
  return absl::OkStatus();
}

absl::Status ConicSolver::Update(const ConicProblem& problem) {
  const auto t0 = Clock::now();
  if (!impl_) return absl::FailedPreconditionError("Update before Setup");
  if (absl::Status s = impl_->Validate(problem); !s.ok()) return s;
  SparseMatrix p_upper = problem.P.triangularView<Eigen::Upper>();
  p_upper.makeCompressed();
  SparseMatrix a = problem.A;
  a.makeCompressed();
  if (!SamePattern(p_upper, impl_->original.P) || !SamePattern(a, impl_->original.A)) {
    return absl::InvalidArgumentError("Update: P or A has a different sparsity pattern; call Setup");
  }
  if (problem.cones.size() != impl_->original.cones.size() ||
      !std::equal(problem.cones.begin(), problem.cones.end(), impl_->original.cones.begin(),
                  [](const Cone& x, const Cone& y) { return x.type == y.type && x.dim == y.dim; })) {
    return absl::InvalidArgumentError("Update: the cones differ; call Setup");
  }
  impl_->original.P = std::move(p_upper);
  impl_->original.A = std::move(a);
  impl_->original.q = problem.q;
  impl_->original.b = problem.b;
  (void)impl_->Equilibrate(options_);  // same pattern: the KKT positions stay valid
  impl_->setup_seconds = Seconds(t0);
  return absl::OkStatus();
}

ConicSolution ConicSolver::Solve() {
  ConicSolution out;
  ConicSummary& sum = out.summary;
  const auto t_start = Clock::now();
  if (!impl_) {
    sum.status = ConicStatus::kNumericalError;
    sum.message = "Solve before Setup";
    return out;
  }
  Impl& I = *impl_;
  const ConicOptions& o = options_;
  const int n = I.n, m = I.m;
  sum.setup_seconds = I.setup_seconds;
  const auto& cones = I.original.cones;
  I.static_base = o.static_regularization;
  I.solves = 0;
  I.nt_w.setZero(m);
  I.nt_lambda.setZero(m);
  I.work1.setZero(m);
  I.work2.setZero(m);
  I.nt_eta.assign(cones.size(), 1.0);
  double factor_s = 0.0;

  // Starting point: solve [P A^T; A -H] [x; z] = [-q; b] with H = I on the
  // inequality cones, take s = -z there, z from [-q; 0], and shift s and z
  // into the cones.
  I.FillKkt(true);
  auto t_f = Clock::now();
  sum.dynamic_regularizations += I.Factor(o);
  factor_s += Seconds(t_f);
  {
    // [x; z] from [-q; b], and z again from [-q; 0] (z = A x for the x
    // minimizing 1/2 x'Px + q'x + 1/2 |Ax|^2): a dual estimate of the cost
    // alone, not of the primal residual. For programs with q = 0 (the
    // Bezier ones) z starts at the cone's identity; the random sweep's mean
    // iterations 10.05 -> 9.63, the time-optimal re-timing 22 -> 19
    // (docs/benchmarks.md). The initial matrix is not the "true" one of
    // SolveKkt (H = I): plain solves, both in one pass.
    Vec sol = Vec::Zero(I.kkt_dim);
    sol.head(n) = -I.q;
    Vec dual = sol;
    sol.segment(n, m) = I.b;
    I.ldl.Solve(sol, dual);
    I.x = sol.head(n);
    I.s = -sol.segment(n, m);
    for (std::size_t k = 0; k < cones.size(); ++k) {
      if (cones[k].type == ConeType::kZero) I.s.segment(I.cone_start[k], cones[k].dim).setZero();
    }
    I.z = dual.segment(n, m);
    const auto shift = [&](Vec& v) {
      double min_eig = std::numeric_limits<double>::infinity();
      for (std::size_t k = 0; k < cones.size(); ++k) {
        min_eig = std::min(min_eig, cone::MinEigen(cones[k], v.segment(I.cone_start[k], cones[k].dim)));
      }
      if (min_eig < 1e-8 && std::isfinite(min_eig)) {
        for (std::size_t k = 0; k < cones.size(); ++k) {
          cone::AddIdentity(cones[k], v.segment(I.cone_start[k], cones[k].dim), 1.0 - min_eig);
        }
      }
    };
    shift(I.s);
    shift(I.z);
    I.tau = 1.0;
    I.kappa = 1.0;
  }

  if (o.verbose && n > 0 && m > 0) {
    std::fprintf(stderr,
                 "n %d, m %d, KKT %d rows (%d nonzeros), factor %d nonzeros; scaled |q| %.1e |b| %.1e, D in [%.1e, "
                 "%.1e], E in [%.1e, %.1e], c %.1e, start mu %.1e\n",
                 n, m, I.kkt_dim, static_cast<int>(I.kkt.nonZeros()), I.ldl.factor_nonzeros(), InfNorm(I.q),
                 InfNorm(I.b), I.D.minCoeff(), I.D.maxCoeff(), I.E.minCoeff(), I.E.maxCoeff(), I.c,
                 (I.s.dot(I.z) + 1.0) / (I.degree + 1));
  }
  struct Best {
    double merit = std::numeric_limits<double>::infinity();
    Vec x, s, z;
    ConicSummary summary;
    int improved_at = 0;
  } best;
  const Vec& q0 = I.original.q;
  const Vec& b0 = I.original.b;
  const double q_norm = InfNorm(q0), b_norm = InfNorm(b0);
  sum.status = ConicStatus::kMaxIterations;
  // Per-iteration vectors, kept across iterations (no allocation once
  // sized); [-q; b] does not change.
  Vec rhs1 = Vec::Zero(I.kkt_dim);
  rhs1.head(n) = -I.q;
  rhs1.segment(n, m) = I.b;
  Vec ds, sol1, sol_affine, x1, z1, dxa, dsa, dza, dx, dsv, dz;
  Vec px(n), ax(m), atz(n), rx(n), rz(m), rx_c(n), rz_c(m);
  int iter = 0;
  for (;; ++iter) {
    // Residuals of the embedding (scaled space).
    px.noalias() = I.P.selfadjointView<Eigen::Upper>() * I.x;
    ax.noalias() = I.A * I.x;
    atz.noalias() = I.At * I.z;
    // Unscaled, normalized iterate for the termination tests. With
    // P_s = c D P D, q_s = c D q, A_s = E A D, b_s = E b and x = D x_s,
    // s = s_s / E, z = E z_s / c, the unscaled residuals and products are
    // the scaled ones unscaled: A x + s - b = E^-1 r_z / tau and
    // P x + A^T z + q = D^-1 r_x / (c tau), with no products of their own.
    // One pass over the rows and one over the columns compute the
    // residuals, the unscaled iterate and the norms and products below.
    const double inv_tau = 1.0 / I.tau, inv_ctau = inv_tau / I.c;
    Vec& xb = out.x;
    Vec& sb = out.s;
    Vec& zb = out.z;
    xb.resize(n);
    sb.resize(m);
    zb.resize(m);
    double primal_res = 0, ax_norm = 0, sb_norm = 0, bz = 0, sz = 0, b0_zb = 0, complementarity = 0;
    for (int i = 0; i < m; ++i) {
      const double r = ax[i] + I.s[i] - I.b[i] * I.tau;
      rz[i] = r;
      const double inv_e = I.E_inv[i];
      sb[i] = I.s[i] * inv_e * inv_tau;
      zb[i] = I.E[i] * I.z[i] * inv_ctau;
      primal_res = std::max(primal_res, std::abs(r) * inv_e);
      ax_norm = std::max(ax_norm, std::abs(ax[i]) * inv_e);
      sb_norm = std::max(sb_norm, std::abs(sb[i]));
      bz += I.b[i] * I.z[i];
      sz += I.s[i] * I.z[i];
      b0_zb += b0[i] * zb[i];
      complementarity += sb[i] * zb[i];
    }
    double dual_res = 0, px_norm = 0, atz_norm = 0, x_px = 0, qx = 0, q0_xb = 0;
    for (int j = 0; j < n; ++j) {
      const double r = px[j] + atz[j] + I.q[j] * I.tau;
      rx[j] = r;
      xb[j] = I.D[j] * I.x[j] * inv_tau;
      const double inv_d = I.D_inv[j];
      dual_res = std::max(dual_res, std::abs(r) * inv_d);
      px_norm = std::max(px_norm, std::abs(px[j]) * inv_d);
      atz_norm = std::max(atz_norm, std::abs(atz[j]) * inv_d);
      x_px += I.x[j] * px[j];
      qx += I.q[j] * I.x[j];
      q0_xb += q0[j] * xb[j];
    }
    ax_norm *= inv_tau;
    px_norm *= inv_ctau;
    atz_norm *= inv_ctau;
    complementarity = std::abs(complementarity);
    const double xpx = x_px * inv_ctau * inv_tau;
    sum.primal_objective = 0.5 * xpx + qx * inv_ctau;
    sum.dual_objective = -0.5 * xpx - bz * inv_ctau;
    sum.primal_residual = primal_res * inv_tau;
    sum.dual_residual = dual_res * inv_ctau;
    sum.gap = std::abs(sum.primal_objective - sum.dual_objective);
    sum.iterations = iter;

    const bool primal_ok = sum.primal_residual <= o.eps_abs + o.eps_rel * std::max({b_norm, ax_norm, sb_norm});
    const bool dual_ok = sum.dual_residual <= o.eps_abs + o.eps_rel * std::max({q_norm, px_norm, atz_norm});
    // The objective gap equals s'z + x'r_dual - z'r_primal: with large x or
    // z its floor is the residuals' (x'r_dual ~ 1e-7 for 1500 positions of
    // ~50 m at r_dual ~ 1e-10), not the complementarity. So, as ECOS does,
    // complementarity s'z within the tolerance also counts, once both
    // residuals are within theirs.
    const double scale_obj = std::min(std::abs(sum.primal_objective), std::abs(sum.dual_objective));
    const bool gap_ok = sum.gap <= o.eps_abs || sum.gap <= o.eps_rel * scale_obj ||
                        complementarity <= o.eps_abs || complementarity <= o.eps_rel * scale_obj;
    if (primal_ok && dual_ok && gap_ok) {
      sum.status = ConicStatus::kSolved;
      break;
    }
    // How far, in multiples of the reduced tolerances, the iterate is from
    // "solved"; the best iterate is kept for a reduced-accuracy answer.
    const double merit = std::max(
        {sum.primal_residual / (o.eps_abs_reduced + o.eps_rel_reduced * std::max({b_norm, ax_norm, sb_norm})),
         sum.dual_residual / (o.eps_abs_reduced + o.eps_rel_reduced * std::max({q_norm, px_norm, atz_norm})),
         std::min(sum.gap / o.eps_abs_reduced,
                  sum.gap / (o.eps_rel_reduced * std::min(std::abs(sum.primal_objective), std::abs(sum.dual_objective))))});
    if (std::isfinite(merit) && merit < best.merit) {
      if (merit < 0.5 * best.merit) best.improved_at = iter;
      best.merit = merit;
      best.summary = sum;
      if (merit <= 1.0) {  // the iterate is only ever answered with then
        best.x = xb;
        best.s = sb;
        best.z = zb;
      }
    }
    // Stagnation: no halving of the merit for a while, and the best is
    // already good to reduced accuracy.
    if (best.merit <= 1.0 && iter - best.improved_at >= kStagnationIterations) {
      sum.status = ConicStatus::kSolvedInaccurate;
      sum.message = "stagnated at reduced accuracy";
      break;
    }
    // Certificates (scale-free tests: the normalization by tau > 0 drops
    // out). |A^T z| and |P x| of the normalized iterate are at hand
    // (atz_norm, px_norm): only a candidate gets the exact check.
    const double btz = b0_zb;
    if (btz < 0 && atz_norm <= 10 * o.eps_infeasible * -btz) {
      const Vec zn = zb / -btz;
      if (InfNorm(I.original.A.transpose() * zn) <= o.eps_infeasible) {
        sum.status = ConicStatus::kPrimalInfeasible;
        out.x = Vec::Constant(n, std::numeric_limits<double>::quiet_NaN());
        out.s = Vec::Constant(m, std::numeric_limits<double>::quiet_NaN());
        out.z = zn;
        break;
      }
    }
    const double qtx = q0_xb;
    if (qtx < 0 && px_norm <= 10 * o.eps_infeasible * -qtx) {
      const Vec xn = xb / -qtx, sn = sb / -qtx;
      if (InfNorm(SymMul(I.original.P, xn)) <= o.eps_infeasible &&
          InfNorm(I.original.A * xn + sn) <= o.eps_infeasible) {
        sum.status = ConicStatus::kDualInfeasible;
        out.x = xn;
        out.s = sn;
        out.z = Vec::Constant(m, std::numeric_limits<double>::quiet_NaN());
        break;
      }
    }
    if (iter >= o.max_iterations) {
      sum.status = ConicStatus::kMaxIterations;
      break;
    }
    if (const auto why = o.stop.Check(static_cast<std::uint64_t>(iter)); why != StopCondition::Reason::kNone) {
      sum.status = ConicStatus::kStopped;
      sum.message = absl::StrFormat("stopped by %s", aloft::ToString(why));
      break;
    }

    const double rtau = qx + bz + I.kappa + x_px / I.tau;
    const double mu = (sz + I.tau * I.kappa) / (I.degree + 1);
    I.refine_floor = o.refinement_mu_fraction * mu;

    // Scaling and factorization.
    I.ComputeScalings();
    I.FillKkt(false);
    t_f = Clock::now();
    sum.dynamic_regularizations += I.Factor(o);
    factor_s += Seconds(t_f);

    // Predictor (affine) step: ds = lambda o lambda, dkappa = tau kappa.
    I.LambdaSquared(&ds);
    // [x1; z1] = K^-1 [-q; b] and the predictor's KKT solve need only the
    // factor: one paired solve. The predictor only sets sigma and the
    // corrector term: one refinement round is enough for it.
    I.solves += I.ldl.SolveRefinedPair(rhs1, I.Refinement(o, o.refinement_steps), I.DirectionRhs(rx, rz, ds),
                                       std::min(1, o.refinement_steps), &sol1, &sol_affine);
    x1 = sol1.head(n);
    z1 = sol1.segment(n, m);
    I.PrepareTauRow(px, x1, z1);
    double dtaua = 0, dkappaa = 0;
    I.FinishDirection(sol_affine, x1, z1, rtau, I.rhs_w_ds, I.tau * I.kappa, &dxa, &dsa, &dza, &dtaua, &dkappaa);
    const double alpha_aff = I.MaxStep(dsa, dza, dtaua, dkappaa, 1.0);
    const double sigma = std::pow(1.0 - alpha_aff, 3);

    // Corrector: Mehrotra's second-order term (W^-1 Ds_a) o (W Dz_a).
    I.AddCorrector(dsa, dza, sigma * mu, &ds);
    const double dkappa = I.tau * I.kappa + dtaua * dkappaa - sigma * mu;
    double dtau = 0, dkap = 0;
    rx_c = (1 - sigma) * rx;
    rz_c = (1 - sigma) * rz;
    I.Direction(o, o.refinement_steps, x1, z1, rx_c, rz_c, (1 - sigma) * rtau, ds, dkappa, &dx, &dsv, &dz, &dtau,
                &dkap);
    // Steps beyond 1 / step_fraction end at 1 anyway: that cap lets most
    // cones skip the root of their boundary crossing.
    const double alpha = std::min(1.0, o.step_fraction * I.MaxStep(dsv, dz, dtau, dkap, 1.0 / o.step_fraction));
    if (!(alpha > 0) || !dx.allFinite() || !std::isfinite(dtau)) {
      sum.status = ConicStatus::kNumericalError;
      sum.message = "no progress possible (zero or non-finite step)";
      break;
    }
    I.x += alpha * dx;
    I.s += alpha * dsv;
    I.z += alpha * dz;
    I.tau += alpha * dtau;
    I.kappa += alpha * dkap;
    if (o.verbose) {
      std::fprintf(stderr, "%3d pobj %+.6e dobj %+.6e pres %.1e dres %.1e gap %.1e mu %.1e step %.3f sigma %.3f\n",
                   iter, sum.primal_objective, sum.dual_objective, sum.primal_residual,
                   sum.dual_residual, sum.gap, mu, alpha, sigma);
    }
  }
  const bool unfinished = sum.status == ConicStatus::kMaxIterations ||
                          sum.status == ConicStatus::kNumericalError ||
                          sum.status == ConicStatus::kSolvedInaccurate;
  if (unfinished && best.merit <= 1.0) {
    // Answer with the best iterate seen, which meets the reduced tolerances.
    const std::string why = sum.status == ConicStatus::kSolvedInaccurate ? sum.message
                            : absl::StrFormat("%s at iteration %d; best iterate kept",
                                              ToString(sum.status), iter);
    const int iterations = iter;
    const int regs = sum.dynamic_regularizations;
    out.x = best.x;
    out.s = best.s;
    out.z = best.z;
    sum = best.summary;
    sum.status = ConicStatus::kSolvedInaccurate;
    sum.message = why;
    sum.iterations = iterations;
    sum.dynamic_regularizations = regs;
  }
  sum.factor_seconds = factor_s;
  sum.kkt_dimension = I.kkt_dim;
  sum.factor_nonzeros = I.ldl.factor_nonzeros();
  sum.triangular_solves = I.solves;
  sum.solve_seconds = Seconds(t_start);
  return out;
}

absl::StatusOr<ConicSolution> SolveConic(const ConicProblem& problem, const ConicOptions& options) {
  ConicSolver solver(options);
  if (absl::Status s = solver.Setup(problem); !s.ok()) return s;
  return solver.Solve();
}

}  // namespace aloft::solver
