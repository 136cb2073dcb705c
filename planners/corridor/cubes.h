// The flight corridor of thesis §4.2.3: axis-aligned boxes of traversable
// voxels along a time-indexed grid path.
//
// For the first path node outside the current box, a new box starts as the
// inscribed cube of the node's free ESDF sphere (grown by the previous node's
// voxel, which lies in the previous box) and is inflated one voxel layer at
// a time on each of its six faces while the new layer is traversable. A
// layer is checked before it is added, so no face ever needs backing off.
// Because every box holds the last node of the box before it, consecutive
// boxes overlap by at least one voxel. A box contained in its successor is
// pruned (its predecessor then overlaps the successor). Each box's time is
// the arrival time from entering it (the node before its first node, in the
// overlap) to entering the next one, or to the goal: always positive.
#pragma once

#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/types.h"
#include "planners/map/esdf.h"
#include "planners/search/fast_marching.h"

namespace aloft {

struct CubeCorridorOptions {
  double robot_radius_m = 0.0;
  double margin_m = -1.0;  // as GridSearchOptions::margin_m
  // Inflation stops after this many layers on a face.
  int max_inflation_voxels = 40;
  // Grow the faces that the path leaves through first (the direction from
  // the node before a box's first node to the node travel_lookahead_voxels
  // after it), then all faces; false: all faces round robin from the start
  // (thesis §4.2.3).
  bool grow_along_travel = false;
  int travel_lookahead_voxels = 20;
};

struct CubeCorridor {
  std::vector<Box> boxes;          // world frame, on voxel faces
  std::vector<Index3> lo, hi;      // the same as inclusive global voxel ranges
  std::vector<double> durations_s;  // arrival time spent in each box
  std::vector<int> first_node;     // path node that started each box
};

// INVALID_ARGUMENT for an empty path or one that leaves the traversable
// voxels, or whose consecutive nodes are not face neighbours.
absl::StatusOr<CubeCorridor> BuildCubeCorridor(const EsdfMap& esdf, const std::vector<GridPathNode>& path,
                                               const CubeCorridorOptions& options);

}  // namespace aloft
