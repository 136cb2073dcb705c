#include "clients/bridge/trajectory_server.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"

namespace aloft::bridge {

const char* ToString(FlightState state) {
  switch (state) {
    case FlightState::kIdle: return "IDLE";
    case FlightState::kFollowing: return "FOLLOWING";
    case FlightState::kHold: return "HOLD";
  }
  return "?";
}

const char* ToString(HoldReason reason) {
  switch (reason) {
    case HoldReason::kNone: return "none";
    case HoldReason::kTrajectoryEnded: return "trajectory ended";
    case HoldReason::kNotEndorsed: return "no endorsement from the server in time";
    case HoldReason::kLinkLost: return "link lost";
    case HoldReason::kCollisionAhead: return "collision ahead and no replacement";
  }
  return "?";
}

absl::Status Validate(const TrajectoryServerOptions& o) {
  const double positive[] = {o.endorsement_timeout_s, o.brake_acceleration_mps2, o.max_tracking_error_m};
  for (double v : positive) {
    if (!std::isfinite(v) || v <= 0) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "trajectory server: endorsement_timeout_s, brake_acceleration_mps2 and max_tracking_error_m must be "
          "positive, got %g, %g, %g",
          o.endorsement_timeout_s, o.brake_acceleration_mps2, o.max_tracking_error_m));
    }
  }
  if (!std::isfinite(o.replan_lead_s) || o.replan_lead_s < 0 || !std::isfinite(o.yaw_min_speed_mps) ||
      o.yaw_min_speed_mps < 0) {
    return absl::InvalidArgumentError("trajectory server: replan_lead_s and yaw_min_speed_mps must be >= 0");
  }
  return absl::OkStatus();
}

TrajectoryServer::TrajectoryServer(TrajectoryServerOptions options) : options_(options) {}

absl::Status TrajectoryServer::Offer(PiecewisePolynomial trajectory, double start_s, bool verification_passed,
                                     double now_s) {
  if (!verification_passed) {
    ++rejected_;
    return absl::FailedPreconditionError("the trajectory's verification did not pass; it is not flown");
  }
  if (absl::Status s = trajectory.Validate(); !s.ok()) {
    ++rejected_;
    return absl::InvalidArgumentError(absl::StrCat("malformed trajectory: ", s.message()));
  }
  if (!std::isfinite(start_s)) {
    ++rejected_;
    return absl::InvalidArgumentError("trajectory start stamp is not finite");
  }
  ++accepted_;
  endorsed_s_ = now_s;
  pending_ = Timed{std::move(trajectory), start_s};
  if (start_s <= now_s) Activate(now_s);
  return absl::OkStatus();
}

void TrajectoryServer::Endorse(double now_s) { endorsed_s_ = std::max(endorsed_s_, now_s); }

void TrajectoryServer::LinkLost(double now_s) {
  pending_.reset();
  if (state_ == FlightState::kFollowing) StartHold(now_s, HoldReason::kLinkLost);
}

void TrajectoryServer::CollisionAhead(double now_s) {
  if (state_ == FlightState::kFollowing) StartHold(now_s, HoldReason::kCollisionAhead);
}

void TrajectoryServer::Activate(double /*now_s*/) {
  active_ = std::move(pending_);
  pending_.reset();
  state_ = FlightState::kFollowing;
  hold_reason_ = HoldReason::kNone;
  brake_.reset();
  hover_m_.reset();
}

void TrajectoryServer::StartHold(double now_s, HoldReason reason) {
  state_ = FlightState::kHold;
  hold_reason_ = reason;
  brake_.reset();
  if (reason != HoldReason::kTrajectoryEnded) pending_.reset();
  const PiecewisePolynomial& p = active_->trajectory;
  const double duration = p.Duration();
  const double tau0 = std::clamp(now_s - active_->start_s, 0.0, duration);
  const double speed = p.Evaluate(tau0, 1).norm();
  const double brake_s = speed / options_.brake_acceleration_mps2;
  if (reason == HoldReason::kTrajectoryEnded || tau0 >= duration || brake_s < 1e-3) {
    hover_m_ = p.Evaluate(tau0);
    return;
  }
  brake_ = Brake{now_s, tau0, brake_s};
}

State TrajectoryServer::Reference(double t_s) const {
  State s;
  if (state_ == FlightState::kFollowing) {
    const Timed& in_effect = pending_ && t_s >= pending_->start_s ? *pending_ : *active_;
    const double tau = t_s - in_effect.start_s;
    const PiecewisePolynomial& p = in_effect.trajectory;
    if (tau >= p.Duration()) {
      s.position_m = p.Evaluate(p.Duration());  // at rest there: the trajectories end at rest
      return s;
    }
    return p.StateAt(tau);
  }
  if (brake_ && t_s < brake_->t0_s + brake_->duration_s) {
    // tau(t) = tau0 + u - u^2 / (2T), f = dtau/dt = 1 - u/T:
    // v = P' f, a = P'' f^2 - P' / T, j = P''' f^3 - 3 P'' f / T.
    const PiecewisePolynomial& p = active_->trajectory;
    const double big_t = brake_->duration_s;
    const double u = std::max(0.0, t_s - brake_->t0_s);
    const double tau = brake_->tau0_s + u - u * u / (2.0 * big_t);
    if (tau >= p.Duration()) {
      s.position_m = p.Evaluate(p.Duration());
      return s;
    }
    const double f = 1.0 - u / big_t;
    const Vec3 d1 = p.Evaluate(tau, 1), d2 = p.Evaluate(tau, 2), d3 = p.Evaluate(tau, 3);
    s.position_m = p.Evaluate(tau);
    s.velocity_mps = d1 * f;
    s.acceleration_mps2 = d2 * f * f - d1 / big_t;
    s.jerk_mps3 = d3 * f * f * f - 3.0 * d2 * f / big_t;
    return s;
  }
  if (brake_) {
    const PiecewisePolynomial& p = active_->trajectory;
    const double tau = brake_->tau0_s + 0.5 * brake_->duration_s;
    s.position_m = p.Evaluate(std::min(tau, p.Duration()));
    return s;
  }
  if (hover_m_) s.position_m = *hover_m_;
  return s;
}

double TrajectoryServer::YawFor(const Vec3& velocity_mps) {
  if (velocity_mps.head<2>().norm() > options_.yaw_min_speed_mps) {
    yaw_rad_ = std::atan2(velocity_mps.y(), velocity_mps.x());
  }
  return yaw_rad_;
}

Setpoint TrajectoryServer::Sample(double now_s, const Vec3& measured_position_m, double measured_yaw_rad) {
  if (state_ == FlightState::kIdle && !hover_m_) {
    hover_m_ = measured_position_m;
    yaw_rad_ = measured_yaw_rad;
  }
  if (pending_ && now_s >= pending_->start_s) Activate(now_s);
  if (state_ == FlightState::kFollowing) {
    if (now_s - endorsed_s_ > options_.endorsement_timeout_s) {
      StartHold(now_s, HoldReason::kNotEndorsed);
    } else if (now_s - active_->start_s >= active_->trajectory.Duration()) {
      StartHold(now_s, HoldReason::kTrajectoryEnded);
    }
  }
  const State s = Reference(now_s);
  if (brake_ && now_s >= brake_->t0_s + brake_->duration_s) {
    hover_m_ = s.position_m;  // stopped: hover here from now on
    brake_.reset();
  }
  Setpoint out;
  out.stamp_s = now_s;
  out.position_m = s.position_m;
  out.velocity_mps = s.velocity_mps;
  out.acceleration_mps2 = s.acceleration_mps2;
  out.yaw_rad = YawFor(s.velocity_mps);
  out.state = state_;
  return out;
}

std::pair<double, State> TrajectoryServer::PlanningState(double now_s, const State& measured) const {
  const bool has_reference = state_ != FlightState::kIdle || hover_m_.has_value();
  if (has_reference &&
      (Reference(now_s).position_m - measured.position_m).norm() <= options_.max_tracking_error_m) {
    const double t = now_s + options_.replan_lead_s;
    return {t, Reference(t)};
  }
  return {now_s, measured};
}

}  // namespace aloft::bridge
