#include "clients/sim/world.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace aloft::sim {

double DistanceToBox(const Box& box, const Vec3& p) {
  const Vec3 outside = (box.min_m - p).cwiseMax(p - box.max_m).cwiseMax(Vec3::Zero());
  return outside.norm();
}

std::optional<double> RayBox(const Box& box, const Vec3& origin, const Vec3& direction) {
  double t_in = 0.0, t_out = std::numeric_limits<double>::infinity();
  for (int k = 0; k < 3; ++k) {
    if (std::abs(direction[k]) < 1e-15) {
      if (origin[k] < box.min_m[k] || origin[k] > box.max_m[k]) return std::nullopt;
      continue;
    }
    double t0 = (box.min_m[k] - origin[k]) / direction[k];
    double t1 = (box.max_m[k] - origin[k]) / direction[k];
    if (t0 > t1) std::swap(t0, t1);
    t_in = std::max(t_in, t0);
    t_out = std::min(t_out, t1);
    if (t_in > t_out) return std::nullopt;
  }
  return t_in;
}

World::World(Box bounds, std::vector<Box> solids, bool ground, double cell_m)
    : bounds_(bounds), solids_(std::move(solids)), ground_(ground), cell_m_(cell_m) {
  nx_ = std::max(1, static_cast<int>(std::ceil((bounds_.max_m.x() - bounds_.min_m.x()) / cell_m_)));
  ny_ = std::max(1, static_cast<int>(std::ceil((bounds_.max_m.y() - bounds_.min_m.y()) / cell_m_)));
  cells_.assign(static_cast<std::size_t>(nx_ * ny_), {});
  for (int i = 0; i < static_cast<int>(solids_.size()); ++i) {
    const Box& b = solids_[static_cast<std::size_t>(i)];
    const int x0 = std::clamp(static_cast<int>(std::floor((b.min_m.x() - bounds_.min_m.x()) / cell_m_)), 0, nx_ - 1);
    const int x1 = std::clamp(static_cast<int>(std::floor((b.max_m.x() - bounds_.min_m.x()) / cell_m_)), 0, nx_ - 1);
    const int y0 = std::clamp(static_cast<int>(std::floor((b.min_m.y() - bounds_.min_m.y()) / cell_m_)), 0, ny_ - 1);
    const int y1 = std::clamp(static_cast<int>(std::floor((b.max_m.y() - bounds_.min_m.y()) / cell_m_)), 0, ny_ - 1);
    for (int y = y0; y <= y1; ++y) {
      for (int x = x0; x <= x1; ++x) cells_[static_cast<std::size_t>(y * nx_ + x)].push_back(i);
    }
  }
}

World World::FromForest(const Forest& forest, const Box& bounds, bool ground) {
  std::vector<Box> solids;
  solids.reserve(forest.pillars.size());
  for (const Pillar& p : forest.pillars) {
    const Vec3 half(0.5 * p.width_m, 0.5 * p.width_m, 0.0);
    solids.push_back({p.center_m - half, p.center_m + half + Vec3(0, 0, p.height_m)});
  }
  return World(bounds, std::move(solids), ground);
}

std::vector<int> World::Near(const Vec3& p, double radius_m) const {
  const int x0 = std::clamp(static_cast<int>(std::floor((p.x() - radius_m - bounds_.min_m.x()) / cell_m_)), 0, nx_ - 1);
  const int x1 = std::clamp(static_cast<int>(std::floor((p.x() + radius_m - bounds_.min_m.x()) / cell_m_)), 0, nx_ - 1);
  const int y0 = std::clamp(static_cast<int>(std::floor((p.y() - radius_m - bounds_.min_m.y()) / cell_m_)), 0, ny_ - 1);
  const int y1 = std::clamp(static_cast<int>(std::floor((p.y() + radius_m - bounds_.min_m.y()) / cell_m_)), 0, ny_ - 1);
  std::vector<int> out;
  for (int y = y0; y <= y1; ++y) {
    for (int x = x0; x <= x1; ++x) {
      const auto& c = cells_[static_cast<std::size_t>(y * nx_ + x)];
      out.insert(out.end(), c.begin(), c.end());
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

std::optional<double> World::RayCast(const Vec3& origin, const Vec3& direction, double max_range_m,
                                     const std::vector<int>& candidates) const {
  double best = std::numeric_limits<double>::infinity();
  for (int i : candidates) {
    const auto t = RayBox(solids_[static_cast<std::size_t>(i)], origin, direction);
    if (t && *t < best) best = *t;
  }
  if (ground_ && direction.z() < -1e-12 && origin.z() >= 0.0) best = std::min(best, -origin.z() / direction.z());
  if (best <= max_range_m) return best;
  return std::nullopt;
}

double World::Distance(const Vec3& p) const {
  double best = ground_ ? std::max(0.0, p.z()) : std::numeric_limits<double>::infinity();
  // Grow the search ring until the nearest solid found cannot be beaten.
  for (double r = cell_m_;; r *= 2.0) {
    for (int i : Near(p, r)) best = std::min(best, DistanceToBox(solids_[static_cast<std::size_t>(i)], p));
    const bool covers_all = r >= (bounds_.max_m - bounds_.min_m).head<2>().norm() + DistanceToBox(bounds_, p);
    if (best <= r || covers_all) return best;
  }
}

}  // namespace aloft::sim
