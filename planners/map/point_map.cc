#include "planners/map/point_map.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/common/timing.h"
#include "planners/common/voxel_key.h"

namespace aloft {

absl::StatusOr<PointMap> PointMap::Create(const PointMapOptions& o) {
  for (const auto& [name, value] : {std::pair<const char*, double>{"density_resolution_m", o.density_resolution_m},
                                    {"delta_m", o.delta_m},
                                    {"observe_range_m", o.observe_range_m}}) {
    ALOFT_RETURN_IF_ERROR(CheckFinite(name, value));
    if (value <= 0.0) return absl::InvalidArgumentError(absl::StrFormat("%s must be > 0, got %g", name, value));
  }
  for (const double v : {o.alpha, o.beta, o.lambda_low, o.lambda_high, o.initial_weight}) {
    ALOFT_RETURN_IF_ERROR(CheckFinite("point map weight parameter", v));
  }
  if (!(o.alpha >= 0.0 && o.alpha < o.beta)) {
    return absl::InvalidArgumentError(absl::StrFormat("need 0 <= alpha < beta, got %g, %g", o.alpha, o.beta));
  }
  if (!(o.lambda_low < o.initial_weight && o.initial_weight < o.lambda_high)) {
    return absl::InvalidArgumentError(absl::StrFormat("need lambda_low < initial_weight < lambda_high, got %g, %g, %g",
                                                      o.lambda_low, o.initial_weight, o.lambda_high));
  }
  PointMap map;
  map.options_ = o;
  return map;
}

std::uint64_t PointMap::VoxelKey(const Point3f& p) const {
  return aloft::VoxelKey(p.cast<double>(), options_.density_resolution_m);
}

bool PointMap::TryAdd(const Point3f& p, double weight) {
  const std::uint64_t key = VoxelKey(p);
  const auto [it, inserted] = voxel_to_point_.emplace(key, static_cast<std::uint32_t>(points_.size()));
  if (!inserted) return false;
  points_.push_back(p);
  weights_.push_back(weight);
  keys_.push_back(key);
  return true;
}

void PointMap::RemoveAt(std::size_t i) {
  voxel_to_point_.erase(keys_[i]);
  const std::size_t last = points_.size() - 1;
  if (i != last) {
    points_[i] = points_[last];
    weights_[i] = weights_[last];
    keys_[i] = keys_[last];
    voxel_to_point_[keys_[i]] = static_cast<std::uint32_t>(i);
  }
  points_.pop_back();
  weights_.pop_back();
  keys_.pop_back();
}

void PointMap::RebuildTree() { tree_.Build(points_); }

PointMapUpdateStats PointMap::InsertScan(const Vec3& origin_m, const std::vector<Point3f>& scan) {
  const auto t0 = std::chrono::steady_clock::now();
  PointMapUpdateStats stats;
  std::vector<Point3f> finite;
  finite.reserve(scan.size());
  for (const Point3f& p : scan) {
    if (p.allFinite()) {
      finite.push_back(p);
    } else {
      ++stats.rejected_non_finite;
    }
  }
  if (origin_m.allFinite()) {
    // Eq. 5.1 for every non-permanent point the scan could have seen.
    const KdTree scan_tree(finite);
    const double range2 = options_.observe_range_m * options_.observe_range_m;
    for (std::size_t i = 0; i < points_.size();) {
      double& w = weights_[i];
      if (w >= options_.lambda_high || (points_[i].cast<double>() - origin_m).squaredNorm() > range2) {
        ++i;
        continue;
      }
      const bool observed = scan_tree.NearestDistance(points_[i].cast<double>()) <= options_.delta_m;
      w = observed ? std::min(w - options_.alpha + options_.beta, options_.lambda_high)
                   : std::max(w - options_.alpha, options_.lambda_low);
      if (w <= options_.lambda_low) {
        RemoveAt(i);  // the last point moves to i: visit i again
        ++stats.removed;
        continue;
      }
      if (w >= options_.lambda_high) ++stats.became_permanent;
      ++i;
    }
  }
  const std::size_t kept = points_.size();
  for (const Point3f& p : finite) {
    if (TryAdd(p, options_.initial_weight)) {
      ++stats.added;
    } else {
      ++stats.rejected_density;
    }
  }
  UpdateTree(kept, stats.removed > 0);
  stats.seconds = SecondsSince(t0);
  return stats;
}

void PointMap::UpdateTree(std::size_t kept, bool removed) {
  // A removal moves points within points_ (RemoveAt): rebuild. Additions
  // only append: index them alone (KdTree::Insert), keeping the tree's
  // OriginalIndex equal to the position in points_.
  if (removed) {
    RebuildTree();
  } else if (points_.size() > kept) {
    tree_.Insert(std::vector<Point3f>(points_.begin() + static_cast<std::ptrdiff_t>(kept), points_.end()));
  }
}

PointMapUpdateStats PointMap::InsertPermanent(const std::vector<Point3f>& points) {
  const auto t0 = std::chrono::steady_clock::now();
  PointMapUpdateStats stats;
  const std::size_t kept = points_.size();
  for (const Point3f& p : points) {
    if (!p.allFinite()) {
      ++stats.rejected_non_finite;
    } else if (TryAdd(p, options_.lambda_high)) {
      ++stats.added;
    } else {
      ++stats.rejected_density;
    }
  }
  UpdateTree(kept, false);
  stats.seconds = SecondsSince(t0);
  return stats;
}

std::size_t PointMap::Crop(const Box& keep) {
  std::size_t removed = 0;
  for (std::size_t i = 0; i < points_.size();) {
    if (keep.Contains(points_[i].cast<double>())) {
      ++i;
    } else {
      RemoveAt(i);
      ++removed;
    }
  }
  if (removed > 0) RebuildTree();
  return removed;
}

void PointMap::Clear() {
  points_.clear();
  weights_.clear();
  keys_.clear();
  voxel_to_point_.clear();
  RebuildTree();
}

std::size_t PointMap::MemoryBytes() const {
  // Points, weights and keys, the hash (about two words per entry plus a
  // bucket pointer) and the tree (its copy of the points, and its nodes).
  return points_.capacity() * sizeof(Point3f) + weights_.capacity() * sizeof(double) +
         keys_.capacity() * sizeof(std::uint64_t) + voxel_to_point_.size() * 4 * sizeof(void*) +
         voxel_to_point_.bucket_count() * sizeof(void*) + tree_.MemoryBytes();
}

Box PointMap::ContentBounds() const {
  if (points_.empty()) return Box{};
  Eigen::Vector3f lo = points_[0], hi = points_[0];
  for (const Point3f& p : points_) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  return Box{lo.cast<double>(), hi.cast<double>()};
}

}  // namespace aloft
