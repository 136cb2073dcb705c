// A small CHOMP (Ratliff et al. 2009), the baseline of thesis fig. 3.7-3.8:
// N waypoints initialized on the straight line from start to goal, covariant
// functional gradient descent on a finite-difference smoothness metric plus
// the arc-length-weighted obstacle cost, the obstacle gradient projected
// orthogonally to the motion with the curvature term. Benchmark-only.
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "planners/map/kd_tree.h"

namespace aloft::bench {

struct ChompOptions {
  int points = 100;        // the thesis' setting
  int iterations = 200;    // the thesis' setting
  double robot_radius_m = 0.2;
  double epsilon_m = 0.6;  // obstacle cost is non-zero below this clearance
  double smoothness_weight = 1.0;
  // The finite-difference metric is in units of 1 / dt^2 (dt = 1 / (N + 1)):
  // the obstacle term needs a large weight to move anything against it.
  // Weight and step are the best of a grid (weight 1e2..1e6, step
  // 0.02..0.5, epsilon 0.6 or 1.0 m) on the 25- and 100-pillar 2-D maps.
  double obstacle_weight = 1e5;
  double step = 0.05;      // 1 / eta
};

// CHOMP's obstacle cost: -d + eps/2 inside, (d - eps)^2 / (2 eps) below eps.
inline double ChompCost(double d, double eps, double* slope) {
  if (d < 0.0) {
    *slope = -1.0;
    return -d + 0.5 * eps;
  }
  if (d < eps) {
    *slope = (d - eps) / eps;
    return 0.5 * (d - eps) * (d - eps) / eps;
  }
  *slope = 0.0;
  return 0.0;
}

// Returns the optimized waypoints, start and goal included.
inline std::vector<Vec3> RunChomp(const KdTree& map, const Vec3& start, const Vec3& goal, const ChompOptions& o) {
  const int n = o.points;
  const double dt = 1.0 / (n + 1);
  // Finite-difference velocity operator K ((n+1) x n) and A = K^T K.
  Eigen::MatrixXd k = Eigen::MatrixXd::Zero(n + 1, n);
  for (int i = 0; i < n; ++i) {
    k(i, i) = 1.0 / dt;
    k(i + 1, i) = -1.0 / dt;
  }
  const Eigen::MatrixXd a = k.transpose() * k;
  Eigen::MatrixXd e = Eigen::MatrixXd::Zero(n + 1, 3);  // boundary terms of K xi + e
  e.row(0) = -start.transpose() / dt;
  e.row(n) = goal.transpose() / dt;
  const Eigen::MatrixXd b = k.transpose() * e;
  const Eigen::LLT<Eigen::MatrixXd> a_llt(a);
  Eigen::MatrixXd xi(n, 3);
  for (int i = 0; i < n; ++i) xi.row(i) = (start + (goal - start) * (i + 1) * dt).transpose();

  for (int it = 0; it < o.iterations; ++it) {
    Eigen::MatrixXd grad = o.smoothness_weight * (a * xi + b);
    for (int i = 0; i < n; ++i) {
      const Vec3 prev = i == 0 ? start : Vec3(xi.row(i - 1).transpose());
      const Vec3 next = i + 1 == n ? goal : Vec3(xi.row(i + 1).transpose());
      const Vec3 x = xi.row(i).transpose();
      const Vec3 vel = (next - prev) / (2 * dt);
      const Vec3 acc = (next - 2 * x + prev) / (dt * dt);
      const double speed = vel.norm();
      if (speed < 1e-9) continue;
      const Vec3 v_hat = vel / speed;
      const auto [dist, idx] = map.Nearest(x);
      if (idx < 0) continue;
      const Vec3 q = map.points()[static_cast<std::size_t>(idx)].cast<double>();
      const double d = dist - o.robot_radius_m;
      double slope = 0.0;
      const double c = ChompCost(d, o.epsilon_m, &slope);
      if (c == 0.0) continue;
      const Vec3 grad_c = dist > 1e-12 ? Vec3(slope * (x - q) / dist) : Vec3::Zero();
      const Eigen::Matrix3d proj = Eigen::Matrix3d::Identity() - v_hat * v_hat.transpose();
      const Vec3 kappa = proj * acc / (speed * speed);
      grad.row(i) += o.obstacle_weight * (speed * (proj * grad_c - c * kappa)).transpose() * dt;
    }
    xi -= o.step * a_llt.solve(grad);
  }
  std::vector<Vec3> out{start};
  for (int i = 0; i < n; ++i) out.push_back(xi.row(i).transpose());
  out.push_back(goal);
  return out;
}

// Smallest clearance (distance minus radius) along the polyline, sampled
// every 2 cm.
inline double PolylineClearance(const KdTree& map, const std::vector<Vec3>& points, double robot_radius_m) {
  double worst = 1e9;
  for (std::size_t i = 0; i + 1 < points.size(); ++i) {
    const int m = std::max(1, static_cast<int>(std::ceil((points[i + 1] - points[i]).norm() / 0.02)));
    for (int k = 0; k <= m; ++k) {
      const Vec3 p = points[i] + (points[i + 1] - points[i]) * k / m;
      worst = std::min(worst, map.NearestDistance(p) - robot_radius_m);
    }
  }
  return worst;
}

}  // namespace aloft::bench
