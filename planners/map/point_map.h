// The weighted, density-limited point-cloud map of thesis §5.2.3, searched by
// the point-cloud planners (§5.3.1) through its kd-tree.
//
// * Density limit: space is hashed into voxels of density_resolution_m; a
//   new point is rejected when its voxel already holds one.
// * Weights (eq. 5.1): every scan updates the weight of each point it could
//   have seen (within observe_range_m of the scan origin): observed again
//   (a scan point within delta_m) it gains beta - alpha, else it loses alpha,
//   clamped to [lambda_low, lambda_high]. A point at lambda_low is removed
//   (moving objects, outliers); a point at lambda_high is permanent and no
//   longer updated. Points out of range keep their weight: not seeing what
//   the sensor cannot see is no evidence against it.
// * A bounded volume that slides with the vehicle: Crop() drops everything
//   outside a box.
// * The kd-tree grows with the points a scan adds (KdTree::Insert) and is
//   rebuilt when a scan removes points.
#pragma once

#include <cstddef>
#include <cstdint>
#include <unordered_map>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/types.h"
#include "planners/map/kd_tree.h"
#include "planners/map/raw_points.h"

namespace aloft {

struct PointMapOptions {
  double density_resolution_m = 0.1;
  double alpha = 1.0;           // decrease per scan
  double beta = 3.0;            // increase when observed again
  double delta_m = 0.15;        // "the same point" distance
  double lambda_low = 0.0;      // removed at this weight
  double lambda_high = 10.0;    // permanent at this weight
  double initial_weight = 3.0;  // in (lambda_low, lambda_high)
  double observe_range_m = 30.0;
};

struct PointMapUpdateStats {
  std::size_t added = 0;
  std::size_t rejected_density = 0;
  std::size_t rejected_non_finite = 0;
  std::size_t removed = 0;
  std::size_t became_permanent = 0;
  double seconds = 0.0;  // including the kd-tree rebuild
};

class PointMap {
 public:
  // INVALID_ARGUMENT unless resolutions and distances are positive and
  // finite, 0 <= alpha < beta, and lambda_low < initial_weight < lambda_high.
  static absl::StatusOr<PointMap> Create(const PointMapOptions& options);

  // One scan in world coordinates taken from origin_m: weights of the points
  // in range are updated by eq. 5.1, then the scan's new points are added.
  PointMapUpdateStats InsertScan(const Vec3& origin_m, const std::vector<Point3f>& scan);
  // Adds points as permanent (a prior map) under the density limit.
  PointMapUpdateStats InsertPermanent(const std::vector<Point3f>& points);
  // Drops every point outside the box (the sliding volume).
  std::size_t Crop(const Box& keep);
  void Clear();

  std::size_t size() const { return points_.size(); }
  const std::vector<Point3f>& points() const { return points_; }
  double weight(std::size_t i) const { return weights_[i]; }
  bool permanent(std::size_t i) const { return weights_[i] >= options_.lambda_high; }
  const KdTree& tree() const { return tree_; }
  const PointMapOptions& options() const { return options_; }
  std::size_t MemoryBytes() const;
  Box ContentBounds() const;

 private:
  PointMap() = default;
  std::uint64_t VoxelKey(const Point3f& p) const;
  bool TryAdd(const Point3f& p, double weight);
  void RemoveAt(std::size_t i);
  void RebuildTree();
  // After an update that kept points_[0, kept) in place and appended the
  // rest, unless `removed`.
  void UpdateTree(std::size_t kept, bool removed);

  PointMapOptions options_;
  std::vector<Point3f> points_;
  std::vector<double> weights_;
  std::vector<std::uint64_t> keys_;
  std::unordered_map<std::uint64_t, std::uint32_t> voxel_to_point_;
  KdTree tree_;
};

}  // namespace aloft
