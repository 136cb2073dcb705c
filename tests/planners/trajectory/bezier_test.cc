#include "planners/trajectory/bezier.h"

#include <gtest/gtest.h>

#include "planners/common/rng.h"
#include "test_curves.h"

namespace aloft {
namespace {

// Direct evaluation by the Bernstein definition, independent of the basis change.
Vec3 EvaluateBezierDirect(const BezierPiece& b, double t_s) {
  const int n = b.order();
  const double s = t_s / b.duration_s;
  Vec3 p = Vec3::Zero();
  for (int i = 0; i <= n; ++i) {
    p += Binomial(n, i) * std::pow(s, i) * std::pow(1 - s, n - i) * b.control_points_m.col(i);
  }
  return p;
}

TEST(BinomialTest, ExactWhereIntFactorialsOverflow) {
  EXPECT_EQ(Binomial(0, 0), 1.0);
  EXPECT_EQ(Binomial(13, 6), 1716.0);       // 13! overflows 32-bit int
  EXPECT_EQ(Binomial(20, 10), 184756.0);    // 20! overflows double's exact range
  EXPECT_EQ(Binomial(50, 25), 126410606437752.0);
  EXPECT_EQ(Binomial(5, 7), 0.0);
  for (int n = 1; n <= kMaxBernsteinDegree; ++n) {
    for (int k = 1; k < n; ++k) {
      ASSERT_EQ(Binomial(n, k), Binomial(n - 1, k - 1) + Binomial(n - 1, k)) << n << " " << k;
    }
  }
}

TEST(BezierTest, MonomialFormEqualsBezierForEveryOrder3To15) {
  Rng rng(11);
  for (int order = 3; order <= 15; ++order) {
    BezierPiece b;
    b.duration_s = rng.Uniform(0.5, 3.0);
    b.control_points_m.resize(3, order + 1);
    for (int i = 0; i <= order; ++i) b.control_points_m.col(i) = rng.UniformInBox({Vec3(-5, -5, 0), Vec3(5, 5, 3)});
    const PolynomialPiece p = ToPolynomial(b);
    ASSERT_EQ(p.degree(), order);
    for (int k = 0; k <= 20; ++k) {
      const double t = b.duration_s * k / 20.0;
      // The monomial basis loses digits as the order grows (alternating sums of
      // binomials up to C(15, 7)); 1e-8 relative is what double gives at 15.
      EXPECT_LT((p.Evaluate(t) - EvaluateBezierDirect(b, t)).norm(), 1e-8 * 5) << "order " << order;
    }
    // And back: the control points are recovered.
    const BezierPiece back = ToBezier(p);
    EXPECT_LT((back.control_points_m - b.control_points_m).cwiseAbs().maxCoeff(), 1e-8)
        << "order " << order;
  }
}

TEST(BezierTest, EndpointsAreFirstAndLastControlPoints) {
  Rng rng(5);
  const PiecewisePolynomial traj = testing::RandomTrajectory(rng, 4, 7);
  const auto bez = ToBezier(traj);
  for (std::size_t i = 0; i < traj.size(); ++i) {
    const auto& p = traj.pieces()[i];
    EXPECT_LT((bez[i].control_points_m.col(0) - p.Evaluate(0)).norm(), 1e-10);
    EXPECT_LT((bez[i].control_points_m.col(7) - p.Evaluate(p.duration_s)).norm(), 1e-9);
  }
  const PiecewisePolynomial round = ToPolynomial(bez);
  for (double t = 0; t < traj.Duration(); t += 0.05) {
    EXPECT_LT((round.Evaluate(t) - traj.Evaluate(t)).norm(), 1e-9);
  }
}

TEST(BezierTest, DeCasteljauHalvesReproduceTheCurve) {
  Rng rng(2);
  Eigen::MatrixXd cp(3, 8);
  for (int i = 0; i < 8; ++i) cp.col(i) = rng.UniformInBox({Vec3(-1, -1, -1), Vec3(1, 1, 1)});
  Eigen::MatrixXd left, right;
  DeCasteljauSplit(cp, 0.3, &left, &right);
  BezierPiece whole{1.0, cp}, l{0.3, left}, r{0.7, right};
  for (int k = 0; k <= 10; ++k) {
    const double u = k / 10.0;
    EXPECT_LT((EvaluateBezierDirect(l, 0.3 * u) - EvaluateBezierDirect(whole, 0.3 * u)).norm(), 1e-12);
    EXPECT_LT((EvaluateBezierDirect(r, 0.7 * u) - EvaluateBezierDirect(whole, 0.3 + 0.7 * u)).norm(), 1e-12);
  }
}

// Each part of the subdivision is the curve on its interval (the shared
// ends one row), and each row weighs the curve's points convexly.
TEST(BezierTest, SubdivisionMatrixGivesThePartsOfTheCurve) {
  Rng rng(11);
  for (const int n : {1, 4, 6}) {
    for (const int pieces : {1, 2, 3, 5}) {
      Eigen::MatrixXd cp(3, n + 1);
      for (int i = 0; i <= n; ++i) cp.col(i) = rng.UniformInBox({Vec3(-1, -1, -1), Vec3(1, 1, 1)});
      const Eigen::MatrixXd w = SubdivisionMatrix(n, pieces);
      ASSERT_EQ(w.rows(), pieces * n + 1);
      ASSERT_EQ(w.cols(), n + 1);
      const Eigen::MatrixXd points = cp * w.transpose();  // 3 x (pieces n + 1)
      const BezierPiece whole{1.0, cp};
      for (int q = 0; q < pieces; ++q) {
        const BezierPiece part{1.0 / pieces, points.middleCols(q * n, n + 1)};
        for (int k = 0; k <= 8; ++k) {
          const double u = k / 8.0 / pieces;
          EXPECT_LT((EvaluateBezierDirect(part, u) - EvaluateBezierDirect(whole, q / double(pieces) + u)).norm(),
                    1e-12)
              << "n " << n << " pieces " << pieces << " part " << q;
        }
      }
      // Rows are convex weights: the parts' points stay in the curve's hull.
      for (Eigen::Index r = 0; r < w.rows(); ++r) {
        EXPECT_NEAR(w.row(r).sum(), 1.0, 1e-12);
        EXPECT_GE(w.row(r).minCoeff(), -1e-15);
      }
    }
  }
  EXPECT_TRUE(SubdivisionMatrix(5, 1).isApprox(Eigen::MatrixXd::Identity(6, 6)));
}

}  // namespace
}  // namespace aloft
