// The session's raw point store: points exactly as uploaded (finite, inside
// the session bounds). The weighted point map, occupancy and ESDF layers are
// built from it.
#pragma once

#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "planners/common/types.h"

namespace aloft {

using Point3f = Eigen::Vector3f;

class RawPointStore {
 public:
  void Append(const std::vector<Point3f>& points);
  void Clear() { points_.clear(); bounds_valid_ = false; }
  // Room for n points, so that appending up to n cannot allocate.
  void Reserve(std::size_t n) { points_.reserve(n); }

  const std::vector<Point3f>& points() const { return points_; }
  std::size_t size() const { return points_.size(); }
  std::size_t MemoryBytes() const { return points_.capacity() * sizeof(Point3f); }
  // Bounding box of the stored points; empty box when there are none.
  Box ContentBounds() const;

  // Distance from p to the nearest stored point by linear scan; +infinity
  // when empty. O(n): the reference the kd-tree of the map layers is tested
  // against, and the clearance used before those layers exist.
  double NearestDistanceBruteForce(const Vec3& p) const;

 private:
  std::vector<Point3f> points_;
  Eigen::Vector3f min_ = Eigen::Vector3f::Zero();
  Eigen::Vector3f max_ = Eigen::Vector3f::Zero();
  bool bounds_valid_ = false;
};

}  // namespace aloft
