#include "clients/sim/world.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iterator>
#include <limits>

#include "clients/cpp/cloud_io.h"
#include "planners/map/occupancy.h"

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
  if (grid_) {
    // Voxel traversal (Amanatides and Woo): the entry distance of the
    // first occupied voxel the ray crosses, up to the nearest hit so far.
    const double limit = std::min(best, max_range_m);
    const double r = grid_->resolution_m();
    Index3 g = grid_->IndexOf(origin);
    Vec3 t_max, t_delta;
    Index3 step;
    for (int k = 0; k < 3; ++k) {
      const double d = direction[k];
      step[k] = d > 0 ? 1 : (d < 0 ? -1 : 0);
      const double lower = grid_->options().anchor_m[k] + g[k] * r;  // face of voxel g on axis k
      t_delta[k] = d != 0 ? r / std::abs(d) : std::numeric_limits<double>::infinity();
      t_max[k] = d > 0 ? (lower + r - origin[k]) / d
                       : (d < 0 ? (lower - origin[k]) / d : std::numeric_limits<double>::infinity());
    }
    double t = 0.0;
    while (t <= limit) {
      if (grid_->IsObstacle(g)) {
        best = std::min(best, t);
        break;
      }
      int k = 0;
      if (t_max[1] < t_max[k]) k = 1;
      if (t_max[2] < t_max[k]) k = 2;
      t = t_max[k];
      t_max[k] += t_delta[k];
      g[k] += step[k];
    }
  }
  if (best <= max_range_m) return best;
  return std::nullopt;
}

double World::Distance(const Vec3& p) const {
  double best = ground_ ? std::max(0.0, p.z()) : std::numeric_limits<double>::infinity();
  if (grid_) {
    // Outside the grid nothing is solid (the bound is -infinity there).
    const double c = grid_->ClearanceLowerBound(p);
    if (std::isfinite(c)) best = std::min(best, std::max(0.0, c));
  }
  // Grow the search ring until the nearest solid found cannot be beaten.
  for (double r = cell_m_;; r *= 2.0) {
    for (int i : Near(p, r)) best = std::min(best, DistanceToBox(solids_[static_cast<std::size_t>(i)], p));
    const bool covers_all = r >= (bounds_.max_m - bounds_.min_m).head<2>().norm() + DistanceToBox(bounds_, p);
    if (best <= r || covers_all) return best;
  }
}

}  // namespace aloft::sim

namespace aloft::sim {

namespace {

// The grid over `bounds` at `resolution_m`, its distance field truncated
// at a few metres (collision checks need only the near field).
absl::StatusOr<EsdfMap> EmptyGrid(const Box& bounds, double resolution_m) {
  if (!(resolution_m > 0) || bounds.IsEmpty()) {
    return absl::InvalidArgumentError("voxel world: positive resolution and non-empty bounds needed");
  }
  EsdfOptions o;
  o.resolution_m = resolution_m;
  const Vec3 extent = bounds.max_m - bounds.min_m;
  for (int k = 0; k < 3; ++k) o.dims[k] = static_cast<int>(std::ceil(extent[k] / resolution_m));
  if ((o.dims.array() > 4096).any()) return absl::InvalidArgumentError("voxel world: more than 4096 voxels on an axis");
  o.anchor_m = bounds.min_m;
  o.max_distance_m = 3.0;
  o.max_inside_distance_m = resolution_m;
  return EsdfMap::Create(o, bounds.min_m);
}

}  // namespace

bool World::SolidAt(const Vec3& p) const {
  if (ground_ && p.z() < 0.0) return true;
  if (grid_ && grid_->IsObstacle(grid_->IndexOf(p))) return true;
  for (int i : Near(p, 0.0)) {
    if (solids_[static_cast<std::size_t>(i)].Contains(p)) return true;
  }
  return false;
}

absl::Status World::AddVoxels(const std::vector<Point3f>& points, double resolution_m) {
  if (grid_) return absl::InvalidArgumentError("voxel world: the world has a voxel layer already");
  if (points.empty()) return absl::InvalidArgumentError("voxel world: no points");
  absl::StatusOr<EsdfMap> grid = EmptyGrid(bounds_, resolution_m);
  if (!grid.ok()) return grid.status();
  if (grid->InsertHits(points) == 0) return absl::InvalidArgumentError("voxel world: no point lies in the bounds");
  grid->Rebuild();
  grid_ = std::make_shared<const EsdfMap>(*std::move(grid));
  return absl::OkStatus();
}

absl::StatusOr<World> World::FromPoints(const std::vector<Point3f>& points, const Box& bounds, double resolution_m,
                                        bool ground) {
  World w(bounds, {}, ground);
  if (absl::Status s = w.AddVoxels(points, resolution_m); !s.ok()) return s;
  return w;
}

absl::StatusOr<World> World::FromOctoMap(const std::string& bt_bytes, const Box& bounds, bool ground) {
  absl::StatusOr<OccupancyMap> octomap = OccupancyMap::FromBinary(bt_bytes);
  if (!octomap.ok()) return octomap.status();
  return FromOccupancy(*octomap, bounds, ground);
}

absl::StatusOr<World> World::FromOccupancy(const OccupancyMap& octomap, const Box& bounds, bool ground) {
  absl::StatusOr<EsdfMap> grid = EmptyGrid(bounds, octomap.resolution_m());
  if (!grid.ok()) return grid.status();
  octomap.ExportTo(*grid);
  if (grid->ObstacleCount() == 0) return absl::InvalidArgumentError("voxel world: the OctoMap has no occupied voxel in the bounds");
  grid->Rebuild();
  World w(bounds, {}, ground);
  w.grid_ = std::make_shared<const EsdfMap>(*std::move(grid));
  return w;
}

absl::StatusOr<World> World::FromFile(const std::string& path, double resolution_m, double margin_m, bool ground) {
  // The content grown by the margin sideways and up, and down to the ground.
  const auto grown = [margin_m](Box b) {
    b.min_m -= Vec3(margin_m, margin_m, 0);
    b.min_m.z() = std::min(0.0, b.min_m.z());
    b.max_m += Vec3(margin_m, margin_m, margin_m);
    return b;
  };
  const bool octomap = path.size() > 3 && path.compare(path.size() - 3, 3, ".bt") == 0;
  if (octomap) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return absl::NotFoundError("cannot read '" + path + "'");
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    absl::StatusOr<OccupancyMap> map = OccupancyMap::FromBinary(bytes);
    if (!map.ok()) return map.status();
    return FromOccupancy(*map, grown(map->ContentBounds()), ground);
  }
  absl::StatusOr<std::vector<Point3f>> points = client::ReadPointCloudFile(path);
  if (!points.ok()) return points.status();
  if (points->empty()) return absl::InvalidArgumentError("'" + path + "' holds no points");
  Box b{Vec3::Constant(std::numeric_limits<double>::infinity()), Vec3::Constant(-std::numeric_limits<double>::infinity())};
  for (const Point3f& p : *points) {
    b.min_m = b.min_m.cwiseMin(p.cast<double>());
    b.max_m = b.max_m.cwiseMax(p.cast<double>());
  }
  return FromPoints(*points, grown(b), resolution_m, ground);
}

}  // namespace aloft::sim
