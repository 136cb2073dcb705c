// aloft-load: offers aloftd a scenario's calls and reports their latency.
//
//   aloft-load --scenario load_tests/scenarios/tiny.yaml --server 127.0.0.1:50051
//       [--out run.json] [--sweep [--svg sweep.svg]] [--server_pid PID] [--load.rate_per_s=50 ...]
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "absl/strings/numbers.h"
#include "load_tests/runner.h"

namespace {

constexpr const char* kUsage = R"(usage: aloft-load --scenario FILE [options] [--KEY=VALUE ...]

  --scenario FILE     the scenario (load_tests/scenarios/*.yaml)
  --server HOST:PORT  aloftd's address (default 127.0.0.1:50051)
  --out FILE          the results as JSON (a sweep: every step and the saturation)
  --sweep             open loop at rising rates until saturation (sweep.* keys)
  --svg FILE          with --sweep: the throughput-latency curve
  --server_pid PID    sample aloftd's CPU time and RSS from /proc during the run
  --KEY=VALUE         override a scenario key; the keys:
)";

int Fail(const std::string& what) {
  std::cerr << "aloft-load: " << what << "\n";
  return 2;
}

bool WriteFile(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  return static_cast<bool>(out);
}

}  // namespace

int main(int argc, char** argv) {
  std::string scenario_path, server = "127.0.0.1:50051", out_path, svg_path;
  bool sweep = false;
  pid_t server_pid = 0;
  std::vector<std::string> overrides;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    const auto value = [&](std::string* into) {
      if (i + 1 >= argc) return false;
      *into = argv[++i];
      return true;
    };
    std::string pid_text;
    if (arg == "--help" || arg == "-h") {
      std::cout << kUsage << aloft::load::ScenarioHelp();
      return 0;
    } else if (arg == "--sweep") {
      sweep = true;
    } else if (arg == "--scenario") {
      if (!value(&scenario_path)) return Fail("--scenario needs a file");
    } else if (arg == "--server") {
      if (!value(&server)) return Fail("--server needs HOST:PORT");
    } else if (arg == "--out") {
      if (!value(&out_path)) return Fail("--out needs a file");
    } else if (arg == "--svg") {
      if (!value(&svg_path)) return Fail("--svg needs a file");
    } else if (arg == "--server_pid") {
      int pid = 0;
      if (!value(&pid_text) || !absl::SimpleAtoi(pid_text, &pid) || pid <= 0) return Fail("--server_pid needs a pid");
      server_pid = pid;
    } else if (arg.rfind("--", 0) == 0 && arg.find('=') != std::string::npos) {
      overrides.push_back(arg.substr(2));
    } else {
      return Fail("unexpected argument '" + arg + "' (--help lists the options)");
    }
  }
  if (scenario_path.empty()) return Fail("--scenario is required (--help lists the options)");
  absl::StatusOr<aloft::load::Scenario> scenario = aloft::load::LoadScenario(scenario_path, overrides);
  if (!scenario.ok()) return Fail(std::string(scenario.status().message()));
  aloft::load::RunOptions options;
  options.warmup_s = scenario->load.warmup_s;
  options.duration_s = scenario->load.duration_s;
  options.server_pid = server_pid;

  std::string json;
  if (scenario->load.mode == "streams") {
    absl::StatusOr<aloft::load::RunResult> r = aloft::load::RunStreams(*scenario, server, options);
    if (!r.ok()) return Fail("setting up the streams: " + r.status().ToString());
    std::cout << aloft::load::Summary(*r);
    json = aloft::load::ToJson(*r);
  } else {
    std::cout << "preparing " << scenario->sessions.count << " sessions on " << server << "\n" << std::flush;
    absl::StatusOr<std::unique_ptr<aloft::load::Workload>> workload = aloft::load::Workload::Prepare(*scenario, server);
    if (!workload.ok()) return Fail("preparing the sessions: " + workload.status().ToString());
    if (sweep) {
      aloft::load::SweepResult s = aloft::load::RunSweep(**workload, options);
      for (const aloft::load::RunResult& step : s.steps) std::cout << aloft::load::Summary(step);
      std::cout << "saturation: " << s.saturation_per_s << " OK answers per second\n";
      json = aloft::load::ToJson(s);
      if (!svg_path.empty() && !WriteFile(svg_path, aloft::load::ToSvg(s, scenario->name + ": latency against throughput"))) {
        return Fail("cannot write " + svg_path);
      }
    } else {
      const aloft::load::RunResult r = scenario->load.mode == "closed"
                                           ? aloft::load::RunClosed(**workload, scenario->load.concurrency, options)
                                           : aloft::load::RunOpen(**workload, scenario->load.rate_per_s, options);
      std::cout << aloft::load::Summary(r);
      json = aloft::load::ToJson(r);
    }
  }
  if (!out_path.empty() && !WriteFile(out_path, json)) return Fail("cannot write " + out_path);
  return 0;
}
