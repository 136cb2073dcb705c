// Safe-region RRT* on a point cloud (thesis §5.3.2, Alg. 1-2): a tree of
// free spheres. Each node is a sphere whose radius is the kd-tree distance
// to the nearest map point minus a margin; two nodes may be connected only
// when their spheres overlap, so the tree never needs a collision check:
// every straight move between overlapping spheres' centres stays in their
// union. The corridor is the sphere sequence from the start to a sphere
// that contains the goal.
//
// Alg. 1-2 (sampling with goal bias, steering onto the nearest sphere,
// parent choice and rewiring by path length through the centres, goal
// containment) with informed sampling once a solution exists; and, for a
// tree kept across calls (SafeRegionTree, Alg. 3-4 of §5.3.2):
// branch-and-bound pruning, re-rooting at the node that holds the end of
// the committed trajectory, and re-validation after the map changed
// (spheres shrunk to the new distances, branches that lose their overlap or
// their minimum radius cut, most promising nodes first).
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
  // Sampling volume; spheres are also kept inside it (a radius never
  // exceeds the distance to its faces), so the corridor stays in it.
  Box bounds;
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
  // A steered centre whose sphere would be below min_radius_m is moved
  // away from its nearest point (at most half the nearest sphere's radius,
  // staying inside that sphere) before it is given up: in a narrow passage
  // the steered points hug a wall, the retracted ones its middle.
  bool retract_small_spheres = true;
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
// OUT_OF_RANGE when start or goal lies outside the bounds;
// FAILED_PRECONDITION when either lies within margin_m of a point.
absl::StatusOr<SafeRegionRrtResult> PlanSafeRegionRrt(const KdTree& map, const Vec3& start_m, const Vec3& goal_m,
                                                      const SafeRegionRrtOptions& options, Rng& rng);

// A safe sphere's radius at p: the distance to the nearest map point minus
// the margin, capped at max_radius_m and at the distance to the bounds'
// faces (beyond them nothing is known; the corridor must not leave them).
double SafeRegionRadius(const KdTree& map, const SafeRegionRrtOptions& options, const Vec3& p_m);

// A corridor of fewer, larger spheres along a chain's centre line (start,
// the centres, goal): from each sphere, the farthest sphere centred on the
// line, every step_m, that overlaps it at least min_overlap_m deep, until
// one holds the goal. The tree's chain advances by about one radius a
// sphere (each centre lies on its parent's surface); this one by up to two.
// Every sphere is safe by SafeRegionRadius. Returns `chain` itself where no
// candidate continues the corridor, or when it is not shorter.
// shortcut_radius_m > 0 first shortens the line: from each of its points to
// the farthest later one in reach by a straight way along which every
// step_m holds a sphere of at least that radius (the tree's chain bends at
// every centre; the shortened line only where it must). off_line adds
// candidates centred off the line: from each line sample, up to 4 steps up
// the distance field (away from the nearest point, by the current radius),
// each kept while the sphere grows and still holds the sample.
std::vector<Sphere> ResampleCorridor(const KdTree& map, const std::vector<Sphere>& chain, const Vec3& start_m,
                                     const Vec3& goal_m, const SafeRegionRrtOptions& options, double min_overlap_m,
                                     double step_m, double shortcut_radius_m = 0.0, bool off_line = false);

struct SafeRegionRevalidation {
  int checked = 0;  // nodes re-measured
  int shrunk = 0;   // spheres made smaller to fit the new map
  int cut = 0;      // nodes removed (an invalid node and everything below it)
};

// A safe-region tree that lives across calls (the anytime planner of
// §5.3.2): grown by Grow (Alg. 1-2), kept focused by Prune, moved with the
// vehicle by Reroot and kept valid on a changing map by Revalidate. Costs
// are path lengths through the centres from the root.
class SafeRegionTree {
 public:
  // A tree of the root sphere at start. Errors as PlanSafeRegionRrt's.
  static absl::StatusOr<SafeRegionTree> Create(const KdTree& map, const Vec3& start_m, const Vec3& goal_m,
                                               const SafeRegionRrtOptions& options);

  // Up to options.max_iterations more samples (this call), stopping
  // options.refine_iterations after the goal is first held in this call,
  // at options.max_nodes nodes, or when options.stop fires. Never makes the
  // best path longer. INVALID_ARGUMENT for bad options.
  absl::Status Grow(const KdTree& map, const SafeRegionRrtOptions& options, Rng& rng);

  // Branch and bound (Alg. 3): removes every node whose lower bound cost +
  // |goal - centre| exceeds the best path's cost (a node's descendants
  // have larger bounds, so whole subtrees go). Returns how many.
  int Prune();

  // Re-measures every sphere on `map` (most promising first: ascending
  // lower bound, so parents before children) and shrinks those that now
  // reach into obstacles; a node whose radius falls below min_radius_m or
  // that no longer overlaps its parent is cut with its subtree (Alg. 4).
  SafeRegionRevalidation Revalidate(const KdTree& map, const SafeRegionRrtOptions& options);

  // Makes the node that holds p (deepest inside) the root: the path from
  // the old root is reversed (sphere overlaps are symmetric) and costs are
  // recomputed. FAILED_PRECONDITION when no sphere holds p.
  absl::Status Reroot(const Vec3& p_m);

  bool reached() const { return best_goal_ >= 0; }
  double best_cost_m() const { return best_cost_m_; }
  const Vec3& goal_m() const { return goal_m_; }
  const std::vector<SafeRegionNode>& nodes() const { return nodes_; }
  // True when some sphere holds p.
  bool Holds(const Vec3& p_m) const;
  // The tree, the corridor to the goal and the costs; iterations of the
  // last Grow.
  SafeRegionRrtResult Result() const;

 private:
  SafeRegionTree() = default;
  void ConsiderGoal(int n);
  void FindBestGoal();
  // One step of Alg. 1 towards `sample` from the nearest node: steer, size
  // (retracting a too-small sphere), choose the parent, rewire; adds at
  // most one node.
  void Extend(const KdTree& map, const SafeRegionRrtOptions& options, const Vec3& sample);
  // Keeps the nodes with keep[i] (a set closed under parents), renumbered.
  void Compact(const std::vector<char>& keep);
  void RecomputeCosts();

  // Nearest node and overlapping nodes of a new sphere: a kd-tree over the
  // first indexed_ centres, rebuilt as the tree grows, plus a scan of the
  // rest (the scans over all nodes made each sample O(n)).
  void Index();
  int NearestNode(const Vec3& p, double* distance_m) const;
  std::vector<int> NodesWithin(const Vec3& p, double radius_m) const;

  std::vector<SafeRegionNode> nodes_;
  std::vector<std::vector<int>> children_;
  KdTree index_;
  std::size_t indexed_ = 0;
  int root_ = 0;
  Vec3 goal_m_ = Vec3::Zero();
  int best_goal_ = -1;
  double best_cost_m_ = 0.0;
  double first_cost_m_ = 0.0;
  int last_iterations_ = 0;
};

}  // namespace aloft
