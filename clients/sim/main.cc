// aloft-sim: a quadrotor simulator that stands where PX4 SITL would, for
// aloft-bridge to fly against: MAVLink over UDP, a depth camera on a
// sensor stream, a seeded unknown forest, ground truth checked at every
// physics step.
//
//   aloft-sim [--config FILE] [--KEY=VALUE ...]
//
// It flies until the vehicle rests at the scenario's goal or the time
// limit, then prints the flight report as one JSON line. SIGTERM or SIGINT
// ends the flight early (and still prints it).
#include <csignal>
#include <ctime>
#include <array>
#include <iostream>
#include <optional>


#include "clients/sim/node.h"
#include "server/process.h"

namespace {

using namespace aloft;

struct SimConfig {
  std::string world = "short";
  std::string world_file;
  double world_resolution_m = 0.1;
  std::array<double, 3> start_m{0, 0, 1.5};
  std::array<double, 3> goal_m{10, 0, 1.5};
  int seed = 3;
  bool lockstep = true;
  std::string mavlink_bind = "127.0.0.1:14580";
  std::string bridge_address = "127.0.0.1:14540";
  std::string sensor_address = "127.0.0.1:14600";
  double max_flight_s = 90.0;
  double link_delay_s = 0.0;
  double position_noise_m = sim::EstimatorNoise{}.position_m;
  double velocity_noise_mps = sim::EstimatorNoise{}.velocity_mps;
  bool depth_camera = true;
  bool lidar = false;
  double camera_rate_hz = 30.0;
  double camera_range_m = 5.0;
  std::string log_level = "info";
};

std::vector<config::Key<SimConfig>> Keys() {
  using C = SimConfig;
  using config::BoolKey;
  using config::DoubleKey;
  using config::IntKey;
  using config::StringKey;
  return {
      StringKey<C>("world", "scenario family: short (20 x 10 x 4 m, 30 pillars, 14 m), corridor (50 x 20 x 5 m, "
                            "150 pillars, 40 m), racing (20 x 20 x 3 m, 300 pillars, 40 rings, 18 m) or file",
                   {"short", "corridor", "racing", "file"}, [](C& c) -> std::string& { return c.world; }),
      StringKey<C>("world_file", "world: file — a point cloud (.pcd, .ply, x y z text: voxelized) or an OctoMap (.bt)", {},
                   [](C& c) -> std::string& { return c.world_file; }),
      DoubleKey<C>("world_resolution_m", "voxel size of a point-cloud world", 0.01, 5,
                   [](C& c) -> double& { return c.world_resolution_m; }),
      config::Vec3Key<C>("start_m", "world: file — where the vehicle starts, hovering",
                         [](C& c) -> std::array<double, 3>& { return c.start_m; }),
      config::Vec3Key<C>("goal_m", "world: file — the goal", [](C& c) -> std::array<double, 3>& { return c.goal_m; }),
      IntKey<C, int>("seed", "the forest's and the noise's seed", 0, 1 << 30, [](C& c) -> int& { return c.seed; }),
      BoolKey<C>("lockstep", "wait for the bridge at every step (deterministic) instead of real time",
                 [](C& c) -> bool& { return c.lockstep; }),
      StringKey<C>("mavlink.bind", "UDP host:port the simulated autopilot listens on", {},
                   [](C& c) -> std::string& { return c.mavlink_bind; }),
      StringKey<C>("mavlink.bridge", "UDP host:port of the bridge (empty: learnt from its first datagram)", {},
                   [](C& c) -> std::string& { return c.bridge_address; }),
      StringKey<C>("sensors.address", "UDP host:port the camera frames go to", {},
                   [](C& c) -> std::string& { return c.sensor_address; }),
      DoubleKey<C>("max_flight_s", "time limit of the flight (sim time)", 1, 1e5, [](C& c) -> double& { return c.max_flight_s; }),
      DoubleKey<C>("link_delay_s", "added MAVLink delay each way", 0, 5, [](C& c) -> double& { return c.link_delay_s; }),
      DoubleKey<C>("noise.position_m", "estimator position error (standard deviation)", 0, 10,
                   [](C& c) -> double& { return c.position_noise_m; }),
      DoubleKey<C>("noise.velocity_mps", "estimator velocity error (standard deviation)", 0, 10,
                   [](C& c) -> double& { return c.velocity_noise_mps; }),
      BoolKey<C>("camera.enabled", "fly with the depth camera (160 x 120, 86 x 58 deg)",
                 [](C& c) -> bool& { return c.depth_camera; }),
      BoolKey<C>("lidar.enabled", "fly with the 16-beam LiDAR (10 Hz, 10 m)", [](C& c) -> bool& { return c.lidar; }),
      DoubleKey<C>("camera.rate_hz", "depth frames per second", 0.1, 1000, [](C& c) -> double& { return c.camera_rate_hz; }),
      DoubleKey<C>("camera.range_m", "depth camera range", 0.1, 100, [](C& c) -> double& { return c.camera_range_m; }),
      StringKey<C>("log_level", "log verbosity", {"trace", "debug", "info", "warn", "error", "off"},
                   [](C& c) -> std::string& { return c.log_level; }),
  };
}

void Usage(std::ostream& out) {
  out << "usage: aloft-sim [--config FILE] [--KEY=VALUE ...]\n\n"
         "Simulates a quadrotor behind a PX4-like MAVLink interface for aloft-bridge.\n"
         "Configuration keys (YAML file or flags):\n"
      << config::Help(Keys());
}

}  // namespace

int main(int argc, char** argv) {
  const auto startup = config::ReadStartup(argc, argv, "aloft-sim", Usage);
  if (const int* exit_code = std::get_if<int>(&startup)) return *exit_code;
  const auto& [command_line, config_text] = std::get<config::Startup>(startup);
  const auto c = config::Parse(Keys(), config_text, command_line.overrides);
  if (!c.ok()) {
    std::cerr << "aloft-sim: " << c.status().message() << "\n";
    return 2;
  }
  auto log = config::StderrLogger("aloft-sim", c->log_level);

  sim::ForestScenario scenario = c->world == "corridor" ? sim::CorridorScenario()
                                 : c->world == "racing" ? sim::RacingScenario()
                                                        : sim::ShortScenario();
  std::optional<sim::World> loaded;
  if (c->world == "file") {
    auto w = sim::World::FromFile(c->world_file, c->world_resolution_m);
    if (!w.ok()) {
      log->error("world_file: {}", std::string(w.status().message()));
      return 2;
    }
    loaded = *std::move(w);
    scenario.forest.bounds = loaded->bounds();
    scenario.start_m = Vec3(c->start_m[0], c->start_m[1], c->start_m[2]);
    scenario.goal_m = Vec3(c->goal_m[0], c->goal_m[1], c->goal_m[2]);
    if (loaded->SolidAt(scenario.start_m) || loaded->Distance(scenario.start_m) < 0.3) {
      log->error("start_m lies in or next to an obstacle of the world");
      return 2;
    }
  }
  const sim::World world = loaded ? *loaded : sim::BuildWorld(scenario, static_cast<std::uint64_t>(c->seed));
  sim::SimNodeOptions options;
  options.flight.seed = static_cast<std::uint64_t>(c->seed);
  options.flight.max_flight_s = c->max_flight_s;
  options.flight.link_delay_s = c->link_delay_s;
  options.flight.vehicle.noise.position_m = c->position_noise_m;
  options.flight.vehicle.noise.velocity_mps = c->velocity_noise_mps;
  options.flight.depth_camera = c->depth_camera;
  options.flight.lidar = c->lidar;
  options.flight.camera.rate_hz = c->camera_rate_hz;
  options.flight.camera.max_range_m = c->camera_range_m;
  options.mavlink_bind = c->mavlink_bind;
  options.bridge_mavlink = c->bridge_address;
  options.sensor_peer = c->sensor_address;
  options.lockstep = c->lockstep;
  auto node = sim::SimNode::Open(world, scenario, options, log);
  if (!node.ok()) {
    log->error("{}", std::string(node.status().message()));
    return 1;
  }
  const std::string what = loaded ? "voxel world from " + c->world_file
                                  : c->world + " forest (seed " + std::to_string(c->seed) + "), " +
                                        std::to_string(world.solids().size()) + " pillars";
  log->info("aloft-sim: {}, start ({:.1f}, {:.1f}, {:.1f}), goal ({:.1f}, {:.1f}, {:.1f}); MAVLink on {}{}", what,
            scenario.start_m.x(), scenario.start_m.y(), scenario.start_m.z(),
            scenario.goal_m.x(), scenario.goal_m.y(), scenario.goal_m.z(), c->mavlink_bind,
            c->lockstep ? ", lockstep" : ", real time");

  // SIGTERM / SIGINT end the flight; polled between physics steps.
  sigset_t stop_signals = config::BlockStopSignals();
  const timespec zero{0, 0};
  auto report = (*node)->Run([&] { return sigtimedwait(&stop_signals, nullptr, &zero) > 0; });
  if (!report.ok()) {
    log->error("{}", std::string(report.status().message()));
    return 1;
  }
  std::cout << sim::Summary(*report) << std::endl;
  return 0;
}
