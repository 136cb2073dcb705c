// Cones of the conic solver and the operations the interior-point method
// needs on them: Nesterov-Todd scaling, Jordan products, step lengths.
//
//   zero cone        {0}^n                (equalities; its dual is free)
//   nonnegative      R^n_+
//   second-order     { (t, w) : ||w|| <= t }
//
// Rotated second-order cones are mapped onto second-order cones by the
// problem builder (an orthogonal change of the first two coordinates), so
// the solver proper sees only these three.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Core>

namespace aloft::solver {

enum class ConeType { kZero, kNonnegative, kSecondOrder };

struct Cone {
  ConeType type = ConeType::kNonnegative;
  int dim = 0;
};

// Nesterov-Todd scaling of one cone at (s, z): the symmetric W with
// W z = W^-1 s = lambda.
struct NtScaling {
  // Orthant: W = diag(w). SOC: W = eta * [w0 w1^T; w1 I + w1 w1^T / (1 + w0)]
  // with w0^2 - |w1|^2 = 1, stored as w = (w0, w1) and eta.
  Eigen::VectorXd w;
  double eta = 1.0;
  Eigen::VectorXd lambda;
};

// Kernels on one second-order cone of dimension `dim` >= 1, on raw
// pointers to its block (u[0] the head). The interior-point iteration runs
// them over thousands of small cones (dimension 3 and 4 in the thesis'
// programs), so they are inline, allocate nothing and keep the scaling in
// flat arrays: w (dim entries) and eta. The Eigen-facing functions of
// `cone` below are these same kernels.
namespace soc {

inline double Dot(int n, const double* u, const double* v) {
  double r = 0.0;
  for (int i = 0; i < n; ++i) r += u[i] * v[i];
  return r;
}

// u^T J u with J = diag(1, -1, ..., -1), factored to avoid the cancellation
// of u0^2 - |u1|^2 near the cone's boundary.
inline double JNorm2(int dim, const double* u) {
  const double r = std::sqrt(Dot(dim - 1, u + 1, u + 1));
  return (u[0] - r) * (u[0] + r);
}

// W = eta [w0 w1^T; w1 I + w1 w1^T / (1 + w0)].
inline void MulW(int dim, const double* w, double eta, const double* v, double* out) {
  const double w1v1 = Dot(dim - 1, w + 1, v + 1);
  const double k = v[0] + w1v1 / (1.0 + w[0]);
  const double head = eta * (w[0] * v[0] + w1v1);
  for (int i = 1; i < dim; ++i) out[i] = eta * (v[i] + k * w[i]);
  out[0] = head;
}

// W^-1 = (1/eta) J Wbar J: the same form with w1 negated.
inline void MulWInv(int dim, const double* w, double eta, const double* v, double* out) {
  const double w1v1 = -Dot(dim - 1, w + 1, v + 1);
  const double k = v[0] + w1v1 / (1.0 + w[0]);
  const double head = (w[0] * v[0] + w1v1) / eta;
  for (int i = 1; i < dim; ++i) out[i] = (v[i] - k * w[i]) / eta;
  out[0] = head;
}

// Nesterov-Todd point of the Lorentz cone at strictly interior s, z
// (Vandenberghe's notes on CVXOPT; the construction of ECOS):
// s_bar = s / |s|_J, z_bar = z / |z|_J, w = (s_bar + J z_bar) / (2 gamma),
// and lambda = W z.
inline void Scaling(int dim, const double* s, const double* z, double* w, double* eta, double* lambda) {
  const double s_norm = std::sqrt(std::max(JNorm2(dim, s), 1e-300));
  const double z_norm = std::sqrt(std::max(JNorm2(dim, z), 1e-300));
  const double sz = Dot(dim, s, z) / (s_norm * z_norm);
  const double gamma = std::sqrt(std::max(0.5 * (1.0 + sz), 1e-300));
  double w1_sq = 0.0;
  for (int i = 1; i < dim; ++i) {
    w[i] = (s[i] / s_norm - z[i] / z_norm) / (2 * gamma);
    w1_sq += w[i] * w[i];
  }
  // w0 from w0^2 - |w1|^2 = 1 (exact in theory, robust against rounding).
  w[0] = std::sqrt(1.0 + w1_sq);
  *eta = std::sqrt(s_norm / z_norm);
  MulW(dim, w, *eta, z, lambda);
}

// Entry (r, a) of W^2 = eta^2 (2 w w^T - J).
inline double WSquaredEntry(const double* w, double eta, int r, int a) {
  const double j = r != a ? 0.0 : (a == 0 ? -1.0 : 1.0);
  return eta * eta * (2.0 * w[r] * w[a] + j);
}

// u o v = (u^T v, u0 v1 + v0 u1).
inline void JordanProduct(int dim, const double* u, const double* v, double* out) {
  const double uv = Dot(dim, u, v);
  for (int i = 1; i < dim; ++i) out[i] = u[0] * v[i] + v[0] * u[i];
  out[0] = uv;
}

// Arw(u) x = v: x0 = (u0 v0 - u1.v1) / (u0^2 - |u1|^2), x1 = (v1 - x0 u1) / u0.
inline void JordanDivide(int dim, const double* u, const double* v, double* out) {
  const double rho = JNorm2(dim, u);
  const double x0 = (u[0] * v[0] - Dot(dim - 1, u + 1, v + 1)) / rho;
  for (int i = 1; i < dim; ++i) out[i] = (v[i] - x0 * u[i]) / u[0];
  out[0] = x0;
}

// Largest alpha <= cap with u + alpha d in the cone, for u in its interior.
inline double MaxStep(int dim, const double* u, const double* d, double cap) {
  // When u + cap d is inside, so is the whole segment (the cone is convex):
  // no root is needed, and most cones of an interior-point step end here.
  if (cap < std::numeric_limits<double>::infinity()) {
    const double v0 = u[0] + cap * d[0];
    double v1_sq = 0.0;
    for (int i = 1; i < dim; ++i) v1_sq += (u[i] + cap * d[i]) * (u[i] + cap * d[i]);
    if (v0 > 0 && v1_sq < v0 * v0) return cap;
  }
  double alpha = cap;
  // Boundary: (u0 + a d0)^2 = |u1 + a d1|^2 with u0 + a d0 >= 0, i.e. the
  // first positive root of A a^2 + 2 B a + C.
  if (d[0] < 0) alpha = std::min(alpha, -u[0] / d[0]);
  const double a = JNorm2(dim, d);
  const double b = u[0] * d[0] - Dot(dim - 1, u + 1, d + 1);
  const double cc = std::max(JNorm2(dim, u), 0.0);
  const double disc = b * b - a * cc;
  double root = std::numeric_limits<double>::infinity();
  // A direction on the cone's boundary (A = 0 up to rounding, relative to
  // |d|^2: an absolute test would take every tiny direction for one and
  // halve the step to the root of 2 B a + C).
  if (std::abs(a) <= 1e-12 * Dot(dim, d, d)) {
    if (b < 0) root = -cc / (2 * b);
  } else if (a < 0) {
    // One positive root (the roots' product C / A is negative).
    const double sq = std::sqrt(std::max(disc, 0.0));
    root = b >= 0 ? -(b + sq) / a : cc / (sq - b);
  } else if (b < 0 && disc >= 0) {
    // Two positive roots; the smaller, in the stable form.
    root = cc / (std::sqrt(disc) - b);
  }
  return std::min(alpha, root);
}

}  // namespace soc

// Operations on one cone's block of a vector. `u`, `v` are that block.
namespace cone {

// Degree (barrier parameter contribution): n for the orthant, 1 for an SOC,
// 0 for the zero cone.
int Degree(const Cone& c);

// Largest t with u - t e in the cone ("minimum eigenvalue").
double MinEigen(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& u);
// u + alpha e.
void AddIdentity(const Cone& c, Eigen::Ref<Eigen::VectorXd> u, double alpha);

// NT scaling of strictly interior s, z.
void ComputeScaling(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& s,
                    const Eigen::Ref<const Eigen::VectorXd>& z, NtScaling* w);
// out = W v, out = W^-1 v.
void MulW(const Cone& c, const NtScaling& w, const Eigen::Ref<const Eigen::VectorXd>& v,
          Eigen::Ref<Eigen::VectorXd> out);
void MulWInv(const Cone& c, const NtScaling& w, const Eigen::Ref<const Eigen::VectorXd>& v,
             Eigen::Ref<Eigen::VectorXd> out);
// W^2 as a dense block (small second-order cones; the orthant's W^2 is the
// diagonal w^2).
Eigen::MatrixXd WSquared(const Cone& c, const NtScaling& w);
// Entry (r, a) of W^2 of a second-order cone, eta^2 (2 w w^T - J), without
// forming the matrix.
inline double SocWSquaredEntry(const NtScaling& w, int r, int a) { return soc::WSquaredEntry(w.w.data(), w.eta, r, a); }

// Sparse form of a second-order cone's W^2 for large cones:
//   W^2 = eta^2 (D + u u^T - v v^T),  D = diag(d, 1, ..., 1),  v_0 = 0,
// chosen so that D - v v^T is positive definite. In the KKT matrix the block
// -W^2 becomes [-eta^2 D, eta u, eta v; eta u^T, +1, 0; eta v^T, 0, -1]
// (two extra rows), which keeps it sparse and quasi-definite.
struct SocExpansion {
  double eta2 = 1.0;
  double d = 1.0;
  Eigen::VectorXd u, v;
};
SocExpansion ExpandWSquared(const Cone& c, const NtScaling& w);
SocExpansion ExpandWSquared(int dim, const double* w, double eta);

// Jordan product u o v, and the solution x of u o x = v.
void JordanProduct(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& u,
                   const Eigen::Ref<const Eigen::VectorXd>& v, Eigen::Ref<Eigen::VectorXd> out);
void JordanDivide(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& u,
                  const Eigen::Ref<const Eigen::VectorXd>& v, Eigen::Ref<Eigen::VectorXd> out);

// Largest alpha (capped at `cap`) with u + alpha d in the cone, for u in its
// interior.
double MaxStep(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& u,
               const Eigen::Ref<const Eigen::VectorXd>& d, double cap);

// Whether u is in the cone (dual cone: the same; all three are self-dual
// except the zero cone, whose dual is the whole space), up to `tolerance`.
bool Contains(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& u, double tolerance);
bool DualContains(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& u, double tolerance);

}  // namespace cone
}  // namespace aloft::solver
