// Teach and repeat in the simulator (thesis ch. 7): the taught path flown
// by its pilot, the map its camera builds on the way, the corridor and the
// repeat trajectory planned on the server; then the world changes (what
// was not there when the path was taught), and the repeat flight goes
// closed loop through the bridge with Navigate(TEACH_REPEAT).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "aloft/v1/planner.pb.h"
#include "clients/bridge/bridge.h"
#include "clients/sim/flight.h"
#include "clients/sim/sensors.h"
#include "clients/sim/world.h"
#include "planners/trajectory/polynomial.h"

namespace aloft::sim {

struct TeachOptions {
  DepthCameraOptions camera;
  // The pilot looks around as it flies: four camera views (ahead, left,
  // behind, right) every view_spacing_m along the path, each uploaded as a
  // scan from where it was taken (the ESDF ray-casts it: free space too).
  double view_spacing_m = 1.0;
  double pose_spacing_m = 0.05;  // poses streamed to Teach
  int depth_stride = 2;          // every this many pixels of a view
  std::uint64_t seed = 1;        // range noise
  double call_timeout_s = 60.0;
};

struct TeachReport {
  std::string session_id;
  int poses = 0;
  int polytopes = 0;
  int views = 0;
  std::uint64_t points_uploaded = 0;
  double repeat_duration_s = 0.0;
  double repeat_length_m = 0.0;
  PiecewisePolynomial repeat;  // the repeat trajectory
  std::string reason;  // PlanRepeat's
  // Wall time of the map's uploads, the Teach stream and PlanRepeat.
  double map_s = 0.0, teach_s = 0.0, plan_s = 0.0;
};

// Creates a session of `params` on the server, maps it from the pilot's
// views along `path_m` (two points at least, in the world's bounds),
// teaches it the path and plans the repeat trajectory from the path's
// first point at rest. FAILED_PRECONDITION when the repeat trajectory is
// not verified (its reason); the server's errors as they come.
absl::StatusOr<TeachReport> TeachInSim(const World& world, const std::vector<Vec3>& path_m,
                                       const v1::SessionParams& params, const std::string& server_address,
                                       const TeachOptions& options);

// The world with a square column width_m wide, from the ground to the top
// of its bounds, standing at each point: obstacles added after teaching. A
// world with voxels cannot take them (INVALID_ARGUMENT).
absl::StatusOr<World> WithColumnsAt(const World& world, const std::vector<Vec3>& at_m, double width_m);

// `count` points on the repeat trajectory at 1/(count+1), 2/(count+1), ...
// of its duration: where columns block it.
std::vector<Vec3> PointsAlong(const PiecewisePolynomial& trajectory, int count);

struct RepeatFlightOptions {
  double lane_clear_m = 1.5;  // no pillar this close to the taught path
  int columns = 2;            // stood on the repeat trajectory after teaching
  double column_width_m = 0.4;
  // The session: 0.2 m voxels (the polytope corridor's clusters take
  // seconds each at 0.1 m in open space: docs/benchmarks.md, Table 7.1).
  double resolution_m = 0.2;
  double robot_radius_m = 0.3;
  double max_speed_mps = 2.0;
  double max_acceleration_mps2 = 2.0;
  TeachOptions teach;
};

// What a closed-loop repeat flight needs (Fly with these).
struct RepeatFlight {
  ForestScenario scenario;       // the forest kept clear of the path, start and goal at its ends
  World world;                   // as taught, with the columns stood on the repeat trajectory
  TeachReport taught;
  bridge::BridgeOptions bridge;  // TEACH_REPEAT in the taught session, at server_address
};

// Teach and repeat in a forest scenario of `seed`: its forest kept
// lane_clear_m clear of `path_m`, the path taught there (TeachInSim), then
// the columns stood on the repeat trajectory (PointsAlong, WithColumnsAt).
// TeachInSim's and WithColumnsAt's errors.
absl::StatusOr<RepeatFlight> PrepareRepeatFlight(ForestScenario scenario, std::uint64_t seed,
                                                 const std::vector<Vec3>& path_m, const std::string& server_address,
                                                 const RepeatFlightOptions& options);

}  // namespace aloft::sim
