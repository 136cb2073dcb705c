// GRADIENT: the planner of thesis ch. 3. A collision-free initial path
// (given by the caller, or the coarse-to-fine wave of fast marching on the
// ESDF at one uniform speed: a shortest traversable path), then the two-step schedule of
// §3.2.4 on the piecewise polynomial of optimize/gradient_trajectory:
//   1. collision cost only, on the joint positions of the rest-to-rest
//      polyline (waypoints pushed away from the obstacles); a small share of
//      the smoothness term keeps that problem well posed where the collision
//      cost is flat;
//   2. times re-allocated to the moved waypoints (conservative rest-to-rest
//      times, as the thesis), every piece re-initialized at rest, then the
//      full cost of eq. 3.2 over all free joint derivatives.
// When both ends are at rest, the result is finally re-timed uniformly so
// that the tightest limit is met with equality (a uniform time scaling
// keeps the geometry, so the clearance is unchanged): the rest-to-rest
// allocation is slow by design. The independent verifier decides the
// outcome; a trajectory that comes too close or breaks a limit is returned
// as VERIFICATION_FAILED, never as SUCCESS.
#pragma once

#include <functional>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/stop_condition.h"
#include "planners/common/types.h"
#include "planners/map/esdf.h"
#include "planners/optimize/gradient_trajectory.h"
#include "planners/optimize/obstacle_distance.h"
#include "planners/pipeline/planner.h"
#include "planners/search/fast_marching.h"

namespace aloft {

struct GradientPlannerOptions {
  Limits limits;
  bool per_axis_limits = false;
  // Verified clearance: distance to the obstacles minus the robot radius
  // must stay >= safety_margin_m. The robot radius itself lives in the
  // distance source and the clearance function.
  double safety_margin_m = 0.1;
  // Weights and shapes of eq. 3.2; limits, per-axis flag and smoothness
  // reference are set from above.
  GradientCostOptions cost;
  GradientBackend backend = GradientBackend::kNewtonTrustRegion;
  int first_stage_iterations = 15;
  double first_stage_smoothness_share = 0.01;  // of cost.smoothness_weight
  int max_iterations = 50;                     // second stage
  // Initial path pieces longer than this are split, so that every stretch
  // of the curve has joints to bend with.
  double max_segment_length_m = 1.5;
  // The front end (when no path is given): fast marching with the robot
  // radius and margin of the other grid planners; max_speed_mps is taken
  // from the limits. Without a speed_of_clearance the speed is uniform, so
  // the wave's path is a shortest traversable one and its heuristic tight.
  // The first wave runs on blocks of 4 voxels, as FMM_BEZIER's, halved
  // while the blocks find no way (A* over the 26-neighbour grid took 1.6 s
  // median on 50 x 50 x 5 m forests at 0.1 m). A start or goal that is
  // clear of the radius but within the margin is searched again with
  // margin 0.
  GridSearchOptions search = [] {
    GridSearchOptions s;
    s.coarsening = 4;
    return s;
  }();
  bool fit_time_to_limits = true;
  // Stage 2 for a start or goal in motion (a vehicle replanning in
  // flight), where a uniform re-timing would change the given end
  // velocity: one trapezoidal profile over the whole path, from the
  // start's speed to the goal's, at these fractions of the limits (the
  // rest of each limit is the optimization's room to bend), with every
  // joint moving along it. Rest-to-rest pieces would stop the vehicle at
  // every joint of every local plan.
  double moving_speed_fraction = 0.8;
  double moving_acceleration_fraction = 0.6;
  // A soft feasibility cost cannot promise the limits: a curve that fails
  // verification is optimized again with every duration stretched by this
  // factor (interior joint velocities shrunk by it), up to moving_stretches
  // times. A vehicle close to its goal at speed needs the time to overshoot
  // and come back.
  double moving_stretch_factor = 1.5;
  int moving_stretches = 2;
  // Clearance for the verifier (1-Lipschitz: distance to the map minus the
  // robot radius); unset: clearance is not verified.
  std::function<double(const Vec3&)> clearance_m;
  // The map bounds: walls for the robot's centre in the collision cost
  // (BoundedDistance) and verified. Unset: neither.
  std::optional<Box> bounds;
  StopCondition stop;
};

struct GradientPlanInput {
  State start;
  State goal;
  // Intermediate points of a collision-free initial path; empty: the front
  // end finds one on the ESDF.
  std::vector<Vec3> path_m;
};

struct GradientPlan {
  PlanResult result;
  std::vector<Vec3> initial_path_m;  // start, the path's corners, goal
  GradientOptimization first_stage;
  GradientOptimization second_stage;
  // Where the second stage started: rest-to-rest joints and their times.
  JointDerivatives second_stage_start;
  std::vector<double> second_stage_durations_s;
};

// INVALID_ARGUMENT for non-finite input or invalid limits;
// FAILED_PRECONDITION when the start or goal has negative clearance, or
// when no path is given and there is no ESDF; A*'s errors (OUT_OF_RANGE,
// FAILED_PRECONDITION) as they are. No path is outcome NO_PATH.
absl::StatusOr<GradientPlan> PlanGradient(const GradientPlanInput& input, const EsdfMap* esdf,
                                          ObstacleDistance& distance, const GradientPlannerOptions& options);

// The front end's search: fast marching from start to goal with `search`
// (at one uniform speed, max_speed_mps, unless a speed_of_clearance is
// given: a shortest traversable path); an end that is clear of the robot
// radius but within the margin is searched again with margin 0 (a vehicle
// replanning in flight beside an obstacle). When the wave reached the
// goal, `corners` is its line-of-sight shortcut (ShortcutGridPath) with the
// true start and goal as its ends. Errors as FastMarch's.
struct ShortestGridPath {
  GridSearchResult search;
  double margin_m = 0.0;  // the margin the path was searched with
  std::vector<Vec3> corners;
};
absl::StatusOr<ShortestGridPath> SearchShortestGridPath(const EsdfMap& esdf, const Vec3& start_m, const Vec3& goal_m,
                                                       GridSearchOptions search);

// Greedy line-of-sight shortcut of a grid path: from each kept corner, the
// farthest later node whose straight segment stays on traversable voxels
// (the search's rule), sampled every half voxel. Keeps both ends.
std::vector<Vec3> ShortcutGridPath(const EsdfMap& esdf, const std::vector<GridPathNode>& path,
                                   double robot_radius_m, double margin_m);

}  // namespace aloft
