// What the vehicle flies. The trajectory server holds the active trajectory
// and its start stamp, samples it into setpoints (position, velocity,
// acceleration, yaw) for the autopilot, and falls back to HOLD when the
// trajectory ends, when the server stops endorsing it, or when the link is
// lost. It never flies a trajectory whose verification did not pass.
//
// Time is the vehicle's clock, passed into every call (the simulator's in
// lockstep, the system's otherwise): nothing here reads a clock.
//
//   IDLE ──valid trajectory──► FOLLOWING ──ends / timeout / link lost──► HOLD
//                                  ▲                                      │
//                                  └──────────valid trajectory────────────┘
//
// Seamless takeover: the bridge asks for a plan from PlanningState(now),
// the reference state `replan_lead_s` ahead, stamped with that time; the
// server's trajectory starts there, and the trajectory server switches to
// it at its start stamp, so position, velocity and acceleration are
// continuous at the switch. One that arrives after its stamp is joined at
// now - start (the difference grows with the cube of the lateness).
//
// HOLD after an interruption is not a step to zero velocity: the setpoint
// brakes along the (verified) path at brake_acceleration_mps2 and then
// hovers where it stopped. After the end of a trajectory it hovers at the
// end, where the trajectory is at rest.
#pragma once

#include <optional>
#include <string>

#include "absl/status/status.h"
#include "planners/common/types.h"
#include "planners/trajectory/polynomial.h"

namespace aloft::bridge {

enum class FlightState { kIdle, kFollowing, kHold };
enum class HoldReason { kNone, kTrajectoryEnded, kNotEndorsed, kLinkLost, kCollisionAhead };
const char* ToString(FlightState state);
const char* ToString(HoldReason reason);

struct TrajectoryServerOptions {
  // FOLLOWING becomes HOLD when the server has not endorsed the trajectory
  // (sent a new one, or answered KEEP) for this long.
  double endorsement_timeout_s = 1.0;
  // Deceleration along the path when HOLD interrupts a trajectory.
  double brake_acceleration_mps2 = 3.0;
  // How far ahead of now PlanningState puts the next plan's start: above
  // the round trip of a plan, so that it arrives before it starts.
  double replan_lead_s = 0.3;
  // When the vehicle is farther than this from the reference, the next
  // plan starts from the measured state instead.
  double max_tracking_error_m = 0.5;
  // Yaw follows the velocity's heading above this speed and stays where it
  // was below it.
  double yaw_min_speed_mps = 0.3;
};
absl::Status Validate(const TrajectoryServerOptions& options);

struct Setpoint {
  double stamp_s = 0.0;
  Vec3 position_m = Vec3::Zero();
  Vec3 velocity_mps = Vec3::Zero();
  Vec3 acceleration_mps2 = Vec3::Zero();
  double yaw_rad = 0.0;  // ENU: from east, counter-clockwise
  FlightState state = FlightState::kIdle;
};

class TrajectoryServer {
 public:
  explicit TrajectoryServer(TrajectoryServerOptions options = {});

  // A trajectory from the server that starts at start_s. Refused
  // (FAILED_PRECONDITION, counted in rejected(), never flown) when its
  // verification did not pass; INVALID_ARGUMENT when it is malformed. It
  // takes over at start_s, or at once when start_s has passed.
  absl::Status Offer(PiecewisePolynomial trajectory, double start_s, bool verification_passed, double now_s);
  // The server answered and kept the current trajectory.
  void Endorse(double now_s);
  // The stream or the server went away.
  void LinkLost(double now_s);
  // The server found the rest of the trajectory in collision with the
  // updated map and had no replacement: brake now, do not wait for the
  // endorsement timeout.
  void CollisionAhead(double now_s);

  // The setpoint for now. The first call's position and yaw are where IDLE
  // hovers until a trajectory arrives.
  Setpoint Sample(double now_s, const Vec3& measured_position_m, double measured_yaw_rad);

  // The state and stamp to plan the next trajectory from: the reference
  // replan_lead_s ahead while it is being tracked, else the measured state
  // now.
  std::pair<double, State> PlanningState(double now_s, const State& measured) const;

  FlightState state() const { return state_; }
  HoldReason hold_reason() const { return hold_reason_; }
  int rejected() const { return rejected_; }
  int accepted() const { return accepted_; }

 private:
  struct Timed {
    PiecewisePolynomial trajectory;
    double start_s = 0.0;
  };
  // The braking profile: the path parameter tau(t) = tau0 + u - u^2 / (2 T)
  // for u = t - t0 in [0, T], the speed along the path falling linearly to
  // zero.
  struct Brake {
    double t0_s = 0.0;
    double tau0_s = 0.0;
    double duration_s = 0.0;
  };

  void Activate(double now_s);
  void StartHold(double now_s, HoldReason reason);
  State Reference(double t_s) const;
  double YawFor(const Vec3& velocity_mps);

  TrajectoryServerOptions options_;
  FlightState state_ = FlightState::kIdle;
  HoldReason hold_reason_ = HoldReason::kNone;
  std::optional<Timed> active_;
  std::optional<Timed> pending_;
  std::optional<Brake> brake_;
  std::optional<Vec3> hover_m_;  // IDLE's and HOLD's position once at rest
  double yaw_rad_ = 0.0;
  bool yaw_set_ = false;
  double endorsed_s_ = 0.0;
  int rejected_ = 0;
  int accepted_ = 0;
};

}  // namespace aloft::bridge
