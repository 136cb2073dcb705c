// The global repeat trajectory of thesis §7.4: one Bézier piece per convex
// polytope of a taught corridor (corridor/taught_corridor), minimum jerk,
// continuous to jerk at the joints, every control point inside its
// polytope (eq. 7.6-7.8) and the limits on the hodographs, then the
// space-time coordinate descent of §7.2.3 (optimize/space_time) and the
// independent verification: the corridor planners' back end
// (pipeline/corridor_trajectory) on polytopes.
//
// Times start from a trapezoidal profile along the waypoints start, a deep
// point of each pair of consecutive polytopes' intersection (its Chebyshev
// centre: the centre of the largest ball inside both, a small LP), goal.
#pragma once

#include <functional>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/regions.h"
#include "planners/optimize/bezier_corridor.h"
#include "planners/optimize/space_time.h"
#include "planners/pipeline/corridor_trajectory.h"
#include "planners/pipeline/planner.h"

namespace aloft {

struct RepeatPlannerOptions {
  Limits limits;
  // Order 7, C^3, limits on the norms of velocity and acceleration.
  BezierCorridorOptions bezier = [] {
    BezierCorridorOptions b = JerkContinuousCurve();
    b.per_axis_limits = false;
    b.norm_limits = true;
    return b;
  }();
  // The trapezoidal start at these fractions of the limits (as the
  // corridor planners').
  double allocation_speed_fraction = 0.8;
  double allocation_acceleration_fraction = 0.6;
  int max_time_stretches = 6;
  double stretch_factor = 1.25;
  std::optional<SpaceTimeOptions> space_time = SpaceTimeOptions{};
  std::function<double(const Vec3&)> clearance_m;  // unset: not verified
  std::optional<Box> bounds;                       // unset: not verified
  StopCondition stop;
};

struct RepeatPlan {
  PlanResult result;
  std::vector<Vec3> waypoints_m;    // start, one per joint (Chebyshev centres), goal
  std::vector<double> joint_depth_m;  // radius of each joint's Chebyshev ball
  std::vector<BezierPiece> bezier;  // the native form of result.trajectory
};

// The centre and radius of the largest ball inside both polytopes
// (Chebyshev centre of the intersection, by LP); radius <= 0 when they do
// not overlap with interior. INVALID_ARGUMENT for a polytope without rows
// or with a zero normal.
struct ChebyshevBall {
  Vec3 center_m = Vec3::Zero();
  double radius_m = 0.0;
};
absl::StatusOr<ChebyshevBall> IntersectionCentre(const Polytope& a, const Polytope& b);

// INVALID_ARGUMENT for an empty corridor or non-finite states;
// FAILED_PRECONDITION when the start is not in the first polytope or the
// goal not in the last. Consecutive polytopes that do not overlap give
// outcome INFEASIBLE, naming them; an infeasible curve or a failed
// verification are outcomes too.
absl::StatusOr<RepeatPlan> PlanRepeatTrajectory(const std::vector<Polytope>& corridor, const State& start,
                                                const State& goal, const RepeatPlannerOptions& options);

}  // namespace aloft
