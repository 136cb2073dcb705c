// The conic solver on the thesis' own problem shapes, each checked against
// Ipopt (and the time-optimal one against the analytic answer).
#include <gtest/gtest.h>

#include "ipopt_oracle.h"
#include "thesis_shapes.h"

namespace aloft::solver {
namespace {

using testing::BezierShape;

double RelErr(double a, double b) { return std::abs(a - b) / std::max(1.0, std::abs(b)); }

void ExpectSolvedLikeIpopt(const ProblemBuilder& builder, double* objective = nullptr) {
  const auto problem = builder.Build();
  ASSERT_TRUE(problem.ok()) << problem.status();
  const auto sol = SolveConic(*problem);
  ASSERT_TRUE(sol.ok());
  EXPECT_EQ(sol->summary.status, ConicStatus::kSolved) << sol->summary.BriefReport();
  EXPECT_LT(builder.MaxViolation(sol->x), 1e-6);
  const auto oracle = testing::SolveWithIpopt(*problem);
  ASSERT_TRUE(oracle.converged);
  EXPECT_LT(builder.MaxViolation(oracle.x), 1e-6);
  EXPECT_LT(RelErr(sol->summary.primal_objective, oracle.objective), 1e-6)
      << sol->summary.BriefReport() << " vs Ipopt " << oracle.objective;
  if (objective) *objective = sol->summary.primal_objective;
}

TEST(ThesisInstancesTest, MinimumJerkBezierQpInBoxes) {
  // eq. 4.13: 8 legs x 3 axes x order 6, boxes and per-axis speed limits.
  ExpectSolvedLikeIpopt(testing::BuildBezierProblem(BezierShape{8, 6, 3.0, false}));
}

TEST(ThesisInstancesTest, MinimumJerkBezierSocpInSpheres) {
  // eq. 5.19: the same, every control point inside its leg's sphere.
  ExpectSolvedLikeIpopt(testing::BuildBezierProblem(BezierShape{8, 6, 3.0, true}));
}

TEST(ThesisInstancesTest, TimeOptimalSocpMatchesIpoptAndTheTrapezoid) {
  // eq. 6.51 on a 10 m straight line, 2 m/s, 1 m/s^2, K = 30, entering and
  // leaving at 0.5 m/s.
  testing::TimeOptimalShape shape;
  shape.boundary_speed_mps = 0.5;
  Affine time;
  const ProblemBuilder builder = testing::BuildTimeOptimalProblem(shape, &time);
  ExpectSolvedLikeIpopt(builder);
  const auto sol = SolveConic(builder.Build().value());
  ASSERT_TRUE(sol.ok());
  // Trapezoid from 0.5 to 2 m/s and back at 1 m/s^2: 2 x 1.5 s ramps over
  // 3.75 m, 6.25 m cruise in 3.125 s: 6.125 s. The grid and the small
  // acceleration regularizer move the discrete optimum slightly.
  EXPECT_NEAR(time.Evaluate(sol->x), 6.125, 0.2);
}

TEST(ThesisInstancesTest, RestToRestTimeOptimalIsSolvedToReducedAccuracy) {
  // b_0 = b_K = 0: no Slater point (see TimeOptimalShape). The solver ends at
  // reduced accuracy instead of failing; the time is still right.
  testing::TimeOptimalShape shape;
  Affine time;
  const ProblemBuilder builder = testing::BuildTimeOptimalProblem(shape, &time);
  const auto sol = SolveConic(builder.Build().value());
  ASSERT_TRUE(sol.ok());
  EXPECT_TRUE(sol->summary.status == ConicStatus::kSolved ||
              sol->summary.status == ConicStatus::kSolvedInaccurate)
      << sol->summary.BriefReport();
  // Feasible to the accuracy the status claims (reduced: 5e-5 relative).
  EXPECT_LT(builder.MaxViolation(sol->x), sol->summary.status == ConicStatus::kSolved ? 1e-6 : 2e-4);
  EXPECT_NEAR(time.Evaluate(sol->x), 7.0, 0.35);  // L/v + v/a
}

TEST(ThesisInstancesTest, InexactDirectionsKeepTheAnswerWithFewerSolves) {
  // Refinement that stops at a fraction of mu (inexact Newton directions)
  // against refinement to the full tolerance on every solve: the same
  // status and optimum, in fewer triangular solves.
  testing::TimeOptimalShape shape;
  shape.grid = 300;
  shape.boundary_speed_mps = 0.5;
  Affine time;
  const std::vector<ProblemBuilder> builders = {testing::BuildBezierProblem(BezierShape{8, 6, 3.0, true}),
                                                testing::BuildTimeOptimalProblem(shape, &time)};
  for (const ProblemBuilder& builder : builders) {
    const ConicProblem problem = builder.Build().value();
    ConicOptions exact;
    exact.refinement_mu_fraction = 0.0;
    const auto full = SolveConic(problem, exact);
    const auto inexact = SolveConic(problem);
    ASSERT_TRUE(full.ok() && inexact.ok());
    EXPECT_EQ(inexact->summary.status, ConicStatus::kSolved) << inexact->summary.BriefReport();
    EXPECT_EQ(full->summary.status, ConicStatus::kSolved) << full->summary.BriefReport();
    EXPECT_LT(RelErr(inexact->summary.primal_objective, full->summary.primal_objective), 1e-7);
    EXPECT_LT(builder.MaxViolation(inexact->x), 1e-6);
    EXPECT_LT(inexact->summary.triangular_solves, full->summary.triangular_solves);
  }
}

}  // namespace
}  // namespace aloft::solver
