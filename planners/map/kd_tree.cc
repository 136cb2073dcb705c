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
  levels_.clear();
  original_.resize(points_.size());
  for (std::size_t i = 0; i < original_.size(); ++i) original_[i] = static_cast<std::uint32_t>(i);
  if (points_.empty()) return;
  nodes_.reserve(2 * points_.size() / kLeafSize + 64);
  BuildLevel(0, static_cast<std::uint32_t>(points_.size()), 0);
}

void KdTree::Insert(const std::vector<Point3f>& points) {
  if (points.empty()) return;
  const std::size_t old_size = points_.size();
  Reserve(old_size + points.size());
  const auto end = static_cast<std::uint32_t>(old_size + points.size());
  auto begin = static_cast<std::uint32_t>(old_size);
  // Merge with the newest trees while the new one is at least half as big:
  // afterwards every tree holds more than twice the points of the next.
  std::size_t merged = 0;
  while (merged < levels_.size()) {
    const Level& newest = levels_[levels_.size() - 1 - merged];
    if (2 * (end - begin) < newest.end - newest.begin) break;
    begin = newest.begin;
    ++merged;
  }
  // Within the reserved capacity: cannot throw.
  for (std::size_t i = 0; i < points.size(); ++i) original_.push_back(static_cast<std::uint32_t>(old_size + i));
  points_.insert(points_.end(), points.begin(), points.end());
  try {
    BuildLevel(begin, end, merged);
  } catch (...) {
    // BuildLevel left the trees as they were: drop the new points again.
    points_.resize(old_size);
    original_.resize(old_size);
    throw;
  }
}

void KdTree::Reserve(std::size_t n) {
  // Geometric growth: a reserve of the exact size at every scan would copy
  // every point at every scan.
  if (n > points_.capacity()) {
    points_.reserve(std::max(n, 2 * points_.capacity()));
    original_.reserve(points_.capacity());
  }
}

std::size_t KdTree::MemoryBytes() const {
  return points_.capacity() * sizeof(Point3f) + original_.capacity() * sizeof(std::uint32_t) +
         nodes_.capacity() * sizeof(Node) + levels_.capacity() * sizeof(Level);
}

void KdTree::BuildLevel(std::uint32_t begin, std::uint32_t end, std::size_t merged) {
  const std::size_t n = end - begin;
  const auto first = points_.cbegin() + begin;

  // Quantize to cubic cells, 16 bits on the widest axis and as many on the
  // others as their extent needs, and interleave the bits most significant
  // first, always from the axis with the most left (the widest remaining
  // extent): sorting by this key orders the points so that every split of
  // the tree is one bit of it, i.e. a cut across the widest side of the
  // node's cell. A linear-time radix sort replaces the median selection per
  // level (O(n log n)) of a median-split build.
  Eigen::Vector3f lo = *first, hi = *first;
  for (std::size_t i = 0; i < n; ++i) {
    lo = lo.cwiseMin(first[i]);
    hi = hi.cwiseMax(first[i]);
  }
  const Eigen::Vector3d extent = (hi - lo).cast<double>();
  const double cell = std::max(extent.maxCoeff(), 1e-9) / 65536.0;
  int bits[3];
  for (int a = 0; a < 3; ++a) {
    bits[a] = std::clamp(static_cast<int>(std::ceil(std::log2(extent[a] / cell + 1.0))), 0, 16);
  }
  // The new tree is built beside the old ones and replaces the merged ones
  // only once it is complete, so that an allocation failure leaves every
  // point indexed as before.
  BuildScratch b;
  b.base = begin;
  // b.schedule[pos]: the axis of key bit pos; its bit within that axis.
  const int total_bits = bits[0] + bits[1] + bits[2];
  b.schedule.assign(static_cast<std::size_t>(total_bits), 0);
  std::uint64_t spread[3][2][256] = {};  // key bits of each byte value of each axis' quantized value
  int left[3] = {bits[0], bits[1], bits[2]};
  for (int pos = total_bits - 1; pos >= 0; --pos) {
    int axis = 0;
    for (int a = 1; a < 3; ++a) {
      if (left[a] > left[axis]) axis = a;
    }
    const int bit = --left[axis];
    b.schedule[static_cast<std::size_t>(pos)] = static_cast<std::uint8_t>(axis);
    for (int v = 0; v < 256; ++v) {
      if (v & (1 << (bit % 8))) spread[axis][bit / 8][v] |= std::uint64_t{1} << pos;
    }
  }
  std::vector<std::uint64_t> keys(n);
  for (std::size_t i = 0; i < n; ++i) {
    std::uint64_t key = 0;
    for (int a = 0; a < 3; ++a) {
      const double u = (static_cast<double>(first[i][a]) - lo[a]) / cell;
      const auto q = static_cast<std::uint32_t>(std::clamp(u, 0.0, static_cast<double>((1u << bits[a]) - 1)));
      key |= spread[a][0][q & 0xff] | spread[a][1][(q >> 8) & 0xff];
    }
    keys[i] = key;
  }
  // LSD radix sort of (key, index), 16 bits a pass; a comparison sort for
  // batches too small to pay for the passes' 2^16 counters.
  std::vector<std::uint32_t> order(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = static_cast<std::uint32_t>(i);
  if (n < kComparisonSortBelow) {
    std::sort(order.begin(), order.end(),
              [&keys](std::uint32_t i, std::uint32_t j) { return keys[i] < keys[j] || (keys[i] == keys[j] && i < j); });
  }
  std::vector<std::uint32_t> scratch(n);
  std::vector<std::uint32_t> count(n < kComparisonSortBelow ? 0 : 65537);
  for (int shift = 0; n >= kComparisonSortBelow && shift < total_bits; shift += 16) {
    std::fill(count.begin(), count.end(), 0u);
    for (std::size_t i = 0; i < n; ++i) ++count[((keys[order[i]] >> shift) & 0xffff) + 1];
    for (std::size_t d = 1; d < count.size(); ++d) count[d] += count[d - 1];
    for (std::size_t i = 0; i < n; ++i) scratch[count[(keys[order[i]] >> shift) & 0xffff]++] = order[i];
    order.swap(scratch);
  }
  b.points.resize(n);
  b.keys.resize(n);
  std::vector<std::uint32_t> sorted_original(n);
  for (std::size_t i = 0; i < n; ++i) {
    b.points[i] = first[order[i]];
    sorted_original[i] = original_[begin + order[i]];
    b.keys[i] = keys[order[i]];
  }
  levels_.reserve(levels_.size() + 1);
  const std::size_t root = nodes_.size();
  try {
    BuildNode(b, begin, end, total_bits - 1);
  } catch (...) {
    nodes_.resize(root);
    throw;
  }
  // Nothing below allocates.
  std::copy(b.points.begin(), b.points.end(), points_.begin() + begin);
  std::copy(sorted_original.begin(), sorted_original.end(), original_.begin() + begin);
  std::size_t first_root = root;
  if (merged > 0) {
    // Move the new nodes down over those of the trees they replace.
    first_root = static_cast<std::size_t>(levels_[levels_.size() - merged].root);
    const auto shift = static_cast<std::int32_t>(root - first_root);
    for (std::size_t i = root; i < nodes_.size(); ++i) {
      Node node = nodes_[i];
      if (node.left >= 0) {
        node.left -= shift;
        node.right -= shift;
      }
      nodes_[i - static_cast<std::size_t>(shift)] = node;
    }
    nodes_.resize(nodes_.size() - static_cast<std::size_t>(shift));
    levels_.resize(levels_.size() - merged);
  }
  levels_.push_back(Level{begin, end, static_cast<std::int32_t>(first_root)});
}

std::int32_t KdTree::BuildNode(const BuildScratch& b, std::uint32_t begin, std::uint32_t end, int pos) {
  // Skip the bits that do not separate this range (all its keys agree).
  std::uint32_t mid = end;
  while (end - begin > kLeafSize && pos >= 0) {
    const std::uint64_t mask = std::uint64_t{1} << pos;
    // Keys are sorted and share every bit above pos: the first key with bit
    // pos set splits the range.
    mid = static_cast<std::uint32_t>(
        std::partition_point(b.keys.begin() + (begin - b.base), b.keys.begin() + (end - b.base),
                             [mask](std::uint64_t k) { return (k & mask) == 0; }) -
        b.keys.begin()) + b.base;
    if (mid != begin && mid != end) break;
    --pos;
  }
  const auto id = static_cast<std::int32_t>(nodes_.size());
  Node node;
  node.begin = begin;
  node.end = end;
  nodes_.push_back(node);
  if (end - begin <= kLeafSize || pos < 0) {
    Eigen::Vector3f lo = b.points[begin - b.base], hi = lo;
    for (std::uint32_t i = begin + 1; i < end; ++i) {
      lo = lo.cwiseMin(b.points[i - b.base]);
      hi = hi.cwiseMax(b.points[i - b.base]);
    }
    nodes_[id].lo = lo;
    nodes_[id].hi = hi;
    return id;
  }
  const std::uint8_t axis = b.schedule[static_cast<std::size_t>(pos)];
  const std::int32_t left = BuildNode(b, begin, mid, pos - 1);
  const std::int32_t right = BuildNode(b, mid, end, pos - 1);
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
  std::int32_t stack[128];
  for (const Level& level : levels_) {
    int top = 0;
    stack[top++] = level.root;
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

double KdTree::NearestWithin(const Vec3& q, double radius_m) const {
  // The search starts with the radius as its bound, so it visits only the
  // cells that reach within it (a far query costs no walk to the nearest).
  float bound2 = static_cast<float>(radius_m * radius_m);
  std::int64_t best = -1;
  Search(q.cast<float>(), bound2, [&](std::int64_t i, float d2) {
    bound2 = d2;
    best = i;
  });
  if (best < 0) return std::numeric_limits<double>::infinity();
  return (points_[best].cast<double>() - q).norm();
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
