#include "clients/bridge/sensors.h"

#include <cmath>
#include <cstdint>
#include <limits>

#include <pcl/filters/crop_box.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include "absl/strings/str_format.h"

namespace aloft::bridge {

DepthImage DepthImage::FromMillimetres(int width_px, int height_px, const std::uint16_t* mm) {
  DepthImage image;
  image.width_px = width_px;
  image.height_px = height_px;
  image.metres_per_unit = 0.001;
  const std::size_t n = static_cast<std::size_t>(std::max(0, width_px)) * static_cast<std::size_t>(std::max(0, height_px));
  image.depth.assign(mm, mm + n);
  return image;
}

absl::StatusOr<std::vector<Point3f>> DepthToPoints(const DepthImage& image, const PinholeIntrinsics& k, int stride) {
  if (image.width_px != k.width_px || image.height_px != k.height_px) {
    return absl::InvalidArgumentError(absl::StrFormat("depth image is %dx%d but the intrinsics are for %dx%d",
                                                      image.width_px, image.height_px, k.width_px, k.height_px));
  }
  if (image.width_px <= 0 || image.height_px <= 0 ||
      image.depth.size() != static_cast<std::size_t>(image.width_px) * static_cast<std::size_t>(image.height_px)) {
    return absl::InvalidArgumentError(absl::StrFormat("depth image of %dx%d pixels holds %d values",
                                                      image.width_px, image.height_px, image.depth.size()));
  }
  const double params[5] = {k.fx_px, k.fy_px, k.cx_px, k.cy_px, image.metres_per_unit};
  for (double p : params) {
    if (!std::isfinite(p)) return absl::InvalidArgumentError("intrinsics and depth scale must be finite");
  }
  if (k.fx_px <= 0 || k.fy_px <= 0 || image.metres_per_unit <= 0) {
    return absl::InvalidArgumentError("focal lengths and the depth scale must be positive");
  }
  if (stride < 1) return absl::InvalidArgumentError(absl::StrFormat("stride %d: must be at least 1", stride));
  std::vector<Point3f> points;
  points.reserve(image.depth.size() / static_cast<std::size_t>(stride * stride));
  for (int v = 0; v < image.height_px; v += stride) {
    for (int u = 0; u < image.width_px; u += stride) {
      const double z = image.depth[static_cast<std::size_t>(v) * static_cast<std::size_t>(image.width_px) +
                                   static_cast<std::size_t>(u)] *
                       image.metres_per_unit;
      if (!(z > 0.0) || !std::isfinite(z)) continue;
      points.emplace_back(static_cast<float>((u - k.cx_px) * z / k.fx_px),
                          static_cast<float>((v - k.cy_px) * z / k.fy_px), static_cast<float>(z));
    }
  }
  return points;
}

absl::Status Validate(const ScanFilterOptions& o) {
  if (!std::isfinite(o.min_range_m) || !std::isfinite(o.max_range_m) || !std::isfinite(o.leaf_m)) {
    return absl::InvalidArgumentError("scan filter: ranges and leaf must be finite");
  }
  if (o.min_range_m < 0 || o.max_range_m <= o.min_range_m) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "scan filter: need 0 <= min_range_m < max_range_m, got %g and %g", o.min_range_m, o.max_range_m));
  }
  if (o.leaf_m < 0) return absl::InvalidArgumentError(absl::StrFormat("scan filter: leaf_m %g < 0", o.leaf_m));
  if (o.leaf_m > 0) {
    // The crop box turned into the world spans at most its diagonal on
    // each axis; pcl::VoxelGrid refuses (and passes the cloud through) when
    // its voxel count overflows int32.
    const double per_axis = 2.0 * std::sqrt(3.0) * o.max_range_m / o.leaf_m + 2.0;
    if (per_axis * per_axis * per_axis > static_cast<double>(std::numeric_limits<std::int32_t>::max())) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "scan filter: a %g m leaf is too small for a %g m range (voxel indices overflow)", o.leaf_m, o.max_range_m));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<FilteredScan> FilterScan(const std::vector<Point3f>& points_sensor,
                                        const Eigen::Isometry3d& world_from_sensor,
                                        const ScanFilterOptions& options) {
  if (absl::Status s = Validate(options); !s.ok()) return s;
  if (!world_from_sensor.matrix().allFinite()) return absl::InvalidArgumentError("sensor pose is not finite");
  FilteredScan out;
  out.sensor_origin_m = world_from_sensor.translation();

  auto sensor = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  sensor->reserve(points_sensor.size());
  for (const Point3f& p : points_sensor) {
    if (p.allFinite()) sensor->push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
  }
  out.input_points = sensor->size();

  // Crop in the sensor frame: inside the range box, outside the near box.
  const auto max_r = static_cast<float>(options.max_range_m);
  const auto min_r = static_cast<float>(options.min_range_m);
  auto in_range = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  pcl::CropBox<pcl::PointXYZ> far;
  far.setInputCloud(sensor);
  far.setMin(Eigen::Vector4f(-max_r, -max_r, -max_r, 1.0f));
  far.setMax(Eigen::Vector4f(max_r, max_r, max_r, 1.0f));
  far.filter(*in_range);
  if (min_r > 0.0f) {
    auto outside_near = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
    pcl::CropBox<pcl::PointXYZ> near;
    near.setInputCloud(in_range);
    near.setMin(Eigen::Vector4f(-min_r, -min_r, -min_r, 1.0f));
    near.setMax(Eigen::Vector4f(min_r, min_r, min_r, 1.0f));
    near.setNegative(true);
    near.filter(*outside_near);
    in_range = outside_near;
  }
  out.in_range_points = in_range->size();

  // Into the world, where the voxels are the map's.
  const Eigen::Matrix3f r = world_from_sensor.rotation().cast<float>();
  const Eigen::Vector3f t = world_from_sensor.translation().cast<float>();
  auto world = std::make_shared<pcl::PointCloud<pcl::PointXYZ>>();
  world->reserve(in_range->size());
  for (const auto& p : *in_range) {
    const Eigen::Vector3f w = r * p.getVector3fMap() + t;
    world->push_back(pcl::PointXYZ(w.x(), w.y(), w.z()));
  }
  if (options.leaf_m == 0.0 || world->empty()) {
    out.points_world.reserve(world->size());
    for (const auto& p : *world) out.points_world.emplace_back(p.x, p.y, p.z);
    return out;
  }

  pcl::PointCloud<pcl::PointXYZ> filtered;
  pcl::VoxelGrid<pcl::PointXYZ> grid;
  const auto leaf = static_cast<float>(options.leaf_m);
  grid.setInputCloud(world);
  grid.setLeafSize(leaf, leaf, leaf);
  grid.setSaveLeafLayout(true);
  grid.filter(filtered);
  out.points_world.reserve(filtered.size());
  for (const auto& p : filtered) out.points_world.emplace_back(p.x, p.y, p.z);
  for (const auto& p : *world) {
    const int c = grid.getCentroidIndex(p);
    if (c < 0 || static_cast<std::size_t>(c) >= out.points_world.size()) {
      return absl::InternalError("scan filter: a point in range has no voxel");
    }
    out.max_offset_m = std::max(
        out.max_offset_m, static_cast<double>((p.getVector3fMap() - out.points_world[static_cast<std::size_t>(c)]).norm()));
  }
  return out;
}

}  // namespace aloft::bridge
