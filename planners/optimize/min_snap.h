// Closed-form unconstrained minimum-snap trajectory through waypoints
// (thesis §3.2.2, eq. 3.3-3.5, after Richter et al.).
//
// Each piece is a degree-7 polynomial, fully described by position, velocity,
// acceleration and jerk at both of its ends: d_i = M_i eta_i (the mapping
// matrix M of eq. 3.3). Joints share their derivatives, which makes the
// trajectory C^3 by construction (the selection matrix C). Fixed derivatives
// d_F are the start and goal states and the intermediate positions; the free
// ones d_P (velocity, acceleration and jerk at intermediate joints) minimise
// f_s = d^T R d (eq. 3.4-3.5) in closed form:
//   d_P* = -R_PP^-1 R_PF d_F.
// The gradient planner of ch. 3 reuses this parametrization.
#pragma once

#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "planners/common/types.h"
#include "planners/trajectory/polynomial.h"

namespace aloft {

// Derivatives per joint: 4 (position, velocity, acceleration, jerk).
inline constexpr int kMinSnapJointDerivatives = 4;
inline constexpr int kMinSnapDegree = 2 * kMinSnapJointDerivatives - 1;

struct MinSnapProblem {
  State start;
  State goal;
  // Positions of the intermediate joints, in order (size = pieces - 1).
  std::vector<Vec3> waypoints_m;
  // Duration of each piece (size = waypoints + 1), each > 0.
  std::vector<double> durations_s;
};

struct MinSnapSolution {
  PiecewisePolynomial trajectory;
  // Joint derivatives (4 (pieces+1)) x 3: row 4 j + k is derivative k at joint j.
  Eigen::Matrix<double, Eigen::Dynamic, 3> joint_derivatives;
  // Exact integral of ||snap||^2 of the result.
  double snap_energy = 0.0;
};

// Cost matrix of one piece in coefficients: Q with eta^T Q eta = int_0^T
// (d^4 p / dt^4)^2 dt (one axis).
Eigen::MatrixXd SnapCostMatrix(double duration_s);
// The same for the r-th derivative (r = 3: jerk) of a degree-7 piece.
Eigen::MatrixXd DerivativeCostMatrix(double duration_s, int r);
// Mapping matrix of one piece: d = M eta, d = [p v a j at 0; p v a j at T].
Eigen::MatrixXd EndpointMapping(double duration_s);

// Builds the trajectory from given joint derivatives (layout as in
// MinSnapSolution::joint_derivatives) and piece durations.
PiecewisePolynomial TrajectoryFromJointDerivatives(
    const Eigen::Matrix<double, Eigen::Dynamic, 3>& joint_derivatives,
    const std::vector<double>& durations_s);

// INVALID_ARGUMENT on size mismatch, non-finite input or non-positive durations.
absl::StatusOr<MinSnapSolution> SolveMinSnap(const MinSnapProblem& problem);

struct TimeRefinementOptions {
  int max_iterations = 30;
  // No piece gets less than this fraction of its initial duration.
  double min_fraction = 0.2;
  // Stop when an iteration lowers the snap energy by less than this fraction.
  double relative_tolerance = 1e-4;
};

// Redistributes the piece durations at a fixed total time so as to lower
// the snap energy (projected gradient descent with backtracking; the
// gradient with respect to each duration by central differences). Poor
// ratios make minimum-snap pieces ring: overshoot and swing back between
// waypoints. Returns the refined problem's solution; `problem.durations_s`
// is updated.
absl::StatusOr<MinSnapSolution> RefineSegmentTimes(MinSnapProblem& problem,
                                                   const TimeRefinementOptions& options = {});

}  // namespace aloft
