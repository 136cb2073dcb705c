#include <cmath>

#include <gtest/gtest.h>

#include "planners/common/rng.h"
#include "planners/solver/least_squares.h"
#include "planners/solver/newton_trust_region.h"
#include "planners/solver/nlopt_minimizer.h"

namespace aloft::solver {
namespace {

// Rosenbrock in n dimensions, with its analytic gradient.
double Rosenbrock(const Eigen::VectorXd& x, Eigen::VectorXd* g) {
  double f = 0;
  if (g) g->setZero(x.size());
  for (Eigen::Index i = 0; i + 1 < x.size(); ++i) {
    const double a = x[i + 1] - x[i] * x[i], b = 1 - x[i];
    f += 100 * a * a + b * b;
    if (g) {
      (*g)[i] += -400 * a * x[i] - 2 * b;
      (*g)[i + 1] += 200 * a;
    }
  }
  return f;
}

TEST(NloptMinimizerTest, RosenbrockGradientMatchesFiniteDifferences) {
  Rng rng(1);
  Eigen::VectorXd x(5), g;
  for (int i = 0; i < 5; ++i) x[i] = rng.Uniform(-2, 2);
  Rosenbrock(x, &g);
  for (int i = 0; i < 5; ++i) {
    Eigen::VectorXd xp = x, xm = x;
    const double h = 1e-6;
    xp[i] += h;
    xm[i] -= h;
    EXPECT_NEAR((Rosenbrock(xp, nullptr) - Rosenbrock(xm, nullptr)) / (2 * h), g[i], 1e-4 * (1 + std::abs(g[i])));
  }
}

TEST(NloptMinimizerTest, EveryAlgorithmFindsTheRosenbrockMinimum) {
  for (auto algorithm : {NloptOptions::Algorithm::kLbfgs, NloptOptions::Algorithm::kTnewton,
                         NloptOptions::Algorithm::kSlsqp}) {
    Eigen::VectorXd x = Eigen::VectorXd::Constant(4, -1.2);
    NloptOptions options;
    options.algorithm = algorithm;
    const auto s = MinimizeWithNlopt(Rosenbrock, x, options);
    ASSERT_TRUE(s.ok());
    EXPECT_TRUE(s->status == NloptStatus::kConverged || s->status == NloptStatus::kRoundoffLimited)
        << s->BriefReport();
    EXPECT_LT((x - Eigen::VectorXd::Ones(4)).norm(), 1e-4) << s->BriefReport();
    EXPECT_LT(s->final_cost, s->initial_cost);
  }
}

TEST(NloptMinimizerTest, BoundsStopConditionAndBadInput) {
  // min (x - 3)^2 with x <= 1: the bound is active.
  const SmoothObjective f = [](const Eigen::VectorXd& x, Eigen::VectorXd* g) {
    if (g) *g = 2 * (x.array() - 3).matrix();
    return (x.array() - 3).square().sum();
  };
  Eigen::VectorXd x = Eigen::VectorXd::Zero(2);
  const auto s = MinimizeWithNlopt(f, x, NloptOptions{}, Eigen::VectorXd::Constant(2, -5),
                                   Eigen::VectorXd::Constant(2, 1));
  ASSERT_TRUE(s.ok());
  EXPECT_NEAR(x[0], 1.0, 1e-9);
  NloptOptions capped;
  capped.stop = StopCondition::IterationCap(3);
  Eigen::VectorXd y = Eigen::VectorXd::Constant(6, -1.2);
  const auto stopped = MinimizeWithNlopt(Rosenbrock, y, capped);
  ASSERT_TRUE(stopped.ok());
  EXPECT_EQ(stopped->status, NloptStatus::kStopped);
  EXPECT_LE(stopped->evaluations, 3);
  EXPECT_FALSE(MinimizeWithNlopt(f, x, NloptOptions{}, Eigen::VectorXd::Constant(3, 0)).ok());
  Eigen::VectorXd outside = Eigen::VectorXd::Constant(2, 4);
  EXPECT_FALSE(MinimizeWithNlopt(f, outside, NloptOptions{}, {}, Eigen::VectorXd::Constant(2, 1)).ok());
  const SmoothObjective nan_f = [](const Eigen::VectorXd&, Eigen::VectorXd* g) {
    if (g) *g = Eigen::VectorXd::Zero(1);
    return std::nan("");
  };
  Eigen::VectorXd z = Eigen::VectorXd::Zero(1);
  const auto failed = MinimizeWithNlopt(nan_f, z, NloptOptions{});
  ASSERT_TRUE(failed.ok());
  EXPECT_EQ(failed->status, NloptStatus::kFailure);
}

// y = a exp(b t) + c, sampled without noise.
struct ExpFit {
  Eigen::VectorXd t, y;
  bool operator()(const Eigen::VectorXd& p, Eigen::VectorXd* r, Eigen::MatrixXd* j) const {
    const Eigen::ArrayXd e = (p[1] * t.array()).exp();
    *r = (p[0] * e + p[2]).matrix() - y;
    if (j) {
      j->resize(t.size(), 3);
      j->col(0) = e.matrix();
      j->col(1) = (p[0] * t.array() * e).matrix();
      j->col(2).setOnes();
    }
    return true;
  }
};

TEST(LeastSquaresTest, RecoversExponentialParametersWithAnalyticAndNumericJacobians) {
  ExpFit fit;
  fit.t = Eigen::VectorXd::LinSpaced(40, 0, 2);
  const Eigen::Vector3d truth(1.5, -0.8, 0.3);
  fit.y = (truth[0] * (truth[1] * fit.t.array()).exp() + truth[2]).matrix();
  // The analytic Jacobian agrees with central differences.
  Eigen::VectorXd r, rp, rm;
  Eigen::MatrixXd j;
  const Eigen::Vector3d p0(1.0, -0.5, 0.0);
  fit(p0, &r, &j);
  for (int k = 0; k < 3; ++k) {
    Eigen::VectorXd pp = p0, pm = p0;
    pp[k] += 1e-6;
    pm[k] -= 1e-6;
    fit(pp, &rp, nullptr);
    fit(pm, &rm, nullptr);
    EXPECT_LT(((rp - rm) / 2e-6 - j.col(k)).cwiseAbs().maxCoeff(), 1e-6);
  }
  for (bool analytic : {true, false}) {
    Eigen::VectorXd p = p0;
    const auto s = SolveLeastSquares(fit, 40, analytic, p, LeastSquaresOptions{});
    ASSERT_TRUE(s.ok());
    EXPECT_EQ(s->status, LeastSquaresStatus::kConverged) << s->BriefReport();
    EXPECT_LT((p - truth).norm(), 1e-6) << s->BriefReport();
    EXPECT_LT(s->final_cost, 1e-14);
  }
  Eigen::VectorXd p = p0;
  LeastSquaresOptions capped;
  capped.stop = StopCondition::IterationCap(1);
  const auto stopped = SolveLeastSquares(fit, 40, true, p, capped);
  ASSERT_TRUE(stopped.ok());
  EXPECT_EQ(stopped->status, LeastSquaresStatus::kStopped);
  Eigen::VectorXd empty;
  EXPECT_FALSE(SolveLeastSquares(fit, 40, true, empty, LeastSquaresOptions{}).ok());
}

// Rosenbrock's exact Hessian (indefinite away from the valley).
double RosenbrockWithHessian(const Eigen::VectorXd& x, Eigen::VectorXd* g, Eigen::MatrixXd* h) {
  if (h) {
    h->setZero(x.size(), x.size());
    for (Eigen::Index i = 0; i + 1 < x.size(); ++i) {
      (*h)(i, i) += 1200 * x[i] * x[i] - 400 * x[i + 1] + 2;
      (*h)(i, i + 1) += -400 * x[i];
      (*h)(i + 1, i) += -400 * x[i];
      (*h)(i + 1, i + 1) += 200;
    }
  }
  return Rosenbrock(x, g);
}

TEST(NewtonTrustRegionTest, SolvesRosenbrockWithMonotoneCostsAndAdaptsTheDamping) {
  Rng rng(9);
  for (int trial = 0; trial < 10; ++trial) {
    const Eigen::Index n = 2 + trial % 5;
    Eigen::VectorXd x(n);
    for (Eigen::Index i = 0; i < n; ++i) x[i] = rng.Uniform(-2, 2);
    NewtonTrustRegionOptions options;
    options.max_iterations = 500;
    Eigen::VectorXd x_banded = x;
    const auto summary = MinimizeNewtonTrustRegion(RosenbrockWithHessian, x, options);
    ASSERT_TRUE(summary.ok());
    // The banded factorization (Rosenbrock's Hessian is tridiagonal) takes
    // the same steps as the dense one.
    NewtonTrustRegionOptions banded = options;
    banded.bandwidth = 1;
    const auto banded_summary = MinimizeNewtonTrustRegion(RosenbrockWithHessian, x_banded, banded);
    ASSERT_TRUE(banded_summary.ok());
    EXPECT_EQ(banded_summary->iterations, summary->iterations);
    EXPECT_LT((x_banded - x).norm(), 1e-8);
    EXPECT_EQ(summary->status, NewtonStatus::kConverged) << summary->BriefReport();
    Eigen::VectorXd g;
    Rosenbrock(x, &g);
    EXPECT_LT(g.norm(), 1e-4) << summary->BriefReport() << " " << x.transpose();
    // Rosenbrock in 4+ dimensions has a second local minimum near x_0 = -1.
    if (n <= 3) {
      EXPECT_LT(summary->final_cost, 1e-10) << summary->BriefReport() << " " << x.transpose();
    }
    double previous = summary->initial_cost;
    for (std::size_t k = 0; k < summary->history.size(); ++k) {
      const NewtonIteration& it = summary->history[k];
      EXPECT_LE(it.cost, previous);
      EXPECT_EQ(it.accepted, it.trial_cost < previous);
      if (k + 1 < summary->history.size()) {
        const double next = summary->history[k + 1].lambda;
        // A rejected step or a poor model grows the damping (shorter step);
        // a good one shrinks it. Between those it is kept (or grown further
        // when H + lambda D is indefinite).
        if (!it.accepted || it.ratio < options.poor_ratio) {
          EXPECT_GE(next, it.lambda * options.grow * (1 - 1e-12));
        } else if (it.ratio > options.good_ratio) {
          EXPECT_LE(next, std::max(it.lambda / options.shrink, options.min_lambda) * options.grow);
        } else {
          EXPECT_GE(next, it.lambda);
        }
      }
      previous = it.cost;
    }
  }
}

TEST(NewtonTrustRegionTest, StopsOnTheStopConditionAndRejectsBadStarts) {
  Eigen::VectorXd x = Eigen::VectorXd::Constant(3, -1.2);
  NewtonTrustRegionOptions options;
  options.stop = StopCondition::IterationCap(3);
  const auto stopped = MinimizeNewtonTrustRegion(RosenbrockWithHessian, x, options);
  ASSERT_TRUE(stopped.ok());
  EXPECT_EQ(stopped->status, NewtonStatus::kStopped);
  EXPECT_EQ(stopped->iterations, 3);
  Eigen::VectorXd empty;
  EXPECT_FALSE(MinimizeNewtonTrustRegion(RosenbrockWithHessian, empty, {}).ok());
  Eigen::VectorXd nan = Eigen::VectorXd::Constant(2, std::nan(""));
  EXPECT_FALSE(MinimizeNewtonTrustRegion(RosenbrockWithHessian, nan, {}).ok());
}

}  // namespace
}  // namespace aloft::solver
