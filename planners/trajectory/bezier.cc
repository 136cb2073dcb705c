#include "planners/trajectory/bezier.h"

#include <cmath>

namespace aloft {

namespace {

// Monomial coefficients in s = t/T from coefficients in t: a_k(s) = a_k(t) T^k.
Eigen::MatrixXd ToUnitParameter(const CoeffMatrix& coeffs, double duration_s) {
  Eigen::MatrixXd unit = coeffs;
  double scale = 1.0;
  for (Eigen::Index k = 0; k < coeffs.cols(); ++k) {
    unit.col(k) *= scale;
    scale *= duration_s;
  }
  return unit;
}

}  // namespace

PolynomialPiece ToPolynomial(const BezierPiece& bezier) {
  PolynomialPiece piece;
  piece.duration_s = bezier.duration_s;
  piece.coeffs = BernsteinToMonomial(bezier.control_points_m);
  double scale = 1.0;
  for (Eigen::Index k = 0; k < piece.coeffs.cols(); ++k) {
    piece.coeffs.col(k) /= scale;
    scale *= bezier.duration_s;
  }
  return piece;
}

BezierPiece ToBezier(const PolynomialPiece& piece) {
  BezierPiece bezier;
  bezier.duration_s = piece.duration_s;
  bezier.control_points_m = MonomialToBernstein(ToUnitParameter(piece.coeffs, piece.duration_s));
  return bezier;
}

PiecewisePolynomial ToPolynomial(const std::vector<BezierPiece>& pieces) {
  std::vector<PolynomialPiece> out;
  out.reserve(pieces.size());
  for (const auto& b : pieces) out.push_back(ToPolynomial(b));
  return PiecewisePolynomial(std::move(out));
}

std::vector<BezierPiece> ToBezier(const PiecewisePolynomial& trajectory) {
  std::vector<BezierPiece> out;
  out.reserve(trajectory.size());
  for (const auto& p : trajectory.pieces()) out.push_back(ToBezier(p));
  return out;
}

Eigen::MatrixXd DerivativeControlPoints(const PolynomialPiece& piece, int order) {
  return MonomialToBernstein(ToUnitParameter(piece.DerivativeCoeffs(order), piece.duration_s));
}

}  // namespace aloft
