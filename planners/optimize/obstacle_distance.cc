#include "planners/optimize/obstacle_distance.h"

#include <cmath>
#include <limits>

#include "planners/common/voxel_key.h"

namespace aloft {

PointCloudDistance::PointCloudDistance(const KdTree& tree, const PointCloudDistanceOptions& options)
    : tree_(tree), options_(options), half_diagonal_m_(0.5 * std::sqrt(3.0) * options.cache_voxel_m) {}

const std::vector<std::int64_t>& PointCloudDistance::Candidates(const Vec3& p_m) {
  const std::uint64_t key = VoxelKey(p_m, options_.cache_voxel_m);
  auto it = cache_.find(key);
  if (it != cache_.end()) return it->second;
  const Vec3 centre = ((p_m / options_.cache_voxel_m).array().floor() + 0.5).matrix() * options_.cache_voxel_m;
  const auto [d_centre, nearest] = tree_.Nearest(centre);
  std::vector<std::int64_t> candidates;
  if (d_centre > options_.exact_range_m) {
    candidates.push_back(nearest);
  } else {
    // Every point that can be nearest to some point of the voxel (see the
    // header); the small slack covers the float storage of the points.
    candidates = tree_.Radius(centre, d_centre + 2.0 * half_diagonal_m_ + 1e-6);
  }
  return cache_.emplace(key, std::move(candidates)).first->second;
}

ObstacleProbe PointCloudDistance::Probe(const Vec3& p_m) {
  ++probes_;
  ObstacleProbe probe;
  if (tree_.empty()) {
    probe.clearance_m = std::numeric_limits<double>::infinity();
    return probe;
  }
  const std::vector<std::int64_t>& candidates = Candidates(p_m);
  candidate_checks_ += candidates.size();
  double best2 = std::numeric_limits<double>::infinity();
  Vec3 best_diff = Vec3::Zero();
  for (const std::int64_t i : candidates) {
    const Vec3 diff = p_m - tree_.points()[static_cast<std::size_t>(i)].cast<double>();
    const double d2 = diff.squaredNorm();
    if (d2 < best2) {
      best2 = d2;
      best_diff = diff;
    }
  }
  const double d = std::sqrt(best2);
  probe.clearance_m = d - options_.robot_radius_m;
  if (d > 0.0) {
    // d = |p - q|: gradient the unit direction n, Hessian (I - n n^T) / d.
    const Vec3 n = best_diff / d;
    probe.gradient = n;
    probe.hessian = (Eigen::Matrix3d::Identity() - n * n.transpose()) / d;
  }
  return probe;
}

ObstacleProbe EsdfDistance::Probe(const Vec3& p_m) {
  ObstacleProbe probe;
  const auto sample = esdf_.Query(p_m);
  if (!sample) {
    probe.clearance_m = -robot_radius_m_;
    return probe;
  }
  probe.clearance_m = sample->distance_m - robot_radius_m_;
  probe.gradient = sample->gradient;
  probe.hessian = sample->hessian;
  return probe;
}

}  // namespace aloft
