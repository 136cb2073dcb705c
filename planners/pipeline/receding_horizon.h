// Receding-horizon planning with the gradient planner (thesis §3.3.3,
// fig. 3.6). A global path leads to the goal (planned with unknown space
// free, or simply the straight line when nothing is known, and planned
// again on the map as known when that blocks it); the local
// planner plans from the vehicle's current state to a local target on the
// global path at the planning horizon Psi_p, and the vehicle flies only the
// first Psi_e (execution horizon) of each local trajectory before the next
// plan. The local planner runs early when the updated map shows a collision
// anywhere on the rest of the current trajectory, and moves the local target to a nearby
// free point when the global path's point there is occupied.
//
// The object keeps one mission's state (global path, current trajectory,
// its start time). Not thread-safe; one per vehicle.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/map/esdf.h"
#include "planners/optimize/obstacle_distance.h"
#include "planners/pipeline/gradient_planner.h"

namespace aloft {

struct RecedingHorizonOptions {
  double planning_horizon_m = 5.0;   // Psi_p (the thesis flew 5 m)
  double execution_horizon_m = 2.0;  // Psi_e (the thesis flew 2 m)
  double goal_tolerance_m = 0.1;
  // A local target needs this clearance (beyond the robot radius) or it is
  // moved: to the nearest free point within target_search_radius_m, found
  // on spheres every target_search_step_m.
  double target_clearance_m = 0.4;
  double target_search_radius_m = 2.0;
  double target_search_step_m = 0.2;
  // The rest of the current trajectory (all of it still to fly, not only
  // Psi_e) is checked against the map at this spacing of arc length.
  double collision_check_spacing_m = 0.05;
  // An early replan, before the trajectory is known to collide: a sensor
  // reveals a pillar's flank only as the vehicle comes near, so the
  // clearance along the rest of the trajectory can fall from its planned
  // value to below the margin within a fraction of a second, too late to
  // brake at speed. When it falls below early_replan_clearance_m at a point
  // where it is more than early_replan_drop_m below its value on the map
  // the trajectory was planned on, the local planner runs at once; if that
  // plan fails, the current trajectory (still clear by the margin) stays,
  // and the map of now becomes the reference. 0 turns this off.
  double early_replan_clearance_m = 0.35;
  double early_replan_drop_m = 0.05;
  // Only the next this much arc of the trajectory counts for it (the
  // stretch the vehicle could not brake for later; a drop beyond is
  // replanned for when it comes near, or as a collision).
  double early_replan_ahead_m = 4.0;
  // Local plans keep the robot's centre within this height of the global
  // path's altitudes (and within the local planner's bounds). Unknown
  // space counts as free, and a forward-looking sensor sees a pillar only
  // up to the top of its field of view (a 58 deg camera 5 m away: 2.8 m
  // above itself), so an unbounded plan climbs over the visible part of a
  // pillar into space nobody has seen, and finds the rest of it too close
  // to brake. A vehicle outside the band may return to it: the band
  // always holds its current altitude. 0: unbounded.
  double altitude_band_m = 1.0;
  // A vehicle at rest (at most this speed) with no plan in the band plans
  // in the whole volume: the band is a rule for flying at speed, and a
  // wall of pillars across it would otherwise hold the vehicle for ever.
  double band_release_speed_mps = 0.2;
  // Before each local plan, the global path's next global_check_ahead_m
  // (from the vehicle's projection onto it) is checked against the map as
  // now known, every collision_check_spacing_m; where the robot would touch
  // an obstacle there, the global path is searched again from the vehicle
  // to the goal on that map, unknown space free (§3.3.3; the thesis' global
  // planner is called again when the way is blocked, §1.2): the local
  // front end's shortest-path search (local.search) in the altitude band,
  // or in the whole volume when the band has no way. A local target on a
  // blocked global path leads the vehicle to and fro in front of a wall
  // that the local horizon cannot see around. 0: the global path is kept.
  double global_check_ahead_m = 15.0;
  // The local planner; its stop condition is replaced per update.
  GradientPlannerOptions local;
};

enum class HorizonDecision {
  kFirstPlan,         // no trajectory yet
  kKeep,              // the current trajectory stays
  kExecutionHorizon,  // Psi_e flown (or the trajectory ended short of the goal)
  kCollision,         // the map shows a collision anywhere on the rest of the trajectory
  kClearanceLow,      // the trajectory ahead came closer to the map than on the map it was planned on (early replan)
  kGoalReached,
  kRequested,         // Replan: the caller asked for a plan now
};
const char* ToString(HorizonDecision decision);

struct HorizonStep {
  HorizonDecision decision = HorizonDecision::kKeep;
  std::string reason;
  Vec3 local_target_m = Vec3::Zero();  // when a plan was made
  std::optional<PlanResult> plan;      // when a plan was made (any outcome)
};

// A local planner in place of the gradient planner: a trajectory from
// `current` to `target_m` (at rest) on the maps as they are now, its
// robot's centre within `bounds` when set (the altitude band).
using LocalPlanner = std::function<absl::StatusOr<PlanResult>(
    const State& current, const Vec3& target_m, const std::optional<Box>& bounds, const StopCondition& stop)>;

class RecedingHorizonPlanner {
 public:
  // INVALID_ARGUMENT for an empty or non-finite path or non-positive horizons.
  static absl::StatusOr<RecedingHorizonPlanner> Create(std::vector<Vec3> global_path_m,
                                                       const RecedingHorizonOptions& options);

  // One control step at vehicle time t_s. `clearance_m` is the map's
  // clearance (distance minus robot radius) as now known, used for the
  // collision check and the local target; `esdf` and `distance` feed the
  // local planner. A successful plan replaces the current trajectory, which
  // then starts at t_s; a failed one leaves the current trajectory (if any)
  // in place and is reported.
  absl::StatusOr<HorizonStep> Update(double t_s, const State& current, const EsdfMap& esdf,
                                     ObstacleDistance& distance, const std::function<double(const Vec3&)>& clearance_m,
                                     const StopCondition& stop);

  // A plan now from `current`, whatever the state of the current
  // trajectory (decision kRequested); planning_horizon_m > 0 replaces Psi_p
  // for this plan.
  absl::StatusOr<HorizonStep> Replan(double t_s, const State& current, const EsdfMap& esdf,
                                     ObstacleDistance& distance, const std::function<double(const Vec3&)>& clearance_m,
                                     const StopCondition& stop, double planning_horizon_m = 0.0);

  // Plans with `planner` from now on instead of the gradient planner (the
  // maps passed to Update are then only used for the collision check).
  void set_local_planner(LocalPlanner planner) { local_planner_ = std::move(planner); }
  bool has_local_planner() const { return static_cast<bool>(local_planner_); }

  bool has_trajectory() const { return !trajectory_.empty(); }
  const PiecewisePolynomial& trajectory() const { return trajectory_; }
  double trajectory_start_s() const { return start_s_; }
  const std::vector<Vec3>& global_path_m() const { return global_path_m_; }
  int plans() const { return plans_; }
  int global_plans() const { return global_plans_; }  // global paths searched again

  // The local target for a vehicle at p: the global path's point Psi_p
  // ahead of p's projection onto it (into `bounds` when set), moved to free
  // space within them if needed; nullopt when no free point is near.
  std::optional<Vec3> LocalTarget(const Vec3& p_m, const std::function<double(const Vec3&)>& clearance_m,
                                  double planning_horizon_m = 0.0,
                                  const std::optional<Box>& bounds = std::nullopt) const;

 private:
  RecedingHorizonPlanner() = default;
  // Arc length flown along the current trajectory by local time tau.
  double ArcLengthAt(double tau_s) const;
  // Samples the current trajectory's clearance on the map as now known
  // into clearance_table_m_ (the early replan's reference).
  void RecordClearance(const std::function<double(const Vec3&)>& clearance_m);
  // The local planner's bounds for a vehicle at p: options_.local.bounds
  // cut to the altitude band (unset: no bounds at all).
  std::optional<Box> LocalBounds(const Vec3& p_m) const;
  // The global_check_ahead_m check, and the search when it fails; what it
  // did, for the step's reason ("" when the global path was clear).
  std::string RefreshGlobalPath(const Vec3& p_m, const EsdfMap& esdf,
                                const std::function<double(const Vec3&)>& clearance_m, const StopCondition& stop);
  // Plans from `current` to the local target and, on success, makes the
  // result the current trajectory; fills step's target, plan and reason.
  void PlanNow(double t_s, const State& current, const EsdfMap& esdf, ObstacleDistance& distance,
               const std::function<double(const Vec3&)>& clearance_m, const StopCondition& stop,
               double planning_horizon_m, HorizonStep& step);

  std::vector<Vec3> global_path_m_;
  // The altitude band's floor and ceiling: the first global path's
  // altitudes widened by altitude_band_m (a path searched again stays in
  // this band, or the band would creep with every search).
  double band_low_m_ = 0.0, band_high_m_ = 0.0;
  int global_plans_ = 0;
  RecedingHorizonOptions options_;
  PiecewisePolynomial trajectory_;
  double start_s_ = 0.0;
  std::vector<double> arc_table_m_;  // arc length every kArcStep_s of the trajectory
  // The clearance every kArcStep_s of the trajectory on the map of its
  // plan (or of its last failed early replan): the early replan's reference.
  std::vector<double> clearance_table_m_;
  int plans_ = 0;
  LocalPlanner local_planner_;
};

}  // namespace aloft
