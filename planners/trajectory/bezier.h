// Piecewise Bézier trajectories of any order up to kMaxBernsteinDegree, with
// exact conversion to and from the monomial (universal) form.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "planners/trajectory/bernstein.h"
#include "planners/trajectory/polynomial.h"

namespace aloft {

struct BezierPiece {
  double duration_s = 0.0;
  // 3 x (order + 1) control points in metres. The curve is
  // p(t) = sum_i c_i B_{i,n}(t / duration_s), t in [0, duration_s].
  Eigen::Matrix<double, 3, Eigen::Dynamic> control_points_m;

  int order() const { return static_cast<int>(control_points_m.cols()) - 1; }
};

// Exact in exact arithmetic: a_k(t) = a_k(s) / T^k with the Bernstein-to-
// monomial change of basis on s = t / T.
PolynomialPiece ToPolynomial(const BezierPiece& bezier);
BezierPiece ToBezier(const PolynomialPiece& piece);

PiecewisePolynomial ToPolynomial(const std::vector<BezierPiece>& pieces);
std::vector<BezierPiece> ToBezier(const PiecewisePolynomial& trajectory);

// Control points, on s = t / T in [0, 1], of the `order`-th time derivative of
// a piece (3 x max(1, n+1-order)): the hodograph used to bound velocity,
// acceleration and jerk.
Eigen::MatrixXd DerivativeControlPoints(const PolynomialPiece& piece, int order);

}  // namespace aloft
