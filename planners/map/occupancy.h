// Probabilistic occupancy on an octree (OctoMap), for maps larger than a
// dense grid affords and for `.bt` files from other tools (thesis §3.3.3).
// OctoMap's headers stay in occupancy.cc.
//
// * Scans are inserted by ray casting from the sensor origin: the cells a
//   ray crosses get a miss, its end cell a hit (hits win within one scan),
//   log-odds clamped (OctoMap's model; the same defaults as the dense grid).
// * Whether space never observed counts as free or occupied is chosen per
//   query (§3.3.3: free for global search, occupied for local safety).
// * A box exports to a dense grid (EsdfMap), which then gives the ESDF.
#pragma once

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/types.h"
#include "planners/map/esdf.h"
#include "planners/map/raw_points.h"

namespace aloft {

class OccupancyMap {
 public:
  // INVALID_ARGUMENT unless the resolution is finite and in [0.001, 100] m
  // and the model is valid (hit > 0 > miss, min < threshold < max).
  static absl::StatusOr<OccupancyMap> Create(double resolution_m, const OccupancyModel& model = {});
  // Parses OctoMap binary tree bytes (a `.bt` file). INVALID_ARGUMENT, with
  // the reason, for anything that is not one.
  static absl::StatusOr<OccupancyMap> FromBinary(const std::string& bt_bytes);

  OccupancyMap(OccupancyMap&&) noexcept;
  OccupancyMap& operator=(OccupancyMap&&) noexcept;
  ~OccupancyMap();

  // Ray-casts a scan (world frame) from origin_m; rays longer than
  // max_range_m (> 0; <= 0 for unlimited) are cut there without a hit.
  // Non-finite points are skipped; returns how many were.
  std::size_t InsertScan(const Vec3& origin_m, const std::vector<Point3f>& points, double max_range_m);
  // One hit per point, no rays (a prior map without sensor origins).
  std::size_t InsertHits(const std::vector<Point3f>& points);

  VoxelState State(const Vec3& p) const;
  bool IsOccupied(const Vec3& p, UnknownAs unknown_as) const;

  // Sets every voxel of `grid`'s window from the octree state at the voxel
  // centre; the grid's own resolution and unknown policy apply.
  void ExportTo(EsdfMap& grid) const;

  std::string ToBinary() const;  // `.bt` bytes (maximum-likelihood states)
  double resolution_m() const;
  std::size_t LeafCount() const;
  std::size_t OccupiedLeafCount() const;
  std::size_t MemoryBytes() const;
  Box ContentBounds() const;  // empty when nothing was observed

 private:
  struct Impl;
  explicit OccupancyMap(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace aloft
