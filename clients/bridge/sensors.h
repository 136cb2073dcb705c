// The bridge's sensor path: depth images to points, and every scan through
// PCL's CropBox (the sensor's range) and VoxelGrid (the session's
// resolution) before it goes up the link, so that the uplink carries a
// fraction of the raw returns.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/status/statusor.h"
#include "planners/common/types.h"

namespace aloft::bridge {

// A pinhole camera: pixel (u, v) at depth z (along the optical axis) is the
// point ((u - cx) z / fx, (v - cy) z / fy, z) in the optical frame (z
// forward, x right, y down).
struct PinholeIntrinsics {
  int width_px = 0;
  int height_px = 0;
  double fx_px = 0.0;
  double fy_px = 0.0;
  double cx_px = 0.0;
  double cy_px = 0.0;
};

// Row-major depth along the optical axis: value * metres_per_unit metres.
// 0 and non-finite values are "no return".
struct DepthImage {
  int width_px = 0;
  int height_px = 0;
  double metres_per_unit = 1.0;  // 1 for float metres, 0.001 for millimetres
  std::vector<float> depth;

  // A 16-bit millimetre image (the usual format of RGB-D cameras).
  static DepthImage FromMillimetres(int width_px, int height_px, const std::uint16_t* mm);
};

// The returns of `image` as points in the optical frame, every `stride`-th
// pixel in each direction. INVALID_ARGUMENT when the image and the
// intrinsics disagree in size, or the intrinsics or scale are not positive
// and finite.
absl::StatusOr<std::vector<Point3f>> DepthToPoints(const DepthImage& image, const PinholeIntrinsics& intrinsics,
                                                   int stride = 1);

struct ScanFilterOptions {
  // Returns nearer than this are the vehicle itself; farther than max are
  // beyond what the sensor reports reliably. Both are the half-sides of
  // boxes about the sensor (pcl::CropBox), not spheres.
  double min_range_m = 0.1;
  double max_range_m = 5.0;
  // pcl::VoxelGrid's leaf: the session's resolution, so that with session
  // bounds on the resolution's grid each output point lies in the map voxel
  // its inputs lay in, and the occupancy layer sees the same voxels. 0 keeps
  // every point in range.
  double leaf_m = 0.1;
};

// INVALID_ARGUMENT for ranges or a leaf that are not finite, min < 0,
// max <= min, a negative leaf, or a leaf so small against the range that
// PCL's voxel indices would overflow.
absl::Status Validate(const ScanFilterOptions& options);

struct FilteredScan {
  std::vector<Point3f> points_world;  // the service's world frame (ENU)
  Vec3 sensor_origin_m = Vec3::Zero();
  std::size_t input_points = 0;     // finite returns given
  std::size_t in_range_points = 0;  // after the crop
  // The largest distance from a return in range to the output point that
  // stands for it (its voxel's centroid): at most the leaf's diagonal.
  double max_offset_m = 0.0;
};

// Points in the sensor frame with the sensor's pose in the world at capture
// time: non-finite points dropped, cropped to range in the sensor frame,
// transformed into the world and voxel-filtered there.
absl::StatusOr<FilteredScan> FilterScan(const std::vector<Point3f>& points_sensor,
                                        const Eigen::Isometry3d& world_from_sensor,
                                        const ScanFilterOptions& options);

}  // namespace aloft::bridge
