// A closed-loop flight in lockstep: the simulated vehicle, its depth camera
// and the bridge (which talks to a real aloftd over gRPC), stepped on sim
// time. Each camera frame is answered before the simulation goes on, so a
// flight is a function of its seed and the server's answers; planning
// latency is measured in wall time and reported, not simulated.
//
// Ground truth is checked at every physics step: the vehicle's sphere
// against the world's solids and the ground.
#pragma once

#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "clients/bridge/bridge.h"
#include "clients/bridge/node.h"
#include "clients/sim/sensors.h"
#include "clients/sim/vehicle.h"
#include "clients/sim/world.h"
#include "planners/common/percentile.h"

namespace aloft::sim {

// An unknown forest between a start and a goal (DESIGN §7's families made
// to fly through): pillars everywhere except near the start and the goal.
struct ForestScenario {
  ForestOptions forest;
  Vec3 start_m = Vec3::Zero();
  Vec3 goal_m = Vec3::Zero();
  double clear_radius_m = 1.5;  // no pillar this close (horizontally) to the start or the goal
  // The racing family's tilted rings (tori of tube radius ring_tube_m),
  // voxelized at ring_voxel_m; none in the forests.
  int ring_count = 0;
  double ring_min_radius_m = 0.6;
  double ring_max_radius_m = 2.0;
  double ring_tube_m = 0.05;
  double ring_voxel_m = 0.1;
};
// The benchmark's corridor: 50 x 20 x 5 m, 150 pillars, 40 m start to goal.
ForestScenario CorridorScenario();
// A short one for the default test run: 20 x 10 x 4 m, 30 pillars, 14 m.
ForestScenario ShortScenario();
// DESIGN §7's racing-trr family: 20 x 20 x 3 m, 300 pillars 0.1-0.7 m wide
// and 40 tilted rings of radius 0.6-2.0 m; 18 m start to goal.
ForestScenario RacingScenario();
World BuildWorld(const ForestScenario& scenario, std::uint64_t seed);

struct FlightOptions {
  VehicleOptions vehicle;
  bool depth_camera = true;
  DepthCameraOptions camera;
  bool lidar = false;
  LidarOptions lidar_options;
  double setpoint_rate_hz = 50.0;
  double vehicle_radius_m = 0.2;  // the sphere checked against the truth
  double max_flight_s = 90.0;
  double goal_tolerance_m = 0.3;  // reached: this close and below 0.2 m/s
  double flush_timeout_s = 10.0;  // wall time a camera frame may wait for its answer
  // Added to the autopilot link both ways: odometry reaches the bridge and
  // setpoints reach the vehicle this much later (sim time).
  double link_delay_s = 0.0;
  std::uint64_t seed = 1;
  // Faults, in sim time: a hook called at every odometry tick (for killing
  // and restarting the server in a test, say).
  std::function<void(double sim_time_s, const bridge::Bridge&)> on_tick;
  // The bridge's loop (lockstep is forced on here).
  bridge::BridgeNodeOptions node;
};

struct FlightReport {
  bool reached = false;
  int collisions = 0;         // physics steps with the sphere inside an obstacle
  double min_clearance_m = 0; // truth: distance to the nearest surface minus the vehicle radius
  double flight_s = 0.0;
  double path_m = 0.0;
  double mean_speed_mps = 0.0;
  double max_speed_mps = 0.0;
  double tracking_p50_m = 0.0;  // truth to the controller's reference
  double tracking_p95_m = 0.0;
  std::uint64_t replans = 0;
  double replan_latency_p50_s = 0.0;
  double replan_latency_p99_s = 0.0;
  double uplink_points_in_per_s = 0.0;    // returns before the PCL filter
  double uplink_points_sent_per_s = 0.0;  // after it
  int failsafes = 0;            // the vehicle left offboard control for want of setpoints
  int offboard_entries = 0;
  std::uint64_t setpoints_received = 0;
  double max_setpoint_gap_s = 0.0;  // sim time between setpoints reaching the vehicle
  std::uint64_t reconnects = 0;
  std::uint64_t sessions_created = 0;
  std::uint64_t scans_resent = 0;
  std::uint64_t trajectories_refused = 0;
  std::uint64_t trajectories_flown = 0;
  // From the verifier's reports of the trajectories flown (BridgeStats).
  double verified_min_clearance_m = 0.0;
  double verified_max_speed_mps = 0.0;
  double verified_max_acceleration_mps2 = 0.0;
  std::uint64_t flown_without_clearance_check = 0;
  bool bridged = false;  // flown through a bridge (Fly), which fills the link's side
  std::string end;  // why the flight ended
  // Sampled at every setpoint tick: sim time, true position, bridge state.
  std::vector<double> t_s;
  std::vector<Vec3> position_m;
  std::vector<bridge::FlightState> state;
};

// Flies from the scenario's start (hovering, facing the goal) until the
// goal is reached or max_flight_s: aloft-sim's loop and aloft-bridge's
// loop in one process, in lockstep, over loopback UDP (MAVLink and the
// sensor stream), the bridge talking to the aloftd at its
// server_address. The bridge options' goal is set here.
absl::StatusOr<FlightReport> Fly(const World& world, const ForestScenario& scenario, bridge::BridgeOptions bridge,
                                 const FlightOptions& options, std::shared_ptr<spdlog::logger> log);

// The summary line a user reads after a mission.
std::string Summary(const FlightReport& report);

// Session params for a scenario: its bounds, the given resolution, robot
// radius and limits, and the layers its planner needs.
v1::SessionParams ScenarioSession(const ForestScenario& scenario, v1::PlannerKind planner, double resolution_m,
                                  double robot_radius_m, double max_speed_mps, double max_acceleration_mps2);

}  // namespace aloft::sim
