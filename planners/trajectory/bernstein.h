// Bernstein basis tools: exact binomials, basis changes between monomial and
// Bernstein form on s in [0, 1], de Casteljau subdivision, and certified
// maxima of convex functions along a curve (the convex-hull property: a
// Bézier curve lies in the hull of its control points, so a convex function
// is bounded above by its largest value at a control point).
#pragma once

#include <functional>

#include <Eigen/Core>

namespace aloft {

// Highest polynomial degree the Bernstein tools accept: binomials up to
// C(50, 25) ~ 1.3e14 are exact in double (< 2^53).
inline constexpr int kMaxBernsteinDegree = 50;

// Binomial coefficient C(n, k), exact for n <= kMaxBernsteinDegree. Computed
// by Pascal's rule in double, so nothing overflows the way int factorials do.
double Binomial(int n, int k);

// Control points (columns) of the curve sum_k a_k s^k, s in [0, 1].
// `monomial` is dim x (n+1), lowest order first.
Eigen::MatrixXd MonomialToBernstein(const Eigen::MatrixXd& monomial);
// Its matrix for degree n: Bernstein coefficient i is sum_k M(i, k) a_k,
// M(i, k) = C(i, k) / C(n, k) for k <= i (for callers converting many
// polynomials of one degree).
Eigen::MatrixXd MonomialToBernsteinMatrix(int n);
// Inverse of MonomialToBernstein.
Eigen::MatrixXd BernsteinToMonomial(const Eigen::MatrixXd& control_points);

// Splits a Bézier curve at s = `at` into the control points of its two halves.
void DeCasteljauSplit(const Eigen::MatrixXd& control_points, double at, Eigen::MatrixXd* left,
                      Eigen::MatrixXd* right);

// The control points of a degree-n Bézier curve split into `pieces` equal
// parts, as combinations of its own: row p of the (pieces n + 1) x (n + 1)
// result weighs the original points into point p, the parts' points in
// order with each shared end once (part q's points are rows q n .. q n + n).
// The parts' hulls are tighter than the curve's, so a limit on them is a
// guarantee for the curve that gives less away (pieces = 1: the identity).
Eigen::MatrixXd SubdivisionMatrix(int n, int pieces);

// Certified maximum of a convex function f over the curve with the given
// control points: lower is attained on the curve, upper bounds every value,
// and upper - lower <= tolerance unless `max_splits` was reached first.
struct CertifiedMax {
  double lower = 0.0;
  double upper = 0.0;
  double s_at_lower = 0.0;  // curve parameter in [0, 1] where `lower` is attained
  // max_splits was reached with upper - lower above the tolerance: upper is
  // still an upper bound, only a looser one.
  bool capped = false;
};
CertifiedMax MaxOfConvexOnCurve(const Eigen::MatrixXd& control_points,
                                const std::function<double(const Eigen::VectorXd&)>& f,
                                double tolerance, int max_splits = 4000);

}  // namespace aloft
