#include "clients/bridge/config.h"

#include <fstream>

#include "server/config_keys.h"

namespace aloft::bridge {

namespace {

using C = BridgeConfig;
using config::BoolKey;
using config::DoubleKey;
using config::IntKey;
using config::StringKey;
using config::Vec3Key;

std::vector<config::Key<C>> Keys() {
  return {
      StringKey<C>("server_address", "aloftd's host:port", {}, [](C& c) -> std::string& { return c.server_address; }),
      StringKey<C>("link.token_file", "file whose first line is aloftd's bearer token (empty: none)", {},
                   [](C& c) -> std::string& { return c.token_file; }),
      StringKey<C>("link.ca_file", "PEM CA of aloftd's certificate: TLS (empty: plaintext)", {},
                   [](C& c) -> std::string& { return c.ca_file; }),
      StringKey<C>("link.cert_file", "PEM certificate of the bridge, for mutual TLS", {},
                   [](C& c) -> std::string& { return c.cert_file; }),
      StringKey<C>("link.key_file", "PEM key of the bridge's certificate", {},
                   [](C& c) -> std::string& { return c.key_file; }),
      StringKey<C>("planner", "Navigate's local planner", {"gradient", "point_cloud_rrt", "teach_repeat"},
                   [](C& c) -> std::string& { return c.planner; }),
      StringKey<C>("session.existing_id",
                   "fly in this session instead of creating one (teach_repeat: the session the path was taught to and "
                   "planned in with PlanRepeat)",
                   {}, [](C& c) -> std::string& { return c.existing_session; }),
      Vec3Key<C>("goal_m", "the mission's goal, world ENU, m", [](C& c) -> std::array<double, 3>& { return c.goal_m; }),
      StringKey<C>("session.vehicle", "vehicle name in the session", {}, [](C& c) -> std::string& { return c.vehicle; }),
      Vec3Key<C>("session.bounds_min_m", "mapped volume, lower corner",
                 [](C& c) -> std::array<double, 3>& { return c.bounds_min_m; }),
      Vec3Key<C>("session.bounds_max_m", "mapped volume, upper corner",
                 [](C& c) -> std::array<double, 3>& { return c.bounds_max_m; }),
      DoubleKey<C>("session.resolution_m", "voxel size (and the voxel filter's leaf)", 0.01, 5,
                   [](C& c) -> double& { return c.resolution_m; }),
      DoubleKey<C>("session.robot_radius_m", "sphere enclosing the vehicle, with margin", 0, 10,
                   [](C& c) -> double& { return c.robot_radius_m; }),
      DoubleKey<C>("session.max_speed_mps", "speed limit", 0.01, 100, [](C& c) -> double& { return c.max_speed_mps; }),
      DoubleKey<C>("session.max_acceleration_mps2", "acceleration limit", 0.01, 100,
                   [](C& c) -> double& { return c.max_acceleration_mps2; }),
      DoubleKey<C>("filter.min_range_m", "returns nearer than this are dropped", 0, 100,
                   [](C& c) -> double& { return c.min_range_m; }),
      DoubleKey<C>("filter.max_range_m", "returns farther than this are dropped", 0.01, 1000,
                   [](C& c) -> double& { return c.max_range_m; }),
      DoubleKey<C>("filter.leaf_m", "voxel filter leaf; 0 = the session resolution", 0, 5,
                   [](C& c) -> double& { return c.leaf_m; }),
      IntKey<C, int>("filter.depth_stride", "every n-th depth pixel per direction", 1, 64,
                     [](C& c) -> int& { return c.depth_stride; }),
      DoubleKey<C>("trajectory.endorsement_timeout_s", "HOLD when the server has not endorsed the trajectory this long",
                   0.05, 60, [](C& c) -> double& { return c.endorsement_timeout_s; }),
      DoubleKey<C>("trajectory.brake_acceleration_mps2", "deceleration along the path into HOLD", 0.1, 50,
                   [](C& c) -> double& { return c.brake_acceleration_mps2; }),
      DoubleKey<C>("trajectory.replan_lead_s", "how far ahead the next plan starts", 0, 10,
                   [](C& c) -> double& { return c.replan_lead_s; }),
      DoubleKey<C>("link.call_timeout_s", "deadline of every unary call", 0.01, 600,
                   [](C& c) -> double& { return c.call_timeout_s; }),
      DoubleKey<C>("link.answer_timeout_s", "a Navigate answer later than this cancels the stream", 0.01, 600,
                   [](C& c) -> double& { return c.answer_timeout_s; }),
      DoubleKey<C>("link.reconnect_max_s", "longest backoff between reconnection attempts", 0.1, 600,
                   [](C& c) -> double& { return c.reconnect_max_s; }),
      IntKey<C, int>("link.resend_scans", "recent scans re-uploaded into a re-created session", 0, 100000,
                     [](C& c) -> int& { return c.resend_scans; }),
      StringKey<C>("autopilot.bind", "UDP host:port the bridge listens on for MAVLink", {},
                   [](C& c) -> std::string& { return c.autopilot_bind; }),
      StringKey<C>("autopilot.address", "UDP host:port of the autopilot's MAVLink port", {},
                   [](C& c) -> std::string& { return c.autopilot_address; }),
      StringKey<C>("sensors.bind", "UDP host:port of the simulator's sensor stream", {},
                   [](C& c) -> std::string& { return c.sensor_bind; }),
      BoolKey<C>("lockstep", "answer each odometry and frame before the simulator goes on (aloft-sim --lockstep)",
                 [](C& c) -> bool& { return c.lockstep; }),
      DoubleKey<C>("setpoint_rate_hz", "setpoints per second (real time)", 2, 1000,
                   [](C& c) -> double& { return c.setpoint_rate_hz; }),
      StringKey<C>("log_level", "log verbosity", {"trace", "debug", "info", "warn", "error", "off"},
                   [](C& c) -> std::string& { return c.log_level; }),
      StringKey<C>("stats_file", "file the bridge's statistics are written to on exit (JSON)", {},
                   [](C& c) -> std::string& { return c.stats_file; }),
  };
}

}  // namespace

std::string BridgeConfigHelp() { return config::Help(Keys()); }

absl::StatusOr<BridgeConfig> ParseBridgeConfig(const std::string& yaml_text, const std::vector<std::string>& overrides) {
  absl::StatusOr<BridgeConfig> c = config::Parse(Keys(), yaml_text, overrides);
  if (!c.ok()) return c;
  if (!c->token_file.empty()) {
    std::ifstream in(c->token_file);
    if (!in || !std::getline(in, c->token) || c->token.empty()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("config key 'link.token_file': cannot read a token from the first line of '%s'",
                          c->token_file));
    }
  }
  if (c->ca_file.empty() && !(c->cert_file.empty() && c->key_file.empty())) {
    return absl::InvalidArgumentError("config keys 'link.cert_file' and 'link.key_file' need TLS: set link.ca_file");
  }
  if (c->cert_file.empty() != c->key_file.empty()) {
    return absl::InvalidArgumentError("config keys 'link.cert_file' and 'link.key_file' go together");
  }
  return c;
}

BridgeOptions ToBridgeOptions(const BridgeConfig& c) {
  BridgeOptions b;
  b.server_address = c.server_address;
  b.token = c.token;
  b.ca_file = c.ca_file;
  b.cert_file = c.cert_file;
  b.key_file = c.key_file;
  b.planner = c.planner == "point_cloud_rrt" ? v1::POINT_CLOUD_RRT
              : c.planner == "teach_repeat"  ? v1::TEACH_REPEAT
                                             : v1::GRADIENT;
  b.existing_session_id = c.existing_session;
  b.goal_m = Vec3(c.goal_m[0], c.goal_m[1], c.goal_m[2]);
  const Box bounds{Vec3(c.bounds_min_m[0], c.bounds_min_m[1], c.bounds_min_m[2]),
                   Vec3(c.bounds_max_m[0], c.bounds_max_m[1], c.bounds_max_m[2])};
  b.session = NavigateSession(c.vehicle, bounds, c.resolution_m, c.robot_radius_m, c.max_speed_mps,
                              c.max_acceleration_mps2, b.planner);
  b.filter.min_range_m = c.min_range_m;
  b.filter.max_range_m = c.max_range_m;
  b.filter.leaf_m = c.leaf_m > 0 ? c.leaf_m : c.resolution_m;
  b.depth_stride = c.depth_stride;
  b.trajectory.endorsement_timeout_s = c.endorsement_timeout_s;
  b.trajectory.brake_acceleration_mps2 = c.brake_acceleration_mps2;
  b.trajectory.replan_lead_s = c.replan_lead_s;
  b.call_timeout_s = c.call_timeout_s;
  b.answer_timeout_s = c.answer_timeout_s;
  b.reconnect_max_s = c.reconnect_max_s;
  b.resend_scans = c.resend_scans;
  return b;
}

BridgeNodeOptions ToNodeOptions(const BridgeConfig& c) {
  BridgeNodeOptions n;
  n.autopilot.bind = c.autopilot_bind;
  n.autopilot.autopilot = c.autopilot_address;
  n.sensor_bind = c.sensor_bind;
  n.lockstep = c.lockstep;
  n.setpoint_rate_hz = c.setpoint_rate_hz;
  return n;
}

}  // namespace aloft::bridge
