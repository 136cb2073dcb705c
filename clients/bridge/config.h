// aloft-bridge's configuration: the same keyed YAML as aloftd's (defaults,
// then a file, then --key=value overrides; unknown keys refused), turned
// into the bridge's and its loop's options.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "clients/bridge/node.h"

namespace aloft::bridge {

struct BridgeConfig {
  std::string server_address = "127.0.0.1:50051";
  std::string token_file;  // its first line is the bearer token
  std::string token;       // read from token_file by ParseBridgeConfig
  std::string ca_file, cert_file, key_file;
  std::string planner = "gradient";
  std::string existing_session;  // teach_repeat: the taught session to fly
  std::array<double, 3> goal_m{0, 0, 1.5};
  std::string vehicle = "aloft-bridge";
  std::array<double, 3> bounds_min_m{0, 0, 0};
  std::array<double, 3> bounds_max_m{50, 20, 5};
  double resolution_m = 0.1;
  double robot_radius_m = 0.3;
  double max_speed_mps = 2.0;
  double max_acceleration_mps2 = 2.0;
  double min_range_m = 0.1;
  double max_range_m = 5.0;
  double leaf_m = 0.0;  // 0: the session resolution
  int depth_stride = 1;
  double endorsement_timeout_s = 1.0;
  double brake_acceleration_mps2 = 3.0;
  double replan_lead_s = 0.3;
  double call_timeout_s = 2.0;
  double answer_timeout_s = 2.0;
  double reconnect_max_s = 2.0;
  int resend_scans = 300;
  std::string autopilot_bind = "0.0.0.0:14540";
  std::string autopilot_address = "127.0.0.1:14580";
  std::string sensor_bind = "127.0.0.1:14600";
  bool lockstep = false;
  double setpoint_rate_hz = 50.0;
  std::string log_level = "info";
  std::string stats_file;  // JSON written on exit (empty: none)
};

std::string BridgeConfigHelp();
absl::StatusOr<BridgeConfig> ParseBridgeConfig(const std::string& yaml_text, const std::vector<std::string>& overrides);

// The options the configuration stands for (validated when the bridge starts).
BridgeOptions ToBridgeOptions(const BridgeConfig& config);
BridgeNodeOptions ToNodeOptions(const BridgeConfig& config);

}  // namespace aloft::bridge
