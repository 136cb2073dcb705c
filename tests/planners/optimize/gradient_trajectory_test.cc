#include "planners/optimize/gradient_trajectory.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "planners/common/rng.h"
#include "planners/map/esdf.h"
#include "planners/map/kd_tree.h"
#include "planners/optimize/min_snap.h"
#include "planners/trajectory/verify.h"

namespace aloft {
namespace {

// Points on a few random spheres' surfaces in [0, 6]^2 x [0, 3].
std::vector<Point3f> RandomObstacles(Rng& rng, int blobs) {
  std::vector<Point3f> points;
  for (int b = 0; b < blobs; ++b) {
    const Vec3 c = rng.UniformInBox({Vec3(0, 0, 0), Vec3(6, 6, 3)});
    const double r = rng.Uniform(0.2, 0.6);
    for (int k = 0; k < 60; ++k) {
      Vec3 u(rng.Normal(), rng.Normal(), rng.Normal());
      points.push_back((c + r * u.normalized()).cast<float>());
    }
  }
  return points;
}

// A random trajectory through the scene: random joint derivatives of
// moderate size, 1-2 s pieces.
struct RandomTrajectory {
  JointDerivatives joints;
  std::vector<double> durations_s;
};
RandomTrajectory MakeRandomTrajectory(Rng& rng, int pieces) {
  RandomTrajectory t;
  t.joints = JointDerivatives::Zero(4 * (pieces + 1), 3);
  // A random walk, so that speeds and accelerations stay near the limits
  // (where every term's derivatives matter) instead of far above them.
  Vec3 p = rng.UniformInBox({Vec3(2, 2, 1), Vec3(4, 4, 2)});
  for (int j = 0; j <= pieces; ++j) {
    t.joints.row(4 * j) = p.transpose();
    p += Vec3(rng.Normal(), rng.Normal(), 0.5 * rng.Normal()) * 0.8;
    for (int k = 1; k < 4; ++k) {
      for (int a = 0; a < 3; ++a) t.joints(4 * j + k, a) = 0.3 * rng.Normal();
    }
  }
  for (int i = 0; i < pieces; ++i) t.durations_s.push_back(rng.Uniform(1.5, 2.5));
  return t;
}

// Largest relative error of the analytic gradient and Hessian against
// central differences of the cost (and of the analytic gradient).
struct FdErrors {
  double gradient = 0.0;
  double hessian = 0.0;
};
FdErrors CompareWithFiniteDifferences(const GradientTrajectoryCost& cost, const Eigen::VectorXd& x) {
  Eigen::VectorXd g;
  Eigen::MatrixXd h;
  cost.Evaluate(x, &g, &h);
  const Eigen::Index n = x.size();
  Eigen::VectorXd g_fd(n);
  Eigen::MatrixXd h_fd(n, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double step = 1e-6 * std::max(1.0, std::abs(x(i)));
    Eigen::VectorXd xp = x, xm = x;
    xp(i) += step;
    xm(i) -= step;
    g_fd(i) = (cost.Evaluate(xp).total - cost.Evaluate(xm).total) / (2 * step);
    Eigen::VectorXd gp, gm;
    cost.Evaluate(xp, &gp, nullptr);
    cost.Evaluate(xm, &gm, nullptr);
    h_fd.col(i) = (gp - gm) / (2 * step);
  }
  // Per-entry check on top of the norm-relative one: no term may hide
  // behind a larger one.
  // The allowance adds the rounding of central differences of f itself.
  const double f = std::abs(cost.Evaluate(x).total);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double step = 1e-6 * std::max(1.0, std::abs(x(i)));
    EXPECT_NEAR(g(i), g_fd(i), 1e-6 * std::max(1.0, std::abs(g(i))) + 1e-13 * f / step) << "gradient entry " << i;
  }
  FdErrors e;
  e.gradient = (g - g_fd).lpNorm<Eigen::Infinity>() / std::max(1.0, g.lpNorm<Eigen::Infinity>());
  e.hessian = (h - h_fd).lpNorm<Eigen::Infinity>() / std::max(1.0, h.lpNorm<Eigen::Infinity>());
  EXPECT_LT((h - h.transpose()).lpNorm<Eigen::Infinity>(), 1e-9 * std::max(1.0, h.lpNorm<Eigen::Infinity>()));
  // Banded as announced (the Newton solver factors only the band).
  for (Eigen::Index i = 0; i < n; ++i) {
    for (Eigen::Index j = 0; j < n; ++j) {
      if (std::abs(i - j) > cost.bandwidth()) {
        EXPECT_EQ(h(i, j), 0.0) << i << "," << j;
      }
    }
  }
  return e;
}

GradientCostOptions OnlyTerm(double smoothness, double collision, double feasibility, bool per_axis) {
  GradientCostOptions o;
  o.smoothness_weight = smoothness;
  o.collision_weight = collision;
  o.feasibility_weight = feasibility;
  o.smoothness_reference = 10.0;
  o.collision_threshold_m = 0.5;
  o.collision_decay_m = 0.3;
  o.limits.max_speed_mps = 1.0;
  o.limits.max_acceleration_mps2 = 1.5;
  o.feasibility_decay = 0.5;
  o.per_axis_limits = per_axis;
  return o;
}

TEST(GradientTrajectoryCostTest, EveryTermsGradientAndHessianMatchFiniteDifferences) {
  Rng rng(11);
  const KdTree tree(RandomObstacles(rng, 6));
  struct Case {
    const char* name;
    GradientCostOptions options;
    unsigned free_orders;
  };
  const std::vector<Case> cases = {
      {"smoothness (snap)", OnlyTerm(1, 0, 0, false), kFreeAllDerivatives},
      {"collision", OnlyTerm(0, 1, 0, false), kFreeAllDerivatives},
      {"feasibility (norms)", OnlyTerm(0, 0, 1, false), kFreeAllDerivatives},
      {"feasibility (per axis)", OnlyTerm(0, 0, 1, true), kFreeAllDerivatives},
      {"all terms", OnlyTerm(2.5, 1, 1, false), kFreeAllDerivatives},
      {"all terms, positions free", OnlyTerm(2.5, 1, 1, false), kFreePositions},
      {"all terms, velocity and jerk free", OnlyTerm(2.5, 1, 1, true), 0b1010},
  };
  for (const Case& c : cases) {
    for (int trial = 0; trial < 4; ++trial) {
      SCOPED_TRACE(std::string(c.name) + " trial " + std::to_string(trial));
      PointCloudDistanceOptions po;
      po.robot_radius_m = 0.2;
      po.exact_range_m = 100.0;  // exact everywhere: the FD check needs a smooth field
      PointCloudDistance distance(tree, po);
      const RandomTrajectory t = MakeRandomTrajectory(rng, 3);
      auto cost = GradientTrajectoryCost::Create(t.joints, t.durations_s, c.free_orders, c.options, &distance);
      ASSERT_TRUE(cost.ok()) << cost.status();
      const FdErrors e = CompareWithFiniteDifferences(*cost, cost->InitialVariables());
      EXPECT_LT(e.gradient, 1e-6);
      EXPECT_LT(e.hessian, 1e-5);
    }
  }
}

TEST(GradientTrajectoryCostTest, EsdfSourceGradientAndHessianMatchFiniteDifferences) {
  Rng rng(5);
  EsdfOptions eo;
  eo.dims = Index3(60, 60, 30);
  eo.resolution_m = 0.1;
  EsdfMap esdf = *EsdfMap::Create(eo, Vec3::Zero());
  esdf.InsertHits(RandomObstacles(rng, 6));
  esdf.Rebuild();
  EsdfDistance distance(esdf, 0.2);
  for (int trial = 0; trial < 4; ++trial) {
    const RandomTrajectory t = MakeRandomTrajectory(rng, 3);
    auto cost = GradientTrajectoryCost::Create(t.joints, t.durations_s, kFreeAllDerivatives,
                                               OnlyTerm(0, 1, 0, false), &distance);
    ASSERT_TRUE(cost.ok());
    // Trilinear interpolation is only C0 across cell faces; a sample that
    // sits within the differencing step of a face would break the check,
    // and with these seeds none does.
    const FdErrors e = CompareWithFiniteDifferences(*cost, cost->InitialVariables());
    EXPECT_LT(e.gradient, 1e-6) << trial;
    EXPECT_LT(e.hessian, 1e-5) << trial;
  }
}

TEST(PointCloudDistanceTest, CachedDistanceEqualsBruteForceNearTheObstacles) {
  Rng rng(8);
  const std::vector<Point3f> points = RandomObstacles(rng, 8);
  const KdTree tree(points);
  PointCloudDistanceOptions po;
  po.robot_radius_m = 0.1;
  po.exact_range_m = 1.0;
  PointCloudDistance distance(tree, po);
  int near = 0;
  for (int k = 0; k < 3000; ++k) {
    const Vec3 p = rng.UniformInBox({Vec3(-0.5, -0.5, -0.5), Vec3(6.5, 6.5, 3.5)});
    double brute = std::numeric_limits<double>::infinity();
    Vec3 nearest = Vec3::Zero();
    for (const Point3f& q : points) {
      const double d = (p - q.cast<double>()).norm();
      if (d < brute) {
        brute = d;
        nearest = q.cast<double>();
      }
    }
    const ObstacleProbe probe = distance.Probe(p);
    if (brute > 0.7) continue;  // approximate far away by design
    ++near;
    EXPECT_NEAR(probe.clearance_m, brute - 0.1, 1e-9) << p.transpose();
    EXPECT_LT((probe.gradient - (p - nearest) / brute).norm(), 1e-6);
  }
  EXPECT_GT(near, 300);
  // Queries in the same voxels reuse the cache.
  EXPECT_LT(distance.cached_voxels(), distance.probes());
}

TEST(GradientTrajectoryCostTest, MinimumSmoothnessIsTheMinimumSnapEnergy) {
  Rng rng(21);
  for (int trial = 0; trial < 5; ++trial) {
    const RandomTrajectory t = MakeRandomTrajectory(rng, 4);
    MinSnapProblem problem;
    problem.start.position_m = t.joints.row(0).transpose();
    problem.start.velocity_mps = t.joints.row(1).transpose();
    problem.start.acceleration_mps2 = t.joints.row(2).transpose();
    problem.start.jerk_mps3 = t.joints.row(3).transpose();
    problem.goal.position_m = t.joints.row(16).transpose();
    problem.goal.velocity_mps = t.joints.row(17).transpose();
    problem.goal.acceleration_mps2 = t.joints.row(18).transpose();
    problem.goal.jerk_mps3 = t.joints.row(19).transpose();
    for (int j = 1; j < 4; ++j) problem.waypoints_m.push_back(t.joints.row(4 * j).transpose());
    problem.durations_s = t.durations_s;
    const auto min_snap = SolveMinSnap(problem);
    ASSERT_TRUE(min_snap.ok());
    const auto reference = MinimumSmoothness(t.joints, t.durations_s, 4);
    ASSERT_TRUE(reference.ok());
    EXPECT_NEAR(*reference, min_snap->snap_energy, 1e-7 * min_snap->snap_energy);
  }
}

TEST(GradientTrajectoryCostTest, RestToRestDurationMeetsTheLimitsExactly) {
  const Limits limits{1.5, 2.0, 0.0};
  for (const double length : {0.1, 1.0, 4.0, 20.0}) {
    const double t = RestToRestDuration(length, limits);
    const JointDerivatives joints = RestToRestJoints({Vec3::Zero(), Vec3(length, 0, 0)});
    const PiecewisePolynomial traj = TrajectoryFromJointDerivatives(joints, {t});
    const double v = CertifiedMaxDerivativeNorm(traj, 1, 1e-9);
    const double a = CertifiedMaxDerivativeNorm(traj, 2, 1e-9);
    EXPECT_LE(v, limits.max_speed_mps * (1 + 1e-6)) << length;
    EXPECT_LE(a, limits.max_acceleration_mps2 * (1 + 1e-6)) << length;
    // One of the two is tight.
    EXPECT_GT(std::max(v / limits.max_speed_mps, a / limits.max_acceleration_mps2), 1 - 1e-6) << length;
  }
}

TEST(GradientOptimizerTest, NewtonNeverRaisesTheCostAndPushesThePathAwayFromObstacles) {
  Rng rng(3);
  // A wall of points at x = 2 with a straight path grazing its edge.
  std::vector<Point3f> wall;
  for (double y = -2; y <= 0.3; y += 0.05) {
    for (double z = 0; z <= 2; z += 0.05) wall.push_back(Point3f(2.0f, static_cast<float>(y), static_cast<float>(z)));
  }
  const KdTree tree(wall);
  PointCloudDistanceOptions po;
  po.robot_radius_m = 0.2;
  PointCloudDistance distance(tree, po);
  std::vector<Vec3> path;
  for (int k = 0; k <= 4; ++k) path.push_back(Vec3(k, 0.9, 1.0));
  const JointDerivatives joints = RestToRestJoints(path);
  GradientOptimizerOptions options;
  options.cost.limits = {2.0, 2.0, 0.0};
  options.cost.smoothness_reference = 1.0;
  std::vector<double> durations(4, RestToRestDuration(1.0, options.cost.limits));
  options.cost.smoothness_reference = *MinimumSmoothness(joints, durations, 4);
  const auto result = OptimizeGradientTrajectory(joints, durations, kFreeAllDerivatives, options, &distance);
  ASSERT_TRUE(result.ok()) << result.status();
  ASSERT_FALSE(result->history.empty());
  double previous = result->initial.total;
  for (const auto& it : result->history) {
    EXPECT_LE(it.cost, previous);
    if (it.accepted) {
      EXPECT_LT(it.trial_cost, previous);
      EXPECT_EQ(it.cost, it.trial_cost);
    } else {
      EXPECT_EQ(it.cost, previous);
    }
    previous = it.cost;
  }
  EXPECT_LT(result->final.total, result->initial.total);
  EXPECT_LT(result->final.collision, result->initial.collision);
  EXPECT_GT(result->final.min_sample_clearance_m, result->initial.min_sample_clearance_m);
  // The trajectory keeps its boundary states.
  EXPECT_LT((result->trajectory.Evaluate(0.0) - path.front()).norm(), 1e-9);
  EXPECT_LT((result->trajectory.Evaluate(result->trajectory.Duration()) - path.back()).norm(), 1e-8);

  // L-BFGS behind the same options also lowers the cost.
  options.backend = GradientBackend::kLbfgs;
  options.max_iterations = 200;
  const auto lbfgs = OptimizeGradientTrajectory(joints, durations, kFreeAllDerivatives, options, &distance);
  ASSERT_TRUE(lbfgs.ok());
  EXPECT_LT(lbfgs->final.total, lbfgs->initial.total);
  // And MMA (the API's third backend): the cost falls, the ends stay.
  options.backend = GradientBackend::kMma;
  const auto mma = OptimizeGradientTrajectory(joints, durations, kFreeAllDerivatives, options, &distance);
  ASSERT_TRUE(mma.ok());
  EXPECT_LT(mma->final.total, mma->initial.total);
  EXPECT_LT(mma->final.collision, mma->initial.collision);
  EXPECT_LT((mma->trajectory.Evaluate(0.0) - path.front()).norm(), 1e-9);
  EXPECT_LT((mma->trajectory.Evaluate(mma->trajectory.Duration()) - path.back()).norm(), 1e-8);
}

TEST(GradientTrajectoryCostTest, RejectsBadInput) {
  const JointDerivatives joints = RestToRestJoints({Vec3::Zero(), Vec3(1, 0, 0), Vec3(2, 0, 0)});
  GradientCostOptions o;
  EXPECT_FALSE(GradientTrajectoryCost::Create(joints, {1.0}, kFreeAllDerivatives, o, nullptr).ok());  // sizes
  EXPECT_FALSE(GradientTrajectoryCost::Create(joints, {1.0, 1.0}, kFreeAllDerivatives, o, nullptr).ok());  // no source
  o.collision_weight = 0.0;
  EXPECT_TRUE(GradientTrajectoryCost::Create(joints, {1.0, 1.0}, kFreeAllDerivatives, o, nullptr).ok());
  EXPECT_FALSE(GradientTrajectoryCost::Create(joints, {1.0, -1.0}, kFreeAllDerivatives, o, nullptr).ok());
  EXPECT_FALSE(GradientTrajectoryCost::Create(joints, {1.0, 1.0}, 0u, o, nullptr).ok());
  JointDerivatives bad = joints;
  bad(5, 1) = std::nan("");
  EXPECT_FALSE(GradientTrajectoryCost::Create(bad, {1.0, 1.0}, kFreeAllDerivatives, o, nullptr).ok());
  o.collision_decay_m = 0.0;
  EXPECT_FALSE(GradientTrajectoryCost::Create(joints, {1.0, 1.0}, kFreeAllDerivatives, o, nullptr).ok());
}

}  // namespace
}  // namespace aloft
