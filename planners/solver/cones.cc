#include "planners/solver/cones.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace aloft::solver::cone {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

}  // namespace

int Degree(const Cone& c) {
  switch (c.type) {
    case ConeType::kZero: return 0;
    case ConeType::kNonnegative: return c.dim;
    case ConeType::kSecondOrder: return 1;
  }
  return 0;
}

double MinEigen(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& u) {
  switch (c.type) {
    case ConeType::kZero: return kInf;
    case ConeType::kNonnegative: return c.dim > 0 ? u.minCoeff() : kInf;
    case ConeType::kSecondOrder: return u[0] - u.tail(c.dim - 1).norm();
  }
  return kInf;
}

void AddIdentity(const Cone& c, Eigen::Ref<Eigen::VectorXd> u, double alpha) {
  switch (c.type) {
    case ConeType::kZero: return;
    case ConeType::kNonnegative: u.array() += alpha; return;
    case ConeType::kSecondOrder: u[0] += alpha; return;
  }
}

void ComputeScaling(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& s,
                    const Eigen::Ref<const Eigen::VectorXd>& z, NtScaling* w) {
  switch (c.type) {
    case ConeType::kZero:
      w->w.resize(0);
      w->lambda.resize(0);
      return;
    case ConeType::kNonnegative:
      w->w = (s.array() / z.array()).sqrt();
      w->lambda = (s.array() * z.array()).sqrt();
      return;
    case ConeType::kSecondOrder:
      w->w.resize(c.dim);
      w->lambda.resize(c.dim);
      soc::Scaling(c.dim, s.data(), z.data(), w->w.data(), &w->eta, w->lambda.data());
      return;
  }
}

void MulW(const Cone& c, const NtScaling& w, const Eigen::Ref<const Eigen::VectorXd>& v,
          Eigen::Ref<Eigen::VectorXd> out) {
  switch (c.type) {
    case ConeType::kZero: out.setZero(); return;
    case ConeType::kNonnegative: out = w.w.cwiseProduct(v); return;
    case ConeType::kSecondOrder: soc::MulW(c.dim, w.w.data(), w.eta, v.data(), out.data()); return;
  }
}

void MulWInv(const Cone& c, const NtScaling& w, const Eigen::Ref<const Eigen::VectorXd>& v,
             Eigen::Ref<Eigen::VectorXd> out) {
  switch (c.type) {
    case ConeType::kZero: out.setZero(); return;
    case ConeType::kNonnegative: out = v.cwiseQuotient(w.w); return;
    case ConeType::kSecondOrder: soc::MulWInv(c.dim, w.w.data(), w.eta, v.data(), out.data()); return;
  }
}

Eigen::MatrixXd WSquared(const Cone& c, const NtScaling& w) {
  switch (c.type) {
    case ConeType::kZero: return Eigen::MatrixXd::Zero(c.dim, c.dim);
    case ConeType::kNonnegative: return w.w.cwiseAbs2().asDiagonal();
    case ConeType::kSecondOrder: {
      Eigen::MatrixXd m(c.dim, c.dim);
      for (int a = 0; a < c.dim; ++a) {
        for (int r = 0; r < c.dim; ++r) m(r, a) = SocWSquaredEntry(w, r, a);
      }
      return m;
    }
  }
  return {};
}

SocExpansion ExpandWSquared(const Cone& c, const NtScaling& w) { return ExpandWSquared(c.dim, w.w.data(), w.eta); }

SocExpansion ExpandWSquared(int dim, const double* w_data, double eta) {
  SocExpansion e;
  e.eta2 = eta * eta;
  const Eigen::Map<const Eigen::VectorXd> w(w_data, dim);
  const double w0 = w[0];
  const auto w1 = w.tail(dim - 1);
  const double rho = w1.norm();
  // 2 w w^T - J = D + u u^T - v v^T with t = 2 w0^2 - 1 = (0,0) entry.
  const double t = 2.0 * w0 * w0 - 1.0;
  e.d = 0.5 / t;  // d < 1 / t keeps v1^2 < 1, i.e. D - v v^T > 0
  const double u0 = std::sqrt(t - e.d);
  const double u1 = 2.0 * w0 * rho / u0;
  // v1^2 = u1^2 - 2 rho^2, in a form free of cancellation.
  const double v1 = std::sqrt(2.0 * rho * rho * (1.0 + e.d) / (t - e.d));
  e.u = Eigen::VectorXd::Zero(dim);
  e.v = Eigen::VectorXd::Zero(dim);
  e.u[0] = u0;
  if (rho > 0) {
    e.u.tail(dim - 1) = (u1 / rho) * w1;
    e.v.tail(dim - 1) = (v1 / rho) * w1;
  }
  return e;
}

void JordanProduct(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& u,
                   const Eigen::Ref<const Eigen::VectorXd>& v, Eigen::Ref<Eigen::VectorXd> out) {
  switch (c.type) {
    case ConeType::kZero: out.setZero(); return;
    case ConeType::kNonnegative: out = u.cwiseProduct(v); return;
    case ConeType::kSecondOrder: soc::JordanProduct(c.dim, u.data(), v.data(), out.data()); return;
  }
}

void JordanDivide(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& u,
                  const Eigen::Ref<const Eigen::VectorXd>& v, Eigen::Ref<Eigen::VectorXd> out) {
  switch (c.type) {
    case ConeType::kZero: out.setZero(); return;
    case ConeType::kNonnegative: out = v.cwiseQuotient(u); return;
    case ConeType::kSecondOrder: soc::JordanDivide(c.dim, u.data(), v.data(), out.data()); return;
  }
}

double MaxStep(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& u,
               const Eigen::Ref<const Eigen::VectorXd>& d, double cap) {
  double alpha = cap;
  switch (c.type) {
    case ConeType::kZero: return cap;
    case ConeType::kNonnegative:
      for (int i = 0; i < c.dim; ++i) {
        if (d[i] < 0) alpha = std::min(alpha, -u[i] / d[i]);
      }
      return alpha;
    case ConeType::kSecondOrder: return soc::MaxStep(c.dim, u.data(), d.data(), cap);
  }
  return alpha;
}

bool Contains(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& u, double tolerance) {
  switch (c.type) {
    case ConeType::kZero: return u.cwiseAbs().maxCoeff() <= tolerance;
    case ConeType::kNonnegative: return c.dim == 0 || u.minCoeff() >= -tolerance;
    case ConeType::kSecondOrder: return u.tail(c.dim - 1).norm() <= u[0] + tolerance;
  }
  return false;
}

bool DualContains(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& u, double tolerance) {
  return c.type == ConeType::kZero ? true : Contains(c, u, tolerance);
}

}  // namespace aloft::solver::cone
