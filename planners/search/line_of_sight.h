// Shortening of grid paths by line of sight on the ESDF (the first step of
// the corridor planners after the search): the fast-marching path follows
// the velocity field of eq. 4.2 voxel by voxel, so it bends where the field
// does and takes a staircase through open space. Replacing stretches of it
// by straight lines whose every voxel is traversable (the same rule as the
// search, Traversable in fast_marching.h) gives a shorter path with the
// same guarantee: every point of it lies in a traversable voxel.
#pragma once

#include <vector>

#include "planners/common/types.h"
#include "planners/map/esdf.h"
#include "planners/search/fast_marching.h"

namespace aloft {

// The voxels a straight segment from a's centre to b's centre passes
// through, in order, a and b included: consecutive voxels share a face
// (where the segment crosses an edge or a corner of the grid, the voxel
// stepped into first along the lower axis is included too, which only adds
// voxels). |b - a|_1 + 1 voxels.
std::vector<Index3> VoxelLine(const Index3& a, const Index3& b);

// Whether every voxel of VoxelLine(a, b) is traversable.
bool LineOfSight(const EsdfMap& esdf, const Index3& a, const Index3& b, double robot_radius_m, double margin_m);

// A face-connected path from the first to the last node of `path` (whose
// nodes must be traversable) made of straight voxel lines between kept
// nodes: from each kept node, the farthest later node found in line of
// sight (doubling then bisecting; line of sight is not monotone along a
// path, so this is greedy, not the fewest corners). Arrival times are the
// distance along the straight lines over max_speed_mps. `corners`, when
// given, receives the kept nodes' indices into the result.
std::vector<GridPathNode> ShortenGridPath(const EsdfMap& esdf, const std::vector<GridPathNode>& path,
                                          double robot_radius_m, double margin_m, double max_speed_mps,
                                          std::vector<int>* corners = nullptr);

}  // namespace aloft
