// The back end shared by the corridor planners (ch. 4 cubes, ch. 5 spheres):
// time allocation floors, the Bézier program with uniform time stretches
// when it is infeasible, and the independent verification.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/stop_condition.h"
#include "planners/optimize/bezier_corridor.h"
#include "planners/optimize/space_time.h"
#include "planners/pipeline/planner.h"

namespace aloft {

// How the first program's piece durations are set.
enum class TimeAllocation {
  // The planner's own: the boxes' fast-marching arrival times scaled to an
  // average speed (§4.2.3), or the spheres' legs at an average speed
  // (§5.5.2), with the planner's floors.
  kArrivalTimes,
  // A trapezoidal speed profile along the corridor's waypoints
  // (TrapezoidalDurations in optimize/time_heuristic), at the planner's
  // fractions of the limits, from the start's speed to the goal's.
  kTrapezoidal,
};

// The curve both corridor planners fit by default: order 7, continuous to
// jerk at the joints (C^3: the thrust's rate is continuous).
inline BezierCorridorOptions JerkContinuousCurve() {
  BezierCorridorOptions b;
  b.order = 7;
  b.continuity_order = 3;
  return b;
}

// The back end of chs. 4-5 as the thesis states it, on a planner's options
// (FmmBezierPlannerOptions, PointCloudRrtPlannerOptions): order 6 C^2
// curve, the planner's own allocation, three x1.5 stretches, no space-time
// optimization.
template <typename PlannerOptions>
void UseSingleShotBackEnd(PlannerOptions* o) {
  o->bezier = BezierCorridorOptions{};
  o->allocation = TimeAllocation::kArrivalTimes;
  o->max_time_stretches = 3;
  o->stretch_factor = 1.5;
  o->space_time.reset();
}

struct CorridorTrajectoryOptions {
  Limits limits;
  BezierCorridorOptions bezier;  // its limits are replaced by `limits`
  int max_time_stretches = 3;
  double stretch_factor = 1.5;
  // Joint shape and timing improvement after the first feasible solve
  // (optimize/space_time); unset: the single-shot curve.
  std::optional<SpaceTimeOptions> space_time;
  std::function<double(const Vec3&)> clearance_m;  // unset: not verified
  std::optional<Box> bounds;  // the map bounds, verified for the centre; unset: not verified
  StopCondition stop;
};

// The back end's options from a corridor planner's (FmmBezierPlannerOptions,
// PointCloudRrtPlannerOptions, RepeatPlannerOptions): its limits, curve,
// stretches, space-time step and stop; clearance and bounds are the
// planner's to set.
template <typename PlannerOptions>
CorridorTrajectoryOptions BackEndOptions(const PlannerOptions& o) {
  CorridorTrajectoryOptions to;
  to.limits = o.limits;
  to.bezier = o.bezier;
  to.max_time_stretches = o.max_time_stretches;
  to.stretch_factor = o.stretch_factor;
  to.space_time = o.space_time;
  to.stop = o.stop;
  return to;
}

// The shortest piece a trapezoidal allocation gives (a region the path
// only clips).
constexpr double kMinPieceDuration_s = 0.05;

// `limits` with speed and acceleration scaled by the fractions (the
// allocation profiles' limits).
Limits ScaledLimits(const Limits& limits, double speed_fraction, double acceleration_fraction);

// Raises each duration to at least length / (speed_fraction * v_max) (no
// segment is asked to go faster than that on its straight length) and to
// 2 sqrt(length / (accel_fraction * a_max)) (the time to cover it from rest
// to rest at that acceleration). A fraction <= 0 skips its floor.
void FloorSegmentTimes(const std::vector<double>& lengths_m, const Limits& limits, double speed_fraction,
                       double accel_fraction, std::vector<double>* durations_s);

// Solves `problem`, stretching all times when it is infeasible, verifies the
// curve against the corridor, limits, continuity and clearance, and fills
// the outcome, reason (prefixed by `what` on success), trajectory, timings,
// solver reports and verification of `result`. Returns the Bézier pieces
// (empty when there is no trajectory).
absl::StatusOr<std::vector<BezierPiece>> SolveAndVerifyCorridor(BezierCorridorProblem problem,
                                                                const CorridorTrajectoryOptions& options,
                                                                const std::string& what, PlanResult* result);

}  // namespace aloft
