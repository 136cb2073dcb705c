// Distance to the nearest obstacle, with its first and second derivatives,
// for the collision cost of the gradient planner (thesis eq. 3.7-3.10).
//
// Two sources:
// - PointCloudDistance: the exact Euclidean distance to the nearest point of
//   a kd-tree, through a voxel-hashed cache reused across iterations
//   (§3.2.3). The thesis caches a distance and a direction per voxel, which
//   makes the cost piecewise constant and inconsistent with its own
//   gradient. Here a voxel caches the candidate points that can be nearest
//   to any point inside it: every point within d(c) + 2h of the voxel centre
//   c (h the half diagonal), since the nearest point q* of any p in the voxel
//   has |q* - c| <= |q* - p| + |p - c| <= d(p) + h <= d(c) + 2h. The result
//   is the true distance, smooth wherever the nearest point is unique, so
//   gradient and Hessian agree with finite differences.
//   The list is then pruned to the points whose distance to the voxel's box
//   is at most the smallest farthest-corner distance of any candidate (an
//   upper bound of d over the box), and stored as coordinates sorted by
//   their distance r to the centre: a query at p stops at the first
//   candidate with r - |p - c| >= the best distance so far (no later one
//   can be nearer), usually after a few.
//   Far from every point (d(c) beyond exact_range_m) a voxel keeps only the
//   nearest point of its centre: the distance is then approximate (within 2h)
//   where the exponential cost is negligible.
// - EsdfDistance: the ESDF's trilinear interpolant (exact Hessian inside a
//   cell; the interpolant is only C0 across cell faces).
//
// Both report clearance = distance - robot radius.
#pragma once

#include <cstdint>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "planners/common/types.h"
#include "planners/map/esdf.h"
#include "planners/map/kd_tree.h"

namespace aloft {

struct ObstacleProbe {
  double clearance_m = 0.0;
  Vec3 gradient = Vec3::Zero();                     // d clearance / d p
  Eigen::Matrix3d hessian = Eigen::Matrix3d::Zero();  // d² clearance / d p²
};

// Not thread-safe (sources may cache); one per optimization.
class ObstacleDistance {
 public:
  virtual ~ObstacleDistance() = default;
  virtual ObstacleProbe Probe(const Vec3& p_m) = 0;
};

struct PointCloudDistanceOptions {
  double robot_radius_m = 0.0;
  double cache_voxel_m = 0.15;  // the thesis' 0.15 m
  // Voxels whose centre is farther than this from every point keep one
  // candidate (approximate distance there). Set it where the collision cost
  // is negligible: a few decay lengths beyond its threshold.
  double exact_range_m = 1.5;
};

class PointCloudDistance : public ObstacleDistance {
 public:
  // The tree must outlive this object and not change while it is used.
  // An empty tree gives clearance +infinity with zero derivatives.
  PointCloudDistance(const KdTree& tree, const PointCloudDistanceOptions& options);

  ObstacleProbe Probe(const Vec3& p_m) override;

  std::size_t cached_voxels() const { return cache_.size(); }
  std::uint64_t probes() const { return probes_; }
  std::uint64_t candidate_checks() const { return candidate_checks_; }

 private:
  struct Voxel {
    Vec3 centre_m = Vec3::Zero();
    Eigen::Matrix3Xd points;   // columns, by increasing distance to the centre
    std::vector<double> radius_m;  // those distances
  };
  const Voxel& Candidates(const Vec3& p_m);

  const KdTree& tree_;
  PointCloudDistanceOptions options_;
  double half_diagonal_m_ = 0.0;
  std::unordered_map<std::uint64_t, Voxel> cache_;
  std::uint64_t probes_ = 0;
  std::uint64_t candidate_checks_ = 0;
};

class EsdfDistance : public ObstacleDistance {
 public:
  // Outside the ESDF window the clearance is -robot_radius_m (as if at an
  // obstacle: the window is the known local map) with zero derivatives.
  EsdfDistance(const EsdfMap& esdf, double robot_radius_m) : esdf_(esdf), robot_radius_m_(robot_radius_m) {}
  ObstacleProbe Probe(const Vec3& p_m) override;

 private:
  const EsdfMap& esdf_;
  double robot_radius_m_;
};

// The map bounds as walls for the robot's centre: the clearance is the
// smaller of `inner`'s and the centre's distance to the nearest face of
// `bounds` (negative outside; no radius: the bounds confine the centre, the
// obstacles the body). Beyond the bounds nothing is known, so a curve
// pushed away from the obstacles must not be pushed out of the map. Both
// are 1-Lipschitz, and so is their minimum; derivatives are those of the
// smaller (a face's: its unit normal inward, no curvature).
class BoundedDistance : public ObstacleDistance {
 public:
  // `inner` must outlive this object.
  BoundedDistance(ObstacleDistance& inner, const Box& bounds) : inner_(inner), bounds_(bounds) {}
  ObstacleProbe Probe(const Vec3& p_m) override;

 private:
  ObstacleDistance& inner_;
  Box bounds_;
};

}  // namespace aloft
