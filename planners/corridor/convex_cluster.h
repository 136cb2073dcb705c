// Convex cluster inflation (thesis §7.3.1, Alg. 5-6): the largest convex
// set of traversable voxels grown from a seed, and its convex hull as an
// H-polytope (eq. 7.1), a corridor region for the ch. 7 planner.
//
// A voxel joins the cluster when the straight segment from its centre to
// the centre of every voxel already in it crosses traversable voxels only
// (CHECK_CONVEXITY, by exact voxel traversal). Candidates are the
// 26-neighbours of the voxels that joined in the previous round, taken in
// the order they are discovered; a candidate is checked against the
// cluster as it is at that moment, so an earlier candidate can keep a
// later one out (Fig. 7.5).
//
// The three CPU techniques of §7.3.2, each an option:
// - cube initialization: the cluster starts as the largest axis-aligned
//   cube of traversable voxels grown face by face around the seed (§4.2.3's
//   inflation), then clusters on from its faces. The result can differ
//   from clustering from the seed alone (the cube grows along the axes
//   only); the thesis accepts that for the speed.
// - early termination (Theorem 1): a ray stops, as passed, at the first
//   inner voxel (one whose six face neighbours are all in the cluster).
// - outer-voxel selection (Theorem 2): rays go to the outer voxels only.
// On the discrete grid the two theorems hold up to the voxels a ray cuts
// near an inner or outer voxel's corner; the tests measure how far.
//
// The parallel version (§7.3.3, Alg. 7-9) runs behind the same call, on
// CPU threads (ConvexClusterOptions::threads) or on a device
// (ConvexClusterOptions::device: the CUDA GPU of cluster_cuda_device.h);
// both give the same clusters.
//
// Traversable is the corridor builders' rule (search/fast_marching.h): an
// ESDF value of at least robot radius plus margin, a guarantee for the
// robot's centre anywhere in the voxel. The polytope is the hull of cubes
// around the cluster voxels' centres (hull_half_width_voxels below).
// Qhull's headers stay in the .cc.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/regions.h"
#include "planners/common/types.h"
#include "planners/corridor/cluster_rays.h"
#include "planners/corridor/cluster_rounds.h"
#include "planners/map/esdf.h"

namespace aloft {

struct ConvexClusterOptions {
  double robot_radius_m = 0.0;
  double margin_m = -1.0;  // as GridSearchOptions::margin_m (< 0: one voxel diagonal)
  // The cluster stays within this distance of the seed on each axis (and
  // inside the map's window).
  double max_half_extent_m = 3.0;
  // At most this many voxels (the round that reaches it stops there).
  int max_voxels = 100000;
  bool cube_initialization = true;
  bool early_termination = true;
  bool outer_selection = true;
  // The polytope is the hull of cubes of this half-width (in voxels) around
  // the cluster voxels' centres, in (0, 0.5]. 0.5, the voxels' own cubes,
  // puts the faces on voxel faces, but the hull bulges past the cluster in
  // its concave corners: on the racing benchmark (convex_cluster_bench,
  // BM_Repeat) 1 of 10 repeat trajectories came 9 mm nearer than the robot
  // radius there, and the verifier refused it; with 0.25 none of 10, for
  // 7-29 % more polytopes along the same taught paths.
  double hull_half_width_voxels = 0.25;
  // > 1: the parallel rounds of Alg. 7-9 on this many CPU threads (all of a
  // round's candidates checked at once, the conflicts among them resolved
  // in order afterwards); 1: the serial Alg. 5.
  int threads = 1;
  // When set, the parallel rounds with their convexity checks (Alg. 8) on
  // this device (cluster_rounds.h), `threads` unused.
  std::shared_ptr<const cluster::RoundDevice> device;
};

struct ConvexClusterStats {
  std::int64_t rays = 0;         // segments traversed by CHECK_CONVEXITY
  std::int64_t ray_voxels = 0;   // voxels those traversals visited
  std::int64_t candidates = 0;   // CHECK_CONVEXITY calls
  int rounds = 0;                // iterations of Alg. 5's loop
  int initial_voxels = 0;        // the seed, or the initial cube
};

struct ConvexCluster {
  std::vector<Index3> voxels;  // global voxel indices, in the order they joined
  Polytope polytope;           // { p : n_i . p <= k_i } (eq. 7.1), unit normals
  ConvexClusterStats stats;
};

// INVALID_ARGUMENT for a non-finite seed or options out of range;
// FAILED_PRECONDITION when the seed's voxel is outside the window or not
// traversable; INTERNAL for the device's errors.
absl::StatusOr<ConvexCluster> InflateConvexCluster(const EsdfMap& esdf, const Vec3& seed_m,
                                                   const ConvexClusterOptions& options);

// The voxels whose interior the segment between the centres of voxels a and
// b crosses, in order from a to b (both included): cluster::Traverse
// (cluster_rays.h, exact and in integers, for segments under 2^20 voxels
// an axis) on Eigen indices. The visitor
// returns false to stop; returns whether the traversal ran to b.
template <typename Visit>
bool TraverseVoxels(const Index3& a, const Index3& b, Visit&& visit) {
  return cluster::Traverse(a.data(), b.data(), [&](const int g[3]) { return visit(Index3(g[0], g[1], g[2])); });
}

}  // namespace aloft
