#include "clients/sim/sensors.h"

#include <cmath>

namespace aloft::sim {

Eigen::Matrix3d BodyFromOptical() {
  Eigen::Matrix3d m;
  m.col(0) = Vec3(0, -1, 0);  // optical x: right
  m.col(1) = Vec3(0, 0, -1);  // optical y: down
  m.col(2) = Vec3(1, 0, 0);   // optical z: forward
  return m;
}

absl::Status Validate(const DepthCameraOptions& o) {
  if (o.width_px < 2 || o.height_px < 2 || !(o.horizontal_fov_rad > 0 && o.horizontal_fov_rad < M_PI) ||
      !(o.vertical_fov_rad > 0 && o.vertical_fov_rad < M_PI) || !(o.max_range_m > 0) || !(o.rate_hz > 0) ||
      !(o.noise_m_per_m2 >= 0)) {
    return absl::InvalidArgumentError(
        "depth camera: at least 2x2 pixels, fields of view in (0, pi), positive range and rate, noise >= 0");
  }
  return absl::OkStatus();
}

bridge::PinholeIntrinsics IntrinsicsOf(const DepthCameraOptions& o) {
  bridge::PinholeIntrinsics k;
  k.width_px = o.width_px;
  k.height_px = o.height_px;
  k.cx_px = 0.5 * (o.width_px - 1);
  k.cy_px = 0.5 * (o.height_px - 1);
  // The outermost pixel centres lie on the edges of the field of view.
  k.fx_px = k.cx_px / std::tan(0.5 * o.horizontal_fov_rad);
  k.fy_px = k.cy_px / std::tan(0.5 * o.vertical_fov_rad);
  return k;
}

bridge::DepthImage RenderDepth(const World& world, const Eigen::Isometry3d& world_from_optical,
                               const DepthCameraOptions& o, Rng& rng) {
  const bridge::PinholeIntrinsics k = IntrinsicsOf(o);
  bridge::DepthImage image;
  image.width_px = o.width_px;
  image.height_px = o.height_px;
  image.metres_per_unit = 1.0;
  image.depth.assign(static_cast<std::size_t>(o.width_px * o.height_px), 0.0f);
  const Vec3 origin = world_from_optical.translation();
  const Eigen::Matrix3d r = world_from_optical.rotation();
  // Rays reach at most max_range / cos(corner angle) from the camera.
  const double reach = o.max_range_m * std::sqrt(1.0 + std::pow(std::tan(0.5 * o.horizontal_fov_rad), 2) +
                                                 std::pow(std::tan(0.5 * o.vertical_fov_rad), 2));
  const std::vector<int> near = world.Near(origin, reach);
  for (int v = 0; v < o.height_px; ++v) {
    for (int u = 0; u < o.width_px; ++u) {
      const Vec3 ray_optical((u - k.cx_px) / k.fx_px, (v - k.cy_px) / k.fy_px, 1.0);  // z = 1
      const double norm = ray_optical.norm();
      const auto hit = world.RayCast(origin, r * ray_optical / norm, reach, near);
      if (!hit) continue;
      double z = *hit / norm;  // depth along the optical axis
      if (z > o.max_range_m) continue;
      z += o.noise_m_per_m2 * z * z * rng.Normal();
      if (z > 0) image.depth[static_cast<std::size_t>(v * o.width_px + u)] = static_cast<float>(z);
    }
  }
  return image;
}

absl::Status Validate(const LidarOptions& o) {
  if (o.beams < 1 || o.azimuth_steps < 1 || !(o.max_elevation_rad >= o.min_elevation_rad) ||
      !(o.max_elevation_rad < 0.5 * M_PI && o.min_elevation_rad > -0.5 * M_PI) || !(o.max_range_m > 0) ||
      !(o.rate_hz > 0) || !(o.noise_m >= 0)) {
    return absl::InvalidArgumentError(
        "lidar: at least one beam and azimuth step, elevations in (-pi/2, pi/2) in order, positive range and "
        "rate, noise >= 0");
  }
  return absl::OkStatus();
}

std::vector<Point3f> RenderLidar(const World& world, const Eigen::Isometry3d& world_from_lidar,
                                 const LidarOptions& o, Rng& rng) {
  std::vector<Point3f> points;
  const Vec3 origin = world_from_lidar.translation();
  const Eigen::Matrix3d r = world_from_lidar.rotation();
  const std::vector<int> near = world.Near(origin, o.max_range_m);
  for (int b = 0; b < o.beams; ++b) {
    const double el = o.beams == 1 ? o.min_elevation_rad
                                   : o.min_elevation_rad + (o.max_elevation_rad - o.min_elevation_rad) * b / (o.beams - 1);
    for (int a = 0; a < o.azimuth_steps; ++a) {
      const double az = 2.0 * M_PI * a / o.azimuth_steps;
      const Vec3 dir(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
      const auto hit = world.RayCast(origin, r * dir, o.max_range_m, near);
      if (!hit) continue;
      const double range = *hit + o.noise_m * rng.Normal();
      if (range > 0) points.push_back((dir * range).cast<float>());
    }
  }
  return points;
}

}  // namespace aloft::sim
