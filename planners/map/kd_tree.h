// Static 3-d tree over a point set: nearest neighbour, k nearest and radius
// search (thesis §3.2.3, §5.2.3 query the map this way). Built in linear
// time: the points are radix-sorted by an interleaved cell key whose every
// bit cuts a cell across its widest side, and the tree's splits are those
// bits (at most 8 points a leaf, except points sharing a 2^-16-of-the-extent
// cell). Rebuilt when the points change. Tested against linear scans.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "planners/common/types.h"
#include "planners/map/raw_points.h"

namespace aloft {

class KdTree {
 public:
  KdTree() = default;
  explicit KdTree(std::vector<Point3f> points) { Build(std::move(points)); }

  void Build(std::vector<Point3f> points);
  std::size_t size() const { return points_.size(); }
  bool empty() const { return points_.empty(); }
  const std::vector<Point3f>& points() const { return points_; }  // in tree order
  // Position in the vector given to Build of the point at tree index i.
  std::uint32_t OriginalIndex(std::size_t i) const { return original_[i]; }

  // Distance to, and index (into points()) of, the nearest point;
  // {+infinity, -1} when empty.
  std::pair<double, std::int64_t> Nearest(const Vec3& q) const;
  double NearestDistance(const Vec3& q) const { return Nearest(q).first; }
  // Indices of the k nearest points, nearest first.
  std::vector<std::int64_t> KNearest(const Vec3& q, std::size_t k) const;
  // Indices of the points within radius_m (inclusive), unordered.
  std::vector<std::int64_t> Radius(const Vec3& q, double radius_m) const;

 private:
  struct Node {
    std::uint32_t begin = 0, end = 0;  // point range [begin, end)
    std::int32_t left = -1, right = -1;
    std::uint8_t axis = 0;
    float split = 0.0f;
    Eigen::Vector3f lo = Eigen::Vector3f::Zero();  // bounding box of the range
    Eigen::Vector3f hi = Eigen::Vector3f::Zero();
  };
  static constexpr std::uint32_t kLeafSize = 8;

  // Node over [begin, end) of the sorted points, split at key bit pos or below.
  std::int32_t BuildNode(std::uint32_t begin, std::uint32_t end, int pos);
  template <typename Visit>
  void Search(const Eigen::Vector3f& q, float& bound2, Visit&& visit) const;

  std::vector<Point3f> points_;
  std::vector<std::uint32_t> original_;  // tree index -> input index
  std::vector<Node> nodes_;
  // Build scratch: the key bits' axes, and the sorted keys while building.
  std::vector<std::uint8_t> schedule_;
  std::vector<std::uint64_t> sorted_keys_;
};

}  // namespace aloft
