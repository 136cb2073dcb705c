// Conic programs shaped like the thesis' trajectory problems, written with
// ProblemBuilder: the minimum-jerk Bezier QP in boxes (eq. 4.6-4.13), the
// same in spheres (5.19), and the time-optimal allocation SOCP (6.51). Used
// by the tests (against Ipopt) and by the solver benchmark.
#pragma once

#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "planners/solver/problem_builder.h"
#include "planners/trajectory/bernstein.h"

namespace aloft::solver::testing {

struct BezierShape {
  int segments = 8;
  int order = 6;
  double max_speed_mps = 3.0;
  bool spheres = false;  // spheres instead of boxes around each segment
};

// Control point (segment i, axis a, index k) -> variable.
struct BezierVars {
  int order = 0;
  int Index(int i, int a, int k) const { return (i * 3 + a) * (order + 1) + k; }
};

// A zig-zag route of `segments` legs, 2 m each, one box or sphere per leg.
inline ProblemBuilder BuildBezierProblem(const BezierShape& shape) {
  ProblemBuilder b;
  const int n = shape.order;
  BezierVars v{n};
  b.AddVariables(shape.segments * 3 * (n + 1));
  std::vector<Eigen::Vector3d> way;
  for (int i = 0; i <= shape.segments; ++i) way.emplace_back(2.0 * i, (i % 2) ? 1.0 : -1.0, 1.0 + 0.2 * (i % 3));
  std::vector<double> T(shape.segments, 2.0);

  // Minimum jerk (eq. 4.6-4.7): int (p''')^2 dt per segment and axis, in
  // Bernstein form: third differences against the Gram matrix of degree n-3.
  const int m = n - 3;
  Eigen::MatrixXd gram(m + 1, m + 1);
  for (int j = 0; j <= m; ++j) {
    for (int k = 0; k <= m; ++k) {
      gram(j, k) = Binomial(m, j) * Binomial(m, k) / ((2 * m + 1) * Binomial(2 * m, j + k));
    }
  }
  Eigen::MatrixXd d3 = Eigen::MatrixXd::Zero(m + 1, n + 1);
  for (int j = 0; j <= m; ++j) {
    d3(j, j) = -1;
    d3(j, j + 1) = 3;
    d3(j, j + 2) = -3;
    d3(j, j + 3) = 1;
  }
  for (int i = 0; i < shape.segments; ++i) {
    const double f = n * (n - 1) * (n - 2) / std::pow(T[i], 3);
    const Eigen::MatrixXd q = T[i] * f * f * d3.transpose() * gram * d3;
    for (int a = 0; a < 3; ++a) {
      for (int j = 0; j <= n; ++j) {
        b.AddQuadraticCost(v.Index(i, a, j), v.Index(i, a, j), q(j, j));
        for (int k = j + 1; k <= n; ++k) b.AddQuadraticCost(v.Index(i, a, j), v.Index(i, a, k), 2 * q(j, k));
      }
    }
  }
  for (int a = 0; a < 3; ++a) {
    // Waypoints and rest at both ends (eq. 4.9).
    b.AddEquality(Affine::Variable(v.Index(0, a, 0)).Plus(-way[0][a]));
    b.AddEquality(Affine::Variable(v.Index(0, a, 1)).Add(v.Index(0, a, 0), -1));
    b.AddEquality(Affine::Variable(v.Index(0, a, 2)).Add(v.Index(0, a, 1), -2).Add(v.Index(0, a, 0), 1));
    const int last = shape.segments - 1;
    b.AddEquality(Affine::Variable(v.Index(last, a, n)).Plus(-way.back()[a]));
    b.AddEquality(Affine::Variable(v.Index(last, a, n)).Add(v.Index(last, a, n - 1), -1));
    b.AddEquality(Affine::Variable(v.Index(last, a, n)).Add(v.Index(last, a, n - 1), -2).Add(v.Index(last, a, n - 2), 1));
    for (int i = 0; i + 1 < shape.segments; ++i) {
      // Continuity of position, velocity and acceleration (eq. 4.10).
      b.AddEquality(Affine::Variable(v.Index(i, a, n)).Add(v.Index(i + 1, a, 0), -1));
      b.AddEquality(Affine::Variable(v.Index(i, a, n)).Plus(-way[i + 1][a]));
      const double s1 = n / T[i], s2 = n / T[i + 1];
      b.AddEquality(Affine{{{v.Index(i, a, n), s1}, {v.Index(i, a, n - 1), -s1},
                           {v.Index(i + 1, a, 1), -s2}, {v.Index(i + 1, a, 0), s2}}, 0});
      const double a1 = n * (n - 1) / (T[i] * T[i]), a2 = n * (n - 1) / (T[i + 1] * T[i + 1]);
      b.AddEquality(Affine{{{v.Index(i, a, n), a1}, {v.Index(i, a, n - 1), -2 * a1}, {v.Index(i, a, n - 2), a1},
                           {v.Index(i + 1, a, 2), -a2}, {v.Index(i + 1, a, 1), 2 * a2}, {v.Index(i + 1, a, 0), -a2}},
                          0});
    }
    // Velocity on the hodograph's control points, per axis (eq. 4.12).
    for (int i = 0; i < shape.segments; ++i) {
      for (int k = 0; k < n; ++k) {
        const Affine vel = Affine{{{v.Index(i, a, k + 1), n / T[i]}, {v.Index(i, a, k), -n / T[i]}}, 0};
        b.AddLessEqual(vel + Affine::Constant(-shape.max_speed_mps));
        b.AddLessEqual(-vel + Affine::Constant(-shape.max_speed_mps));
      }
    }
  }
  // Safety: every control point in its leg's region (eq. 4.11 / 5.19).
  for (int i = 0; i < shape.segments; ++i) {
    const Eigen::Vector3d lo = way[i].cwiseMin(way[i + 1]).array() - 0.6;
    const Eigen::Vector3d hi = way[i].cwiseMax(way[i + 1]).array() + 0.6;
    const Eigen::Vector3d center = 0.5 * (way[i] + way[i + 1]);
    const double radius = 0.5 * (way[i + 1] - way[i]).norm() + 0.6;
    for (int k = 0; k <= n; ++k) {
      if (shape.spheres) {
        std::vector<Affine> cone = {Affine::Constant(radius)};
        for (int a = 0; a < 3; ++a) cone.push_back(Affine::Variable(v.Index(i, a, k)).Plus(-center[a]));
        b.AddSecondOrderCone(cone);
      } else {
        for (int a = 0; a < 3; ++a) {
          b.AddLessEqual(Affine::Variable(v.Index(i, a, k)).Plus(-hi[a]));
          b.AddGreaterEqual(Affine::Variable(v.Index(i, a, k)).Plus(-lo[a]));
        }
      }
    }
  }
  return b;
}

struct TimeOptimalShape {
  int grid = 30;          // K, grid points per piece
  double length_m = 10.0; // a straight path of this length, f(s) = L s
  double max_speed_mps = 2.0;
  double max_accel_mps2 = 1.0;
  double rho = 0.01;      // weight of the acceleration regularizer
  // Speed at both ends. 0 (rest to rest) pins b_0 = 0 and so the cone of
  // eq. 6.36 to its boundary: no strictly feasible point exists, and interior
  // methods converge only linearly there.
  double boundary_speed_mps = 0.0;
};

// Eq. 6.51 on one straight piece, rest to rest. Variables b_k = s'^2,
// a_k = s'', c_k <= sqrt(b_k), d_k >= 1/(c_k + c_k+1), t >= |a|^2 / 2.
// Returns the builder; `time_terms` gets the affine total time sum 2 ds d_k.
inline ProblemBuilder BuildTimeOptimalProblem(const TimeOptimalShape& s, Affine* time_terms) {
  ProblemBuilder p;
  const int K = s.grid;
  const double ds = 1.0 / K;
  const double L = s.length_m;
  const int b = p.AddVariables(K + 1), a = p.AddVariables(K), c = p.AddVariables(K + 1), d = p.AddVariables(K);
  const int t = p.AddVariable();
  time_terms->terms.clear();
  time_terms->constant = 0.0;
  for (int k = 0; k < K; ++k) {
    p.AddLinearCost(d + k, 2 * ds);                                                   // eq. 6.37
    time_terms->Add(d + k, 2 * ds);
    p.AddEquality(Affine::Variable(b + k + 1).Add(b + k, -1).Add(a + k, -2 * ds));    // eq. 6.27
    p.AddRotatedCone({Affine::Variable(d + k), Affine::Variable(c + k).Add(c + k + 1, 1),
                      Affine::Constant(std::sqrt(2.0))});                              // eq. 6.34
    p.AddLessEqual(Affine::Variable(a + k, L).Plus(-s.max_accel_mps2));               // eq. 6.45, f'' = 0
    p.AddLessEqual(Affine::Variable(a + k, -L).Plus(-s.max_accel_mps2));
  }
  p.AddLinearCost(t, s.rho * ds);
  for (int k = 0; k <= K; ++k) {
    p.AddSecondOrderCone({Affine::Variable(b + k).Plus(1), Affine::Variable(b + k).Plus(-1),
                          Affine::Variable(c + k, 2)});                                // eq. 6.36
    p.AddLessEqual(Affine::Variable(b + k, L * L).Plus(-s.max_speed_mps * s.max_speed_mps));  // eq. 6.42
  }
  std::vector<Affine> reg = {Affine::Variable(t), Affine::Constant(1.0)};
  for (int k = 0; k < K; ++k) reg.push_back(Affine::Variable(a + k));
  p.AddRotatedCone(reg);                                                                // eq. 6.39
  // Boundary speeds (eq. 6.47-6.48): f'(s) sqrt(b) = v, i.e. b = (v / L)^2.
  const double b_end = std::pow(s.boundary_speed_mps / L, 2);
  p.AddEquality(Affine::Variable(b).Plus(-b_end));
  p.AddEquality(Affine::Variable(b + K).Plus(-b_end));
  return p;
}

}  // namespace aloft::solver::testing
