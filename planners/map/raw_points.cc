#include "planners/map/raw_points.h"

#include <cmath>
#include <limits>

namespace aloft {

void RawPointStore::Append(const std::vector<Point3f>& points) {
  for (const auto& p : points) {
    if (!bounds_valid_) {
      min_ = max_ = p;
      bounds_valid_ = true;
    } else {
      min_ = min_.cwiseMin(p);
      max_ = max_.cwiseMax(p);
    }
  }
  points_.insert(points_.end(), points.begin(), points.end());
}

Box RawPointStore::ContentBounds() const {
  if (!bounds_valid_) return Box{};
  return Box{min_.cast<double>(), max_.cast<double>()};
}

double RawPointStore::NearestDistanceBruteForce(const Vec3& p) const {
  const Eigen::Vector3f q = p.cast<float>();
  float best = std::numeric_limits<float>::infinity();
  for (const auto& x : points_) best = std::min(best, (x - q).squaredNorm());
  return std::sqrt(static_cast<double>(best));
}

}  // namespace aloft
