// Simulated sensors: ray casting against the world's true geometry, with
// Gaussian range noise. The depth camera's image is what an RGB-D driver
// hands the bridge (depth along the optical axis, 0 for no return); the
// LiDAR's scan is points in its own frame, like a spinning sensor's driver.
#pragma once

#include <vector>

#include <Eigen/Geometry>

#include "absl/status/status.h"
#include "clients/bridge/sensors.h"
#include "clients/sim/world.h"
#include "planners/common/rng.h"

namespace aloft::sim {

// The optical frame (z forward, x right, y down) of a camera looking along
// the body's x axis: columns are the optical axes in body FLU.
Eigen::Matrix3d BodyFromOptical();

struct DepthCameraOptions {
  int width_px = 160;
  int height_px = 120;
  double horizontal_fov_rad = 86.0 * M_PI / 180.0;
  double vertical_fov_rad = 58.0 * M_PI / 180.0;
  double max_range_m = 5.0;
  double rate_hz = 30.0;
  // Range noise grows with the square of the depth, as stereo and
  // structured-light cameras' does: sigma = noise_m_per_m2 z^2.
  double noise_m_per_m2 = 0.002;
};
absl::Status Validate(const DepthCameraOptions& options);
bridge::PinholeIntrinsics IntrinsicsOf(const DepthCameraOptions& options);

// The image seen from the optical frame's pose in the world.
bridge::DepthImage RenderDepth(const World& world, const Eigen::Isometry3d& world_from_optical,
                               const DepthCameraOptions& options, Rng& rng);

struct LidarOptions {
  int beams = 16;
  double min_elevation_rad = -15.0 * M_PI / 180.0;
  double max_elevation_rad = 15.0 * M_PI / 180.0;
  int azimuth_steps = 900;  // 0.4 degrees
  double max_range_m = 10.0;
  double rate_hz = 10.0;
  double noise_m = 0.02;
};
absl::Status Validate(const LidarOptions& options);

// One revolution's returns, in the LiDAR's frame (x forward, z up).
std::vector<Point3f> RenderLidar(const World& world, const Eigen::Isometry3d& world_from_lidar,
                                 const LidarOptions& options, Rng& rng);

}  // namespace aloft::sim
