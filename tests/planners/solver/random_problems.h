// Random conic programs with a known optimum, built backwards from a
// complementary primal-dual pair: pick x*, s* in K, z* in K* with
// s*^T z* = 0, then set b = A x* + s* and q = -P x* - A^T z*. The KKT
// conditions hold at (x*, s*, z*), so the optimal value is known exactly.
#pragma once

#include <vector>

#include "planners/common/rng.h"
#include "planners/solver/conic_solver.h"

namespace aloft::solver::testing {

// The symmetric P of a problem (its upper triangle mirrored) as a dense matrix.
inline Eigen::MatrixXd DenseP(const SparseMatrix& p) {
  const SparseMatrix upper = p.triangularView<Eigen::Upper>();
  const SparseMatrix full = upper.selfadjointView<Eigen::Upper>();
  return Eigen::MatrixXd(full);
}

struct KnownProblem {
  ConicProblem problem;
  Eigen::VectorXd x, s, z;
  double objective = 0.0;
};

struct RandomShape {
  int n = 5;
  int equalities = 1;
  int inequalities = 4;
  std::vector<int> soc_dims = {3};
  int p_rank = 3;          // 0 makes an LP/SOCP
  double density = 0.6;    // of A
  double scale = 1.0;      // spread of magnitudes (rows scaled by 10^U(-s, s))
};

inline KnownProblem RandomKnownProblem(Rng& rng, const RandomShape& shape) {
  KnownProblem k;
  const int n = shape.n;
  std::vector<Cone> cones;
  if (shape.equalities > 0) cones.push_back({ConeType::kZero, shape.equalities});
  if (shape.inequalities > 0) cones.push_back({ConeType::kNonnegative, shape.inequalities});
  for (int d : shape.soc_dims) cones.push_back({ConeType::kSecondOrder, d});
  int m = 0;
  for (const auto& c : cones) m += c.dim;

  k.x = Eigen::VectorXd(n);
  for (int i = 0; i < n; ++i) k.x[i] = rng.Normal();
  k.s = Eigen::VectorXd::Zero(m);
  k.z = Eigen::VectorXd::Zero(m);
  int row = 0;
  for (const auto& c : cones) {
    auto s = k.s.segment(row, c.dim);
    auto z = k.z.segment(row, c.dim);
    if (c.type == ConeType::kZero) {
      for (int i = 0; i < c.dim; ++i) z[i] = rng.Normal();
    } else if (c.type == ConeType::kNonnegative) {
      for (int i = 0; i < c.dim; ++i) {
        const double u = rng.Uniform(0, 1);
        if (u < 0.45) s[i] = rng.Uniform(0.1, 2);
        else if (u < 0.9) z[i] = rng.Uniform(0.1, 2);
      }
    } else {
      Eigen::VectorXd dir(c.dim - 1);
      for (int i = 0; i < c.dim - 1; ++i) dir[i] = rng.Normal();
      if (dir.norm() > 0) dir.normalize();
      // A 1-dimensional cone has no boundary rays: only one side may be nonzero.
      const double u = c.dim == 1 ? rng.Uniform(0.6, 1) : rng.Uniform(0, 1);
      if (u < 0.6) {  // both on the boundary, opposite rays
        const double a = rng.Uniform(0.2, 2), b = rng.Uniform(0.2, 2);
        s[0] = a;
        s.tail(c.dim - 1) = a * dir;
        z[0] = b;
        z.tail(c.dim - 1) = -b * dir;
      } else if (u < 0.8) {  // s interior, z = 0
        s[0] = rng.Uniform(1, 2);
        s.tail(c.dim - 1) = rng.Uniform(0, 0.9) * s[0] * dir;
      } else {  // z interior, s = 0
        z[0] = rng.Uniform(1, 2);
        z.tail(c.dim - 1) = rng.Uniform(0, 0.9) * z[0] * dir;
      }
    }
    row += c.dim;
  }

  std::vector<Eigen::Triplet<double, int>> a;
  for (int i = 0; i < m; ++i) {
    const double row_scale = std::pow(10.0, rng.Uniform(-shape.scale, shape.scale) * (shape.scale > 1 ? 1 : 0));
    bool any = false;
    for (int j = 0; j < n; ++j) {
      if (rng.Uniform(0, 1) < shape.density) {
        a.emplace_back(i, j, row_scale * rng.Normal());
        any = true;
      }
    }
    if (!any) a.emplace_back(i, static_cast<int>(rng.UniformInt(0, n - 1)), row_scale * rng.Normal());
  }
  k.problem.A.resize(m, n);
  k.problem.A.setFromTriplets(a.begin(), a.end());
  Eigen::MatrixXd msq = Eigen::MatrixXd::Zero(std::max(shape.p_rank, 1), n);
  for (int r = 0; r < shape.p_rank; ++r) {
    for (int j = 0; j < n; ++j) msq(r, j) = rng.Normal();
  }
  const Eigen::MatrixXd p = shape.p_rank > 0 ? Eigen::MatrixXd(msq.transpose() * msq)
                                             : Eigen::MatrixXd::Zero(n, n);
  k.problem.P = p.sparseView();
  k.problem.cones = cones;
  k.problem.b = k.problem.A * k.x + k.s;
  k.problem.q = -p * k.x - k.problem.A.transpose() * k.z;
  k.objective = 0.5 * k.x.dot(p * k.x) + k.problem.q.dot(k.x);
  return k;
}

// The random shape of the solver tests: n <= 30, up to 20 inequalities and
// 5 cones of dimension <= 10, P of random rank (0: LP / SOCP).
inline RandomShape WellScaledShape(Rng& rng) {
  RandomShape sh;
  sh.n = static_cast<int>(rng.UniformInt(2, 30));
  sh.equalities = static_cast<int>(rng.UniformInt(0, sh.n / 2));
  sh.inequalities = static_cast<int>(rng.UniformInt(0, 20));
  sh.soc_dims.clear();
  const int cones = static_cast<int>(rng.UniformInt(0, 5));
  for (int i = 0; i < cones; ++i) sh.soc_dims.push_back(static_cast<int>(rng.UniformInt(1, 10)));
  if (sh.inequalities == 0 && sh.soc_dims.empty()) sh.inequalities = 1;
  sh.p_rank = static_cast<int>(rng.UniformInt(0, sh.n));  // 0: LP / SOCP
  sh.density = rng.Uniform(0.1, 0.9);
  return sh;
}

}  // namespace aloft::solver::testing
