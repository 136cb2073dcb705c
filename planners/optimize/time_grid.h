// The grid that both time-optimal methods (time_optimal.h) re-time a curve
// on, and what they share: the validated request (cells per piece, exact
// boundary speeds), the cell bounds that certify the limits over each whole
// cell, and the composition of a speed profile into the exact trajectory.
// Internal to planners/optimize.
#pragma once

#include <limits>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "planners/common/types.h"
#include "planners/optimize/time_optimal.h"
#include "planners/trajectory/polynomial.h"

namespace aloft::time_grid {

constexpr double kInf = std::numeric_limits<double>::infinity();

// f'(s), f''(s) of a piece on s in [0, 1]: f(s) = p(T s).
struct CurveSample {
  Vec3 d1, d2;
};
CurveSample Sample(const PolynomialPiece& p, double s);

// Over one cell [s0, s0 + ds] of a piece, with sigma in [0, 1] and
// b(s) = b_k + 2 a_k (s - s0), the acceleration is
//   A(sigma) = f'(s) a_k + f''(s) b(s) = g_a(sigma) a_k + g_b(sigma) b_k,
//   g_a = f' + 2 ds sigma f'',  g_b = f'',
// and the squared speed |f'(s)|^2 b(s). The limits are certified over the
// whole cell, not only at the grid points, by two bounds:
//  - speed: |f'|^2 b <= M max(b_k, b_k+1), M the largest Bernstein
//    coefficient of |f'|^2 on the cell (convex hull), since b is linear;
//  - acceleration: A deviates from the chord between its end values by at
//    most sigma (1 - sigma) / 2 max |A''| <= (alpha |a_k| + beta b_k) / 8
//    (Green's function of the second derivative; b_k >= 0), with alpha and
//    beta the largest Bernstein coefficients of |g_a''| and |g_b''|, so
//    |A(0)|, |A(1)| <= a_max - (alpha |a_k| + beta b_k) / 8 bounds the cell.
// The tightening is O(ds^2) of the curve's higher derivatives; the thesis
// constrains the grid points only, and lets the limits be exceeded between
// them.
struct CellBounds {
  Eigen::Matrix<double, 3, 2> a_ends, b_ends;  // g_a, g_b at sigma = 0 and 1
  // Bounds on |g_a''|, |g_b''|: per axis, and of the Euclidean norm.
  Vec3 alpha_axis = Vec3::Zero(), beta_axis = Vec3::Zero();
  double alpha_norm = 0.0, beta_norm = 0.0;
  // Bounds on |f'|^2 over the cell: per axis, and of the Euclidean norm.
  Vec3 speed2_axis = Vec3::Zero();
  double speed2_norm = 0.0;
};

// CellBounds of every cell of one piece. The piece's derivative
// polynomials, the monomial-to-Bernstein transforms (lower triangular) and
// the Bernstein product weights are shared by its cells, and the work
// space is the object's, so a cell costs a few hundred flops and no
// allocation: |f'|^2's Bernstein coefficients come from f''s by the product
// rule of Bernstein bases, not from the squared polynomial's monomials.
class CellBounder {
 public:
  explicit CellBounder(const PolynomialPiece& p);
  CellBounds Of(double s0, double ds);

 private:
  // Lower-triangular monomial-to-Bernstein transform of n coefficients,
  // row-major: b_i = sum_{k<=i} C(i,k) / C(n-1,k) a_k.
  static std::vector<double> ToBernstein(int n);
  // out[i] = sum_{k<=i} m(i, k) in[k], i < n.
  static void Transform(const std::vector<double>& m, int n, const double* in, double* out);

  double T_;
  CoeffMatrix d1_, d2_;  // p', p'' (monomials in t)
  std::vector<double> d1_rows_, d2_rows_;  // the same, per axis contiguous (CoefficientRows)
  int n1_ = 0, n2_ = 0, na_ = 0;  // coefficients of f', f'', g_a (in sigma)
  int na2_ = 0, nb2_ = 0;         // of g_a'', g_b'' (0: identically zero)
  std::vector<double> to_b1_, to_ba_, to_bb_;
  std::vector<double> product_;  // C(d,i) C(d,j) / C(2d,i+j), d = n1 - 1, row-major
  // Work space: per axis, n coefficients each.
  std::vector<double> f1_, f2_, ga_, sec_, bern_a_, bern_b_, bern1_, speed2_;
};

// R = [r11 r12; 0 r22] with [g_a g_b] = Q R, Q orthonormal (3x2): for all
// y, |g_a y_0 + g_b y_1| = |R y|. Gram-Schmidt on two columns; r11 = 0
// where the tangent vanishes (then r12 = 0 and r22 = |g_b|).
struct PlaneTriangle {
  double r11 = 0.0, r12 = 0.0, r22 = 0.0;
};
PlaneTriangle Triangle(const Vec3& ga, const Vec3& gb);

// r(t) = p(alpha + beta t + gamma t^2), coefficients lowest first, r of
// size 2 deg(p) + 1, or deg(p) + 1 when gamma = 0 (a linear map). Horner in
// place: r <- r u + p_j, where multiplying by u = alpha + beta t + gamma t^2
// runs from the highest coefficient down so that each r_k is read before
// it is overwritten.
// A coefficient matrix's rows (axes), one after the other: what ComposeRaw
// reads.
std::vector<double> CoefficientRows(const CoeffMatrix& coeffs);

// On contiguous arrays: p of n + 1 coefficients, r of 2 n + 1 (gamma != 0)
// or n + 1, written entirely.
void ComposeRaw(const double* p, int n, double alpha, double beta, double gamma, double* r);

template <typename In, typename Out>
void ComposeInto(const In& p, double alpha, double beta, double gamma, Out&& r) {
  constexpr int kMax = 64;
  const int n = static_cast<int>(p.size()) - 1;
  double in[kMax] = {}, out[2 * kMax];
  for (int i = 0; i <= n; ++i) in[i] = p[i];
  ComposeRaw(in, n, alpha, beta, gamma, out);
  const int size = static_cast<int>(r.size());
  for (int i = 0; i < size; ++i) r[i] = i <= (gamma != 0 ? 2 * n : n) ? out[i] : 0.0;
}

// A validated request on its grid.
struct Grid {
  int cells_per_piece = 0;  // K
  double ds = 0.0;          // 1 / K
  bool norm = true;         // norm limits (else per axis)
  // b = sdot^2 fixed by the boundary velocities (eq. 6.47-6.48), or -1
  // where it is free (the curve is at rest there, and so is the velocity).
  double b_start = -1.0, b_goal = -1.0;
};
// INVALID_ARGUMENT for an invalid curve, limits or boundary conditions
// (velocities off the tangent or over the limits), and a grid outside
// [1, 10000] cells per piece.
absl::StatusOr<Grid> MakeGrid(const PiecewisePolynomial& curve, const TimeOptimalOptions& options);

// The re-timed trajectory of a profile given by b at every grid point
// (b[i][k]: piece i, point k = 0..K; b[i][K] and b[i + 1][0] at the same
// speed): sdot from b, cell times by constant sddot (exact: the mean speed
// of a cell is the mean of its end speeds), and p(T (s0 + sdot0 t + sddot
// t^2 / 2)) per cell. Fills result's profile, total time and trajectory
// and sets solved; a cell at rest at both ends leaves solved false with a
// message, and a stop condition that fires does too (status kStopped).
void ComposeProfile(const PiecewisePolynomial& curve, const Grid& grid, const StopCondition& stop,
                    const std::vector<Eigen::VectorXd>& b, TimeOptimalResult* result);

// For the tests: the objective of the reachability method's barrier
// polish (time plus mu times the log barrier of every limit) over grid
// points [lo, hi] of a profile x (b at every grid point) of a curve's grid,
// with its gradient and tridiagonal Hessian there; inside = false outside
// the limits' interior.
struct BarrierProbe {
  bool inside = false;
  double value = 0.0;
  std::vector<double> gradient, diagonal, super_diagonal;  // over [lo, hi]
};
BarrierProbe ProbeReachabilityBarrier(const PiecewisePolynomial& curve, const Grid& grid,
                                      const TimeOptimalOptions& options, const std::vector<double>& x, int lo, int hi,
                                      double mu);

// The two methods (OptimizeTime's dispatch), on a grid MakeGrid made of
// the same curve and options.
absl::StatusOr<TimeOptimalResult> SolveBySocp(const PiecewisePolynomial& curve, const Grid& grid,
                                              const TimeOptimalOptions& options);
absl::StatusOr<TimeOptimalResult> SolveByReachability(const PiecewisePolynomial& curve, const Grid& grid,
                                                      const TimeOptimalOptions& options);

}  // namespace aloft::time_grid
