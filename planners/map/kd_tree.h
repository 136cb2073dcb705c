// 3-d tree over a point set: nearest neighbour, k nearest and radius search
// (thesis §3.2.3, §5.2.3 query the map this way). A tree is built in linear
// time: the points are radix-sorted by an interleaved cell key whose every
// bit cuts a cell across its widest side, and the tree's splits are those
// bits (at most 8 points a leaf, except points sharing a 2^-16-of-the-extent
// cell). Tested against linear scans.
//
// Points arrive scan by scan, so the index is a short list of such trees
// (the logarithmic method of Bentley and Saxe): Insert() builds a tree over
// the new points and merges it with the newest trees while it is at least
// half their size, so every tree holds more than twice the points of the
// next and there are at most log2(n / scan) + 1 of them. A point is rebuilt
// O(log n) times over its life instead of once per scan, and a query visits
// each tree with the bound found so far.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "planners/common/types.h"

namespace aloft {

class KdTree {
 public:
  KdTree() = default;
  explicit KdTree(std::vector<Point3f> points) { Build(std::move(points)); }

  // Replaces the points: one tree over all of them.
  void Build(std::vector<Point3f> points);
  // Adds points (amortized O(log n) work per point; see above). Indices into
  // points() of the points already held may change.
  // Strong guarantee: when it throws (allocation), the index is unchanged.
  void Insert(const std::vector<Point3f>& points);
  // Room for n points in all, so that Insert copies without reallocating.
  void Reserve(std::size_t n);
  std::size_t size() const { return points_.size(); }
  bool empty() const { return points_.empty(); }
  std::size_t tree_count() const { return levels_.size(); }
  const std::vector<Point3f>& points() const { return points_; }  // in tree order
  // Position of the point at tree index i in the order it was given: in the
  // vector given to Build, followed by those of each Insert.
  std::uint32_t OriginalIndex(std::size_t i) const { return original_[i]; }
  std::size_t MemoryBytes() const;

  // Distance to, and index (into points()) of, the nearest point;
  // {+infinity, -1} when empty.
  std::pair<double, std::int64_t> Nearest(const Vec3& q) const;
  double NearestDistance(const Vec3& q) const { return Nearest(q).first; }
  // The nearest distance when some point lies within radius_m (inclusive,
  // to float rounding), else +infinity; cheaper than Nearest far from points.
  double NearestWithin(const Vec3& q, double radius_m) const;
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
  // One tree: points_[begin, end) and its nodes, from `root` up to the next
  // tree's root (trees are stored oldest, and largest, first).
  struct Level {
    std::uint32_t begin = 0, end = 0;
    std::int32_t root = 0;
  };
  static constexpr std::uint32_t kLeafSize = 8;
  static constexpr std::size_t kComparisonSortBelow = 2048;

  // The points of the tree being built, in tree order, and their keys;
  // element i is point base + i.
  struct BuildScratch {
    std::uint32_t base = 0;
    std::vector<Point3f> points;
    std::vector<std::uint64_t> keys;
    std::vector<std::uint8_t> schedule;  // the axis of each key bit
  };
  // Builds one tree over points_[begin, end) in place of the `merged`
  // newest trees (whose points are that range's head) and sorts the range
  // (and original_) into tree order.
  void BuildLevel(std::uint32_t begin, std::uint32_t end, std::size_t merged);
  // Node over [begin, end) of the sorted points, split at key bit pos or below.
  std::int32_t BuildNode(const BuildScratch& b, std::uint32_t begin, std::uint32_t end, int pos);
  template <typename Visit>
  void Search(const Eigen::Vector3f& q, float& bound2, Visit&& visit) const;

  std::vector<Point3f> points_;
  std::vector<std::uint32_t> original_;  // tree index -> input index
  std::vector<Node> nodes_;
  std::vector<Level> levels_;
};

}  // namespace aloft
