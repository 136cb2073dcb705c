#include "clients/sim/se3_controller.h"

#include <algorithm>
#include <cmath>

namespace aloft::sim {

namespace {

Vec3 Vee(const Eigen::Matrix3d& m) { return Vec3(m(2, 1), m(0, 2), m(1, 0)); }

}  // namespace

absl::Status Validate(const Se3Gains& g) {
  const bool ok = g.position_hz > 0 && g.position_damping > 0 && g.attitude_hz > 0 && g.attitude_damping > 0 &&
                  g.max_tilt_rad > 0 && g.max_tilt_rad < 0.5 * M_PI &&
                  std::isfinite(g.position_hz + g.position_damping + g.attitude_hz + g.attitude_damping);
  if (!ok) {
    return absl::InvalidArgumentError(
        "controller: frequencies and damping must be positive and finite, max_tilt_rad in (0, pi/2)");
  }
  return absl::OkStatus();
}

Se3Controller::Se3Controller(const QuadrotorParams& params, const Se3Gains& gains) : params_(params), gains_(gains) {
  const double wx = 2.0 * M_PI * gains.position_hz;
  const double wr = 2.0 * M_PI * gains.attitude_hz;
  kx_ = params.mass_kg * wx * wx;
  kv_ = params.mass_kg * 2.0 * gains.position_damping * wx;
  kr_ = params.inertia_kgm2 * wr * wr;
  kw_ = params.inertia_kgm2 * 2.0 * gains.attitude_damping * wr;
}

MotorCommand Se3Controller::Compute(const RigidBodyState& s, const TrackingReference& ref) const {
  const double m = params_.mass_kg;
  const Vec3 ex = s.position_m - ref.position_m;
  const Vec3 ev = s.velocity_mps - ref.velocity_mps;
  Vec3 f = -kx_ * ex - kv_ * ev + m * params_.gravity_mps2 * Vec3::UnitZ() + m * ref.acceleration_mps2 +
           params_.drag_n_per_mps * ref.velocity_mps;
  // Tilt limit: keep the vertical component (at least a tenth of hover),
  // shorten the horizontal one.
  f.z() = std::max(f.z(), 0.1 * params_.hover_thrust_n());
  const double max_horizontal = f.z() * std::tan(gains_.max_tilt_rad);
  const double horizontal = f.head<2>().norm();
  if (horizontal > max_horizontal) f.head<2>() *= max_horizontal / horizontal;
  if (f.norm() > params_.max_thrust_n()) f *= params_.max_thrust_n() / f.norm();

  const Eigen::Matrix3d r = s.attitude.toRotationMatrix();
  const Vec3 b3d = f.normalized();
  const Vec3 b1c(std::cos(ref.yaw_rad), std::sin(ref.yaw_rad), 0.0);
  Vec3 b2d = b3d.cross(b1c);
  if (b2d.norm() < 1e-6) b2d = r.col(1);  // heading undefined with b3_d horizontal: keep the current one
  b2d.normalize();
  Eigen::Matrix3d rd;
  rd.col(0) = b2d.cross(b3d);
  rd.col(1) = b2d;
  rd.col(2) = b3d;

  const Vec3 er = 0.5 * Vee(rd.transpose() * r - r.transpose() * rd);
  const Vec3& w = s.angular_velocity_radps;
  const Vec3 ew = w;  // W_d = 0
  MotorCommand cmd;
  cmd.thrust_n = f.dot(r.col(2));
  cmd.torque_nm = -kr_.cwiseProduct(er) - kw_.cwiseProduct(ew) + w.cross(params_.inertia_kgm2.cwiseProduct(w));
  return cmd;
}

}  // namespace aloft::sim
