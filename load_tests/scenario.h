// A load scenario (load_tests/scenarios/*.yaml): what the generator offers
// aloftd and on what sessions. Keyed like aloftd's own configuration
// (server/config_keys.h): nested mappings are dotted keys, every value is
// range-checked, unknown keys are refused by name, and any key can be
// overridden on the command line (--load.rate_per_s=40).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace aloft::load {

// The calls a scenario mixes. Each unary call picks one by its share.
enum class CallKind {
  kGetSession,     // GetSession of an existing session: the service's own overhead
  kMinSnap,        // PlanTrajectory(MIN_SNAP_WAYPOINTS) through the route's waypoints
  kFmmBezier,      // PlanTrajectory(FMM_BEZIER) from the route's start to its goal
  kPointCloudRrt,  // PlanTrajectory(POINT_CLOUD_RRT), the same
  kOptimizeTime,   // OptimizeTime of a minimum-snap trajectory planned at set-up
  kSessionChurn,   // CreateSession, UploadPointCloud (its forest), MIN_SNAP, DeleteSession
};
constexpr int kCallKinds = 6;
const char* CallName(CallKind kind);  // "GetSession", "PlanTrajectory/MIN_SNAP_WAYPOINTS", ...

struct Scenario {
  std::string name = "unnamed";

  struct Load {
    // open: calls at a fixed arrival rate, latency from each call's
    // scheduled send time; closed: `concurrency` callers, each sending its
    // next call when the last is answered; streams: Navigate only.
    std::string mode = "open";
    std::string arrivals = "poisson";  // open: poisson or uniform
    double rate_per_s = 10.0;          // open
    int concurrency = 4;               // closed
    double warmup_s = 2.0;             // calls scheduled before this are not counted
    double duration_s = 10.0;          // measured, after the warm-up
    double deadline_s = 2.0;           // of each call, from its send
    std::int64_t seed = 1;
    int channels = 1;  // HTTP/2 connections the calls spread over
  } load;

  // The sessions the calls use, created and filled before the run.
  struct Sessions {
    int count = 4;
    std::array<double, 3> bounds_min_m{0, 0, 0};
    std::array<double, 3> bounds_max_m{40, 20, 5};
    double resolution_m = 0.2;
    double robot_radius_m = 0.3;
    double max_speed_mps = 2.0;
    double max_acceleration_mps2 = 2.0;
    std::string layers = "raw,esdf";  // as aloft's --layers: raw, points, occupancy, esdf
    int pillars = 100;                // each session's seeded forest (0: an empty map)
    // The route every planning call flies: start, two waypoints, goal; the
    // forest keeps keep_clear_m clear of it.
    std::array<double, 3> start_m{2, 10, 1.5};
    std::array<double, 3> via1_m{14, 6, 2.0};
    std::array<double, 3> via2_m{26, 14, 2.0};
    std::array<double, 3> goal_m{38, 10, 1.5};
    double keep_clear_m = 3.5;
  } sessions;

  // Shares of the unary calls (any non-negative numbers; normalized).
  std::array<double, kCallKinds> mix{};

  // Navigate streams (mode streams): one session each, empty at the start;
  // every message carries the vehicle's odometry (it follows the last
  // trajectory it was sent, exactly) and a scan of the forest points
  // within scan_range_m, at most scan_points of them.
  struct Navigate {
    int vehicles = 20;
    double rate_hz = 10.0;
    double scan_range_m = 6.0;
    int scan_points = 1500;
  } navigate;

  // --sweep: open loop at rates from start_per_s, times factor each step,
  // step_s each, until the achieved rate falls under 90 % of the offered or
  // more than 1 % of calls fail, at most steps steps.
  struct Sweep {
    double start_per_s = 5.0;
    double factor = 1.25;
    double step_s = 8.0;
    int steps = 20;
  } sweep;
};

// Defaults, then the YAML text, then "key=value" overrides; INVALID_ARGUMENT
// naming the key for an unknown key, a value out of range, or a mix with no
// positive share.
absl::StatusOr<Scenario> ParseScenario(const std::string& yaml_text, const std::vector<std::string>& overrides);
absl::StatusOr<Scenario> LoadScenario(const std::string& path, const std::vector<std::string>& overrides);
// Every key, its help and default (for --help).
std::string ScenarioHelp();

}  // namespace aloft::load
