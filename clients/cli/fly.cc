// `aloft fly`: a closed-loop flight against a running aloftd. The
// simulator and the bridge run in this process, joined by loopback UDP
// (MAVLink and the sensor stream) exactly as aloft-sim and aloft-bridge
// are; the map is built only from the simulated depth camera.
#include <iostream>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "absl/strings/str_format.h"
#include "clients/cli/commands.h"
#include "clients/sim/flight.h"
#include "clients/sim/teach.h"

namespace aloft::cli {

namespace {

// The flight against the server and its summary line; 0 when the goal was
// reached without a collision.
int FlyAndReport(const Args& args, const sim::World& world, const sim::ForestScenario& scenario,
                 const bridge::BridgeOptions& bridge, std::uint64_t seed, double max_flight_s,
                 int (*fail)(const absl::Status&)) {
  sim::FlightOptions options;
  options.seed = seed;
  options.max_flight_s = max_flight_s;
  auto log = spdlog::stderr_color_mt("aloft-fly");
  log->set_level(args.Has("verbose") ? spdlog::level::info : spdlog::level::warn);
  auto report = sim::Fly(world, scenario, bridge, options, log);
  if (!report.ok()) return fail(report.status());
  std::cout << sim::Summary(*report) << "\n";
  return report->reached && report->collisions == 0 ? 0 : 1;
}

// `aloft fly --teach FILE`: the path taught in a forest kept clear of it,
// then flown as repeated with columns stood on it.
int RunTeachRepeat(const Args& args, const sim::ForestScenario& scenario, std::uint64_t seed, double max_flight_s,
                   int (*fail)(const absl::Status&)) {
  auto path = ReadPathFile(args.Get("teach"));
  if (!path.ok()) return fail(path.status());
  auto columns = args.GetInt("columns", 2);
  if (!columns.ok() || *columns < 0 || *columns > 20) {
    return fail(absl::InvalidArgumentError("--columns must be in [0, 20]"));
  }
  sim::RepeatFlightOptions o;
  o.columns = static_cast<int>(*columns);
  auto flight = sim::PrepareRepeatFlight(scenario, seed, *path, args.Get("server", "127.0.0.1:50051"), o);
  if (!flight.ok()) return fail(flight.status());
  const sim::TeachReport& taught = flight->taught;
  std::cerr << absl::StrFormat(
      "aloft fly: taught %d poses from %d camera views (%.1f s): %d polytopes; repeat trajectory %.2f s over %.2f m "
      "(session %s)\n",
      taught.poses, taught.views, taught.map_s + taught.teach_s, taught.polytopes, taught.repeat_duration_s,
      taught.repeat_length_m, taught.session_id);
  std::cerr << "aloft fly: " << *columns << " columns stood on the repeat trajectory; flying it through Navigate\n";
  return FlyAndReport(args, flight->world, flight->scenario, flight->bridge, seed, max_flight_s, fail);
}

}  // namespace

int RunFly(const Args& args, int (*fail)(const absl::Status&)) {
  const std::string world_name = args.Get("world", "short");
  if (world_name != "short" && world_name != "corridor") {
    return fail(absl::InvalidArgumentError("--world must be short or corridor"));
  }
  sim::ForestScenario scenario = world_name == "corridor" ? sim::CorridorScenario() : sim::ShortScenario();
  auto seed = args.GetInt("seed", 3);
  if (!seed.ok() || *seed < 0) return fail(absl::InvalidArgumentError("--seed must be a non-negative integer"));
  if (args.Has("goal")) {
    auto goal = args.GetVec3("goal");
    if (!goal.ok()) return fail(goal.status());
    if (!scenario.forest.bounds.Contains(*goal)) return fail(absl::InvalidArgumentError("--goal lies outside the world"));
    scenario.goal_m = *goal;
  }
  const std::string planner_name = args.Get("planner", "gradient");
  if (planner_name != "gradient" && planner_name != "rrt") {
    return fail(absl::InvalidArgumentError("--planner must be gradient or rrt"));
  }
  const v1::PlannerKind planner = planner_name == "rrt" ? v1::POINT_CLOUD_RRT : v1::GRADIENT;
  auto max_flight = args.GetDouble("max-flight-s", 90.0);
  if (!max_flight.ok() || *max_flight <= 0) return fail(absl::InvalidArgumentError("--max-flight-s must be > 0"));
  if (args.Has("teach")) return RunTeachRepeat(args, scenario, static_cast<std::uint64_t>(*seed), *max_flight, fail);

  const sim::World world = sim::BuildWorld(scenario, static_cast<std::uint64_t>(*seed));
  bridge::BridgeOptions bridge;
  bridge.server_address = args.Get("server", "127.0.0.1:50051");
  bridge.planner = planner;
  bridge.session = sim::ScenarioSession(scenario, planner, 0.1, 0.3, 2.0, 2.0);
  std::cerr << "aloft fly: " << world_name << " forest (seed " << *seed << "), " << world.solids().size()
            << " pillars, unknown to the planner; " << planner_name << " through Navigate at " << bridge.server_address
            << "\n";
  return FlyAndReport(args, world, scenario, bridge, static_cast<std::uint64_t>(*seed), *max_flight, fail);
}

}  // namespace aloft::cli
