// aloft-bridge: the onboard bridge between a vehicle's autopilot (MAVLink
// over UDP), its sensors and aloftd.
//
//   aloft-bridge [--config FILE] [--KEY=VALUE ...]
//
// Keys are those of the YAML file, dotted for nested ones
// (--session.resolution_m=0.1). SIGTERM or SIGINT stops it; it then prints
// its statistics as one JSON line (and writes them to stats_file).
#include <csignal>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <thread>


#include "absl/strings/str_format.h"
#include "clients/bridge/config.h"
#include "planners/common/percentile.h"
#include "server/process.h"

namespace {

void Usage(std::ostream& out) {
  out << "usage: aloft-bridge [--config FILE] [--KEY=VALUE ...]\n\n"
         "Bridges an autopilot (MAVLink v2 over UDP) and a sensor stream to aloftd's Navigate stream.\n"
         "Configuration keys (YAML file or flags):\n"
      << aloft::bridge::BridgeConfigHelp();
}

std::string StatsJson(const aloft::bridge::BridgeStats& s, const aloft::bridge::BridgeNodeStats& n) {
  return absl::StrFormat(
      "{\"session_id\": \"%s\", \"goal_reached\": %s, \"scans\": %d, \"uplink_points_in\": %d, "
      "\"uplink_points_sent\": %d, \"requests\": %d, \"plans\": %d, \"replan_latency_p50_ms\": %.1f, "
      "\"replan_latency_p99_ms\": %.1f, \"trajectories_flown\": %d, \"trajectories_refused\": %d, \"reconnects\": %d, "
      "\"sessions_created\": %d, \"scans_resent\": %d, \"setpoints_sent\": %d, \"odometry_received\": %d, "
      "\"frames_received\": %d, \"mode_requests\": %d}",
      s.session_id, s.goal_reached ? "true" : "false", s.scans, s.points_in, s.points_sent, s.requests, s.plans,
      1e3 * aloft::Percentile(s.plan_latency_s, 0.5), 1e3 * aloft::Percentile(s.plan_latency_s, 0.99),
      s.trajectories_flown, s.trajectories_refused, s.reconnects, s.sessions_created, s.scans_resent, n.setpoints_sent,
      n.odometry_received, n.frames_received, n.mode_requests);
}

}  // namespace

int main(int argc, char** argv) {
  const auto startup = aloft::config::ReadStartup(argc, argv, "aloft-bridge", Usage);
  if (const int* exit_code = std::get_if<int>(&startup)) return *exit_code;
  const auto& [command_line, config_text] = std::get<aloft::config::Startup>(startup);
  const auto config = aloft::bridge::ParseBridgeConfig(config_text, command_line.overrides);
  if (!config.ok()) {
    std::cerr << "aloft-bridge: " << config.status().message() << "\n";
    return 2;
  }
  auto log = aloft::config::StderrLogger("aloft-bridge", config->log_level);
  sigset_t stop_signals = aloft::config::BlockStopSignals();

  auto node = aloft::bridge::BridgeNode::Start(aloft::bridge::ToBridgeOptions(*config),
                                               aloft::bridge::ToNodeOptions(*config), log);
  if (!node.ok()) {
    log->error("{}", std::string(node.status().message()));
    return 1;
  }
  log->info("aloft-bridge: autopilot {} (listening on {}), sensors on {}, aloftd at {}{}", config->autopilot_address,
            config->autopilot_bind, config->sensor_bind, config->server_address, config->lockstep ? ", lockstep" : "");
  std::atomic<bool> done{false};
  std::thread loop([&] { (*node)->Run([&] { return done.load(); }); });
  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
  log->info("received {}", signal_number == SIGTERM ? "SIGTERM" : "SIGINT");
  done = true;
  loop.join();
  const std::string stats = StatsJson((*node)->bridge().Stats(), (*node)->Stats());
  std::cout << stats << std::endl;
  if (!config->stats_file.empty()) std::ofstream(config->stats_file) << stats << "\n";
  return 0;
}
