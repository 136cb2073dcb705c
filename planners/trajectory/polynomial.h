// Piecewise polynomial trajectories in R^3, the universal form of aloft:
// each piece is a polynomial per axis in local time t in [0, duration_s],
// monomial coefficients lowest order first.
#pragma once

#include <cstddef>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "absl/status/status.h"
#include "planners/common/types.h"

namespace aloft {

// Coefficients of one piece: row = axis (x, y, z), column k = coefficient of t^k.
using CoeffMatrix = Eigen::Matrix<double, 3, Eigen::Dynamic>;

struct PolynomialPiece {
  double duration_s = 0.0;
  CoeffMatrix coeffs;  // 3 x (degree + 1)

  int degree() const { return static_cast<int>(coeffs.cols()) - 1; }
  // Derivative `order` (0 = position) at local time t.
  Vec3 Evaluate(double t_s, int order = 0) const;
  // Coefficients of the `order`-th derivative (3 x max(1, n+1-order)).
  CoeffMatrix DerivativeCoeffs(int order) const;
};

class PiecewisePolynomial {
 public:
  PiecewisePolynomial() = default;
  explicit PiecewisePolynomial(std::vector<PolynomialPiece> pieces) : pieces_(std::move(pieces)) {}

  // OK when there is at least one piece, every duration is finite and
  // positive, every coefficient finite and every piece non-empty.
  absl::Status Validate() const;

  const std::vector<PolynomialPiece>& pieces() const { return pieces_; }
  std::vector<PolynomialPiece>& mutable_pieces() { return pieces_; }
  std::size_t size() const { return pieces_.size(); }
  bool empty() const { return pieces_.empty(); }

  double Duration() const;
  // Piece index and local time for a global time, clamped to [0, Duration()].
  std::pair<std::size_t, double> Locate(double t_s) const;
  // Derivative `order` at global time t (clamped to the trajectory's span).
  Vec3 Evaluate(double t_s, int order = 0) const;
  // Position, velocity, acceleration and jerk at global time t (clamped).
  State StateAt(double t_s) const;

  // Arc length (composite Gauss-Legendre, relative error ~1e-10 for smooth pieces).
  double ArcLength() const;
  // Exact integral of ||d^order p / dt^order||^2 over the trajectory.
  double DerivativeEnergy(int order) const;
  double JerkEnergy() const { return DerivativeEnergy(3); }

  // The trajectory on [t0_s, t1_s] (clamped to [0, Duration()]) as one of
  // its own, starting at time 0: the pieces it overlaps, cut and with
  // their polynomials shifted exactly (Taylor shift). Overlaps shorter than
  // min_piece_s are left out; empty when nothing is left.
  PiecewisePolynomial Segment(double t0_s, double t1_s, double min_piece_s = 1e-9) const;

 private:
  std::vector<PolynomialPiece> pieces_;
};

// Coefficients of the `order`-th derivative of a scalar polynomial given by
// `c` (lowest order first).
Eigen::VectorXd DerivativeOf(const Eigen::VectorXd& c, int order);

}  // namespace aloft
