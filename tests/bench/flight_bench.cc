// Closed-loop flights through unknown forests (issue #20's benchmark): per
// planner, N seeded corridor missions (50 x 20 x 5 m, 150 pillars, 40 m
// start to goal, depth camera only, 2 m/s and 2 m/s^2), lockstep, against
// aloftd's server object in-process on a loopback port, over the same
// MAVLink/UDP links the binaries use. Ground truth is checked at every
// physics step. Writes one JSON file (every mission and the summaries).
// teach_repeat (not in the default --planners) teaches a weaving path
// across the same corridor in the simulator (the forest kept 1.5 m clear
// of it), stands 3 columns on the repeat trajectory, and flies the repeat
// closed loop through Navigate(TEACH_REPEAT).
//   build-bench/tests/bench/flight_bench [--missions N] [--planners gradient,rrt,teach_repeat] [--out FILE]
//                                        [--seed FIRST] [--log info] [--trace DIR]
// --seed moves the first seed (100 by default); --log sends the bridge's
// and the simulator's log to stderr at that level, and a mission that
// touched an obstacle prints where it first did; --trace writes each
// mission's setpoint-rate trace (t_s, x_m, y_m, z_m, bridge state) to
// DIR/<planner>_<seed>.csv.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include <spdlog/sinks/null_sink.h>
#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "clients/sim/flight.h"
#include "clients/sim/teach.h"
#include "server/server.h"

namespace {

using namespace aloft;

struct Summary {
  std::string planner;
  int missions = 0, reached = 0, collided = 0;
  std::vector<double> mean_speed, flight_s, latency_p50, latency_p99, uplink_in, uplink_out, tracking_p95;
  std::vector<std::string> rows;
};

}  // namespace

int main(int argc, char** argv) {
  int missions = 20;
  std::vector<std::string> planners = {"gradient", "rrt"};
  std::string out = "tests/bench/results/flight_bench.json";
  int first_seed = 100;
  std::string log_level;
  std::string trace_dir;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--missions") (void)absl::SimpleAtoi(argv[i + 1], &missions);
    if (flag == "--planners") planners = absl::StrSplit(argv[i + 1], ',');
    if (flag == "--out") out = argv[i + 1];
    if (flag == "--seed") (void)absl::SimpleAtoi(argv[i + 1], &first_seed);
    if (flag == "--log") log_level = argv[i + 1];
    if (flag == "--trace") trace_dir = argv[i + 1];
  }
  if (!trace_dir.empty() && !std::filesystem::is_directory(trace_dir)) {
    std::fprintf(stderr, "--trace %s: not a directory\n", trace_dir.c_str());
    return 1;
  }
  auto quiet = std::make_shared<spdlog::logger>("quiet", std::make_shared<spdlog::sinks::null_sink_mt>());
  std::shared_ptr<spdlog::logger> flight_log = quiet;
  if (!log_level.empty()) {
    flight_log = std::make_shared<spdlog::logger>("flight", std::make_shared<spdlog::sinks::stderr_sink_mt>());
    flight_log->set_level(spdlog::level::from_str(log_level));
  }
  auto config = server::ParseConfig("", {"listen_address=127.0.0.1:0", "log_level=warn"});
  auto srv = server::AloftServer::Start(*config, quiet);
  if (!srv.ok()) {
    std::fprintf(stderr, "%s\n", std::string(srv.status().message()).c_str());
    return 1;
  }
  const std::string address = "127.0.0.1:" + std::to_string((*srv)->port());
  const sim::ForestScenario scenario = sim::CorridorScenario();
  std::vector<Summary> summaries;
  for (const std::string& name : planners) {
    Summary s;
    s.planner = name;
    summaries.push_back(s);
  }
  // The file is rewritten after every mission, so that a run cut short
  // still leaves its missions (the count is in it).
  auto write = [&] {
    std::ofstream json(out);
    json << "{\n  \"benchmark\": \"flight_bench\",\n  \"scenario\": \"corridor 50x20x5 m, 150 pillars, 40 m, depth camera "
            "160x120 86x58 deg 5 m 30 Hz, 2 m/s 2 m/s^2, robot radius 0.3 m, vehicle sphere 0.2 m, 0.1 m voxels\",\n"
         << "  \"planners\": [\n";
    for (std::size_t i = 0; i < summaries.size(); ++i) {
      const Summary& s = summaries[i];
      json << absl::StrFormat(
          "    {\"planner\": \"%s\", \"missions\": %d, \"reached\": %d, \"missions_with_collisions\": %d, "
          "\"mean_speed_mps_median\": %.3f, \"flight_s_median\": %.2f, \"replan_latency_p50_ms_median\": %.1f, "
          "\"replan_latency_p99_ms_max\": %.1f, \"uplink_bytes_per_s_before_filter_median\": %.0f, "
          "\"uplink_bytes_per_s_after_filter_median\": %.0f, \"tracking_p95_m_median\": %.3f,\n     \"flights\": [\n",
          s.planner, s.missions, s.reached, s.collided, Percentile(s.mean_speed, 0.5), Percentile(s.flight_s, 0.5),
          1e3 * Percentile(s.latency_p50, 0.5), 1e3 * Percentile(s.latency_p99, 1.0), Percentile(s.uplink_in, 0.5),
          Percentile(s.uplink_out, 0.5), Percentile(s.tracking_p95, 0.5));
      for (std::size_t k = 0; k < s.rows.size(); ++k) json << "      " << s.rows[k] << (k + 1 < s.rows.size() ? ",\n" : "\n");
      json << "    ]}" << (i + 1 < summaries.size() ? ",\n" : "\n");
    }
    json << "  ]\n}\n";
  };
  // Seeds outside, planners inside: every planner flies the same forests,
  // and a run cut short has the same seeds for each.
  for (int m = 0; m < missions; ++m) {
    const std::uint64_t seed = static_cast<std::uint64_t>(first_seed + m);
    const sim::World world = sim::BuildWorld(scenario, seed);
    for (Summary& s : summaries) {
      const v1::PlannerKind planner = s.planner == "rrt"            ? v1::POINT_CLOUD_RRT
                                      : s.planner == "teach_repeat" ? v1::TEACH_REPEAT
                                                                    : v1::GRADIENT;
      bridge::BridgeOptions b;
      b.server_address = address;
      b.planner = planner;
      b.session = sim::ScenarioSession(scenario, planner, 0.1, 0.3, 2.0, 2.0);
      sim::FlightOptions options;
      options.seed = seed;
      options.max_flight_s = 120.0;  // 40 m: 33 s at 1.2 m/s
      const sim::World* flown = &world;
      const sim::ForestScenario* flown_scenario = &scenario;
      std::optional<sim::RepeatFlight> repeat;
      std::string teach_row;
      if (planner == v1::TEACH_REPEAT) {
        // Teach and repeat (ch. 7): a weaving path across the corridor, the
        // forest kept 1.5 m clear of it, taught from the pilot's camera
        // views at 0.2 m voxels; then 3 columns 0.4 m square stood on the
        // repeat trajectory (at a quarter, half and three quarters of its
        // duration), which the repeat flight must go round.
        const std::vector<Vec3> path = {scenario.start_m, Vec3(18, 7, 1.5), Vec3(32, 13, 1.5), scenario.goal_m};
        sim::RepeatFlightOptions ro;
        ro.columns = 3;
        auto prepared = sim::PrepareRepeatFlight(scenario, seed, path, address, ro);
        if (!prepared.ok()) {
          std::fprintf(stderr, "teach mission %d: %s\n", m, std::string(prepared.status().message()).c_str());
          return 1;
        }
        repeat = *std::move(prepared);
        flown = &repeat->world;
        flown_scenario = &repeat->scenario;
        b = repeat->bridge;
        const sim::TeachReport* taught = &repeat->taught;
        teach_row = absl::StrFormat(", \"teach\": {\"poses\": %d, \"polytopes\": %d, \"repeat_duration_s\": %.2f, "
                                    "\"repeat_length_m\": %.2f, \"teach_s\": %.2f}",
                                    taught->poses, taught->polytopes, taught->repeat_duration_s, taught->repeat_length_m,
                                    taught->map_s + taught->teach_s + taught->plan_s);
      }
      auto r = sim::Fly(*flown, *flown_scenario, b, options, flight_log);
      if (!r.ok()) {
        std::fprintf(stderr, "%s mission %d: %s\n", s.planner.c_str(), m, std::string(r.status().message()).c_str());
        return 1;
      }
      if (!trace_dir.empty()) {
        const std::string trace_path = absl::StrFormat("%s/%s_%d.csv", trace_dir, s.planner, seed);
        std::ofstream trace(trace_path);
        if (!trace) {
          std::fprintf(stderr, "cannot write %s\n", trace_path.c_str());
          return 1;
        }
        trace << "t_s,x_m,y_m,z_m,state\n";
        for (std::size_t k = 0; k < r->position_m.size(); ++k) {
          trace << absl::StrFormat("%.3f,%.3f,%.3f,%.3f,%s\n", r->t_s[k], r->position_m[k].x(), r->position_m[k].y(),
                                   r->position_m[k].z(), bridge::ToString(r->state[k]));
        }
      }
      if (r->collisions > 0) {
        // The setpoint-rate trace: where the sphere first touched.
        for (std::size_t k = 0; k < r->position_m.size(); ++k) {
          const double clearance_m = flown->Distance(r->position_m[k]) - options.vehicle_radius_m;
          if (clearance_m < 0.0) {
            std::printf("%s seed %d: touched at t = %.2f s at (%.2f, %.2f, %.2f), clearance %.3f m\n",
                        s.planner.c_str(), static_cast<int>(seed), r->t_s[k], r->position_m[k].x(),
                        r->position_m[k].y(), r->position_m[k].z(), clearance_m);
            break;
          }
        }
      }
      ++s.missions;
      s.reached += r->reached ? 1 : 0;
      s.collided += r->collisions > 0 ? 1 : 0;
      if (r->reached) {
        s.mean_speed.push_back(r->mean_speed_mps);
        s.flight_s.push_back(r->flight_s);
      }
      s.latency_p50.push_back(r->replan_latency_p50_s);
      s.latency_p99.push_back(r->replan_latency_p99_s);
      s.uplink_in.push_back(r->uplink_points_in_per_s * 12.0);
      s.uplink_out.push_back(r->uplink_points_sent_per_s * 12.0);
      s.tracking_p95.push_back(r->tracking_p95_m);
      s.rows.push_back(absl::StrFormat("{\"seed\": %d, \"summary\": %s%s}", seed, sim::Summary(*r), teach_row));
      std::printf("%s seed %d: %s\n", s.planner.c_str(), static_cast<int>(seed), sim::Summary(*r).c_str());
      std::fflush(stdout);
      write();
    }
  }
  (*srv)->Shutdown(std::chrono::seconds(1));
  for (const Summary& s : summaries) {
    std::printf("%s: %d/%d reached, %d with collisions, median mean speed %.2f m/s, replan latency p50 %.1f ms "
                "(median), p99 %.1f ms (max), uplink %.0f -> %.0f B/s\n",
                s.planner.c_str(), s.reached, s.missions, s.collided, Percentile(s.mean_speed, 0.5),
                1e3 * Percentile(s.latency_p50, 0.5), 1e3 * Percentile(s.latency_p99, 1.0), Percentile(s.uplink_in, 0.5),
                Percentile(s.uplink_out, 0.5));
  }
  return 0;
}
