#include "planners/optimize/obstacle_distance.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "planners/common/voxel_key.h"

namespace aloft {

PointCloudDistance::PointCloudDistance(const KdTree& tree, const PointCloudDistanceOptions& options)
    : tree_(tree), options_(options), half_diagonal_m_(0.5 * std::sqrt(3.0) * options.cache_voxel_m) {}

const PointCloudDistance::Voxel& PointCloudDistance::Candidates(const Vec3& p_m) {
  const std::uint64_t key = VoxelKey(p_m, options_.cache_voxel_m);
  auto it = cache_.find(key);
  if (it != cache_.end()) return it->second;
  const double h = options_.cache_voxel_m;
  const Vec3 lo = (p_m / h).array().floor().matrix() * h;
  const Vec3 hi = lo + Vec3::Constant(h);
  const Vec3 centre = 0.5 * (lo + hi);
  const auto [d_centre, nearest] = tree_.Nearest(centre);
  std::vector<Vec3> candidates;
  auto point = [&](std::int64_t i) { return tree_.points()[static_cast<std::size_t>(i)].cast<double>(); };
  if (d_centre > options_.exact_range_m) {
    candidates.push_back(point(nearest));
  } else {
    // Every point that can be nearest to some point of the voxel (see the
    // header); the small slack covers the float storage of the points.
    const std::vector<std::int64_t> within = tree_.Radius(centre, d_centre + 2.0 * half_diagonal_m_ + 1e-6);
    // d(p) <= farthest-corner distance of any one point, for every p in the
    // box; a point farther than that from the whole box is never nearest.
    double upper2 = std::numeric_limits<double>::infinity();
    std::vector<double> near2;
    near2.reserve(within.size());
    for (const std::int64_t i : within) {
      const Vec3 q = point(i);
      const Vec3 far = (q - centre).cwiseAbs() + Vec3::Constant(0.5 * h);
      const Vec3 gap = (lo - q).cwiseMax(q - hi).cwiseMax(0.0);
      upper2 = std::min(upper2, far.squaredNorm());
      near2.push_back(gap.squaredNorm());
    }
    for (std::size_t k = 0; k < within.size(); ++k) {
      if (near2[k] <= upper2 * (1.0 + 1e-9) + 1e-12) candidates.push_back(point(within[k]));
    }
  }
  std::vector<std::pair<double, std::size_t>> order;
  order.reserve(candidates.size());
  for (std::size_t k = 0; k < candidates.size(); ++k) order.emplace_back((candidates[k] - centre).norm(), k);
  std::sort(order.begin(), order.end());
  Voxel voxel;
  voxel.centre_m = centre;
  voxel.points.resize(3, static_cast<Eigen::Index>(candidates.size()));
  voxel.radius_m.reserve(candidates.size());
  for (std::size_t k = 0; k < order.size(); ++k) {
    voxel.points.col(static_cast<Eigen::Index>(k)) = candidates[order[k].second];
    voxel.radius_m.push_back(order[k].first);
  }
  return cache_.emplace(key, std::move(voxel)).first->second;
}

ObstacleProbe PointCloudDistance::Probe(const Vec3& p_m) {
  ++probes_;
  ObstacleProbe probe;
  if (tree_.empty()) {
    probe.clearance_m = std::numeric_limits<double>::infinity();
    return probe;
  }
  const Voxel& voxel = Candidates(p_m);
  // |p - q| >= r(q) - |p - c|: once that bound reaches the best distance,
  // no later (farther from the centre) candidate can be nearer.
  const double offset = (p_m - voxel.centre_m).norm();
  double best2 = std::numeric_limits<double>::infinity();
  double best = best2;
  Vec3 best_diff = Vec3::Zero();
  const Eigen::Index count = voxel.points.cols();
  for (Eigen::Index k = 0; k < count; ++k) {
    const double bound = voxel.radius_m[static_cast<std::size_t>(k)] - offset;
    if (bound > 0.0 && bound >= best) break;
    ++candidate_checks_;
    const Vec3 diff = p_m - voxel.points.col(k);
    const double d2 = diff.squaredNorm();
    if (d2 < best2) {
      best2 = d2;
      best = std::sqrt(d2);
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

ObstacleProbe BoundedDistance::Probe(const Vec3& p_m) {
  ObstacleProbe probe = inner_.Probe(p_m);
  for (int axis = 0; axis < 3; ++axis) {
    for (const double sign : {1.0, -1.0}) {
      // Distance inside the face: p - min (sign +1) or max - p (sign -1).
      const double d = sign > 0 ? p_m[axis] - bounds_.min_m[axis] : bounds_.max_m[axis] - p_m[axis];
      if (d < probe.clearance_m) {
        probe.clearance_m = d;
        probe.gradient = Vec3::Unit(axis) * sign;
        probe.hessian.setZero();
      }
    }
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
