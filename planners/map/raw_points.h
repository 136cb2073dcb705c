// The session's raw point layer: the points as uploaded (finite, inside the
// session bounds), indexed by a kd-tree that grows scan by scan, under a
// density limit so that a vehicle scanning the same surfaces again and again
// does not grow it.
//
// * Density limit: a point is kept only when no kept point lies within
//   spacing_m of it (nor an earlier point of the same batch); 0 keeps every
//   point. Kept points are therefore more than spacing_m apart, which bounds
//   the layer by the volume scanned, whatever the number of scans.
// * What a dropped point costs: it lies within max_offset_m() of a kept
//   point (the largest such distance actually seen, <= spacing_m), so the
//   distance from any position to the uploaded points is at least the
//   distance to the kept ones minus max_offset_m(). Clearance certified on
//   the layer subtracts it (ClearanceLowerBound).
// * Admission is split from commit: Admit() decides, without changing
//   anything, which points a batch adds (so a caller can check quotas and
//   answer before it commits), Commit() adds them.
#pragma once

#include <cstddef>
#include <vector>

#include "planners/common/types.h"
#include "planners/map/kd_tree.h"

namespace aloft {

// The outcome of Admit(): the points a batch adds, and the largest distance
// from a dropped point of the batch to the point that stands for it.
struct RawAdmission {
  std::vector<Point3f> fresh;
  std::size_t dropped = 0;
  double max_offset_m = 0.0;
};

class RawPointStore {
 public:
  // Keeps every point.
  RawPointStore() = default;
  // Keeps a point only if none kept lies within spacing_m (>= 0, finite).
  explicit RawPointStore(double spacing_m) : spacing_m_(spacing_m) {}

  RawAdmission Admit(const std::vector<Point3f>& points) const;
  // Adds an admission of this store's current state.
  void Commit(RawAdmission admission);
  void Append(const std::vector<Point3f>& points) { Commit(Admit(points)); }
  // Room for n more points, so that committing up to n cannot allocate
  // (the kd-tree's rebuild scratch aside).
  void Reserve(std::size_t n);
  void Clear();

  double spacing_m() const { return spacing_m_; }
  double max_offset_m() const { return max_offset_m_; }
  const KdTree& tree() const { return tree_; }
  const std::vector<Point3f>& points() const { return tree_.points(); }  // in tree order
  std::size_t size() const { return tree_.size(); }
  bool empty() const { return tree_.empty(); }
  std::size_t MemoryBytes() const { return tree_.MemoryBytes(); }
  // Bounding box of the stored points; empty box when there are none.
  Box ContentBounds() const;

  // A lower bound on the distance from p to every point ever admitted:
  // nearest kept point minus max_offset_m(). 1-Lipschitz; +infinity when
  // empty.
  double ClearanceLowerBound(const Vec3& p) const { return tree_.NearestDistance(p) - max_offset_m_; }
  // Distance from p to the nearest stored point by linear scan; +infinity
  // when empty. O(n): the reference the kd-tree is tested against.
  double NearestDistanceBruteForce(const Vec3& p) const;

 private:
  double spacing_m_ = 0.0;
  double max_offset_m_ = 0.0;
  KdTree tree_;
  Eigen::Vector3f min_ = Eigen::Vector3f::Zero();
  Eigen::Vector3f max_ = Eigen::Vector3f::Zero();
};

}  // namespace aloft
