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
  original_.clear();
  if (points_.empty()) return;
  const std::size_t n = points_.size();

  // Quantize to cubic cells, 16 bits on the widest axis and as many on the
  // others as their extent needs, and interleave the bits most significant
  // first, always from the axis with the most left (the widest remaining
  // extent): sorting by this key orders the points so that every split of
  // the tree is one bit of it, i.e. a cut across the widest side of the
  // node's cell. A linear-time radix sort replaces the median selection per
  // level (O(n log n)) of a median-split build.
  Eigen::Vector3f lo = points_.front(), hi = points_.front();
  for (const Point3f& p : points_) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const Eigen::Vector3d extent = (hi - lo).cast<double>();
  const double cell = std::max(extent.maxCoeff(), 1e-9) / 65536.0;
  int bits[3];
  for (int a = 0; a < 3; ++a) {
    bits[a] = std::clamp(static_cast<int>(std::ceil(std::log2(extent[a] / cell + 1.0))), 0, 16);
  }
  // schedule_[pos]: the axis of key bit pos; its bit within that axis.
  const int total_bits = bits[0] + bits[1] + bits[2];
  schedule_.assign(static_cast<std::size_t>(total_bits), 0);
  std::uint64_t spread[3][2][256] = {};  // key bits of each byte value of each axis' quantized value
  int left[3] = {bits[0], bits[1], bits[2]};
  for (int pos = total_bits - 1; pos >= 0; --pos) {
    int axis = 0;
    for (int a = 1; a < 3; ++a) {
      if (left[a] > left[axis]) axis = a;
    }
    const int bit = --left[axis];
    schedule_[static_cast<std::size_t>(pos)] = static_cast<std::uint8_t>(axis);
    for (int v = 0; v < 256; ++v) {
      if (v & (1 << (bit % 8))) spread[axis][bit / 8][v] |= std::uint64_t{1} << pos;
    }
  }
  std::vector<std::uint64_t> keys(n);
  for (std::size_t i = 0; i < n; ++i) {
    std::uint64_t key = 0;
    for (int a = 0; a < 3; ++a) {
      const double u = (static_cast<double>(points_[i][a]) - lo[a]) / cell;
      const auto q = static_cast<std::uint32_t>(std::clamp(u, 0.0, static_cast<double>((1u << bits[a]) - 1)));
      key |= spread[a][0][q & 0xff] | spread[a][1][(q >> 8) & 0xff];
    }
    keys[i] = key;
  }
  // LSD radix sort of (key, index), 16 bits a pass.
  std::vector<std::uint32_t> order(n), scratch(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = static_cast<std::uint32_t>(i);
  std::vector<std::uint32_t> count(65537);
  for (int shift = 0; shift < total_bits; shift += 16) {
    std::fill(count.begin(), count.end(), 0u);
    for (std::size_t i = 0; i < n; ++i) ++count[((keys[order[i]] >> shift) & 0xffff) + 1];
    for (std::size_t d = 1; d < count.size(); ++d) count[d] += count[d - 1];
    for (std::size_t i = 0; i < n; ++i) scratch[count[(keys[order[i]] >> shift) & 0xffff]++] = order[i];
    order.swap(scratch);
  }
  std::vector<Point3f> sorted(n);
  sorted_keys_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    sorted[i] = points_[order[i]];
    sorted_keys_[i] = keys[order[i]];
  }
  points_ = std::move(sorted);
  original_ = std::move(order);
  nodes_.reserve(2 * n / kLeafSize + 64);
  BuildNode(0, static_cast<std::uint32_t>(n), total_bits - 1);
  sorted_keys_.clear();
  sorted_keys_.shrink_to_fit();
}

std::int32_t KdTree::BuildNode(std::uint32_t begin, std::uint32_t end, int pos) {
  // Skip the bits that do not separate this range (all its keys agree).
  std::uint32_t mid = end;
  while (end - begin > kLeafSize && pos >= 0) {
    const std::uint64_t mask = std::uint64_t{1} << pos;
    // Keys are sorted and share every bit above pos: the first key with bit
    // pos set splits the range.
    mid = static_cast<std::uint32_t>(
        std::partition_point(sorted_keys_.begin() + begin, sorted_keys_.begin() + end,
                             [mask](std::uint64_t k) { return (k & mask) == 0; }) -
        sorted_keys_.begin());
    if (mid != begin && mid != end) break;
    --pos;
  }
  const auto id = static_cast<std::int32_t>(nodes_.size());
  Node node;
  node.begin = begin;
  node.end = end;
  nodes_.push_back(node);
  if (end - begin <= kLeafSize || pos < 0) {
    Eigen::Vector3f lo = points_[begin], hi = points_[begin];
    for (std::uint32_t i = begin + 1; i < end; ++i) {
      lo = lo.cwiseMin(points_[i]);
      hi = hi.cwiseMax(points_[i]);
    }
    nodes_[id].lo = lo;
    nodes_[id].hi = hi;
    return id;
  }
  const std::uint8_t axis = schedule_[static_cast<std::size_t>(pos)];
  const std::int32_t left = BuildNode(begin, mid, pos - 1);
  const std::int32_t right = BuildNode(mid, end, pos - 1);
  // Boxes bottom-up; every left point lies below every right one on the
  // split axis, so the right box's lower face separates them.
  nodes_[id].lo = nodes_[left].lo.cwiseMin(nodes_[right].lo);
  nodes_[id].hi = nodes_[left].hi.cwiseMax(nodes_[right].hi);
  nodes_[id].axis = axis;
  nodes_[id].split = nodes_[right].lo[axis];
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
