#include "planners/trajectory/polynomial.h"

#include <algorithm>
#include <array>
#include <cmath>

#include "absl/strings/str_format.h"

namespace aloft {

Eigen::VectorXd DerivativeOf(const Eigen::VectorXd& c, int order) {
  const int n = static_cast<int>(c.size());
  if (order >= n) return Eigen::VectorXd::Zero(1);
  Eigen::VectorXd d(n - order);
  for (int k = order; k < n; ++k) {
    double falling = 1.0;  // k! / (k - order)!
    for (int j = 0; j < order; ++j) falling *= static_cast<double>(k - j);
    d[k - order] = falling * c[k];
  }
  return d;
}

CoeffMatrix PolynomialPiece::DerivativeCoeffs(int order) const {
  const int n = static_cast<int>(coeffs.cols());
  const int m = std::max(1, n - order);
  CoeffMatrix d = CoeffMatrix::Zero(3, m);
  for (int axis = 0; axis < 3; ++axis) {
    d.row(axis) = DerivativeOf(coeffs.row(axis).transpose(), order).transpose();
  }
  return d;
}

Vec3 PolynomialPiece::Evaluate(double t_s, int order) const {
  const int n = static_cast<int>(coeffs.cols());
  Vec3 value = Vec3::Zero();
  // Horner on the derivative's coefficients, computed on the fly.
  for (int k = n - 1; k >= order; --k) {
    double falling = 1.0;
    for (int j = 0; j < order; ++j) falling *= static_cast<double>(k - j);
    value = value * t_s + falling * coeffs.col(k);
  }
  return value;
}

absl::Status PiecewisePolynomial::Validate() const {
  if (pieces_.empty()) return absl::InvalidArgumentError("trajectory has no pieces");
  for (std::size_t i = 0; i < pieces_.size(); ++i) {
    const auto& p = pieces_[i];
    if (!(std::isfinite(p.duration_s) && p.duration_s > 0)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "piece %d: duration_s must be finite and > 0, got %g", i, p.duration_s));
    }
    if (p.coeffs.cols() == 0) {
      return absl::InvalidArgumentError(absl::StrFormat("piece %d has no coefficients", i));
    }
    if (!p.coeffs.allFinite()) {
      return absl::InvalidArgumentError(absl::StrFormat("piece %d has non-finite coefficients", i));
    }
  }
  return absl::OkStatus();
}

PiecewisePolynomial PiecewisePolynomial::Segment(double t0_s, double t1_s, double min_piece_s) const {
  const double total = Duration();
  t0_s = std::clamp(t0_s, 0.0, total);
  t1_s = std::clamp(t1_s, 0.0, total);
  std::vector<PolynomialPiece> out;
  double start = 0.0;
  for (const PolynomialPiece& p : pieces_) {
    const double end = start + p.duration_s;
    const double a = std::max(start, t0_s), b = std::min(end, t1_s);
    if (b - a >= min_piece_s) {
      PolynomialPiece cut;
      cut.duration_s = b - a;
      cut.coeffs = p.coeffs;
      // p(tau + u) in powers of u: repeated synthetic division by (t - tau).
      const double tau = a - start;
      const Eigen::Index n = cut.coeffs.cols();
      for (Eigen::Index i = 0; i + 1 < n; ++i) {
        for (Eigen::Index j = n - 2; j >= i; --j) cut.coeffs.col(j) += tau * cut.coeffs.col(j + 1);
      }
      out.push_back(std::move(cut));
    }
    start = end;
  }
  return PiecewisePolynomial(std::move(out));
}

State PiecewisePolynomial::StateAt(double t_s) const {
  State s;
  s.position_m = Evaluate(t_s);
  s.velocity_mps = Evaluate(t_s, 1);
  s.acceleration_mps2 = Evaluate(t_s, 2);
  s.jerk_mps3 = Evaluate(t_s, 3);
  return s;
}

double PiecewisePolynomial::Duration() const {
  double total = 0.0;
  for (const auto& p : pieces_) total += p.duration_s;
  return total;
}

std::pair<std::size_t, double> PiecewisePolynomial::Locate(double t_s) const {
  if (pieces_.empty()) return {0, 0.0};
  double t = std::max(0.0, t_s);
  for (std::size_t i = 0; i < pieces_.size(); ++i) {
    if (t <= pieces_[i].duration_s || i + 1 == pieces_.size()) {
      return {i, std::min(t, pieces_[i].duration_s)};
    }
    t -= pieces_[i].duration_s;
  }
  return {pieces_.size() - 1, pieces_.back().duration_s};
}

Vec3 PiecewisePolynomial::Evaluate(double t_s, int order) const {
  if (pieces_.empty()) return Vec3::Zero();
  const auto [i, t] = Locate(t_s);
  return pieces_[i].Evaluate(t, order);
}

double PiecewisePolynomial::ArcLength() const {
  // 5-point Gauss-Legendre nodes and weights on [-1, 1].
  constexpr std::array<double, 5> kNode = {0.0, -0.5384693101056831, 0.5384693101056831,
                                           -0.9061798459386640, 0.9061798459386640};
  constexpr std::array<double, 5> kWeight = {0.5688888888888889, 0.4786286704993665,
                                             0.4786286704993665, 0.2369268850561891,
                                             0.2369268850561891};
  constexpr int kSubintervals = 16;
  double length = 0.0;
  for (const auto& p : pieces_) {
    const double h = p.duration_s / kSubintervals;
    for (int s = 0; s < kSubintervals; ++s) {
      const double mid = (s + 0.5) * h;
      for (std::size_t q = 0; q < kNode.size(); ++q) {
        length += 0.5 * h * kWeight[q] * p.Evaluate(mid + 0.5 * h * kNode[q], 1).norm();
      }
    }
  }
  return length;
}

double PiecewisePolynomial::DerivativeEnergy(int order) const {
  double energy = 0.0;
  for (const auto& p : pieces_) {
    const CoeffMatrix d = p.DerivativeCoeffs(order);
    const int m = static_cast<int>(d.cols());
    // int_0^T (sum_a d_a t^a)(sum_b d_b t^b) dt = sum_ab d_a d_b T^(a+b+1)/(a+b+1)
    for (int a = 0; a < m; ++a) {
      for (int b = 0; b < m; ++b) {
        const double e = static_cast<double>(a + b + 1);
        energy += d.col(a).dot(d.col(b)) * std::pow(p.duration_s, e) / e;
      }
    }
  }
  return energy;
}

}  // namespace aloft
