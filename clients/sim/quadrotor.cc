#include "clients/sim/quadrotor.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"

namespace aloft::sim {

namespace {

// The integrated state as one vector: p 3, v 3, q 4 (w x y z), w 3, T 1, tau 3.
using Vec17 = Eigen::Matrix<double, 17, 1>;

Vec17 Pack(const RigidBodyState& s) {
  Vec17 x;
  x << s.position_m, s.velocity_mps, s.attitude.w(), s.attitude.x(), s.attitude.y(), s.attitude.z(),
      s.angular_velocity_radps, s.thrust_n, s.torque_nm;
  return x;
}

RigidBodyState Unpack(const Vec17& x) {
  RigidBodyState s;
  s.position_m = x.segment<3>(0);
  s.velocity_mps = x.segment<3>(3);
  s.attitude = Eigen::Quaterniond(x(6), x(7), x(8), x(9)).normalized();
  s.angular_velocity_radps = x.segment<3>(10);
  s.thrust_n = x(13);
  s.torque_nm = x.segment<3>(14);
  return s;
}

Vec17 Derivative(const QuadrotorParams& p, const Vec17& x, const MotorCommand& cmd) {
  const Eigen::Quaterniond q(x(6), x(7), x(8), x(9));
  const Vec3 v = x.segment<3>(3);
  const Vec3 w = x.segment<3>(10);
  const double thrust = x(13);
  const Vec3 torque = x.segment<3>(14);
  const Vec3 j = p.inertia_kgm2;
  // Unnormalized q in the stages: use its rotation scaled back to unit.
  const Vec3 body_z = q.normalized() * Vec3::UnitZ();
  Vec17 dx;
  dx.segment<3>(0) = v;
  dx.segment<3>(3) = body_z * thrust / p.mass_kg - p.gravity_mps2 * Vec3::UnitZ() - (p.drag_n_per_mps / p.mass_kg) * v;
  const Eigen::Quaterniond dq = q * Eigen::Quaterniond(0.0, w.x(), w.y(), w.z());
  dx.segment<4>(6) << 0.5 * dq.w(), 0.5 * dq.x(), 0.5 * dq.y(), 0.5 * dq.z();
  const Vec3 jw = j.cwiseProduct(w);
  dx.segment<3>(10) = (torque - w.cross(jw)).cwiseQuotient(j);
  dx(13) = (cmd.thrust_n - thrust) / p.motor_time_constant_s;
  dx.segment<3>(14) = (cmd.torque_nm - torque) / p.motor_time_constant_s;
  return dx;
}

}  // namespace

absl::Status Validate(const QuadrotorParams& p) {
  const bool ok = p.mass_kg > 0 && (p.inertia_kgm2.array() > 0).all() && p.drag_n_per_mps >= 0 &&
                  p.motor_time_constant_s > 0 && p.thrust_to_weight > 1 && (p.max_torque_nm.array() > 0).all() &&
                  p.gravity_mps2 > 0 && std::isfinite(p.mass_kg + p.inertia_kgm2.sum() + p.drag_n_per_mps +
                                                      p.motor_time_constant_s + p.thrust_to_weight +
                                                      p.max_torque_nm.sum() + p.gravity_mps2);
  if (!ok) {
    return absl::InvalidArgumentError(
        "quadrotor: mass, inertia, motor time constant, torque limits and gravity must be positive and finite, "
        "drag >= 0, thrust_to_weight > 1");
  }
  return absl::OkStatus();
}

Quadrotor::Quadrotor(QuadrotorParams params, RigidBodyState initial) : params_(params), state_(initial) {}

RigidBodyState Quadrotor::HoverAt(const QuadrotorParams& params, const Vec3& position_m, double yaw_rad) {
  RigidBodyState s;
  s.position_m = position_m;
  s.attitude = Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad, Vec3::UnitZ()));
  s.thrust_n = params.hover_thrust_n();
  return s;
}

void Quadrotor::Step(const MotorCommand& command, double dt_s) {
  MotorCommand cmd;
  cmd.thrust_n = std::clamp(command.thrust_n, 0.0, params_.max_thrust_n());
  cmd.torque_nm = command.torque_nm.cwiseMax(-params_.max_torque_nm).cwiseMin(params_.max_torque_nm);
  const Vec17 x = Pack(state_);
  const Vec17 k1 = Derivative(params_, x, cmd);
  const Vec17 k2 = Derivative(params_, x + 0.5 * dt_s * k1, cmd);
  const Vec17 k3 = Derivative(params_, x + 0.5 * dt_s * k2, cmd);
  const Vec17 k4 = Derivative(params_, x + dt_s * k3, cmd);
  state_ = Unpack(x + dt_s / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4));
}

Vec3 Quadrotor::Acceleration() const {
  return state_.attitude * Vec3::UnitZ() * state_.thrust_n / params_.mass_kg -
         params_.gravity_mps2 * Vec3::UnitZ() - (params_.drag_n_per_mps / params_.mass_kg) * state_.velocity_mps;
}

}  // namespace aloft::sim
