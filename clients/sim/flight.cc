#include "clients/sim/flight.h"

#include <algorithm>
#include <cmath>
#include <atomic>
#include <deque>
#include <thread>

#include "absl/strings/str_format.h"
#include "clients/sim/node.h"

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

ForestScenario RacingScenario() {
  ForestScenario s;
  s.forest.bounds = {Vec3(0, 0, 0), Vec3(20, 20, 3)};
  s.forest.pillar_count = 300;
  s.forest.min_width_m = 0.1;
  s.forest.max_width_m = 0.7;
  s.forest.max_height_m = 3.0;
  s.start_m = Vec3(1, 10, 1.5);
  s.goal_m = Vec3(19, 10, 1.5);
  s.clear_radius_m = 1.0;
  s.ring_count = 40;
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
  World world = World::FromForest(forest, scenario.forest.bounds);
  if (scenario.ring_count > 0) {
    // Each ring: a centre in the volume (clear of the start and the goal),
    // an axis tilted at most 30 degrees from horizontal, the tube's surface
    // sampled at half the voxel size.
    std::vector<Point3f> surface;
    const Box& b = scenario.forest.bounds;
    for (int i = 0; i < scenario.ring_count; ++i) {
      const double radius = rng.Uniform(scenario.ring_min_radius_m, scenario.ring_max_radius_m);
      Vec3 centre;
      do {
        centre = Vec3(rng.Uniform(b.min_m.x(), b.max_m.x()), rng.Uniform(b.min_m.y(), b.max_m.y()),
                      rng.Uniform(b.min_m.z() + 0.5, b.max_m.z() - 0.5));
      } while ((centre - scenario.start_m).norm() < radius + scenario.clear_radius_m ||
               (centre - scenario.goal_m).norm() < radius + scenario.clear_radius_m);
      const double heading = rng.Uniform(0.0, 2.0 * M_PI), tilt = rng.Uniform(-M_PI / 6, M_PI / 6);
      const Vec3 axis(std::cos(heading) * std::cos(tilt), std::sin(heading) * std::cos(tilt), std::sin(tilt));
      const Vec3 u = axis.unitOrthogonal(), v = axis.cross(u);
      const double step = 0.5 * scenario.ring_voxel_m;
      const int around = static_cast<int>(std::ceil(2.0 * M_PI * radius / step));
      const int tube = std::max(8, static_cast<int>(std::ceil(2.0 * M_PI * scenario.ring_tube_m / step)));
      for (int a = 0; a < around; ++a) {
        const double phi = 2.0 * M_PI * a / around;
        const Vec3 radial = std::cos(phi) * u + std::sin(phi) * v;
        for (int t = 0; t < tube; ++t) {
          const double psi = 2.0 * M_PI * t / tube;
          const Vec3 p = centre + radius * radial + scenario.ring_tube_m * (std::cos(psi) * radial + std::sin(psi) * axis);
          surface.push_back(p.cast<float>());
        }
      }
    }
    // The rings are made in the bounds, so the voxels take them.
    (void)world.AddVoxels(surface, scenario.ring_voxel_m);
  }
  return world;
}

v1::SessionParams ScenarioSession(const ForestScenario& scenario, v1::PlannerKind planner, double resolution_m,
                                  double robot_radius_m, double max_speed_mps, double max_acceleration_mps2) {
  return bridge::NavigateSession("aloft-sim", scenario.forest.bounds, resolution_m, robot_radius_m, max_speed_mps,
                                 max_acceleration_mps2, planner);
}

absl::StatusOr<FlightReport> Fly(const World& world, const ForestScenario& scenario, bridge::BridgeOptions bridge_options,
                                 const FlightOptions& options, std::shared_ptr<spdlog::logger> log) {
  bridge_options.goal_m = scenario.goal_m;
  bridge_options.filter.max_range_m = std::max(options.depth_camera ? options.camera.max_range_m : 0.0,
                                               options.lidar ? options.lidar_options.max_range_m : 0.0);
  bridge_options.filter.leaf_m = bridge_options.session.resolution_m();  // the map's voxels
  std::vector<bridge::FlightState> states;
  bridge::BridgeNode* bridge_node = nullptr;  // set once started, before the flight
  SimNodeOptions sim_options;
  sim_options.flight = options;
  sim_options.mavlink_bind = "127.0.0.1:0";
  sim_options.bridge_mavlink = "";  // learnt from the bridge's first heartbeat
  sim_options.lockstep = true;
  sim_options.on_tick = [&](double t) {
    if (options.on_tick) options.on_tick(t, bridge_node->bridge());
    states.push_back(bridge_node->bridge().flight_state());
  };
  absl::StatusOr<std::unique_ptr<SimNode>> sim = SimNode::Open(world, scenario, sim_options, log);
  if (!sim.ok()) return sim.status();
  bridge::BridgeNodeOptions node_options = options.node;
  node_options.lockstep = true;
  node_options.autopilot.bind = "127.0.0.1:0";
  node_options.autopilot.autopilot = "127.0.0.1:" + std::to_string((*sim)->mavlink_port());
  node_options.sensor_bind = "127.0.0.1:0";
  absl::StatusOr<std::unique_ptr<bridge::BridgeNode>> node =
      bridge::BridgeNode::Start(std::move(bridge_options), node_options, log);
  if (!node.ok()) return node.status();
  bridge_node = node->get();
  (*sim)->set_sensor_peer({"127.0.0.1", bridge_node->sensor_port()});

  std::atomic<bool> done{false};
  std::thread bridge_thread([&] { bridge_node->Run([&] { return done.load(); }); });
  absl::StatusOr<FlightReport> report = (*sim)->Run();
  done = true;
  bridge_thread.join();
  if (!report.ok()) return report;
  report->state = std::move(states);
  report->bridged = true;
  const bridge::BridgeStats stats = bridge_node->bridge().Stats();
  report->replans = stats.plans;
  report->replan_latency_p50_s = Percentile(stats.plan_latency_s, 0.5);
  report->replan_latency_p99_s = Percentile(stats.plan_latency_s, 0.99);
  report->uplink_points_in_per_s = static_cast<double>(stats.points_in) / std::max(report->flight_s, 1e-9);
  report->uplink_points_sent_per_s = static_cast<double>(stats.points_sent) / std::max(report->flight_s, 1e-9);
  report->reconnects = stats.reconnects;
  report->sessions_created = stats.sessions_created;
  report->scans_resent = stats.scans_resent;
  report->trajectories_refused = stats.trajectories_refused;
  report->trajectories_flown = stats.trajectories_flown;
  report->verified_min_clearance_m = stats.verified_min_clearance_m;
  report->verified_max_speed_mps = stats.verified_max_speed_mps;
  report->verified_max_acceleration_mps2 = stats.verified_max_acceleration_mps2;
  report->flown_without_clearance_check = stats.flown_without_clearance_check;
  return report;
}

std::string Summary(const FlightReport& r) {
  if (!r.bridged) {
    // The simulator's own report (aloft-sim): ground truth only; the
    // bridge reports the link's side.
    return absl::StrFormat(
        "{\"reached\": %s, \"end\": \"%s\", \"collisions\": %d, \"min_clearance_m\": %.3f, \"flight_s\": %.2f, "
        "\"path_m\": %.2f, \"mean_speed_mps\": %.2f, \"max_speed_mps\": %.2f, \"tracking_p50_m\": %.3f, "
        "\"tracking_p95_m\": %.3f, \"failsafes\": %d, \"offboard_entries\": %d, \"max_setpoint_gap_s\": %.3f}",
        r.reached ? "true" : "false", r.end, r.collisions, r.min_clearance_m, r.flight_s, r.path_m, r.mean_speed_mps,
        r.max_speed_mps, r.tracking_p50_m, r.tracking_p95_m, r.failsafes, r.offboard_entries, r.max_setpoint_gap_s);
  }
  return absl::StrFormat(
      "{\"reached\": %s, \"end\": \"%s\", \"collisions\": %d, \"min_clearance_m\": %.3f, \"flight_s\": %.2f, "
      "\"path_m\": %.2f, \"mean_speed_mps\": %.2f, \"max_speed_mps\": %.2f, \"replans\": %d, "
      "\"replan_latency_p50_ms\": %.1f, \"replan_latency_p99_ms\": %.1f, \"tracking_p50_m\": %.3f, "
      "\"tracking_p95_m\": %.3f, \"uplink_points_per_s\": {\"before_filter\": %.0f, \"after_filter\": %.0f}, "
      "\"failsafes\": %d, \"reconnects\": %d, \"sessions_created\": %d, \"trajectories_refused\": %d, "
      "\"trajectories_flown\": %d, \"verified_min_clearance_m\": %.3f, \"verified_max_speed_mps\": %.3f}",
      r.reached ? "true" : "false", r.end, r.collisions, r.min_clearance_m, r.flight_s, r.path_m, r.mean_speed_mps,
      r.max_speed_mps, r.replans, 1e3 * r.replan_latency_p50_s, 1e3 * r.replan_latency_p99_s, r.tracking_p50_m,
      r.tracking_p95_m, r.uplink_points_in_per_s, r.uplink_points_sent_per_s, r.failsafes, r.reconnects,
      r.sessions_created, r.trajectories_refused, r.trajectories_flown, r.verified_min_clearance_m,
      r.verified_max_speed_mps);
}

}  // namespace aloft::sim
