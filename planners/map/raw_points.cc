#include "planners/map/raw_points.h"

#include <cmath>
#include <limits>
#include <unordered_map>

#include "planners/common/voxel_key.h"

namespace aloft {

RawAdmission RawPointStore::Admit(const std::vector<Point3f>& points) const {
  RawAdmission out;
  if (spacing_m_ <= 0.0) {
    out.fresh = points;
    return out;
  }
  // Against the kept points through the tree; against the batch's own
  // earlier survivors through a hash of spacing-sized cells (a point within
  // spacing_m lies in one of the 27 cells around its own).
  std::unordered_multimap<std::uint64_t, std::uint32_t> cells;
  cells.reserve(points.size());
  const double s = spacing_m_;
  for (const Point3f& p : points) {
    const Vec3 q = p.cast<double>();
    double nearest = tree_.NearestWithin(q, s);
    if (nearest > s) {
      for (int dx = -1; dx <= 1 && nearest > s; ++dx) {
        for (int dy = -1; dy <= 1 && nearest > s; ++dy) {
          for (int dz = -1; dz <= 1 && nearest > s; ++dz) {
            const auto [lo, hi] = cells.equal_range(VoxelKey(q + s * Vec3(dx, dy, dz), s));
            for (auto it = lo; it != hi; ++it) {
              nearest = std::min(nearest, (out.fresh[it->second].cast<double>() - q).norm());
            }
          }
        }
      }
    }
    if (nearest <= s) {
      ++out.dropped;
      out.max_offset_m = std::max(out.max_offset_m, nearest);
      continue;
    }
    cells.emplace(VoxelKey(q, s), static_cast<std::uint32_t>(out.fresh.size()));
    out.fresh.push_back(p);
  }
  return out;
}

void RawPointStore::Commit(RawAdmission admission) {
  if (admission.fresh.empty()) {
    max_offset_m_ = std::max(max_offset_m_, admission.max_offset_m);
    return;
  }
  Eigen::Vector3f lo = tree_.empty() ? admission.fresh.front() : min_;
  Eigen::Vector3f hi = tree_.empty() ? admission.fresh.front() : max_;
  for (const Point3f& p : admission.fresh) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  tree_.Insert(admission.fresh);  // the strong guarantee: all or nothing
  min_ = lo;
  max_ = hi;
  max_offset_m_ = std::max(max_offset_m_, admission.max_offset_m);
}

void RawPointStore::Reserve(std::size_t n) { tree_.Reserve(tree_.size() + n); }

void RawPointStore::Clear() {
  tree_ = KdTree();
  max_offset_m_ = 0.0;
}

Box RawPointStore::ContentBounds() const {
  if (tree_.empty()) return Box{};
  return Box{min_.cast<double>(), max_.cast<double>()};
}

double RawPointStore::NearestDistanceBruteForce(const Vec3& p) const {
  const Eigen::Vector3f q = p.cast<float>();
  float best = std::numeric_limits<float>::infinity();
  for (const auto& x : tree_.points()) best = std::min(best, (x - q).squaredNorm());
  return std::sqrt(static_cast<double>(best));
}

}  // namespace aloft
