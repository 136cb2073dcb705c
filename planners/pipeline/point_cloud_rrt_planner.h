// The planner of thesis ch. 5 on a point cloud: a safe-region RRT* sphere
// corridor on the kd-tree, then a minimum-jerk Bézier curve with every
// control point in its sphere (the SOCP of eq. 5.19), timed by the average
// speed over the corridor (§5.5.2), and the independent verifier.
#pragma once

#include <functional>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/rng.h"
#include "planners/map/kd_tree.h"
#include "planners/optimize/bezier_corridor.h"
#include "planners/optimize/space_time.h"
#include "planners/pipeline/corridor_trajectory.h"
#include "planners/pipeline/planner.h"
#include "planners/search/safe_region_rrt.h"

namespace aloft {

struct PointCloudRrtPlannerOptions {
  Limits limits;
  double robot_radius_m = 0.3;
  // Extra distance kept from the points beyond the robot radius (the sphere
  // radii are the nearest distance minus both).
  double safety_margin_m = 0.05;
  // Its margin is replaced by the two above; its stop (a front-end budget)
  // applies together with `stop` below.
  SafeRegionRrtOptions rrt;
  // Without a kept tree: this many independent trees, one after another
  // from the same generator, and the one whose path through the centres is
  // shortest is kept (a stopped call keeps the best reached so far). A
  // tree's first path fixes the way around the obstacles, and rewiring
  // seldom changes it: on the first 3 maps of limits_bench at 0.1 m
  // (scratch runs) 6000 instead of 500 refinement iterations shortened the
  // flown curve by under 1 %, while 3 / 6 trees flew 1.13 / 1.10x the
  // straight line instead of 1.23x, 31.9 / 30.9 s instead of 33.5 s, for
  // 26 / 54 ms of tree growth instead of 4 ms. 1: the thesis' one tree.
  int trees = 6;
  // The curve's corridor: spheres centred on the tree chain's centre line,
  // every resample_step_m, each the farthest that overlaps the previous at
  // least min_overlap_m deep (ResampleCorridor). 0: the tree's chain.
  double min_overlap_m = 0.2;
  double resample_step_m = 0.1;
  // Shortcut the chain's centre line first, where a straight way keeps
  // spheres of this radius (ResampleCorridor); 0: the centre line as grown.
  double shortcut_radius_m = 0.4;
  // Candidates centred off the line too (ResampleCorridor's off_line).
  bool resample_off_line = true;
  BezierCorridorOptions bezier = JerkContinuousCurve();  // pieces up to its order
  // Per-segment order by the leg's length (§5.4.3): min_order plus one per
  // order_step_m of leg, at most bezier.order; the first and last segments
  // at least 5 (they carry the boundary accelerations). 0: every piece at
  // bezier.order. On the tables 5.1-5.2 benchmark (docs/benchmarks.md),
  // same goals: orders 4-6 take the SOCP's p50 from 11.1 ms (5-6) to
  // 8.6 ms for the same jerk energy (within 0.2 %); 3-6 to 8.2 ms for 4 %
  // more.
  int min_order = 4;
  double order_step_m = 1.0;
  // kTrapezoidal: at the limits along the waypoints (start, the overlaps'
  // middles, goal). kArrivalTimes: average_speed_mps over each leg
  // (§5.5.2) with the floors below.
  TimeAllocation allocation = TimeAllocation::kTrapezoidal;
  double allocation_speed_fraction = 0.8;  // as in FmmBezierPlannerOptions
  double allocation_acceleration_fraction = 0.6;
  double average_speed_mps = 1.0;
  double max_segment_speed_fraction = 0.6;  // as in FmmBezierPlannerOptions
  // Each leg also gets at least 2 sqrt(length / (fraction a_max)): the time
  // to cover it from rest to rest at that acceleration. <= 0: no floor.
  double segment_acceleration_fraction = 0.5;
  int max_time_stretches = 6;
  double stretch_factor = 1.25;
  // As in FmmBezierPlannerOptions; unset: the single-shot curve of ch. 5.
  std::optional<SpaceTimeOptions> space_time = SpaceTimeOptions{};
  StopCondition stop;
};

// The planner as ch. 5 states it: one tree, its chain resampled but not shortcut,
// average-speed allocation at 1 m/s, three x1.5 stretches, order 6 C^2
// single-shot curve (the benchmark runs both).
PointCloudRrtPlannerOptions SingleShotPointCloudRrtOptions();

struct PointCloudRrtPlan {
  PlanResult result;
  SafeRegionRrtResult tree;        // tree.corridor: the chain before shortcutting
  // With a kept tree: whether this call refined it (else it was planted),
  // and what re-validation on the current map did.
  bool refined = false;
  SafeRegionRevalidation revalidation;
  int pruned = 0;
  std::vector<Sphere> corridor;    // the spheres the curve was fitted in
  std::vector<BezierPiece> bezier;
};

// Errors as PlanSafeRegionRrt's; no corridor within the budget is outcome
// NO_PATH, an infeasible curve INFEASIBLE. Clearance is verified against
// the same kd-tree.
//
// With `kept` (the anytime planner of §5.3.2), the tree outlives the call:
// when *kept holds a tree for the same goal with a sphere holding the
// start, it is re-validated on `map` (spheres shrunk, invalid branches cut),
// re-rooted at the start and grown further, then pruned by branch and
// bound; otherwise a new tree is planted there. On a static map the best
// path through the centres never gets longer from call to call.
absl::StatusOr<PointCloudRrtPlan> PlanPointCloudRrt(const KdTree& map, const State& start, const State& goal,
                                                    const PointCloudRrtPlannerOptions& options, Rng& rng,
                                                    std::optional<SafeRegionTree>* kept = nullptr);

}  // namespace aloft
