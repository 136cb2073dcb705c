// The one place where the service's world frame (ENU: x east, y north, z
// up; body FLU: x forward, y left, z up) meets MAVLink's local frame (NED:
// x north, y east, z down; body FRD: x forward, y right, z down).
#pragma once

#include <cmath>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace aloft::bridge {

// A vector (position, velocity, acceleration) ENU -> NED; its own inverse.
inline Eigen::Vector3d EnuToNed(const Eigen::Vector3d& v) { return {v.y(), v.x(), -v.z()}; }
inline Eigen::Vector3d NedToEnu(const Eigen::Vector3d& v) { return EnuToNed(v); }

// Heading: ENU yaw is measured from east, counter-clockwise; NED yaw from
// north, clockwise. Each is pi/2 minus the other (not wrapped).
inline double EnuYawToNed(double yaw_rad) { return 0.5 * M_PI - yaw_rad; }
inline double NedYawToEnu(double yaw_rad) { return 0.5 * M_PI - yaw_rad; }

// Attitude: q_ned_frd rotates body FRD into NED. In ENU/FLU terms
// q_enu_flu = R_enu_ned * q_ned_frd * R_frd_flu, where R_enu_ned swaps x
// and y and negates z (a rotation by pi about (1, 1, 0)/sqrt 2) and
// R_frd_flu negates y and z (a rotation by pi about x).
inline Eigen::Quaterniond NedFrdToEnuFlu(const Eigen::Quaterniond& q_ned_frd) {
  const Eigen::Quaterniond enu_from_ned(0.0, M_SQRT1_2, M_SQRT1_2, 0.0);
  const Eigen::Quaterniond frd_from_flu(0.0, 1.0, 0.0, 0.0);
  return (enu_from_ned * q_ned_frd * frd_from_flu).normalized();
}
inline Eigen::Quaterniond EnuFluToNedFrd(const Eigen::Quaterniond& q_enu_flu) {
  const Eigen::Quaterniond ned_from_enu(0.0, M_SQRT1_2, M_SQRT1_2, 0.0);  // its own inverse
  const Eigen::Quaterniond flu_from_frd(0.0, 1.0, 0.0, 0.0);
  return (ned_from_enu * q_enu_flu * flu_from_frd).normalized();
}

}  // namespace aloft::bridge
