// Local replanning along a repeat trajectory (thesis §7.4.3-7.4.4): a
// temporal window slides over the trajectory the vehicle flies (the global
// repeat trajectory of pipeline/repeat_planner, or that with earlier local
// plans spliced in); the window is checked on the map as now known, and
// when it shows a collision (an obstacle that was not there when the path
// was taught), a uniform cubic B-spline fitted to the window is moved
// around it by the elastic-band optimization of optimize/bspline_replan and
// rejoins the trajectory at the window's end, position to acceleration.
//
// The local trajectory starts at the vehicle's state (the B-spline's first
// three control points give its position, velocity and acceleration) and
// is verified independently: continuity to acceleration, the limits, the
// clearance on the map and the bounds.
//
// RepeatMission keeps one repeat flight's state for a Navigate stream: the
// trajectory flown (the global one, then local plans spliced in ahead of
// the rest of it) and when it started.
#pragma once

#include <functional>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "planners/common/regions.h"
#include "planners/map/esdf.h"
#include "planners/optimize/bspline_replan.h"
#include "planners/pipeline/planner.h"

namespace aloft {

struct RepeatReplanOptions {
  Limits limits;
  double robot_radius_m = 0.3;
  // The sliding window (thesis Fig. 7.10): the trajectory's next window_s
  // is checked, and a local plan rejoins at its end. A blocked window whose
  // end is not clear by rejoin_clearance_m grows by window_growth_s up to
  // max_window_s (or the trajectory's end): the plan cannot rejoin inside
  // an obstacle.
  double window_s = 3.0;
  double window_growth_s = 0.5;
  double max_window_s = 8.0;
  double rejoin_clearance_m = 0.1;
  // ... and it ends at least this long after the last blocked point: time
  // to come back to the trajectory after going around.
  double rejoin_after_s = 1.5;
  // A local plan that fails (clearance or limits) is tried again up to
  // max_window_retries times, its window window_retry_s longer
  // each (within max_window_s).
  int max_window_retries = 2;
  double window_retry_s = 1.5;
  double check_step_s = 0.02;  // the blocked points are sampled this often
  // The B-spline's knot span (thesis: the local trajectory discretized by
  // a given Δt).
  double span_s = 0.2;
  // A vehicle this close to the trajectory's point at the given time (and
  // within on_track_speed_mps of its velocity) is on it: with a clear
  // window it keeps flying it, without a plan.
  double on_track_tolerance_m = 0.1;
  double on_track_speed_mps = 0.2;
  // RepeatMission: at most this many local plans an update (one per
  // blocked stretch of the rest of the trajectory).
  int max_plans_per_update = 4;
  // RepeatMission: a vehicle farther than resync_tolerance_m from the
  // trajectory's point at its time is placed at the nearest point of the
  // last resync_search_s and planned back onto the trajectory.
  double resync_tolerance_m = 0.5;
  double resync_search_s = 5.0;
  // RepeatMission: the first update needs the vehicle this close to the
  // global trajectory's start; the goal is reached this close to its end
  // at most on_track_speed_mps fast.
  double start_tolerance_m = 0.5;
  double goal_tolerance_m = 0.1;
  // Clearance of the window (certified, beyond the robot radius) below
  // which it counts as a collision.
  double collision_clearance_m = 0.0;
  // Elastic band: d0 of eq. 7.17 on the ESDF's trilinear distance beyond
  // the robot radius, and the clearance (`clearance_m`, sampled every
  // 0.025 s) a solve must reach before the verifier checks it: a little
  // above collision_clearance_m, for the verifier's certificate between
  // its samples. The certified clearance lies
  // below the trilinear one, by up to a voxel diagonal less half a voxel
  // (0.12 m at 0.1 m): d0 must leave room for that.
  double expected_clearance_m = 0.4;
  double sampled_clearance_m = 0.02;
  // Weights and refinement of optimize/bspline_replan; its limits,
  // clearances and stop are set from the fields above.
  BsplineReplanOptions bspline;
  // The robot's centre must stay inside these (the map's bounds): the
  // elastic band treats them as walls and the verifier checks them.
  std::optional<Box> bounds;
  StopCondition stop;
};

struct RepeatReplan {
  // The local trajectory from the vehicle's state, rejoining the reference
  // at rejoin_time_s; verified (outcome kSuccess) or not.
  PlanResult result;
  bool replanned = false;       // false: the window is clear and the vehicle on track; result is the window itself
  double rejoin_time_s = 0.0;   // on the reference trajectory
  double window_s = 0.0;        // the window checked (grown when its end was blocked)
  // Certified clearance of the reference in the window on the map now.
  double window_clearance_m = 0.0;
  std::optional<BsplineReplanResult> bspline;  // when replanned
};

// The window of `reference` from time_s checked on the map now: its end
// (grown while blocked, see RepeatReplanOptions) and its certified
// clearance. Requires valid input (ReplanRepeatWindow checks it).
struct RepeatWindow {
  double t0_s = 0.0, t1_s = 0.0;
  double clearance_m = 0.0;  // certified, beyond the robot radius
  bool blocked = false;      // clearance below collision_clearance_m
  double last_blocked_s = 0.0;  // latest sampled time below it (when blocked)
};
RepeatWindow CheckRepeatWindow(const PiecewisePolynomial& reference, double time_s,
                               const std::function<double(const Vec3&)>& clearance_m,
                               const RepeatReplanOptions& options);

// The local B-spline from `current` through `window` of `reference`
// (replanned = true), verified.
absl::StatusOr<RepeatReplan> PlanLocalRepeat(const PiecewisePolynomial& reference, const RepeatWindow& window,
                                             const State& current, const EsdfMap& esdf,
                                             const std::function<double(const Vec3&)>& clearance_m,
                                             const RepeatReplanOptions& options);

// `reference` is the trajectory being flown, `time_s` where on it the
// vehicle is, `current` its state: the window checked, and a local plan
// when it is blocked or the vehicle is off track; else the window itself,
// verified. `clearance_m` is the map's clearance
// (distance minus robot radius, or a lower bound of it) for the checks and
// the verifier; `esdf` gives the elastic band its distances and gradients.
// INVALID_ARGUMENT for non-finite input, a time outside the reference,
// options out of range, or a time at the reference's end (nothing is left
// to fly). A blocked window too short for room (the B-spline has at least
// 4 spans; near the reference's end they shorten) is an outcome.
absl::StatusOr<RepeatReplan> ReplanRepeatWindow(const PiecewisePolynomial& reference, double time_s,
                                                const State& current, const EsdfMap& esdf,
                                                const std::function<double(const Vec3&)>& clearance_m,
                                                const RepeatReplanOptions& options);

enum class RepeatDecision {
  kStart,        // the first update: the global trajectory is flown from now
  kKeep,         // the window is clear
  kCollision,    // the window showed a collision: a local plan was spliced in
  kGoalReached,
  kOffTrack,     // the vehicle was off the trajectory: planned back onto it from where it is
};
const char* ToString(RepeatDecision decision);

struct RepeatStep {
  RepeatDecision decision = RepeatDecision::kKeep;
  std::string reason;
  std::optional<RepeatReplan> replan;  // the last local plan made (any outcome)
  // kStart, and kCollision when every plan succeeded: the whole rest of the
  // trajectory (to the goal) verified on the map now; when it passed, it is
  // trajectory() from t_s.
  std::optional<PlanResult> whole;
};

class RepeatMission {
 public:
  // INVALID_ARGUMENT for an invalid trajectory.
  static absl::StatusOr<RepeatMission> Create(PiecewisePolynomial global, const RepeatReplanOptions& options);

  // One control step at vehicle time t_s (the first call starts the
  // flight: the vehicle must be within start_tolerance_m of the global
  // trajectory's start, else FAILED_PRECONDITION). The rest of the
  // trajectory is checked on the map now; each stretch it blocks gets a
  // local plan (PlanLocalRepeat) from window_s before it, or from the
  // vehicle's state when that is nearer, and when all succeed and the
  // whole rest then verifies, it becomes trajectory(), starting at t_s. A
  // failed plan or verification keeps the trajectory and is reported.
  // `stop` bounds this update's plan (with the options' own).
  absl::StatusOr<RepeatStep> Update(double t_s, const State& current, const EsdfMap& esdf,
                                    const std::function<double(const Vec3&)>& clearance_m,
                                    const StopCondition& stop = StopCondition());

  const PiecewisePolynomial& trajectory() const { return trajectory_; }  // to the goal, at rest
  double trajectory_start_s() const { return start_s_; }
  const Vec3& goal_m() const { return goal_m_; }
  int plans() const { return plans_; }
  bool started() const { return started_; }

 private:
  RepeatMission() = default;
  PiecewisePolynomial trajectory_;
  double start_s_ = 0.0;
  bool started_ = false;
  Vec3 goal_m_ = Vec3::Zero();
  int plans_ = 0;
  RepeatReplanOptions options_;
};

}  // namespace aloft
