#include "load_tests/scenario.h"

#include "server/config_keys.h"

namespace aloft::load {

const char* CallName(CallKind kind) {
  switch (kind) {
    case CallKind::kGetSession: return "GetSession";
    case CallKind::kMinSnap: return "PlanTrajectory/MIN_SNAP_WAYPOINTS";
    case CallKind::kFmmBezier: return "PlanTrajectory/FMM_BEZIER";
    case CallKind::kPointCloudRrt: return "PlanTrajectory/POINT_CLOUD_RRT";
    case CallKind::kOptimizeTime: return "OptimizeTime";
    case CallKind::kSessionChurn: return "SessionChurn";
  }
  return "unknown";
}

namespace {

using C = Scenario;
using config::BoolKey;
using config::DoubleKey;
using config::IntKey;
using config::StringKey;
using config::Vec3Key;

config::Key<C> ShareKey(const char* name, const char* help, CallKind kind) {
  return DoubleKey<C>(std::string("mix.") + name, help, 0, 1e6,
                      [kind](C& c) -> double& { return c.mix[static_cast<std::size_t>(kind)]; });
}

std::vector<config::Key<C>> Keys() {
  return {
      StringKey<C>("name", "the scenario's name, in the results", {}, [](C& c) -> std::string& { return c.name; }),
      StringKey<C>("load.mode", "how calls are offered", {"open", "closed", "streams"},
                   [](C& c) -> std::string& { return c.load.mode; }),
      StringKey<C>("load.arrivals", "open loop: gaps between sends", {"poisson", "uniform"},
                   [](C& c) -> std::string& { return c.load.arrivals; }),
      DoubleKey<C>("load.rate_per_s", "open loop: calls offered per second", 0.01, 1e6,
                   [](C& c) -> double& { return c.load.rate_per_s; }),
      IntKey<C, int>("load.concurrency", "closed loop: callers", 1, 10000,
                     [](C& c) -> int& { return c.load.concurrency; }),
      DoubleKey<C>("load.warmup_s", "seconds of calls not counted", 0, 3600,
                   [](C& c) -> double& { return c.load.warmup_s; }),
      DoubleKey<C>("load.duration_s", "seconds measured", 0.1, 86400,
                   [](C& c) -> double& { return c.load.duration_s; }),
      DoubleKey<C>("load.deadline_s", "each call's deadline", 0.001, 600,
                   [](C& c) -> double& { return c.load.deadline_s; }),
      IntKey<C, std::int64_t>("load.seed", "seeds arrivals, call choice, forests", 0, std::int64_t{1} << 62,
                              [](C& c) -> std::int64_t& { return c.load.seed; }),
      IntKey<C, int>("load.channels", "gRPC channels (connections)", 1, 64,
                     [](C& c) -> int& { return c.load.channels; }),
      IntKey<C, int>("sessions.count", "sessions the unary calls use", 1, 10000,
                     [](C& c) -> int& { return c.sessions.count; }),
      Vec3Key<C>("sessions.bounds_min_m", "map bounds, lower corner",
                 [](C& c) -> std::array<double, 3>& { return c.sessions.bounds_min_m; }),
      Vec3Key<C>("sessions.bounds_max_m", "map bounds, upper corner",
                 [](C& c) -> std::array<double, 3>& { return c.sessions.bounds_max_m; }),
      DoubleKey<C>("sessions.resolution_m", "voxel size", 0.02, 5,
                   [](C& c) -> double& { return c.sessions.resolution_m; }),
      DoubleKey<C>("sessions.robot_radius_m", "robot radius", 0, 5,
                   [](C& c) -> double& { return c.sessions.robot_radius_m; }),
      DoubleKey<C>("sessions.max_speed_mps", "speed limit", 0.01, 100,
                   [](C& c) -> double& { return c.sessions.max_speed_mps; }),
      DoubleKey<C>("sessions.max_acceleration_mps2", "acceleration limit", 0.01, 100,
                   [](C& c) -> double& { return c.sessions.max_acceleration_mps2; }),
      StringKey<C>("sessions.layers", "map layers, comma-separated (raw, points, occupancy, esdf)", {},
                   [](C& c) -> std::string& { return c.sessions.layers; }),
      IntKey<C, int>("sessions.pillars", "pillars of each session's forest", 0, 100000,
                     [](C& c) -> int& { return c.sessions.pillars; }),
      Vec3Key<C>("sessions.start_m", "the route's start", [](C& c) -> std::array<double, 3>& { return c.sessions.start_m; }),
      Vec3Key<C>("sessions.via1_m", "the route's first waypoint",
                 [](C& c) -> std::array<double, 3>& { return c.sessions.via1_m; }),
      Vec3Key<C>("sessions.via2_m", "the route's second waypoint",
                 [](C& c) -> std::array<double, 3>& { return c.sessions.via2_m; }),
      Vec3Key<C>("sessions.goal_m", "the route's goal", [](C& c) -> std::array<double, 3>& { return c.sessions.goal_m; }),
      DoubleKey<C>("sessions.keep_clear_m", "pillars keep this far from the route", 0, 100,
                   [](C& c) -> double& { return c.sessions.keep_clear_m; }),
      ShareKey("get_session", "share of GetSession", CallKind::kGetSession),
      ShareKey("min_snap", "share of PlanTrajectory(MIN_SNAP_WAYPOINTS)", CallKind::kMinSnap),
      ShareKey("fmm_bezier", "share of PlanTrajectory(FMM_BEZIER)", CallKind::kFmmBezier),
      ShareKey("point_cloud_rrt", "share of PlanTrajectory(POINT_CLOUD_RRT)", CallKind::kPointCloudRrt),
      ShareKey("optimize_time", "share of OptimizeTime", CallKind::kOptimizeTime),
      ShareKey("session_churn", "share of create-upload-plan-delete sequences", CallKind::kSessionChurn),
      IntKey<C, int>("navigate.vehicles", "streams mode: vehicles, one Navigate stream each", 1, 10000,
                     [](C& c) -> int& { return c.navigate.vehicles; }),
      DoubleKey<C>("navigate.rate_hz", "messages per second per vehicle", 0.1, 1000,
                   [](C& c) -> double& { return c.navigate.rate_hz; }),
      DoubleKey<C>("navigate.scan_range_m", "scan range", 0.1, 100,
                   [](C& c) -> double& { return c.navigate.scan_range_m; }),
      IntKey<C, int>("navigate.scan_points", "points per scan at most", 0, 1000000,
                     [](C& c) -> int& { return c.navigate.scan_points; }),
      DoubleKey<C>("sweep.start_per_s", "first offered rate", 0.01, 1e6,
                   [](C& c) -> double& { return c.sweep.start_per_s; }),
      DoubleKey<C>("sweep.factor", "rate factor per step", 1.01, 10, [](C& c) -> double& { return c.sweep.factor; }),
      DoubleKey<C>("sweep.step_s", "seconds measured per step", 0.5, 3600,
                   [](C& c) -> double& { return c.sweep.step_s; }),
      IntKey<C, int>("sweep.steps", "steps at most", 1, 200, [](C& c) -> int& { return c.sweep.steps; }),
  };
}

}  // namespace

absl::StatusOr<Scenario> ParseScenario(const std::string& yaml_text, const std::vector<std::string>& overrides) {
  absl::StatusOr<Scenario> s = config::Parse(Keys(), yaml_text, overrides);
  if (!s.ok()) return s.status();
  double total = 0.0;
  for (const double share : s->mix) total += share;
  if (s->load.mode != "streams" && !(total > 0.0)) {
    return absl::InvalidArgumentError("scenario: the mix has no positive share (mix.get_session, mix.min_snap, ...)");
  }
  for (int i = 0; i < 3; ++i) {
    if (!(s->sessions.bounds_min_m[i] < s->sessions.bounds_max_m[i])) {
      return absl::InvalidArgumentError("scenario: sessions.bounds_min_m must lie below sessions.bounds_max_m");
    }
  }
  return s;
}

absl::StatusOr<Scenario> LoadScenario(const std::string& path, const std::vector<std::string>& overrides) {
  absl::StatusOr<std::string> text = config::ReadConfigFile(path);
  if (!text.ok()) return text.status();
  return ParseScenario(*text, overrides);
}

std::string ScenarioHelp() { return config::Help(Keys()); }

}  // namespace aloft::load
