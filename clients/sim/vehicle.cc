#include "clients/sim/vehicle.h"

#include <algorithm>
#include <cmath>

namespace aloft::sim {

absl::Status Validate(const VehicleOptions& o) {
  if (absl::Status s = Validate(o.quadrotor); !s.ok()) return s;
  if (absl::Status s = Validate(o.gains); !s.ok()) return s;
  const EstimatorNoise& n = o.noise;
  if (!(n.position_m >= 0 && n.velocity_mps >= 0 && n.yaw_rad >= 0 && n.correlation_time_s > 0)) {
    return absl::InvalidArgumentError("estimator noise: deviations >= 0 and a positive correlation time");
  }
  if (!(o.physics_dt_s > 0 && o.physics_dt_s <= 0.01)) {
    return absl::InvalidArgumentError("physics_dt_s must be in (0, 0.01] s");
  }
  if (!(o.max_extrapolation_s >= 0 && o.setpoint_timeout_s > 0)) {
    return absl::InvalidArgumentError("max_extrapolation_s >= 0 and setpoint_timeout_s > 0");
  }
  return absl::OkStatus();
}

Vehicle::Vehicle(VehicleOptions options, const RigidBodyState& initial, Rng& rng)
    : options_(options),
      quadrotor_(options.quadrotor, initial),
      controller_(options.quadrotor, options.gains),
      rng_(rng) {
  // Until the first setpoint the autopilot holds where it is.
  TrackingReference hold;
  hold.position_m = initial.position_m;
  const Vec3 heading = initial.attitude * Vec3::UnitX();
  hold.yaw_rad = std::atan2(heading.y(), heading.x());
  failsafe_ = hold;
  reference_ = hold;
}

void Vehicle::SetSetpoint(const TrackingReference& reference, double stamp_s) {
  setpoint_ = reference;
  setpoint_s_ = stamp_s;
  failsafe_.reset();
}

void Vehicle::UpdateNoise() {
  // Exact discretization of dx = -x / tau dt + sigma sqrt(2 / tau) dW.
  const double dt = options_.physics_dt_s;
  const double phi = std::exp(-dt / options_.noise.correlation_time_s);
  const double scale = std::sqrt(1.0 - phi * phi);
  for (int k = 0; k < 3; ++k) {
    position_error_m_[k] = phi * position_error_m_[k] + scale * options_.noise.position_m * rng_.Normal();
    velocity_error_mps_[k] = phi * velocity_error_mps_[k] + scale * options_.noise.velocity_mps * rng_.Normal();
  }
  yaw_error_rad_ = phi * yaw_error_rad_ + scale * options_.noise.yaw_rad * rng_.Normal();
}

RigidBodyState Vehicle::Estimate() const {
  RigidBodyState e = quadrotor_.state();
  e.position_m += position_error_m_;
  e.velocity_mps += velocity_error_mps_;
  e.attitude = Eigen::Quaterniond(Eigen::AngleAxisd(yaw_error_rad_, Vec3::UnitZ())) * e.attitude;
  return e;
}

void Vehicle::Step() {
  UpdateNoise();
  const RigidBodyState estimate = Estimate();
  if (setpoint_ && time_s_ - setpoint_s_ > options_.setpoint_timeout_s) {
    TrackingReference hold;
    hold.position_m = estimate.position_m;
    hold.yaw_rad = setpoint_->yaw_rad;
    failsafe_ = hold;
    setpoint_.reset();
    ++failsafe_entries_;
  }
  if (failsafe_) {
    reference_ = *failsafe_;
  } else {
    const double d = std::clamp(time_s_ - setpoint_s_, 0.0, options_.max_extrapolation_s);
    reference_ = *setpoint_;
    reference_.position_m += setpoint_->velocity_mps * d + 0.5 * setpoint_->acceleration_mps2 * d * d;
    reference_.velocity_mps += setpoint_->acceleration_mps2 * d;
  }
  quadrotor_.Step(controller_.Compute(estimate, reference_), options_.physics_dt_s);
  time_s_ += options_.physics_dt_s;
}

}  // namespace aloft::sim
