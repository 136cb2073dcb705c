// Rigid-body quadrotor dynamics for aloft-sim, in the service's world frame
// (ENU, z up) with the body frame FLU (x forward, z along the thrust):
//
//   p' = v
//   v' = R e3 T / m - g e3 - (c / m) v          (linear drag c)
//   q' = q (x) (0, w) / 2                       (w in the body frame)
//   w' = J^-1 (tau - w x J w)
//   T' = (T_cmd - T) / t_m,  tau' = (tau_cmd - tau) / t_m   (motor lag)
//
// integrated with classical RK4 at a fixed step; commands are clamped to
// the thrust and torque limits before they enter the motor lag.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/status.h"
#include "planners/common/types.h"

namespace aloft::sim {

struct QuadrotorParams {
  double mass_kg = 1.0;
  Vec3 inertia_kgm2 = Vec3(0.0082, 0.0082, 0.0149);  // principal moments (diagonal J)
  double drag_n_per_mps = 0.1;
  double motor_time_constant_s = 0.02;
  double thrust_to_weight = 2.5;  // maximum collective thrust / (m g)
  Vec3 max_torque_nm = Vec3(0.6, 0.6, 0.15);
  double gravity_mps2 = 9.81;

  double max_thrust_n() const { return thrust_to_weight * mass_kg * gravity_mps2; }
  double hover_thrust_n() const { return mass_kg * gravity_mps2; }
};
absl::Status Validate(const QuadrotorParams& params);

struct RigidBodyState {
  Vec3 position_m = Vec3::Zero();
  Vec3 velocity_mps = Vec3::Zero();
  Eigen::Quaterniond attitude = Eigen::Quaterniond::Identity();  // world from body
  Vec3 angular_velocity_radps = Vec3::Zero();                    // body frame
  double thrust_n = 0.0;                                         // after the motor lag
  Vec3 torque_nm = Vec3::Zero();                                 // after the motor lag
};

struct MotorCommand {
  double thrust_n = 0.0;
  Vec3 torque_nm = Vec3::Zero();
};

class Quadrotor {
 public:
  explicit Quadrotor(QuadrotorParams params, RigidBodyState initial = {});

  // Hovering at rest at p: thrust already at m g.
  static RigidBodyState HoverAt(const QuadrotorParams& params, const Vec3& position_m, double yaw_rad);

  // One RK4 step of dt with the command held over it.
  void Step(const MotorCommand& command, double dt_s);

  const RigidBodyState& state() const { return state_; }
  RigidBodyState& mutable_state() { return state_; }
  const QuadrotorParams& params() const { return params_; }
  // World-frame acceleration now (for an IMU or a check).
  Vec3 Acceleration() const;

 private:
  QuadrotorParams params_;
  RigidBodyState state_;
};

}  // namespace aloft::sim
