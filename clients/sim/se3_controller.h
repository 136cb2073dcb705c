// The simulated autopilot's position controller: geometric tracking on
// SE(3) (T. Lee, M. Leok, N. H. McClamroch, "Geometric tracking control of
// a quadrotor UAV on SE(3)", CDC 2010), written for z up:
//
//   e_x = x - x_d,  e_v = v - v_d
//   F_d = -k_x e_x - k_v e_v + m g e3 + m a_d + c v_d       (eq. 15, drag fed forward)
//   f   = F_d . R e3                                          (eq. 15)
//   b3_d = F_d / |F_d|,  b2_d = b3_d x b1_c / |.|,  R_d = [b2_d x b3_d, b2_d, b3_d]
//   e_R = (R_d^T R - R^T R_d)^v / 2,  e_W = W - R^T R_d W_d  (eq. 10-11)
//   M   = -k_R e_R - k_W e_W + W x J W                        (eq. 16, W_d = 0)
//
// with F_d's tilt from vertical limited to max_tilt_rad and its norm to the
// thrust limit, as an autopilot does. The gains are set from natural
// frequencies and damping ratios of the position and attitude loops.
#pragma once

#include "clients/sim/quadrotor.h"

namespace aloft::sim {

struct Se3Gains {
  double position_hz = 0.5;   // natural frequency of the position loop, w_n / 2 pi
  double position_damping = 0.9;
  double attitude_hz = 3.5;
  double attitude_damping = 0.8;
  double max_tilt_rad = 0.61;  // 35 degrees
};
absl::Status Validate(const Se3Gains& gains);

// What the controller tracks: a MAVLink position target's fields, in ENU.
struct TrackingReference {
  Vec3 position_m = Vec3::Zero();
  Vec3 velocity_mps = Vec3::Zero();
  Vec3 acceleration_mps2 = Vec3::Zero();
  double yaw_rad = 0.0;
};

class Se3Controller {
 public:
  Se3Controller(const QuadrotorParams& params, const Se3Gains& gains);
  // The command for the (estimated) state to track the reference.
  MotorCommand Compute(const RigidBodyState& estimate, const TrackingReference& reference) const;

 private:
  QuadrotorParams params_;
  Se3Gains gains_;
  double kx_, kv_;
  Vec3 kr_, kw_;
};

}  // namespace aloft::sim
