// The simulator's true geometry: solid axis-aligned boxes (a forest's
// pillars), occupied voxels (a world read from a point-cloud or OctoMap
// file) and the ground plane z = 0. Sensors ray-cast against it and the
// vehicle's sphere is checked against it at every physics step; the
// planner never sees it, only what the sensors return.
#pragma once

#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/types.h"
#include "planners/map/esdf.h"
#include "planners/map/forest.h"

namespace aloft {
class OccupancyMap;
}

namespace aloft::sim {

class World {
 public:
  // Solids are indexed on a horizontal grid of cell_m cells.
  World(Box bounds, std::vector<Box> solids, bool ground = true, double cell_m = 2.0);
  static World FromForest(const Forest& forest, const Box& bounds, bool ground = true);
  // Every voxel of resolution_m (on the lattice of bounds.min_m) that holds
  // a point is solid. INVALID_ARGUMENT for empty or non-finite input.
  static absl::StatusOr<World> FromPoints(const std::vector<Point3f>& points, const Box& bounds, double resolution_m,
                                          bool ground = true);
  // The occupied voxels of an OctoMap (.bt bytes) at its resolution.
  static absl::StatusOr<World> FromOctoMap(const std::string& bt_bytes, const Box& bounds, bool ground = true);
  // Adds the voxels of resolution_m (on the lattice of the bounds' lower
  // corner) that hold a point to the solids (a world has one voxel layer;
  // INVALID_ARGUMENT if it has one already, or for empty input).
  absl::Status AddVoxels(const std::vector<Point3f>& points, double resolution_m);
  // By extension: .bt is an OctoMap, anything else a point cloud (PCD, PLY,
  // x y z text) voxelized at resolution_m; the bounds are the file's
  // content, grown by margin_m sideways and from z = 0 up.
  static absl::StatusOr<World> FromFile(const std::string& path, double resolution_m, double margin_m = 2.0,
                                        bool ground = true);

  const Box& bounds() const { return bounds_; }
  const std::vector<Box>& solids() const { return solids_; }
  bool ground() const { return ground_; }

  // The solids whose footprint comes within radius_m of p horizontally
  // (a superset: whole grid cells), for many rays from one place.
  std::vector<int> Near(const Vec3& p, double radius_m) const;
  // Distance along the unit direction to the first surface hit within
  // max_range_m, among `candidates` (from Near) and the ground.
  std::optional<double> RayCast(const Vec3& origin, const Vec3& direction, double max_range_m,
                                const std::vector<int>& candidates) const;
  // Distance from p to the nearest solid or the ground (0 inside one). For
  // voxels, a lower bound (their whole cubes, from the distance field):
  // within a voxel's diagonal of the truth, never above it.
  double Distance(const Vec3& p) const;
  bool has_voxels() const { return grid_ != nullptr; }
  // Inside a solid box, a solid voxel, or below the ground.
  bool SolidAt(const Vec3& p) const;

 private:
  Box bounds_;
  std::vector<Box> solids_;
  bool ground_;
  double cell_m_;
  static absl::StatusOr<World> FromOccupancy(const OccupancyMap& octomap, const Box& bounds, bool ground);

  int nx_ = 0, ny_ = 0;
  std::vector<std::vector<int>> cells_;  // solid indices per cell, row-major
  std::shared_ptr<const EsdfMap> grid_;   // occupied voxels and their distance field
};

// Distance from p to the box (0 inside); ray-box entry distance (slabs),
// nullopt when the ray misses it or it lies behind.
double DistanceToBox(const Box& box, const Vec3& p);
std::optional<double> RayBox(const Box& box, const Vec3& origin, const Vec3& direction);

}  // namespace aloft::sim
