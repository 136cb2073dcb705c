// Geometry and kinematic types shared by every planner stage.
#pragma once

#include <Eigen/Core>

namespace aloft {

using Vec3 = Eigen::Vector3d;
// Map points are stored in single precision (12 bytes a point).
using Point3f = Eigen::Vector3f;

// Position and its first three derivatives, world frame.
struct State {
  Vec3 position_m = Vec3::Zero();
  Vec3 velocity_mps = Vec3::Zero();
  Vec3 acceleration_mps2 = Vec3::Zero();
  Vec3 jerk_mps3 = Vec3::Zero();
};

// Kinematic limits on vector norms. A limit of 0 means "not limited" for
// jerk only; speed and acceleration limits must be positive.
struct Limits {
  double max_speed_mps = 2.0;
  double max_acceleration_mps2 = 2.0;
  double max_jerk_mps3 = 0.0;
};

// Axis-aligned box [min_m, max_m].
struct Box {
  Vec3 min_m = Vec3::Zero();
  Vec3 max_m = Vec3::Zero();

  bool Contains(const Vec3& p) const {
    return (p.array() >= min_m.array()).all() && (p.array() <= max_m.array()).all();
  }
  bool IsEmpty() const { return (max_m.array() <= min_m.array()).any(); }
};

}  // namespace aloft
