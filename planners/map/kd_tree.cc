#include "planners/map/kd_tree.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <queue>

namespace aloft {

namespace {

// Squared distance from q to the box [lo, hi] (0 inside).
float BoxDistance2(const Eigen::Vector3f& q, const Eigen::Vector3f& lo, const Eigen::Vector3f& hi) {
  const Eigen::Vector3f d = (lo - q).cwiseMax(q - hi).cwiseMax(0.0f);
  return d.squaredNorm();
}

}  // namespace

void KdTree::Build(std::vector<Point3f> points) {
  points_ = std::move(points);
  nodes_.clear();
  if (points_.empty()) return;
  nodes_.reserve(2 * points_.size() / kLeafSize + 1);
  BuildNode(0, static_cast<std::uint32_t>(points_.size()));
}

std::int32_t KdTree::BuildNode(std::uint32_t begin, std::uint32_t end) {
  const auto id = static_cast<std::int32_t>(nodes_.size());
  Node node;
  node.begin = begin;
  node.end = end;
  nodes_.push_back(node);
  Eigen::Vector3f lo = points_[begin], hi = points_[begin];
  for (std::uint32_t i = begin + 1; i < end; ++i) {
    lo = lo.cwiseMin(points_[i]);
    hi = hi.cwiseMax(points_[i]);
  }
  nodes_[id].lo = lo;
  nodes_[id].hi = hi;
  if (end - begin <= kLeafSize) return id;
  // Median split on the widest axis.
  Eigen::Index axis;
  (hi - lo).maxCoeff(&axis);
  const std::uint32_t mid = begin + (end - begin) / 2;
  std::nth_element(points_.begin() + begin, points_.begin() + mid, points_.begin() + end,
                   [axis](const Point3f& a, const Point3f& b) { return a[axis] < b[axis]; });
  nodes_[id].axis = static_cast<std::uint8_t>(axis);
  nodes_[id].split = points_[mid][axis];
  const std::int32_t left = BuildNode(begin, mid);
  const std::int32_t right = BuildNode(mid, end);
  nodes_[id].left = left;
  nodes_[id].right = right;
  return id;
}

// Depth-first search visiting leaves nearest first; `visit(index, d2)` may
// shrink bound2, the squared radius beyond which nothing is visited.
template <typename Visit>
void KdTree::Search(const Eigen::Vector3f& q, float& bound2, Visit&& visit) const {
  if (nodes_.empty()) return;
  std::int32_t stack[128];
  int top = 0;
  stack[top++] = 0;
  while (top > 0) {
    const Node& node = nodes_[stack[--top]];
    if (BoxDistance2(q, node.lo, node.hi) > bound2) continue;
    if (node.left < 0) {
      for (std::uint32_t i = node.begin; i < node.end; ++i) {
        const float d2 = (points_[i] - q).squaredNorm();
        if (d2 <= bound2) visit(static_cast<std::int64_t>(i), d2);
      }
      continue;
    }
    // Push the far child first so the near one is searched first.
    const bool left_first = q[node.axis] < node.split;
    stack[top++] = left_first ? node.right : node.left;
    stack[top++] = left_first ? node.left : node.right;
  }
}

std::pair<double, std::int64_t> KdTree::Nearest(const Vec3& q) const {
  float bound2 = std::numeric_limits<float>::infinity();
  std::int64_t best = -1;
  Search(q.cast<float>(), bound2, [&](std::int64_t i, float d2) {
    if (d2 < bound2 || best < 0) {
      bound2 = d2;
      best = i;
    }
  });
  if (best < 0) return {std::numeric_limits<double>::infinity(), -1};
  // Distance in double from the stored point, as a linear scan computes it.
  return {(points_[best].cast<double>() - q).norm(), best};
}

std::vector<std::int64_t> KdTree::KNearest(const Vec3& q, std::size_t k) const {
  std::vector<std::int64_t> out;
  if (k == 0 || points_.empty()) return out;
  std::priority_queue<std::pair<float, std::int64_t>> heap;  // max-heap of the k best
  float bound2 = std::numeric_limits<float>::infinity();
  Search(q.cast<float>(), bound2, [&](std::int64_t i, float d2) {
    heap.emplace(d2, i);
    if (heap.size() > k) heap.pop();
    if (heap.size() == k) bound2 = heap.top().first;
  });
  out.resize(heap.size());
  for (std::size_t j = heap.size(); j-- > 0;) {
    out[j] = heap.top().second;
    heap.pop();
  }
  return out;
}

std::vector<std::int64_t> KdTree::Radius(const Vec3& q, double radius_m) const {
  std::vector<std::int64_t> out;
  float bound2 = static_cast<float>(radius_m * radius_m);
  Search(q.cast<float>(), bound2, [&](std::int64_t i, float) { out.push_back(i); });
  return out;
}

}  // namespace aloft
