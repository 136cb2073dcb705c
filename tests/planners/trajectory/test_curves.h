// Random trajectories for the trajectory tests.
#pragma once

#include "planners/common/rng.h"
#include "planners/trajectory/polynomial.h"

namespace aloft::testing {

inline PiecewisePolynomial RandomTrajectory(Rng& rng, int pieces, int degree) {
  std::vector<PolynomialPiece> out;
  for (int i = 0; i < pieces; ++i) {
    PolynomialPiece p;
    p.duration_s = rng.Uniform(0.3, 2.5);
    p.coeffs = CoeffMatrix(3, degree + 1);
    for (int k = 0; k <= degree; ++k) {
      for (int axis = 0; axis < 3; ++axis) {
        // Shrink higher coefficients so values stay O(1..10) over the piece.
        p.coeffs(axis, k) = rng.Uniform(-2.0, 2.0) / std::pow(p.duration_s, k) / (k + 1);
      }
    }
    out.push_back(std::move(p));
  }
  return PiecewisePolynomial(std::move(out));
}

}  // namespace aloft::testing
