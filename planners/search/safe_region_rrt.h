// Safe-region RRT* on a point cloud (thesis §5.3.2, Alg. 1-2): a tree of
// free spheres. Each node is a sphere whose radius is the kd-tree distance
// to the nearest map point minus a margin; two nodes may be connected only
// when their spheres overlap, so the tree never needs a collision check:
// every straight move between overlapping spheres' centres stays in their
// union. The corridor is the sphere sequence from the start to a sphere
// that contains the goal.
//
// This is the core of Alg. 1-2 (sampling with goal bias, steering onto the
// nearest sphere, parent choice and rewiring by path length through the
// centres, goal containment) and informed sampling once a solution exists.
// Pruning, commitment and the anytime refinement across calls (Alg. 3-4)
// are not implemented yet.
#pragma once

#include <cstddef>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/regions.h"
#include "planners/common/rng.h"
#include "planners/common/stop_condition.h"
#include "planners/common/types.h"
#include "planners/map/kd_tree.h"

namespace aloft {

struct SafeRegionRrtOptions {
  Box bounds;                   // sampling volume
  double margin_m = 0.3;        // robot radius plus safety margin
  double min_radius_m = 0.1;    // smaller spheres are not added
  double max_radius_m = 3.0;    // radii are capped here
  // Two spheres connect only when they overlap at least this deep (sum of
  // radii minus centre distance; 0: any overlap). At most min_radius_m (a
  // new sphere on its nearest's surface overlaps it by its own radius).
  // Demanding 0.1 m lengthened the chains and lowered the curve's success on
  // the forest benchmark (59 % -> 30 %), so it is off by default.
  double min_overlap_m = 0.0;
  double goal_bias = 0.1;       // probability of sampling the goal
  int max_nodes = 10000;
  int max_iterations = 60000;
  // After the goal is reached, keep refining (rewiring) for this many more
  // iterations; 0 stops at the first solution.
  int refine_iterations = 500;
  // Once a solution of cost c exists, sample only in the prolate ellipsoid
  // |x - start| + |x - goal| <= c (informed sampling): no point outside it
  // can lie on a shorter path.
  bool informed_sampling = true;
  StopCondition stop;
};

struct SafeRegionNode {
  Sphere sphere;
  int parent = -1;     // -1 for the root
  double cost_m = 0.0;  // path length through the centres from the root
};

struct SafeRegionRrtResult {
  bool reached = false;
  std::vector<SafeRegionNode> tree;
  std::vector<Sphere> corridor;  // root to goal; empty when not reached
  double path_cost_m = 0.0;      // through the centres, plus the goal leg
  double first_path_cost_m = 0.0;  // of the first solution found
  int iterations = 0;
};

// INVALID_ARGUMENT for non-finite input, an empty box, or bad options;
// FAILED_PRECONDITION when start or goal lies within margin_m of a point.
absl::StatusOr<SafeRegionRrtResult> PlanSafeRegionRrt(const KdTree& map, const Vec3& start_m, const Vec3& goal_m,
                                                      const SafeRegionRrtOptions& options, Rng& rng);

}  // namespace aloft
