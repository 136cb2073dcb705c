// One simulated vehicle as the bridge sees a PX4 SITL one: the rigid body,
// its position controller, the state estimate the autopilot flies on (the
// truth plus estimator error) and its handling of offboard setpoints.
#pragma once

#include <optional>

#include "clients/sim/quadrotor.h"
#include "clients/sim/se3_controller.h"
#include "planners/common/rng.h"

namespace aloft::sim {

// Estimator error: first-order Gauss-Markov processes (stationary standard
// deviation sigma, correlation time tau) on position, velocity and yaw:
// an estimate drifts slowly about the truth rather than jittering.
struct EstimatorNoise {
  double position_m = 0.03;
  double velocity_mps = 0.05;
  double yaw_rad = 0.01;
  double correlation_time_s = 0.2;
  static EstimatorNoise None() { return {0.0, 0.0, 0.0, 0.2}; }
};

struct VehicleOptions {
  QuadrotorParams quadrotor;
  Se3Gains gains;
  EstimatorNoise noise;
  double physics_dt_s = 0.002;
  // A setpoint is carried forward by its own velocity and acceleration to
  // the control instant, for at most this long after its stamp.
  double max_extrapolation_s = 0.1;
  // Offboard loss, as PX4 handles it: with no setpoint for this long the
  // vehicle leaves offboard control and hovers where it is.
  double setpoint_timeout_s = 0.5;
};
absl::Status Validate(const VehicleOptions& options);

class Vehicle {
 public:
  Vehicle(VehicleOptions options, const RigidBodyState& initial, Rng& rng);

  // A position target received at stamp_s (sim time).
  void SetSetpoint(const TrackingReference& reference, double stamp_s);
  // One physics step.
  void Step();

  double time_s() const { return time_s_; }
  const RigidBodyState& truth() const { return quadrotor_.state(); }
  // What the autopilot believes (and reports as odometry).
  RigidBodyState Estimate() const;
  // The reference the controller tracked in the last step.
  const TrackingReference& reference() const { return reference_; }
  bool in_failsafe() const { return failsafe_.has_value(); }
  int failsafe_entries() const { return failsafe_entries_; }
  const VehicleOptions& options() const { return options_; }

 private:
  void UpdateNoise();

  VehicleOptions options_;
  Quadrotor quadrotor_;
  Se3Controller controller_;
  Rng& rng_;
  double time_s_ = 0.0;
  std::optional<TrackingReference> setpoint_;
  double setpoint_s_ = 0.0;
  std::optional<TrackingReference> failsafe_;
  int failsafe_entries_ = 0;
  TrackingReference reference_;
  Vec3 position_error_m_ = Vec3::Zero();
  Vec3 velocity_error_mps_ = Vec3::Zero();
  double yaw_error_rad_ = 0.0;
};

}  // namespace aloft::sim
