#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "clients/sim/quadrotor.h"
#include "clients/sim/se3_controller.h"
#include "clients/sim/vehicle.h"
#include "planners/optimize/min_snap.h"

namespace aloft::sim {
namespace {

// Constant thrust straight up against gravity and linear drag, from rest:
// v(t) = (a / k)(1 - e^(-k t)), a = T/m - g, k = c/m.
TEST(QuadrotorTest, VerticalFlightMatchesTheClosedForm) {
  QuadrotorParams params;
  const double thrust = 1.5 * params.hover_thrust_n();
  RigidBodyState s = Quadrotor::HoverAt(params, Vec3(0, 0, 1), 0.0);
  s.thrust_n = thrust;
  Quadrotor quad(params, s);
  const double dt = 0.002;
  for (int i = 0; i < 1000; ++i) quad.Step({thrust, Vec3::Zero()}, dt);
  const double t = 2.0, a = thrust / params.mass_kg - params.gravity_mps2, k = params.drag_n_per_mps / params.mass_kg;
  const double v = a / k * (1.0 - std::exp(-k * t));
  const double z = 1.0 + a / k * (t - (1.0 - std::exp(-k * t)) / k);
  EXPECT_NEAR(quad.state().velocity_mps.z(), v, 1e-9);
  EXPECT_NEAR(quad.state().position_m.z(), z, 1e-9);
  EXPECT_LT(quad.state().position_m.head<2>().norm(), 1e-12);
}

// A constant yaw torque from rest: w = tau t / J_z, yaw = tau t^2 / (2 J_z).
TEST(QuadrotorTest, ConstantTorqueSpinsUpAsTheClosedForm) {
  QuadrotorParams params;
  RigidBodyState s = Quadrotor::HoverAt(params, Vec3(0, 0, 1), 0.0);
  const double tau = 0.01;
  s.torque_nm = Vec3(0, 0, tau);
  Quadrotor quad(params, s);
  for (int i = 0; i < 500; ++i) quad.Step({params.hover_thrust_n(), Vec3(0, 0, tau)}, 0.002);
  const double t = 1.0, jz = params.inertia_kgm2.z();
  EXPECT_NEAR(quad.state().angular_velocity_radps.z(), tau * t / jz, 1e-9);
  const Vec3 heading = quad.state().attitude * Vec3::UnitX();
  EXPECT_NEAR(std::atan2(heading.y(), heading.x()), tau * t * t / (2 * jz), 1e-7);
  EXPECT_NEAR(quad.state().position_m.z(), 1.0, 1e-9);  // thrust stays vertical
}

// RK4 is fourth order: halving the step divides the error by ~16.
TEST(QuadrotorTest, IntegrationIsFourthOrder) {
  QuadrotorParams params;
  RigidBodyState s0 = Quadrotor::HoverAt(params, Vec3(0, 0, 2), 0.3);
  s0.angular_velocity_radps = Vec3(1.0, -0.5, 0.8);
  const MotorCommand cmd{1.2 * params.hover_thrust_n(), Vec3(0.01, -0.02, 0.005)};
  auto run = [&](double dt) {
    Quadrotor q(params, s0);
    for (int i = 0; i < static_cast<int>(std::lround(1.0 / dt)); ++i) q.Step(cmd, dt);
    return q.state().position_m;
  };
  const Vec3 reference = run(0.0001);
  const double e1 = (run(0.004) - reference).norm(), e2 = (run(0.002) - reference).norm();
  EXPECT_GT(e1 / e2, 12.0) << e1 << " " << e2;
  EXPECT_LT(e1 / e2, 20.0);
}

// A 2 m/s minimum-snap slalom, sampled at 50 Hz like the bridge's
// trajectory server, flown by the SE(3) controller; the error is measured
// from the true position to the trajectory at every physics step.
struct Tracking {
  double p95_m = 0.0;
  double max_m = 0.0;
  double max_speed_mps = 0.0;
};

Tracking FlySlalom(const EstimatorNoise& noise, std::uint64_t seed) {
  MinSnapProblem problem;
  problem.start.position_m = Vec3(0, 0, 1.5);
  for (int i = 1; i < 8; ++i) problem.waypoints_m.push_back(Vec3(3.0 * i, i % 2 == 0 ? -1.5 : 1.5, 1.5 + 0.3 * (i % 3)));
  problem.goal.position_m = Vec3(24, 0, 1.5);
  problem.durations_s.assign(8, 3.15);
  auto solution = SolveMinSnap(problem);
  EXPECT_TRUE(solution.ok());
  const PiecewisePolynomial& traj = solution->trajectory;

  VehicleOptions options;
  options.noise = noise;
  Rng rng(seed);
  Vehicle vehicle(options, Quadrotor::HoverAt(options.quadrotor, problem.start.position_m, 0.0), rng);
  std::vector<double> errors;
  Tracking out;
  const double end_s = traj.Duration() + 1.0;
  double next_setpoint_s = 0.0;
  while (vehicle.time_s() < end_s) {
    const double t = vehicle.time_s();
    if (t >= next_setpoint_s - 1e-9) {
      TrackingReference ref;
      ref.position_m = traj.Evaluate(t);
      ref.velocity_mps = traj.Evaluate(t, 1);
      ref.acceleration_mps2 = traj.Evaluate(t, 2);
      vehicle.SetSetpoint(ref, t);
      next_setpoint_s += 0.02;
      out.max_speed_mps = std::max(out.max_speed_mps, ref.velocity_mps.norm());
    }
    vehicle.Step();
    errors.push_back((vehicle.truth().position_m - traj.Evaluate(vehicle.time_s())).norm());
  }
  std::sort(errors.begin(), errors.end());
  out.p95_m = errors[errors.size() * 95 / 100];
  out.max_m = errors.back();
  return out;
}

TEST(Se3ControllerTest, TracksATwoMetrePerSecondMinSnapTrajectory) {
  const Tracking clean = FlySlalom(EstimatorNoise::None(), 1);
  std::printf("no noise: p95 %.3f m, max %.3f m at up to %.2f m/s\n", clean.p95_m, clean.max_m, clean.max_speed_mps);
  EXPECT_GT(clean.max_speed_mps, 1.9);
  EXPECT_LE(clean.max_speed_mps, 2.1);
  EXPECT_LE(clean.p95_m, 0.10);
  const Tracking noisy = FlySlalom(EstimatorNoise{}, 1);
  std::printf("default noise: p95 %.3f m, max %.3f m\n", noisy.p95_m, noisy.max_m);
  EXPECT_LE(noisy.p95_m, 0.20);
  EXPECT_GT(noisy.p95_m, clean.p95_m) << "the noise reaches the controller";
}

TEST(VehicleTest, StopsFollowingWhenSetpointsStop) {
  VehicleOptions options;
  options.noise = EstimatorNoise::None();
  Rng rng(2);
  Vehicle vehicle(options, Quadrotor::HoverAt(options.quadrotor, Vec3(0, 0, 2), 0.0), rng);
  TrackingReference moving;
  moving.position_m = Vec3(0, 0, 2);
  moving.velocity_mps = Vec3(1, 0, 0);
  vehicle.SetSetpoint(moving, 0.0);
  for (int i = 0; i < 1000; ++i) vehicle.Step();  // 2 s, one setpoint at t = 0
  EXPECT_TRUE(vehicle.in_failsafe());
  EXPECT_EQ(vehicle.failsafe_entries(), 1);
  const Vec3 where = vehicle.truth().position_m;
  for (int i = 0; i < 1500; ++i) vehicle.Step();
  // Extrapolated at most 0.1 s, then held where it was after 0.5 s.
  EXPECT_LT(where.x(), 0.6);
  EXPECT_LT((vehicle.truth().position_m - where).norm(), 0.15);
  EXPECT_LT(vehicle.truth().velocity_mps.norm(), 0.05);
}

TEST(VehicleTest, OptionsAreValidated) {
  VehicleOptions options;
  EXPECT_TRUE(Validate(options).ok());
  options.quadrotor.thrust_to_weight = 0.9;
  EXPECT_FALSE(Validate(options).ok());
  options = {};
  options.gains.max_tilt_rad = 2.0;
  EXPECT_FALSE(Validate(options).ok());
  options = {};
  options.physics_dt_s = 0.0;
  EXPECT_FALSE(Validate(options).ok());
}

}  // namespace
}  // namespace aloft::sim
