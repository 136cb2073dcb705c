#include "planners/solver/cones.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace aloft::solver::cone {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// u^T J u with J = diag(1, -1, ..., -1), factored to avoid the cancellation
// of u0^2 - |u1|^2 near the cone's boundary.
double JNorm2(const Eigen::Ref<const Eigen::VectorXd>& u) {
  const double r = u.tail(u.size() - 1).norm();
  return (u[0] - r) * (u[0] + r);
}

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
    case ConeType::kSecondOrder: {
      // Nesterov-Todd point of the Lorentz cone (Vandenberghe's notes on
      // CVXOPT; the same construction as ECOS), without temporaries:
      // s_bar = s / |s|_J, z_bar = z / |z|_J, w = (s_bar + J z_bar) / (2 gamma).
      const double s_norm = std::sqrt(std::max(JNorm2(s), 1e-300));
      const double z_norm = std::sqrt(std::max(JNorm2(z), 1e-300));
      const double sz = s.dot(z) / (s_norm * z_norm);
      const double gamma = std::sqrt(std::max(0.5 * (1.0 + sz), 1e-300));
      w->w.resize(c.dim);
      w->w.tail(c.dim - 1) = (s.tail(c.dim - 1) / s_norm - z.tail(c.dim - 1) / z_norm) / (2 * gamma);
      // w0 from w0^2 - |w1|^2 = 1 (exact in theory, robust against rounding).
      w->w[0] = std::sqrt(1.0 + w->w.tail(c.dim - 1).squaredNorm());
      w->eta = std::sqrt(s_norm / z_norm);
      w->lambda.resize(c.dim);
      MulW(c, *w, z, w->lambda);
      return;
    }
  }
}

void MulW(const Cone& c, const NtScaling& w, const Eigen::Ref<const Eigen::VectorXd>& v,
          Eigen::Ref<Eigen::VectorXd> out) {
  switch (c.type) {
    case ConeType::kZero: out.setZero(); return;
    case ConeType::kNonnegative: out = w.w.cwiseProduct(v); return;
    case ConeType::kSecondOrder: {
      const double w0 = w.w[0];
      const auto w1 = w.w.tail(c.dim - 1);
      const auto v1 = v.tail(c.dim - 1);
      const double w1v1 = w1.dot(v1);
      const double v0 = v[0];
      out[0] = w.eta * (w0 * v0 + w1v1);
      out.tail(c.dim - 1) = w.eta * (v1 + (v0 + w1v1 / (1.0 + w0)) * w1);
      return;
    }
  }
}

void MulWInv(const Cone& c, const NtScaling& w, const Eigen::Ref<const Eigen::VectorXd>& v,
             Eigen::Ref<Eigen::VectorXd> out) {
  switch (c.type) {
    case ConeType::kZero: out.setZero(); return;
    case ConeType::kNonnegative: out = v.cwiseQuotient(w.w); return;
    case ConeType::kSecondOrder: {
      // W^-1 = (1/eta) J Wbar J: the same form with w1 negated.
      const double w0 = w.w[0];
      const auto w1 = w.w.tail(c.dim - 1);
      const auto v1 = v.tail(c.dim - 1);
      const double w1v1 = -w1.dot(v1);
      const double v0 = v[0];
      out[0] = (w0 * v0 + w1v1) / w.eta;
      out.tail(c.dim - 1) = (v1 - (v0 + w1v1 / (1.0 + w0)) * w1) / w.eta;
      return;
    }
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

SocExpansion ExpandWSquared(const Cone& c, const NtScaling& w) {
  SocExpansion e;
  e.eta2 = w.eta * w.eta;
  const double w0 = w.w[0];
  const auto w1 = w.w.tail(c.dim - 1);
  const double rho = w1.norm();
  // 2 w w^T - J = D + u u^T - v v^T with t = 2 w0^2 - 1 = (0,0) entry.
  const double t = 2.0 * w0 * w0 - 1.0;
  e.d = 0.5 / t;  // d < 1 / t keeps v1^2 < 1, i.e. D - v v^T > 0
  const double u0 = std::sqrt(t - e.d);
  const double u1 = 2.0 * w0 * rho / u0;
  // v1^2 = u1^2 - 2 rho^2, in a form free of cancellation.
  const double v1 = std::sqrt(2.0 * rho * rho * (1.0 + e.d) / (t - e.d));
  e.u = Eigen::VectorXd::Zero(c.dim);
  e.v = Eigen::VectorXd::Zero(c.dim);
  e.u[0] = u0;
  if (rho > 0) {
    e.u.tail(c.dim - 1) = (u1 / rho) * w1;
    e.v.tail(c.dim - 1) = (v1 / rho) * w1;
  }
  return e;
}

void JordanProduct(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& u,
                   const Eigen::Ref<const Eigen::VectorXd>& v, Eigen::Ref<Eigen::VectorXd> out) {
  switch (c.type) {
    case ConeType::kZero: out.setZero(); return;
    case ConeType::kNonnegative: out = u.cwiseProduct(v); return;
    case ConeType::kSecondOrder: {
      const double uv = u.dot(v);
      out.tail(c.dim - 1) = u[0] * v.tail(c.dim - 1) + v[0] * u.tail(c.dim - 1);
      out[0] = uv;
      return;
    }
  }
}

void JordanDivide(const Cone& c, const Eigen::Ref<const Eigen::VectorXd>& u,
                  const Eigen::Ref<const Eigen::VectorXd>& v, Eigen::Ref<Eigen::VectorXd> out) {
  switch (c.type) {
    case ConeType::kZero: out.setZero(); return;
    case ConeType::kNonnegative: out = v.cwiseQuotient(u); return;
    case ConeType::kSecondOrder: {
      // Arw(u) x = v: x0 = (u0 v0 - u1.v1) / (u0^2 - |u1|^2), x1 = (v1 - x0 u1) / u0.
      const double rho = JNorm2(u);
      const double x0 = (u[0] * v[0] - u.tail(c.dim - 1).dot(v.tail(c.dim - 1))) / rho;
      out.tail(c.dim - 1) = (v.tail(c.dim - 1) - x0 * u.tail(c.dim - 1)) / u[0];
      out[0] = x0;
      return;
    }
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
    case ConeType::kSecondOrder: {
      // Boundary: (u0 + a d0)^2 = |u1 + a d1|^2 with u0 + a d0 >= 0, i.e. the
      // first positive root of A a^2 + 2 B a + C.
      if (d[0] < 0) alpha = std::min(alpha, -u[0] / d[0]);
      const double a = JNorm2(d);
      const double b = u[0] * d[0] - u.tail(c.dim - 1).dot(d.tail(c.dim - 1));
      const double cc = std::max(JNorm2(u), 0.0);
      const double disc = b * b - a * cc;
      double root = kInf;
      // A direction on the cone's boundary (A = 0 up to rounding, relative to
      // |d|^2: an absolute test would take every tiny direction for one and
      // halve the step to the root of 2 B a + C).
      if (std::abs(a) <= 1e-12 * d.squaredNorm()) {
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
