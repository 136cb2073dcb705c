#include "planners/trajectory/polynomial.h"

#include <gtest/gtest.h>

#include "planners/common/rng.h"
#include "test_curves.h"

namespace aloft {
namespace {

TEST(PolynomialTest, DerivativesMatchCentralFiniteDifferences) {
  Rng rng(1);
  const PiecewisePolynomial traj = testing::RandomTrajectory(rng, 3, 9);
  const double h = 1e-5;
  for (const auto& piece : traj.pieces()) {
    for (int order = 0; order < 4; ++order) {
      for (double t = 2 * h; t < piece.duration_s - 2 * h; t += piece.duration_s / 7) {
        const Vec3 fd = (piece.Evaluate(t + h, order) - piece.Evaluate(t - h, order)) / (2 * h);
        const Vec3 exact = piece.Evaluate(t, order + 1);
        EXPECT_LT((fd - exact).norm(), 1e-5 * std::max(1.0, exact.norm()))
            << "order " << order << " t " << t;
      }
    }
  }
}

TEST(PolynomialTest, DerivativeCoeffsAgreeWithEvaluate) {
  Rng rng(4);
  const PiecewisePolynomial traj = testing::RandomTrajectory(rng, 1, 6);
  const auto& piece = traj.pieces()[0];
  for (int order = 0; order <= 7; ++order) {
    PolynomialPiece d{piece.duration_s, piece.DerivativeCoeffs(order)};
    for (double t = 0; t <= piece.duration_s; t += 0.1) {
      EXPECT_LT((d.Evaluate(t) - piece.Evaluate(t, order)).norm(), 1e-9);
    }
  }
  EXPECT_EQ(piece.Evaluate(0.5, 7), Vec3::Zero());  // degree 6
}

TEST(PolynomialTest, LocateAndGlobalEvaluation) {
  PolynomialPiece a{1.0, CoeffMatrix::Zero(3, 2)}, b{2.0, CoeffMatrix::Zero(3, 2)};
  a.coeffs.col(1) = Vec3(1, 0, 0);  // x = t
  b.coeffs.col(0) = Vec3(1, 0, 0);
  b.coeffs.col(1) = Vec3(0, 1, 0);  // then y = t
  const PiecewisePolynomial traj({a, b});
  EXPECT_DOUBLE_EQ(traj.Duration(), 3.0);
  EXPECT_EQ(traj.Locate(0.5).first, 0u);
  EXPECT_EQ(traj.Locate(1.5).first, 1u);
  EXPECT_DOUBLE_EQ(traj.Locate(1.5).second, 0.5);
  EXPECT_EQ(traj.Evaluate(10.0), Vec3(1, 2, 0));  // clamped to the end
  EXPECT_EQ(traj.Evaluate(-1.0), Vec3(0, 0, 0));
  EXPECT_NEAR(traj.ArcLength(), 3.0, 1e-12);
}

TEST(PolynomialTest, EnergyMatchesNumericalQuadrature) {
  Rng rng(9);
  const PiecewisePolynomial traj = testing::RandomTrajectory(rng, 2, 7);
  for (int order : {2, 3, 4}) {
    double numeric = 0.0;
    for (const auto& piece : traj.pieces()) {
      const int n = 20000;
      const double h = piece.duration_s / n;
      for (int i = 0; i < n; ++i) numeric += piece.Evaluate((i + 0.5) * h, order).squaredNorm() * h;
    }
    EXPECT_NEAR(traj.DerivativeEnergy(order), numeric, 1e-6 * std::max(1.0, numeric));
  }
}

// A segment is the trajectory shifted in time, every derivative, across
// the cut pieces; a window over one joint keeps two pieces.
TEST(PolynomialTest, SegmentIsTheTrajectoryShiftedInTime) {
  Rng rng(12);
  const PiecewisePolynomial traj = testing::RandomTrajectory(rng, 4, 8);
  const double total = traj.Duration();
  for (const auto& [t0, t1] : {std::pair{0.0, total}, {0.3 * total, 0.8 * total}, {0.11 * total, 0.12 * total}}) {
    const PiecewisePolynomial seg = traj.Segment(t0, t1);
    ASSERT_FALSE(seg.empty());
    EXPECT_NEAR(seg.Duration(), t1 - t0, 1e-12);
    for (int order = 0; order <= 4; ++order) {
      for (int i = 0; i <= 50; ++i) {
        const double u = (t1 - t0) * i / 50.0;
        const Vec3 expected = traj.Evaluate(t0 + u, order);
        EXPECT_LT((seg.Evaluate(u, order) - expected).norm(), 1e-8 * std::max(1.0, expected.norm()))
            << "[" << t0 << ", " << t1 << "] order " << order << " u " << u;
      }
    }
  }
  const double joint = traj.pieces()[0].duration_s;
  EXPECT_EQ(traj.Segment(joint - 0.01, joint + 0.01).size(), 2u);
  EXPECT_TRUE(traj.Segment(0.5, 0.5).empty());
  EXPECT_NEAR(traj.Segment(-1.0, total + 1.0).Duration(), total, 1e-12);  // clamped
}

TEST(PolynomialTest, ValidateRejectsBadPieces) {
  EXPECT_FALSE(PiecewisePolynomial().Validate().ok());
  PolynomialPiece p{1.0, CoeffMatrix::Zero(3, 3)};
  EXPECT_TRUE(PiecewisePolynomial({p}).Validate().ok());
  p.duration_s = 0.0;
  EXPECT_FALSE(PiecewisePolynomial({p}).Validate().ok());
  p.duration_s = 1.0;
  p.coeffs(1, 1) = std::nan("");
  EXPECT_FALSE(PiecewisePolynomial({p}).Validate().ok());
}

}  // namespace
}  // namespace aloft
