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
inline double SocWSquaredEntry(const NtScaling& w, int r, int a) {
  const double j = r != a ? 0.0 : (a == 0 ? -1.0 : 1.0);
  return w.eta * w.eta * (2.0 * w.w[r] * w.w[a] + j);
}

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
