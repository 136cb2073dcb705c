// Independent verifier of trajectories (DESIGN §6). It knows nothing of the
// planner that made a trajectory: it bounds each polynomial piece with
// Bernstein control points (subdivided until the bound is tight), samples
// densely where a map is involved, and reports what it found.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "planners/common/regions.h"
#include "planners/common/stop_condition.h"
#include "planners/common/types.h"
#include "planners/trajectory/polynomial.h"

namespace aloft {

struct VerifyOptions {
  // Limits to check; unset means only measure.
  bool check_limits = true;
  Limits limits;
  // Speed and acceleration limits apply to each axis (|v_x| <= max_speed, ...)
  // instead of the vectors' norms. The jerk limit is always a norm.
  bool per_axis_limits = false;
  // Relative tolerance: a value v passes limit L when v <= L (1 + tolerance),
  // and maxima are certified to within tolerance * max(1, |value|).
  double tolerance = 1e-6;
  // Check continuity of derivatives 0..continuity_order at joints.
  int continuity_order = 2;
  // Clearance: distance from a point to the nearest obstacle minus the robot
  // radius (negative inside), or any lower bound of it (the ESDF's
  // EsdfMap::ClearanceLowerBound): the certificate rests on the true
  // distance being 1-Lipschitz, not on this function. Unset means clearance
  // is not checked.
  std::function<double(const Vec3&)> clearance_m;
  // Required clearance (>= this passes).
  double min_clearance_m = 0.0;
  // Spacing of clearance samples along the path.
  double clearance_spacing_m = 0.05;
  // Corridor: one region per piece, or empty for no corridor check.
  std::vector<Region> corridor;
  // The session's map bounds: the robot's centre must stay inside them (the
  // only volume the map knows anything about). Unset: not checked.
  std::optional<Box> bounds;
  // How far outside the bounds still passes (a re-timing keeps its input's
  // geometry and only reports containment: +infinity).
  double allowed_bounds_violation_m = 0.0;
  // Checked between pieces: when it fires the check is left unfinished, and
  // the report fails (complete = false) — an answer due at a deadline is
  // then never claimed verified. Unset: never stops.
  StopCondition stop;
};

struct VerificationReport {
  bool passed = true;
  std::vector<std::string> violations;
  // False when VerifyOptions::stop ended the check before every piece was
  // bounded (passed is then false too).
  bool complete = true;
  // VerifyOptions::tolerance: each certified maximum m below is an upper
  // bound of the true maximum with m - tolerance * max(1, m) <= true <= m.
  double tolerance = 0.0;

  double duration_s = 0.0;
  double length_m = 0.0;
  double jerk_energy = 0.0;

  // Certified maxima (upper bounds within tolerance of the true maximum).
  double max_speed_mps = 0.0;
  double max_acceleration_mps2 = 0.0;
  double max_jerk_mps3 = 0.0;
  Vec3 max_abs_velocity_mps = Vec3::Zero();
  Vec3 max_abs_acceleration_mps2 = Vec3::Zero();

  // continuity_error[k]: largest jump of derivative k at any joint.
  std::vector<double> continuity_error;

  bool clearance_checked = false;
  double min_clearance_m = 0.0;  // certified lower bound

  bool corridor_checked = false;
  double max_corridor_violation_m = 0.0;  // <= 0: inside

  // Certified bounds whose subdivision stopped at its split cap before the
  // tolerance: still upper bounds, only looser than `tolerance` says.
  int loose_bounds = 0;

  bool bounds_checked = false;
  // Certified largest distance of the centre outside the bounds (<= 0:
  // inside, by at least its magnitude from the nearest face).
  double max_bounds_violation_m = 0.0;
};

// An invalid trajectory (see PiecewisePolynomial::Validate) fails with one
// violation that says why.
VerificationReport Verify(const PiecewisePolynomial& trajectory, const VerifyOptions& options);

// Certified maximum of ||d^order p / dt^order|| over the trajectory.
double CertifiedMaxDerivativeNorm(const PiecewisePolynomial& trajectory, int order,
                                  double tolerance);

}  // namespace aloft
