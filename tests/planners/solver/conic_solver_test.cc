#include "planners/solver/conic_solver.h"

#include <Eigen/Eigenvalues>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "ipopt_oracle.h"
#include "planners/solver/problem_builder.h"
#include "random_problems.h"

namespace aloft::solver {
namespace {

using testing::KnownProblem;
using testing::RandomKnownProblem;
using testing::RandomShape;
using testing::WellScaledShape;

double RelErr(double a, double b) { return std::abs(a - b) / std::max(1.0, std::abs(b)); }

// s in K, z in K*, A x + s = b and P x + A^T z + q = 0 to the given tolerance.
void ExpectOptimalityConditions(const ConicProblem& p, const ConicSolution& sol, double tol) {
  const Eigen::MatrixXd P = testing::DenseP(p.P);
  const double scale = 1 + std::max(p.q.cwiseAbs().maxCoeff(), p.b.size() ? p.b.cwiseAbs().maxCoeff() : 0.0);
  EXPECT_LT((p.A * sol.x + sol.s - p.b).cwiseAbs().maxCoeff(), tol * scale);
  EXPECT_LT((P * sol.x + p.A.transpose() * sol.z + p.q).cwiseAbs().maxCoeff(), tol * scale * 10);
  int row = 0;
  for (const Cone& c : p.cones) {
    EXPECT_TRUE(cone::Contains(c, sol.s.segment(row, c.dim), tol * scale)) << "s outside its cone";
    EXPECT_TRUE(cone::DualContains(c, sol.z.segment(row, c.dim), tol * scale)) << "z outside the dual cone";
    row += c.dim;
  }
  EXPECT_LT(std::abs(sol.s.dot(sol.z)), tol * scale * 100);
}

// 200 random QPs, LPs, SOCPs and mixed programs with known optima, each also
// handed to Ipopt as an independent oracle.
TEST(ConicSolverTest, RandomProgramsMatchTheKnownOptimumAndIpopt) {
  Rng rng(2026);
  int inaccurate = 0, ipopt_converged = 0, compared = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const KnownProblem k = RandomKnownProblem(rng, WellScaledShape(rng));
    const auto sol = SolveConic(k.problem);
    ASSERT_TRUE(sol.ok()) << sol.status();
    const ConicStatus status = sol->summary.status;
    ASSERT_TRUE(status == ConicStatus::kSolved || status == ConicStatus::kSolvedInaccurate)
        << "trial " << trial << ": " << sol->summary.BriefReport();
    inaccurate += status == ConicStatus::kSolvedInaccurate;
    const double tol = status == ConicStatus::kSolved ? 1e-6 : 1e-4;
    EXPECT_LT(RelErr(sol->summary.primal_objective, k.objective), tol)
        << "trial " << trial << ": " << sol->summary.BriefReport() << " known " << k.objective;
    ExpectOptimalityConditions(k.problem, *sol, status == ConicStatus::kSolved ? 1e-6 : 1e-3);

    const auto oracle = testing::SolveWithIpopt(k.problem);
    if (!oracle.converged) continue;
    ++ipopt_converged;
    // Never less accurate than the oracle; and where the oracle is accurate,
    // the two agree.
    const double ours = RelErr(sol->summary.primal_objective, k.objective);
    const double theirs = RelErr(oracle.objective, k.objective);
    EXPECT_LE(ours, theirs + tol) << "trial " << trial;
    if (theirs < 1e-6) {
      ++compared;
      EXPECT_LT(RelErr(sol->summary.primal_objective, oracle.objective), 2e-6) << "trial " << trial;
    }
  }
  RecordProperty("inaccurate", inaccurate);
  RecordProperty("ipopt_converged", ipopt_converged);
  RecordProperty("compared", compared);
  std::printf("200 programs: %d at reduced accuracy, Ipopt converged on %d, agreed with the known optimum on %d\n",
              inaccurate, ipopt_converged, compared);
  EXPECT_LE(inaccurate, 6);         // measured: 6 of 667 in a wider sweep
  EXPECT_GE(ipopt_converged, 150);  // the oracle itself struggles at cone apexes
  EXPECT_GE(compared, 150);  // measured: 199 converged, 135 of them within 1e-7
}

TEST(ConicSolverTest, BadlyScaledRowsStillSolve) {
  Rng rng(77);
  for (int trial = 0; trial < 60; ++trial) {
    RandomShape sh = WellScaledShape(rng);
    sh.scale = 3.0;  // rows scaled by 10^U(-3, 3)
    const KnownProblem k = RandomKnownProblem(rng, sh);
    const auto sol = SolveConic(k.problem);
    ASSERT_TRUE(sol.ok());
    const ConicStatus status = sol->summary.status;
    ASSERT_TRUE(status == ConicStatus::kSolved || status == ConicStatus::kSolvedInaccurate)
        << sol->summary.BriefReport();
    EXPECT_LT(RelErr(sol->summary.primal_objective, k.objective), 1e-4) << "trial " << trial;
  }
}

TEST(ConicSolverTest, PrimalInfeasibleWithCertificate) {
  // x <= -1 and -x <= -1 (x >= 1): infeasible LP.
  ProblemBuilder lp;
  const int x = lp.AddVariable();
  lp.AddLinearCost(x, 1.0);
  lp.AddLessEqual(Affine::Variable(x).Plus(1.0));
  lp.AddGreaterEqual(Affine::Variable(x).Plus(-1.0));
  // ||(y, 1)|| <= t with t <= 0.5: infeasible SOCP.
  ProblemBuilder socp;
  const int y = socp.AddVariable(), t = socp.AddVariable();
  socp.AddSecondOrderCone({Affine::Variable(t), Affine::Variable(y), Affine::Constant(1.0)});
  socp.AddLessEqual(Affine::Variable(t).Plus(-0.5));
  for (ProblemBuilder* b : {&lp, &socp}) {
    const ConicProblem p = b->Build().value();
    const auto sol = SolveConic(p);
    ASSERT_TRUE(sol.ok());
    EXPECT_EQ(sol->summary.status, ConicStatus::kPrimalInfeasible) << sol->summary.BriefReport();
    // Certificate: A^T z = 0, b^T z < 0, z in K*.
    EXPECT_LT((p.A.transpose() * sol->z).cwiseAbs().maxCoeff(), 1e-7);
    EXPECT_LT(p.b.dot(sol->z), 0.0);
    int row = 0;
    for (const Cone& c : p.cones) {
      EXPECT_TRUE(cone::DualContains(c, sol->z.segment(row, c.dim), 1e-9));
      row += c.dim;
    }
  }
}

TEST(ConicSolverTest, DualInfeasibleWithCertificate) {
  // min -x - y s.t. x >= 0, y >= 0, x - y = 0: unbounded along (1, 1).
  ProblemBuilder lp;
  const int x = lp.AddVariables(2);
  lp.AddLinearCost(x, -1.0);
  lp.AddLinearCost(x + 1, -1.0);
  lp.AddGreaterEqual(Affine::Variable(x));
  lp.AddGreaterEqual(Affine::Variable(x + 1));
  lp.AddEquality(Affine::Variable(x).Add(x + 1, -1.0));
  // min u^2 / 2 - v over the cone ||u|| <= v: unbounded along (0, 1).
  ProblemBuilder qp;
  const int u = qp.AddVariables(2);
  qp.AddQuadraticCost(u, u, 0.5);
  qp.AddLinearCost(u + 1, -1.0);
  qp.AddSecondOrderCone({Affine::Variable(u + 1), Affine::Variable(u)});
  for (ProblemBuilder* b : {&lp, &qp}) {
    const ConicProblem p = b->Build().value();
    const auto sol = SolveConic(p);
    ASSERT_TRUE(sol.ok());
    EXPECT_EQ(sol->summary.status, ConicStatus::kDualInfeasible) << sol->summary.BriefReport();
    // Certificate: q^T x < 0, P x = 0, A x + s = 0 with s in K.
    EXPECT_LT(p.q.dot(sol->x), 0.0);
    const Eigen::MatrixXd P = testing::DenseP(p.P);
    EXPECT_LT((P * sol->x).cwiseAbs().maxCoeff(), 1e-7);
    EXPECT_LT((p.A * sol->x + sol->s).cwiseAbs().maxCoeff(), 1e-7);
    int row = 0;
    for (const Cone& c : p.cones) {
      EXPECT_TRUE(cone::Contains(c, sol->s.segment(row, c.dim), 1e-9));
      row += c.dim;
    }
  }
}

TEST(ConicSolverTest, RedundantEqualitiesAndTinyAndHugeCones) {
  Rng rng(5);
  // Redundant equalities: duplicate every equality row.
  RandomShape sh;
  sh.n = 12;
  sh.equalities = 4;
  sh.inequalities = 6;
  sh.soc_dims = {1, 2, 300};
  sh.p_rank = 5;
  KnownProblem k = RandomKnownProblem(rng, sh);
  const Eigen::MatrixXd a = Eigen::MatrixXd(k.problem.A);
  Eigen::MatrixXd a2(a.rows() + 4, a.cols());
  a2 << a.topRows(4), a.topRows(4), a.bottomRows(a.rows() - 4);
  Eigen::VectorXd b2(a2.rows());
  b2 << k.problem.b.head(4), k.problem.b.head(4), k.problem.b.tail(a.rows() - 4);
  ConicProblem p = k.problem;
  p.A = a2.sparseView();
  p.b = b2;
  p.cones[0].dim = 8;
  const auto sol = SolveConic(p);
  ASSERT_TRUE(sol.ok());
  EXPECT_EQ(sol->summary.status, ConicStatus::kSolved) << sol->summary.BriefReport();
  EXPECT_LT(RelErr(sol->summary.primal_objective, k.objective), 1e-6);
}

// A dense inequality row is not eliminated ahead of its variables (it
// would join all 400 into one clique, 80 000 factor entries): the
// elimination order leaves it to AMD, and the factor stays sparse.
// minimize sum x_i over x_i >= i / 400 and sum x_i <= 1000: x_i = i / 400.
TEST(ConicSolverTest, DenseRowsDoNotFillTheFactor) {
  const int n = 400;
  ProblemBuilder b;
  const int x = b.AddVariables(n);
  Affine sum = Affine::Constant(-1000.0);
  double optimum = 0.0;
  for (int i = 0; i < n; ++i) {
    b.AddLinearCost(x + i, 1.0);
    b.AddGreaterEqual(Affine::Variable(x + i).Plus(-i / 400.0));
    sum.Add(x + i, 1.0);
    optimum += i / 400.0;
  }
  b.AddLessEqual(sum);
  const auto problem = b.Build();
  ASSERT_TRUE(problem.ok());
  const auto sol = SolveConic(*problem);
  ASSERT_TRUE(sol.ok());
  EXPECT_EQ(sol->summary.status, ConicStatus::kSolved) << sol->summary.BriefReport();
  EXPECT_NEAR(sol->summary.primal_objective, optimum, 1e-6 * optimum);
  EXPECT_LT(sol->summary.factor_nonzeros, 4 * (2 * n + 1));
}

TEST(ConicSolverTest, UpdateResolvesTheSamePatternWithNewNumbers) {
  Rng rng(9);
  RandomShape sh;
  sh.n = 10;
  KnownProblem k1 = RandomKnownProblem(rng, sh);
  ConicSolver solver;
  ASSERT_TRUE(solver.Setup(k1.problem).ok());
  const ConicSolution first = solver.Solve();
  ASSERT_EQ(first.summary.status, ConicStatus::kSolved);
  EXPECT_LT(RelErr(first.summary.primal_objective, k1.objective), 1e-6);
  // Same structure, new values: perturb the nonzeros and rebuild q, b from a
  // new optimum of the same shape.
  ConicProblem p2 = k1.problem;
  for (int i = 0; i < p2.A.nonZeros(); ++i) p2.A.valuePtr()[i] *= 1.0 + 0.3 * rng.Normal();
  p2.b = p2.A * k1.x + k1.s;
  const Eigen::MatrixXd P = Eigen::MatrixXd(p2.P);
  p2.q = -P * k1.x - p2.A.transpose() * k1.z;
  const double objective2 = 0.5 * k1.x.dot(P * k1.x) + p2.q.dot(k1.x);
  ASSERT_TRUE(solver.Update(p2).ok());
  const ConicSolution second = solver.Solve();
  ASSERT_EQ(second.summary.status, ConicStatus::kSolved) << second.summary.BriefReport();
  EXPECT_LT(RelErr(second.summary.primal_objective, objective2), 1e-6);
  // A different pattern is refused.
  ConicProblem p3 = p2;
  Eigen::MatrixXd dense = Eigen::MatrixXd(p3.A);
  dense(0, 0) = dense(0, 0) == 0.0 ? 1.0 : 0.0;
  p3.A = dense.sparseView();
  EXPECT_EQ(solver.Update(p3).code(), absl::StatusCode::kInvalidArgument);
}

TEST(ConicSolverTest, StopConditionAndBadInput) {
  Rng rng(1);
  KnownProblem k = RandomKnownProblem(rng, RandomShape{});
  ConicOptions options;
  options.stop = StopCondition::IterationCap(2);
  const auto stopped = SolveConic(k.problem, options);
  ASSERT_TRUE(stopped.ok());
  EXPECT_EQ(stopped->summary.status, ConicStatus::kStopped);
  EXPECT_EQ(stopped->summary.iterations, 2);
  ConicProblem bad = k.problem;
  bad.cones.back().dim += 1;
  EXPECT_EQ(SolveConic(bad).status().code(), absl::StatusCode::kInvalidArgument);
  bad = k.problem;
  bad.q[0] = std::nan("");
  EXPECT_EQ(SolveConic(bad).status().code(), absl::StatusCode::kInvalidArgument);
  ConicSolver never_set_up;
  EXPECT_EQ(never_set_up.Solve().summary.status, ConicStatus::kNumericalError);
}

TEST(ProblemBuilderTest, RotatedConeAndDualsInTheConstraintsTerms) {
  // min x + y s.t. 2 x y >= 1 (x, y >= 0): optimum x = y = 1/sqrt2.
  ProblemBuilder b;
  const int x = b.AddVariables(2);
  b.AddLinearCost(x, 1.0);
  b.AddLinearCost(x + 1, 1.0);
  const int cone = b.AddRotatedCone({Affine::Variable(x), Affine::Variable(x + 1), Affine::Constant(1.0)});
  const auto p = b.Build();
  ASSERT_TRUE(p.ok());
  const auto sol = SolveConic(*p);
  ASSERT_TRUE(sol.ok());
  ASSERT_EQ(sol->summary.status, ConicStatus::kSolved);
  EXPECT_NEAR(sol->x[0], std::sqrt(0.5), 1e-6);
  EXPECT_NEAR(sol->x[1], std::sqrt(0.5), 1e-6);
  EXPECT_NEAR(sol->summary.primal_objective, std::sqrt(2.0), 1e-7);
  EXPECT_LT(b.MaxViolation(sol->x), 1e-7);
  // Dual in the rotated cone's coordinates: (1, 1, -sqrt2) (stationarity).
  const Eigen::VectorXd z = b.Dual(*sol, cone);
  EXPECT_NEAR(z[0], 1.0, 1e-6);
  EXPECT_NEAR(z[1], 1.0, 1e-6);
  EXPECT_NEAR(std::abs(z[2]), std::sqrt(2.0), 1e-6);
  // Bad input.
  ProblemBuilder bad;
  bad.AddVariable();
  bad.AddEquality(Affine::Variable(3));
  EXPECT_EQ(bad.Build().status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(ProblemBuilderTest, SignedViolationsAndManyTerms) {
  ProblemBuilder b;
  const int x = b.AddVariables(6);
  // An expression of six terms (more than the inline four) keeps them all.
  Affine sum;
  for (int i = 0; i < 6; ++i) sum.Add(x + i, i + 1.0);
  const int row = b.AddLessEqual(sum + Affine::Constant(-10));  // sum (i+1) x_i <= 10
  const int eq = b.AddEquality(Affine::Variable(x).Plus(-1));   // x_0 == 1
  const int soc = b.AddSecondOrderCone({Affine::Variable(x + 1), Affine::Variable(x + 2), Affine::Variable(x + 3)});
  Eigen::VectorXd v = Eigen::VectorXd::Zero(6);
  v << 1, 5, 3, 4, 0, 0;
  EXPECT_DOUBLE_EQ(b.Violation(row, v), 1 + 10 + 9 + 16 - 10.0);  // violated by 26
  EXPECT_DOUBLE_EQ(b.Violation(eq, v), 0.0);
  EXPECT_DOUBLE_EQ(b.Violation(soc, v), 0.0);  // on the boundary: |(3, 4)| = 5
  v[1] = 6;                                      // inside by 1
  EXPECT_DOUBLE_EQ(b.Violation(soc, v), -1.0);
  v[5] = -10;                                    // the row: 1 + 12 + 9 + 16 - 60 - 10 = -32
  EXPECT_DOUBLE_EQ(b.Violation(row, v), -32.0);
  EXPECT_DOUBLE_EQ(b.MaxViolation(v), 0.0);
  v[0] = 0.5;
  EXPECT_DOUBLE_EQ(b.MaxViolation(v), 0.5);
}

TEST(ConesTest, NesterovToddScalingAndStepLengths) {
  Rng rng(4);
  for (int trial = 0; trial < 200; ++trial) {
    const int dim = static_cast<int>(rng.UniformInt(1, 8));
    const Cone c{trial % 2 ? ConeType::kSecondOrder : ConeType::kNonnegative, dim};
    Eigen::VectorXd s(dim), z(dim), d(dim);
    for (int i = 0; i < dim; ++i) {
      s[i] = rng.Normal();
      z[i] = rng.Normal();
      d[i] = 3 * rng.Normal();
    }
    cone::AddIdentity(c, s, 1e-3 - std::min(0.0, cone::MinEigen(c, s)));
    cone::AddIdentity(c, z, 1e-3 - std::min(0.0, cone::MinEigen(c, z)));
    NtScaling w;
    cone::ComputeScaling(c, s, z, &w);
    Eigen::VectorXd wz(dim), winv_s(dim), w2z(dim);
    cone::MulW(c, w, z, wz);
    cone::MulWInv(c, w, s, winv_s);
    EXPECT_LT((wz - winv_s).norm(), 1e-8 * (1 + wz.norm()));   // W z = W^-1 s = lambda
    EXPECT_LT((wz - w.lambda).norm(), 1e-8 * (1 + wz.norm()));
    w2z = cone::WSquared(c, w) * z;
    if (c.type == ConeType::kSecondOrder) {
      // The sparse expansion is W^2 exactly, and D - v v^T stays positive
      // definite (the expanded KKT block is quasi-definite).
      const cone::SocExpansion e = cone::ExpandWSquared(c, w);
      Eigen::MatrixXd dm = Eigen::MatrixXd::Identity(dim, dim);
      dm(0, 0) = e.d;
      const Eigen::MatrixXd w2 = e.eta2 * (dm + e.u * e.u.transpose() - e.v * e.v.transpose());
      EXPECT_LT((w2 - cone::WSquared(c, w)).norm(), 1e-9 * (1 + w2.norm()));
      const Eigen::MatrixXd dv = dm - e.v * e.v.transpose();
      EXPECT_GT(Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(dv).eigenvalues().minCoeff(), 0.0);
    }
    EXPECT_LT((w2z - s).norm(), 1e-7 * (1 + s.norm()));       // W^2 z = s
    // Jordan division inverts the product.
    Eigen::VectorXd prod(dim), back(dim);
    cone::JordanProduct(c, w.lambda, d, prod);
    cone::JordanDivide(c, w.lambda, prod, back);
    EXPECT_LT((back - d).norm(), 1e-7 * (1 + d.norm()));
    // Step length against bisection.
    const double alpha = cone::MaxStep(c, s, d, 1e6);
    double lo = 0, hi = std::min(alpha * 2 + 1, 1e6);
    for (int it = 0; it < 200; ++it) {
      const double mid = 0.5 * (lo + hi);
      (cone::MinEigen(c, s + mid * d) >= 0 ? lo : hi) = mid;
    }
    if (alpha < 1e6) {
      EXPECT_NEAR(alpha, lo, 1e-7 * (1 + lo)) << "trial " << trial;
    } else {
      EXPECT_GE(lo, 1e5);
    }
  }
}

// The step to the boundary does not depend on the scale of the point and
// direction: a direction along -u (an inactive constraint's multiplier
// going to zero) reaches the apex at 1 / 1.002, at any magnitude. (An
// absolute test for a direction on the cone's boundary once halved such
// steps for tiny multipliers, and the interior-point iterations crawled.)
TEST(ConeTest, MaxStepIsScaleFree) {
  const Cone c{ConeType::kSecondOrder, 4};
  Eigen::VectorXd u(4);
  u << 1.0, 0.2, -0.1, 0.05;
  const Eigen::VectorXd d = -1.002 * u;
  for (const double scale : {1e-9, 1e-6, 1.0, 1e6}) {
    EXPECT_NEAR(cone::MaxStep(c, scale * u, scale * d, 10.0), 1.0 / 1.002, 1e-7) << "scale " << scale;
  }
  // And on the boundary itself (A = 0): d = (1, 1, 0, 0) from the interior
  // never leaves the cone along its surface direction... unless pushed out.
  Eigen::VectorXd v(4), e(4);
  v << 1.0, 0.0, 0.0, 0.0;
  e << -1.0, 1.0, 0.0, 0.0;  // |e1| = -e0: boundary direction, B < 0
  for (const double scale : {1e-9, 1.0, 1e6}) {
    EXPECT_NEAR(cone::MaxStep(c, scale * v, scale * e, 10.0), 0.5, 1e-9) << "scale " << scale;
  }
}

}  // namespace
}  // namespace aloft::solver
