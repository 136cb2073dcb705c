// aloft-load's drivers: open loop at a fixed arrival rate (latency from each
// call's scheduled send time, so a stalled server cannot hide its queue:
// no coordinated omission), closed loop with N callers, Navigate streams,
// and the sweep of open-loop rates to saturation; their results as JSON in
// the shape of common gRPC load tools (count, rps, latencyDistribution,
// statusCodeDistribution; latencies in ns) and the sweep as an SVG plot.
#pragma once

#include <algorithm>
#include <cstdint>
#include <map>
#include <string>
#include <sys/types.h>
#include <vector>

#include "load_tests/histogram.h"
#include "load_tests/process_usage.h"
#include "load_tests/scenario.h"
#include "load_tests/workload.h"

namespace aloft::load {

struct RpcStats {
  LatencyHistogram latency;   // every call, whatever its code
  LatencyHistogram overhead;  // latency less the server's stage timings (planning calls that answered)
  std::map<std::string, std::uint64_t> codes;     // by gRPC code name
  std::map<std::string, LatencyHistogram> latency_by_code;
  std::map<std::string, std::uint64_t> outcomes;  // by PlanResponseEnvelope outcome (planning calls)
  void Add(const CallResult& r);
  std::uint64_t ok() const;
};

struct RunResult {
  std::string scenario;
  std::string mode;
  double offered_per_s = 0.0;  // open loop: the target rate
  int concurrency = 0;         // closed loop
  double window_s = 0.0;       // the measured window (calls scheduled in it are counted)
  // From the window's start to the last counted answer (>= window_s): a
  // server that falls behind answers the window's calls after it ends.
  double span_s = 0.0;
  RpcStats total;              // the offered calls (a churn sequence counts once)
  std::map<std::string, RpcStats> rpcs;
  std::int64_t max_send_lag_ns = 0;  // open loop: the sender's worst lag behind its schedule
  std::uint64_t sent = 0;            // calls sent in the window
  int streams = 0;
  int streams_dropped = 0;  // Navigate streams that ended before the run did, or not OK
  std::map<std::string, std::uint64_t> stream_ends;  // by the streams' final gRPC code
  ServerUsage server;
  // The rate calls were sent at in the window (the offered rate as drawn).
  double sent_per_s() const { return window_s > 0 ? static_cast<double>(sent) / window_s : 0.0; }
  // OK answers per second of the span: the throughput achieved.
  double ok_per_s() const {
    const double span = std::max(window_s, span_s);
    return span > 0 ? static_cast<double>(total.ok()) / span : 0.0;
  }
};

struct RunOptions {
  double warmup_s = 2.0;
  double duration_s = 10.0;
  pid_t server_pid = 0;  // > 0: sample its CPU and RSS
};

RunResult RunOpen(Workload& workload, double rate_per_s, const RunOptions& options);
RunResult RunClosed(Workload& workload, int concurrency, const RunOptions& options);
// One Navigate stream per vehicle (navigate.*), each on a session of its own
// created here and deleted after.
absl::StatusOr<RunResult> RunStreams(const Scenario& scenario, const std::string& address, const RunOptions& options);

struct SweepResult {
  std::vector<RunResult> steps;
  double saturation_per_s = 0.0;  // the highest rate of OK answers reached
};
SweepResult RunSweep(Workload& workload, const RunOptions& options);

std::string ToJson(const RunResult& r);
std::string ToJson(const SweepResult& s);
// Latency percentiles (p50, p90, p99) against the achieved rate, log scale.
std::string ToSvg(const SweepResult& s, const std::string& title);
// A table of the run, a line per RPC.
std::string Summary(const RunResult& r);

}  // namespace aloft::load
