// The planner of thesis ch. 4: fast marching on the ESDF velocity field for
// a time-indexed path, a cube corridor along it, and a minimum-jerk Bézier
// curve in the cubes; the result is checked by the independent verifier.
#pragma once

#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/stop_condition.h"
#include "planners/common/types.h"
#include "planners/corridor/cubes.h"
#include "planners/map/esdf.h"
#include "planners/optimize/bezier_corridor.h"
#include "planners/optimize/space_time.h"
#include "planners/pipeline/corridor_trajectory.h"
#include "planners/pipeline/planner.h"
#include "planners/search/fast_marching.h"

namespace aloft {

struct FmmBezierPlannerOptions {
  Limits limits;
  double robot_radius_m = 0.0;
  // Fast marching (eq. 4.2). max_speed_mps defaults to limits.max_speed_mps.
  // A first wave on blocks of 4 voxels: on the forest-btraj benchmark
  // 9 ms p50 instead of 430 ms, at the same success (docs/benchmarks.md).
  // tanh_shift_m is the trade between length and clearance: the wave runs
  // at half speed where the clearance equals it, so a large shift (the
  // thesis' e = 2.72 m) steers the path far around obstacles and a small
  // one lets it pass them close (down to the margin, which always holds).
  // 0.5 m: in clutter the path stays near the shortest one and the
  // corridor, which only needs traversable voxels, still finds room.
  GridSearchOptions search = [] {
    GridSearchOptions s;
    s.coarsening = 4;
    s.tanh_shift_m = 0.5;
    return s;
  }();
  // Replace the fast-marching path by straight voxel lines in line of sight
  // (search/line_of_sight) before the corridor: same clearance rule, shorter.
  bool shorten_path = true;
  // Clearance the straight lines keep beyond the search's (robot radius plus
  // margin): a line that grazes obstacles seeds boxes too small to carry
  // speed, and many short pieces that condition the program badly.
  // On the forest benchmark 0.4 m: 20 pieces instead of 28 at a length
  // 1.6 % longer, 3x less planning time.
  double shortcut_clearance_m = 0.4;
  CubeCorridorOptions corridor = [] {
    CubeCorridorOptions c;
    c.grow_along_travel = true;
    return c;
  }();
  // Order and objective of the curve; its limits and radius come from above.
  BezierCorridorOptions bezier = JerkContinuousCurve();
  TimeAllocation allocation = TimeAllocation::kTrapezoidal;
  // kTrapezoidal's profile runs at these fractions of the limits: the
  // program's limits hold on the hodograph's control points, which bound
  // the curve from outside, so a profile at the limits themselves is
  // seldom feasible.
  double allocation_speed_fraction = 0.8;
  double allocation_acceleration_fraction = 0.6;
  // kArrivalTimes: the whole corridor takes (length of the path through the
  // box entries) / average_speed_mps. <= 0 keeps the raw arrival times.
  double average_speed_mps = 1.0;
  // No segment gets less time than its straight length over this fraction
  // of the speed limit: arrival times are short where eq. 4.2 is fast, and
  // scaled to the average speed they can ask more than the limit of open
  // stretches (which a uniform stretch of all times then over-corrects).
  // <= 0: no floor.
  double max_segment_speed_fraction = 0.6;
  // When the curve is infeasible for the allocated times, stretch them by
  // stretch_factor and retry, at most this many times.
  int max_time_stretches = 6;
  double stretch_factor = 1.25;
  // Joint shape and timing improvement after the first feasible curve;
  // unset: that curve (the single-shot planner of ch. 4).
  std::optional<SpaceTimeOptions> space_time = SpaceTimeOptions{};
  // Clearance for the verifier (distance to the map's points minus the
  // robot radius); unset: clearance is not verified.
  std::function<double(const Vec3&)> clearance_m;
  // The map bounds (the session's): boxes are clipped to them and the curve
  // is verified inside them. Unset: the ESDF window, not verified.
  std::optional<Box> bounds;
  StopCondition stop;
};

struct FmmBezierPlan {
  PlanResult result;
  std::vector<GridPathNode> path;  // fast-marching path (empty without one)
  CubeCorridor corridor;           // empty without a path
  std::vector<BezierPiece> bezier;  // the native form of result.trajectory
};

// The planner as ch. 4 states it, before the options above changed: the
// thesis' velocity field (shift e), the path as marched, cubes grown round
// robin, arrival-time allocation at 1 m/s, three x1.5 stretches, order 6
// C^2 single-shot curve. For comparison (the benchmark runs both).
FmmBezierPlannerOptions SingleShotFmmBezierOptions();

// Bad input (non-finite states, invalid limits) and start or goal outside
// the ESDF (OUT_OF_RANGE) or not traversable (FAILED_PRECONDITION) are
// errors; no path, an infeasible curve or a failed verification are
// outcomes.
absl::StatusOr<FmmBezierPlan> PlanFmmBezier(const EsdfMap& esdf, const State& start, const State& goal,
                                            const FmmBezierPlannerOptions& options);

// Only the first two stages: path and corridor (FindCorridor(CUBES)).
absl::StatusOr<FmmBezierPlan> FindCubeCorridor(const EsdfMap& esdf, const Vec3& start_m, const Vec3& goal_m,
                                               const FmmBezierPlannerOptions& options);

}  // namespace aloft
