#include "clients/sim/flight.h"

#include <algorithm>
#include <cmath>
#include <deque>

#include "absl/strings/str_format.h"
#include "server/convert.h"

namespace aloft::sim {

ForestScenario CorridorScenario() {
  ForestScenario s;
  s.forest.bounds = {Vec3(0, 0, 0), Vec3(50, 20, 5)};
  s.forest.pillar_count = 150;
  s.forest.max_height_m = 5.0;
  s.start_m = Vec3(5, 10, 1.5);
  s.goal_m = Vec3(45, 10, 1.5);
  return s;
}

ForestScenario ShortScenario() {
  ForestScenario s;
  s.forest.bounds = {Vec3(0, 0, 0), Vec3(20, 10, 4)};
  s.forest.pillar_count = 30;
  s.forest.max_height_m = 4.0;
  s.start_m = Vec3(3, 5, 1.5);
  s.goal_m = Vec3(17, 5, 1.5);
  return s;
}

World BuildWorld(const ForestScenario& scenario, std::uint64_t seed) {
  Rng rng(seed);
  Forest forest = GenerateForest(scenario.forest, rng);
  std::vector<Pillar> kept;
  for (const Pillar& p : forest.pillars) {
    const double half_diagonal = M_SQRT1_2 * p.width_m;
    const double ds = (p.center_m - scenario.start_m).head<2>().norm() - half_diagonal;
    const double dg = (p.center_m - scenario.goal_m).head<2>().norm() - half_diagonal;
    if (ds > scenario.clear_radius_m && dg > scenario.clear_radius_m) kept.push_back(p);
  }
  forest.pillars = std::move(kept);
  return World::FromForest(forest, scenario.forest.bounds);
}

v1::SessionParams ScenarioSession(const ForestScenario& scenario, v1::PlannerKind planner, double resolution_m,
                                  double robot_radius_m, double max_speed_mps, double max_acceleration_mps2) {
  v1::SessionParams p;
  p.set_vehicle("aloft-sim");
  convert::ToProto(scenario.forest.bounds.min_m, p.mutable_bounds()->mutable_min_m());
  convert::ToProto(scenario.forest.bounds.max_m, p.mutable_bounds()->mutable_max_m());
  p.set_resolution_m(resolution_m);
  p.set_robot_radius_m(robot_radius_m);
  p.mutable_limits()->set_max_speed_mps(max_speed_mps);
  p.mutable_limits()->set_max_acceleration_mps2(max_acceleration_mps2);
  if (planner == v1::POINT_CLOUD_RRT) p.add_layers(v1::MAP_LAYER_RAW_POINTS);
  p.add_layers(v1::MAP_LAYER_ESDF);
  return p;
}

double Percentile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const auto i = static_cast<std::size_t>(std::clamp(q, 0.0, 1.0) * static_cast<double>(values.size() - 1) + 0.5);
  return values[std::min(i, values.size() - 1)];
}

absl::StatusOr<FlightReport> Fly(const World& world, const ForestScenario& scenario, bridge::BridgeOptions bridge_options,
                                 const FlightOptions& options, std::shared_ptr<spdlog::logger> log) {
  if (absl::Status s = Validate(options.vehicle); !s.ok()) return s;
  if (absl::Status s = Validate(options.camera); !s.ok()) return s;
  if (!(options.setpoint_rate_hz >= 2.0)) return absl::InvalidArgumentError("setpoint_rate_hz must be >= 2");
  bridge_options.goal_m = scenario.goal_m;
  bridge_options.filter.max_range_m = options.camera.max_range_m;
  auto started = bridge::Bridge::Start(std::move(bridge_options), log);
  if (!started.ok()) return started.status();
  bridge::Bridge& bridge = **started;

  Rng rng(options.seed);
  const Vec3 to_goal = scenario.goal_m - scenario.start_m;
  const double yaw0 = std::atan2(to_goal.y(), to_goal.x());
  Vehicle vehicle(options.vehicle, Quadrotor::HoverAt(options.vehicle.quadrotor, scenario.start_m, yaw0), rng);
  const bridge::PinholeIntrinsics intrinsics = IntrinsicsOf(options.camera);
  const Eigen::Matrix3d body_from_optical = BodyFromOptical();

  const double dt = options.vehicle.physics_dt_s;
  const int steps_per_tick = std::max(1, static_cast<int>(std::lround(1.0 / (options.setpoint_rate_hz * dt))));
  const int steps_per_frame = std::max(1, static_cast<int>(std::lround(1.0 / (options.camera.rate_hz * dt))));
  const auto max_steps = static_cast<long>(std::ceil(options.max_flight_s / dt));

  // The autopilot link's delay lines (sim time of delivery, message).
  std::deque<std::pair<double, RigidBodyState>> odometry_line;
  std::deque<std::pair<double, TrackingReference>> setpoint_line;

  FlightReport report;
  report.min_clearance_m = std::numeric_limits<double>::infinity();
  std::vector<double> tracking;
  Vec3 last_p = vehicle.truth().position_m;
  bool in_collision = false;
  report.end = absl::StrFormat("time limit (%.0f s)", options.max_flight_s);
  for (long step = 0; step < max_steps; ++step) {
    const double t = vehicle.time_s();
    if (step % steps_per_tick == 0) {
      odometry_line.emplace_back(t + options.link_delay_s, vehicle.Estimate());
      while (!odometry_line.empty() && odometry_line.front().first <= t + 1e-9) {
        // Stamped when it was measured, arriving late.
        const RigidBodyState& est = odometry_line.front().second;
        State measured;
        measured.position_m = est.position_m;
        measured.velocity_mps = est.velocity_mps;
        const Vec3 heading = est.attitude * Vec3::UnitX();
        bridge.OnOdometry(measured, std::atan2(heading.y(), heading.x()), odometry_line.front().first - options.link_delay_s);
        odometry_line.pop_front();
      }
      if (options.on_tick) options.on_tick(t, bridge);
      const bridge::Setpoint sp = bridge.Tick(t);
      TrackingReference ref;
      ref.position_m = sp.position_m;
      ref.velocity_mps = sp.velocity_mps;
      ref.acceleration_mps2 = sp.acceleration_mps2;
      ref.yaw_rad = sp.yaw_rad;
      setpoint_line.emplace_back(t + options.link_delay_s, ref);
      while (!setpoint_line.empty() && setpoint_line.front().first <= t + 1e-9) {
        // Taken as of its arrival, as PX4 does (it ignores the sender's stamp).
        vehicle.SetSetpoint(setpoint_line.front().second, t);
        setpoint_line.pop_front();
      }
      report.t_s.push_back(t);
      report.position_m.push_back(vehicle.truth().position_m);
      report.state.push_back(sp.state);
      if (sp.state != bridge::FlightState::kIdle) {
        tracking.push_back((vehicle.truth().position_m - sp.position_m).norm());
      }
      const bool at_goal = (vehicle.truth().position_m - scenario.goal_m).norm() <= options.goal_tolerance_m &&
                           vehicle.truth().velocity_mps.norm() < 0.2;
      if (at_goal) {
        report.reached = true;
        report.end = "goal reached";
        break;
      }
    }
    if (step % steps_per_frame == 0) {
      const RigidBodyState est = vehicle.Estimate();  // the pose the driver stamps the frame with
      Eigen::Isometry3d world_from_optical = Eigen::Isometry3d::Identity();
      world_from_optical.linear() = est.attitude.toRotationMatrix() * body_from_optical;
      world_from_optical.translation() = est.position_m;
      Eigen::Isometry3d true_pose = world_from_optical;
      true_pose.linear() = vehicle.truth().attitude.toRotationMatrix() * body_from_optical;
      true_pose.translation() = vehicle.truth().position_m;
      const bridge::DepthImage image = RenderDepth(world, true_pose, options.camera, rng);
      if (absl::Status s = bridge.OnDepth(image, intrinsics, world_from_optical, t); !s.ok()) return s;
      if (!bridge.Flush(std::chrono::duration<double>(options.flush_timeout_s))) {
        log->warn("flight: a camera frame waited {:.1f} s for its answer", options.flush_timeout_s);
      }
    }
    vehicle.Step();
    const Vec3 p = vehicle.truth().position_m;
    const double clearance = world.Distance(p) - options.vehicle_radius_m;
    report.min_clearance_m = std::min(report.min_clearance_m, clearance);
    if (clearance < 0.0) {
      ++report.collisions;
      if (!in_collision) log->error("flight: collision at ({:.2f}, {:.2f}, {:.2f}), t = {:.2f} s", p.x(), p.y(), p.z(), t);
    }
    in_collision = clearance < 0.0;
    report.path_m += (p - last_p).norm();
    report.max_speed_mps = std::max(report.max_speed_mps, vehicle.truth().velocity_mps.norm());
    last_p = p;
  }
  report.flight_s = vehicle.time_s();
  report.mean_speed_mps = report.flight_s > 0 ? report.path_m / report.flight_s : 0.0;
  report.tracking_p50_m = Percentile(tracking, 0.5);
  report.tracking_p95_m = Percentile(tracking, 0.95);
  report.failsafes = vehicle.failsafe_entries();
  const bridge::BridgeStats stats = bridge.Stats();
  report.replans = stats.plans;
  report.replan_latency_p50_s = Percentile(stats.plan_latency_s, 0.5);
  report.replan_latency_p99_s = Percentile(stats.plan_latency_s, 0.99);
  report.uplink_points_in_per_s = static_cast<double>(stats.points_in) / std::max(report.flight_s, 1e-9);
  report.uplink_points_sent_per_s = static_cast<double>(stats.points_sent) / std::max(report.flight_s, 1e-9);
  report.reconnects = stats.reconnects;
  report.sessions_created = stats.sessions_created;
  report.scans_resent = stats.scans_resent;
  report.trajectories_refused = stats.trajectories_refused;
  return report;
}

std::string Summary(const FlightReport& r) {
  return absl::StrFormat(
      "{\"reached\": %s, \"end\": \"%s\", \"collisions\": %d, \"min_clearance_m\": %.3f, \"flight_s\": %.2f, "
      "\"path_m\": %.2f, \"mean_speed_mps\": %.2f, \"max_speed_mps\": %.2f, \"replans\": %d, "
      "\"replan_latency_p50_ms\": %.1f, \"replan_latency_p99_ms\": %.1f, \"tracking_p50_m\": %.3f, "
      "\"tracking_p95_m\": %.3f, \"uplink_points_per_s\": {\"before_filter\": %.0f, \"after_filter\": %.0f}, "
      "\"failsafes\": %d, \"reconnects\": %d, \"sessions_created\": %d, \"trajectories_refused\": %d}",
      r.reached ? "true" : "false", r.end, r.collisions, r.min_clearance_m, r.flight_s, r.path_m, r.mean_speed_mps,
      r.max_speed_mps, r.replans, 1e3 * r.replan_latency_p50_s, 1e3 * r.replan_latency_p99_s, r.tracking_p50_m,
      r.tracking_p95_m, r.uplink_points_in_per_s, r.uplink_points_sent_per_s, r.failsafes, r.reconnects,
      r.sessions_created, r.trajectories_refused);
}

}  // namespace aloft::sim
