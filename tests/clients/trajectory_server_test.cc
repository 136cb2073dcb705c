#include "clients/bridge/trajectory_server.h"

#include <cmath>
#include <cstdio>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "planners/optimize/min_snap.h"

namespace aloft::bridge {
namespace {

constexpr double kDt = 0.02;  // 50 Hz

// A rest-to-rest minimum-snap trajectory through waypoints, ~2 m/s at most.
PiecewisePolynomial MinSnap(const State& start, std::vector<Vec3> points, double seconds_per_piece) {
  MinSnapProblem problem;
  problem.start = start;
  problem.goal.position_m = points.back();
  points.pop_back();
  problem.waypoints_m = points;
  problem.durations_s.assign(points.size() + 1, seconds_per_piece);
  auto solution = SolveMinSnap(problem);
  EXPECT_TRUE(solution.ok()) << solution.status();
  return solution->trajectory;
}

PiecewisePolynomial Straight() {
  State start;
  start.position_m = Vec3(0, 0, 1);
  return MinSnap(start, {Vec3(3, 1, 1), Vec3(7, -1, 1.5), Vec3(10, 0, 1)}, 2.0);
}

// How far a setpoint lands from where the previous one was heading
// (second-order prediction): a jump shows up here, smooth motion does not.
double Jump(const Setpoint& prev, const Setpoint& next) {
  const double dt = next.stamp_s - prev.stamp_s;
  const Vec3 predicted = prev.position_m + prev.velocity_mps * dt + 0.5 * prev.acceleration_mps2 * dt * dt;
  return (next.position_m - predicted).norm();
}

TEST(TrajectoryServerTest, IdleHoversWhereTheVehicleWasFirstSeen) {
  TrajectoryServer server;
  Setpoint s = server.Sample(0.0, Vec3(1, 2, 3), 0.4);
  EXPECT_EQ(s.state, FlightState::kIdle);
  EXPECT_EQ(s.position_m, Vec3(1, 2, 3));
  EXPECT_EQ(s.velocity_mps, Vec3::Zero());
  EXPECT_DOUBLE_EQ(s.yaw_rad, 0.4);
  s = server.Sample(5.0, Vec3(1.3, 2, 2.8), 0.1);  // drift does not move the hover point
  EXPECT_EQ(s.position_m, Vec3(1, 2, 3));
  EXPECT_DOUBLE_EQ(s.yaw_rad, 0.4);
}

TEST(TrajectoryServerTest, AnUnverifiedOrMalformedTrajectoryIsNeverFlown) {
  TrajectoryServer server;
  server.Sample(0.0, Vec3(0, 0, 1), 0.0);
  EXPECT_EQ(server.Offer(Straight(), 0.0, /*verification_passed=*/false, 0.0).code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(server.Offer(PiecewisePolynomial(), 0.0, true, 0.0).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(server.Offer(Straight(), std::nan(""), true, 0.0).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(server.rejected(), 3);
  for (double t = 0.0; t < 3.0; t += kDt) {
    const Setpoint s = server.Sample(t, Vec3(0, 0, 1), 0.0);
    ASSERT_EQ(s.state, FlightState::kIdle);
    ASSERT_EQ(s.position_m, Vec3(0, 0, 1));
  }
}

TEST(TrajectoryServerTest, FollowsFromTheStartStampAndHoldsAtTheEnd) {
  const PiecewisePolynomial a = Straight();
  TrajectoryServer server;
  server.Sample(0.0, Vec3(0, 0, 1), 0.0);
  ASSERT_TRUE(server.Offer(a, 1.0, true, 0.5).ok());
  EXPECT_EQ(server.Sample(0.98, Vec3(0, 0, 1), 0.0).state, FlightState::kIdle);  // not yet
  double max_error = 0.0;
  Setpoint s;
  for (double t = 1.0; t < 1.0 + a.Duration() - 1e-9; t += kDt) {
    server.Endorse(t);
    s = server.Sample(t, Vec3::Zero(), 0.0);
    ASSERT_EQ(s.state, FlightState::kFollowing) << t;
    max_error = std::max(max_error, (s.position_m - a.Evaluate(t - 1.0)).norm() +
                                        (s.velocity_mps - a.Evaluate(t - 1.0, 1)).norm());
  }
  EXPECT_LT(max_error, 1e-12);
  server.Endorse(1.0 + a.Duration());
  s = server.Sample(1.0 + a.Duration() + kDt, Vec3::Zero(), 0.0);
  EXPECT_EQ(s.state, FlightState::kHold);
  EXPECT_EQ(server.hold_reason(), HoldReason::kTrajectoryEnded);
  EXPECT_LT((s.position_m - Vec3(10, 0, 1)).norm(), 1e-9);
  EXPECT_EQ(s.velocity_mps, Vec3::Zero());
  // Yaw faced the direction of flight and stays where it was at the end.
  const Vec3 v_end = a.Evaluate(a.Duration() - 0.3, 1);
  EXPECT_NEAR(std::cos(s.yaw_rad), v_end.normalized().x(), 0.2);
}

// The bridge plans from PlanningState(now): the next trajectory starts at
// the reference's state replan_lead_s ahead, and takes over at that stamp.
void CheckSeamlessSwitch(double arrival_delay_s, double max_jump_m) {
  const PiecewisePolynomial a = Straight();
  TrajectoryServer server;
  server.Sample(0.0, Vec3(0, 0, 1), 0.0);
  ASSERT_TRUE(server.Offer(a, 0.0, true, 0.0).ok());
  Setpoint prev = server.Sample(0.0, Vec3::Zero(), 0.0);
  double worst = 0.0, worst_at = 0.0;
  bool planned = false, delivered = false;
  double switch_s = 0.0;
  PiecewisePolynomial b;
  for (int k = 1; k * kDt < 9.0; ++k) {
    const double t = k * kDt;
    server.Endorse(t);
    if (!planned && t >= 2.0) {
      State measured;
      measured.position_m = prev.position_m + Vec3(0.05, -0.03, 0.02);  // tracking error
      const auto [stamp, state] = server.PlanningState(t, measured);
      EXPECT_NEAR(stamp, t + 0.3, 1e-12);
      EXPECT_LT((state.position_m - a.Evaluate(stamp)).norm(), 1e-12) << "the reference, not the measurement";
      EXPECT_LT((state.velocity_mps - a.Evaluate(stamp, 1)).norm(), 1e-12);
      b = MinSnap(state, {Vec3(8, 3, 2), Vec3(12, 4, 2)}, 2.5);
      planned = true;
      switch_s = stamp;
    }
    // The answer comes 0.1 s after the request, plus the delay.
    if (planned && !delivered && t >= switch_s - 0.3 + 0.1 + arrival_delay_s - 1e-9) {
      ASSERT_TRUE(server.Offer(b, switch_s, true, t).ok());
      delivered = true;
    }
    const Setpoint s = server.Sample(t, Vec3::Zero(), 0.0);
    if (Jump(prev, s) > worst) {
      worst = Jump(prev, s);
      worst_at = t;
    }
    prev = s;
  }
  EXPECT_GT(switch_s, 2.0);
  std::printf("answer %.2f s late: largest jump %.2e m at t = %.2f s\n", arrival_delay_s, worst, worst_at);
  EXPECT_LT(worst, max_jump_m) << "at t = " << worst_at;
  EXPECT_LT((prev.position_m - Vec3(12, 4, 2)).norm(), 0.5) << "flew the new trajectory";
}

TEST(TrajectoryServerTest, ANewTrajectoryTakesOverWithoutAJump) { CheckSeamlessSwitch(0.0, 1e-3); }
TEST(TrajectoryServerTest, ALateTrajectoryIsJoinedWithoutAJump) { CheckSeamlessSwitch(0.3, 1e-2); }

// The server stops answering: the setpoint brakes along the verified path,
// continuously, and hovers where it stopped.
void CheckBrakeToHold(bool link_lost) {
  const PiecewisePolynomial a = Straight();
  TrajectoryServerOptions options;
  options.endorsement_timeout_s = 1.0;
  options.brake_acceleration_mps2 = 3.0;
  TrajectoryServer server(options);
  server.Sample(0.0, Vec3(0, 0, 1), 0.0);
  ASSERT_TRUE(server.Offer(a, 0.0, true, 0.0).ok());
  const double last_answer_s = 2.0;
  Setpoint prev = server.Sample(0.0, Vec3::Zero(), 0.0);
  double worst_jump = 0.0, hold_s = -1.0, prev_speed = 0.0;
  Vec3 hold_entry = Vec3::Zero();
  for (int k = 1; k * kDt < 8.0; ++k) {
    const double t = k * kDt;
    if (t <= last_answer_s) server.Endorse(t);
    if (link_lost && std::abs(t - 2.5) < 1e-9) server.LinkLost(t);
    const Setpoint s = server.Sample(t, Vec3::Zero(), 0.0);
    worst_jump = std::max(worst_jump, Jump(prev, s));
    if (s.state == FlightState::kHold && hold_s < 0) {
      hold_s = t;
      hold_entry = prev.position_m;
      prev_speed = prev.velocity_mps.norm();
      EXPECT_GT(prev_speed, 0.5);
    }
    if (hold_s >= 0) {
      EXPECT_LE(s.velocity_mps.norm(), prev.velocity_mps.norm() + 1e-9) << "braking only slows down, t = " << t;
      // On the path: some point of the trajectory within a millimetre.
      double nearest = 1e9;
      for (double tau = 0.0; tau <= a.Duration(); tau += 1e-3) nearest = std::min(nearest, (a.Evaluate(tau) - s.position_m).norm());
      EXPECT_LT(nearest, 2e-3) << t;
    }
    prev = s;
  }
  EXPECT_NEAR(hold_s, link_lost ? 2.5 : last_answer_s + options.endorsement_timeout_s + kDt, 1e-6);
  EXPECT_EQ(server.hold_reason(), link_lost ? HoldReason::kLinkLost : HoldReason::kNotEndorsed);
  EXPECT_EQ(prev.velocity_mps, Vec3::Zero());
  const double stop_m = (prev.position_m - hold_entry).norm();
  const double expected_m = prev_speed * prev_speed / (2.0 * options.brake_acceleration_mps2);
  EXPECT_NEAR(stop_m, expected_m, 0.25 * expected_m + 0.05) << "braking distance";
  std::printf("braked from %.2f m/s in %.3f m (v^2/2a = %.3f m); largest jump %.2e m\n", prev_speed, stop_m,
              expected_m, worst_jump);
  EXPECT_LT(worst_jump, 2e-3);
}

TEST(TrajectoryServerTest, NoEndorsementInTimeBrakesAlongThePathToHold) { CheckBrakeToHold(false); }
TEST(TrajectoryServerTest, ALostLinkBrakesAlongThePathToHold) { CheckBrakeToHold(true); }

TEST(TrajectoryServerTest, ACollisionAheadBrakesAtOnce) {
  TrajectoryServer server;
  server.Sample(0.0, Vec3(0, 0, 1), 0.0);
  ASSERT_TRUE(server.Offer(Straight(), 0.0, true, 0.0).ok());
  server.Endorse(2.0);
  const Setpoint before = server.Sample(2.0, Vec3::Zero(), 0.0);
  server.CollisionAhead(2.0);
  EXPECT_EQ(server.state(), FlightState::kHold);
  EXPECT_EQ(server.hold_reason(), HoldReason::kCollisionAhead);
  const Setpoint after = server.Sample(2.02, Vec3::Zero(), 0.0);
  EXPECT_LT(after.velocity_mps.norm(), before.velocity_mps.norm()) << "braking, well before the 1 s timeout";
  EXPECT_LT(Jump(before, after), 2e-3);
}

TEST(TrajectoryServerTest, AValidTrajectoryResumesFollowingAfterHold) {
  TrajectoryServer server;
  server.Sample(0.0, Vec3(0, 0, 1), 0.0);
  ASSERT_TRUE(server.Offer(Straight(), 0.0, true, 0.0).ok());
  server.Sample(1.0, Vec3::Zero(), 0.0);
  server.LinkLost(1.0);
  EXPECT_EQ(server.state(), FlightState::kHold);
  Setpoint s;
  for (double t = 1.0; t < 4.0; t += kDt) s = server.Sample(t, Vec3::Zero(), 0.0);
  EXPECT_EQ(s.velocity_mps, Vec3::Zero());
  State measured;
  measured.position_m = s.position_m;
  const auto [stamp, state] = server.PlanningState(4.0, measured);
  EXPECT_EQ(state.position_m, s.position_m);
  EXPECT_EQ(state.velocity_mps, Vec3::Zero());
  ASSERT_TRUE(server.Offer(MinSnap(state, {Vec3(0, 5, 1)}, 4.0), stamp, true, 4.1).ok());
  EXPECT_EQ(server.Sample(4.2, Vec3::Zero(), 0.0).state, FlightState::kHold);
  EXPECT_EQ(server.Sample(stamp, Vec3::Zero(), 0.0).state, FlightState::kFollowing);
}

TEST(TrajectoryServerTest, PlansFromTheMeasuredStateWhenTrackingIsPoor) {
  TrajectoryServer server;
  server.Sample(0.0, Vec3(0, 0, 1), 0.0);
  ASSERT_TRUE(server.Offer(Straight(), 0.0, true, 0.0).ok());
  State measured;
  measured.position_m = Straight().Evaluate(1.0) + Vec3(0, 0.8, 0);
  measured.velocity_mps = Vec3(1, 0, 0);
  const auto [stamp, state] = server.PlanningState(1.0, measured);
  EXPECT_EQ(stamp, 1.0);
  EXPECT_EQ(state.position_m, measured.position_m);
  EXPECT_EQ(state.velocity_mps, measured.velocity_mps);
}

TEST(TrajectoryServerTest, OptionsAreValidated) {
  EXPECT_TRUE(Validate(TrajectoryServerOptions{}).ok());
  TrajectoryServerOptions bad;
  bad.brake_acceleration_mps2 = 0.0;
  EXPECT_FALSE(Validate(bad).ok());
  bad = {};
  bad.replan_lead_s = -1.0;
  EXPECT_FALSE(Validate(bad).ok());
  bad = {};
  bad.endorsement_timeout_s = std::nan("");
  EXPECT_FALSE(Validate(bad).ok());
}

}  // namespace
}  // namespace aloft::bridge
