#include "planners/solver/sparse_ldl.h"

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "planners/common/rng.h"

namespace aloft::solver {
namespace {

// Random quasi-definite [H A^T; A -G] with H, G positive definite, some
// empty rows and columns in A, stored as its upper triangle.
SparseLdl::SparseMatrix RandomQuasiDefinite(Rng& rng, int n, int m, double density,
                                            Eigen::MatrixXd* dense) {
  Eigen::MatrixXd h = Eigen::MatrixXd::Zero(n, n), g = Eigen::MatrixXd::Zero(m, m);
  for (int i = 0; i < n; ++i) h(i, i) = rng.Uniform(1e-3, 2);
  for (int i = 0; i < m; ++i) g(i, i) = rng.Uniform(1e-3, 2);
  for (int k = 0; k < n; ++k) {
    const int i = static_cast<int>(rng.UniformInt(0, n - 1)), j = static_cast<int>(rng.UniformInt(0, n - 1));
    if (i != j && rng.Uniform(0, 1) < density) {
      const double v = 0.3 * rng.Normal();
      h(i, j) += v; h(j, i) += v; h(i, i) += std::abs(v); h(j, j) += std::abs(v);
    }
  }
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(m, n);
  for (int i = 0; i < m; ++i) {
    for (int j = 0; j < n; ++j) {
      if (rng.Uniform(0, 1) < density) a(i, j) = rng.Normal();
    }
  }
  dense->resize(n + m, n + m);
  *dense << h, a.transpose(), a, -g;
  Eigen::MatrixXd upper = dense->triangularView<Eigen::Upper>();
  for (int i = 0; i < n + m; ++i) upper(i, i) = (*dense)(i, i);  // keep every diagonal entry
  SparseLdl::SparseMatrix s = upper.sparseView(1.0, 0.0);
  // sparseView drops exact zeros; diagonal entries are never zero here.
  s.makeCompressed();
  return s;
}

// A random system of up to 30 + 30 rows, analysed; signs + for the first n.
struct RandomSystem {
  int n = 0, m = 0;
  Eigen::MatrixXd dense;
  SparseLdl::SparseMatrix upper;
  std::vector<int> signs;
  SparseLdl ldl;
};
void MakeRandomSystem(Rng& rng, RandomSystem* r) {
  r->n = static_cast<int>(rng.UniformInt(1, 30));
  r->m = static_cast<int>(rng.UniformInt(0, 30));
  r->upper = RandomQuasiDefinite(rng, r->n, r->m, rng.Uniform(0.05, 0.8), &r->dense);
  ASSERT_TRUE(r->ldl.Analyze(r->upper).ok());
  r->signs.assign(static_cast<std::size_t>(r->n + r->m), 1);
  for (int i = r->n; i < r->n + r->m; ++i) r->signs[static_cast<std::size_t>(i)] = -1;
}
// check(trial, system, rng) on `trials` random systems drawn from `seed`
// (the check may draw more from the same stream).
template <typename F>
void ForEachRandomSystem(std::uint64_t seed, int trials, F&& check) {
  Rng rng(seed);
  for (int trial = 0; trial < trials; ++trial) {
    RandomSystem sys;
    ASSERT_NO_FATAL_FAILURE(MakeRandomSystem(rng, &sys));
    check(trial, sys, rng);
  }
}

TEST(SparseLdlTest, SolvesRandomQuasiDefiniteSystemsLikeDenseLu) {
  ForEachRandomSystem(3, 60, [](int trial, RandomSystem& sys, Rng& rng) {
    auto& [n, m, dense, upper, signs, ldl] = sys;
    EXPECT_EQ(ldl.Factor(upper.valuePtr(), signs, 1e-13, 1e-7), 0) << "trial " << trial;
    Eigen::VectorXd b(n + m);
    for (int i = 0; i < n + m; ++i) b[i] = rng.Normal();
    Eigen::VectorXd x = b;
    ldl.Solve(x);
    const Eigen::VectorXd reference = dense.fullPivLu().solve(b);
    EXPECT_LT((x - reference).cwiseAbs().maxCoeff(), 1e-9 * (1 + reference.cwiseAbs().maxCoeff()))
        << "trial " << trial;
    // Two right-hand sides in one pass: the single solves, bit for bit.
    Eigen::VectorXd p1 = b, p2 = 2.0 * b - Eigen::VectorXd::Ones(n + m), x2 = p2;
    ldl.Solve(x2);
    ldl.Solve(p1, p2);
    for (int i = 0; i < n + m; ++i) {
      EXPECT_EQ(p1[i], x[i]) << "trial " << trial;
      EXPECT_EQ(p2[i], x2[i]) << "trial " << trial;
    }
    // Same pattern, new values: refactor without new analysis.
    Eigen::MatrixXd scaled = dense * 3.0;
    scaled.bottomRightCorner(m, m) = dense.bottomRightCorner(m, m) * 3.0;
    Eigen::VectorXd values(upper.nonZeros());
    for (int k = 0; k < upper.nonZeros(); ++k) values[k] = 3.0 * upper.valuePtr()[k];
    ldl.Factor(values.data(), signs, 1e-13, 1e-7);
    Eigen::VectorXd y = b;
    ldl.Solve(y);
    EXPECT_LT((y - reference / 3.0).cwiseAbs().maxCoeff(), 1e-9 * (1 + reference.cwiseAbs().maxCoeff()));
  });
}

// Refinement recovers the unregularized solution from a factor of the
// regularized matrix, and the paired solve gives both right-hand sides
// bit for bit what two single solves give.
TEST(SparseLdlTest, RefinementUndoesTheRegularizationAndPairsMatchSingles) {
  ForEachRandomSystem(11, 40, [](int trial, RandomSystem& sys, Rng& rng) {
    auto& [n, m, dense, upper, signs, ldl] = sys;
    // Factor A + 1e-4 diag(signs); refine against A.
    const double eps = 1e-4;
    Eigen::VectorXd shift(n + m);
    for (int i = 0; i < n + m; ++i) shift[i] = eps * signs[static_cast<std::size_t>(i)];
    SparseLdl::SparseMatrix regularized = upper;
    for (int i = 0; i < n + m; ++i) regularized.coeffRef(i, i) += shift[i];
    ldl.Factor(regularized.valuePtr(), signs, 1e-13, 1e-7);
    Eigen::VectorXd b1(n + m), b2(n + m);
    for (int i = 0; i < n + m; ++i) {
      b1[i] = rng.Normal();
      b2[i] = rng.Normal();
    }
    SparseLdl::RefineOptions refine;
    refine.regularization = &shift;
    refine.max_rounds = 10;
    refine.tolerance = 1e-14;
    Eigen::VectorXd x1, x2, p1, p2;
    const int single = ldl.SolveRefined(b1, refine, &x1);
    refine.max_rounds = 2;
    const int single2 = ldl.SolveRefined(b2, refine, &x2);
    refine.max_rounds = 10;
    const int paired = ldl.SolveRefinedPair(b1, refine, b2, 2, &p1, &p2);
    const Eigen::VectorXd reference = dense.fullPivLu().solve(b1);
    EXPECT_LT((x1 - reference).cwiseAbs().maxCoeff(), 1e-9 * (1 + reference.cwiseAbs().maxCoeff()))
        << "trial " << trial;
    EXPECT_GE(single, 2) << "the regularization leaves something to refine";
    EXPECT_EQ(paired, single + single2);
    for (int i = 0; i < n + m; ++i) {
      EXPECT_EQ(p1[i], x1[i]) << "trial " << trial;
      EXPECT_EQ(p2[i], x2[i]) << "trial " << trial;
    }
    // An absolute floor ends refinement as soon as the residual of the
    // unregularized system is below it: fewer solves, and the floor holds.
    refine.floor = 1e-6 * b1.cwiseAbs().maxCoeff();
    Eigen::VectorXd xf;
    const int floored = ldl.SolveRefined(b1, refine, &xf);
    EXPECT_LE(floored, single);
    EXPECT_LE((b1 - dense * xf).cwiseAbs().maxCoeff(), refine.floor * (1 + 1e-9)) << "trial " << trial;
    refine.floor = 0.0;
    // A stop ratio ends refinement at the first round that gains less than
    // it (and keeps that round). With an unreachable tolerance: a huge
    // ratio stops after one round, better than no refinement; ratio 2
    // takes no more solves than refining to the stall, and lands within
    // the factor 2 it gave up of the stalled residual.
    refine.tolerance = 0.0;
    Eigen::VectorXd x_full, x_ratio, x_one, x_none;
    const int full = ldl.SolveRefined(b1, refine, &x_full);
    refine.stop_ratio = 2.0;
    const int ratio = ldl.SolveRefined(b1, refine, &x_ratio);
    refine.stop_ratio = 1e30;
    EXPECT_EQ(ldl.SolveRefined(b1, refine, &x_one), 2) << "trial " << trial;
    refine.max_rounds = 0;
    ldl.SolveRefined(b1, refine, &x_none);
    refine.max_rounds = 10;
    const auto residual = [&](const Eigen::VectorXd& x) { return (b1 - dense * x).cwiseAbs().maxCoeff(); };
    EXPECT_LT(residual(x_one), residual(x_none)) << "trial " << trial;
    EXPECT_LE(ratio, full) << "trial " << trial;
    EXPECT_LE(residual(x_ratio), 2.0 * residual(x_full) + 1e-15 * (1 + b1.cwiseAbs().maxCoeff())) << "trial " << trial;
    refine.stop_ratio = 0.0;
    refine.tolerance = 1e-14;
  });
}

// Any elimination order of a quasi-definite matrix factors it: a given
// order (here reversed and a random shuffle) solves like AMD's, and an
// order that is not a permutation is refused.
TEST(SparseLdlTest, GivenOrdersSolveLikeAmd) {
  ForEachRandomSystem(21, 40, [](int trial, RandomSystem& sys, Rng& rng) {
    auto& [n, m, dense, upper, signs, ldl] = sys;
    const int size = n + m;
    Eigen::VectorXd b(size);
    for (int i = 0; i < size; ++i) b[i] = rng.Normal();
    const Eigen::VectorXd reference = dense.fullPivLu().solve(b);
    std::vector<int> reversed(static_cast<std::size_t>(size)), shuffled;
    for (int i = 0; i < size; ++i) reversed[static_cast<std::size_t>(i)] = size - 1 - i;
    shuffled = reversed;
    for (int i = size - 1; i > 0; --i) {
      std::swap(shuffled[static_cast<std::size_t>(i)], shuffled[static_cast<std::size_t>(rng.UniformInt(0, i))]);
    }
    for (const auto* order : {&reversed, &shuffled}) {
      SparseLdl given;
      ASSERT_TRUE(given.Analyze(upper, order).ok());
      given.Factor(upper.valuePtr(), signs, 1e-13, 1e-7);
      Eigen::VectorXd x = b;
      given.Solve(x);
      EXPECT_LT((x - reference).cwiseAbs().maxCoeff(), 1e-8 * (1 + reference.cwiseAbs().maxCoeff()))
          << "trial " << trial;
    }
    std::vector<int> repeated = reversed;
    repeated[0] = repeated[static_cast<std::size_t>(size - 1)];
    SparseLdl bad;
    if (size > 1) {
      EXPECT_FALSE(bad.Analyze(upper, &repeated).ok());
    }
    std::vector<int> short_order(reversed.begin(), reversed.end() - 1);
    EXPECT_FALSE(bad.Analyze(upper, &short_order).ok());
  });
}

TEST(SparseLdlTest, DynamicRegularizationReplacesBadPivots) {
  // [1 1; 1 1] is singular: the second pivot is 0 and gets replaced.
  Eigen::MatrixXd upper(2, 2);
  upper << 1, 1, 0, 1;
  SparseLdl::SparseMatrix s = upper.sparseView();
  s.makeCompressed();
  SparseLdl ldl;
  ASSERT_TRUE(ldl.Analyze(s).ok());
  EXPECT_EQ(ldl.Factor(s.valuePtr(), {1, -1}, 1e-13, 1e-7), 1);
}

TEST(SparseLdlTest, RejectsBadPatterns) {
  SparseLdl ldl;
  Eigen::MatrixXd lower(2, 2);
  lower << 1, 0, 1, 1;
  SparseLdl::SparseMatrix s = lower.sparseView();
  s.makeCompressed();
  EXPECT_FALSE(ldl.Analyze(s).ok());
  Eigen::MatrixXd no_diag(2, 2);
  no_diag << 1, 1, 0, 0;
  s = no_diag.sparseView();
  s.makeCompressed();
  EXPECT_FALSE(ldl.Analyze(s).ok());
}

}  // namespace
}  // namespace aloft::solver
