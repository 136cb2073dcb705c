#include "load_tests/runner.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "absl/status/status.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "planners/common/rng.h"
#include "server/json.h"

namespace aloft::load {

namespace {

std::string CodeName(grpc::StatusCode code) { return absl::StatusCodeToString(static_cast<absl::StatusCode>(code)); }

// Collects results from the gRPC threads; counts the calls still open.
class Recorder {
 public:
  void Record(const CallResult& r, bool counted) {
    std::lock_guard<std::mutex> lock(mu_);
    if (counted) {
      result_.rpcs[r.rpc].Add(r);
      if (r.last) {
        result_.total.Add(r);
        last_answer_ = std::max(last_answer_, Clock::now());
      }
    }
    if (r.last && --open_ == 0) cv_.notify_all();
  }
  void Opened() {
    std::lock_guard<std::mutex> lock(mu_);
    ++open_;
  }
  // Waits until every call has ended, at most `limit`.
  void Drain(std::chrono::duration<double> limit) {
    std::unique_lock<std::mutex> lock(mu_);
    cv_.wait_for(lock, limit, [this] { return open_ == 0; });
  }
  // The results; span_s from `window_start`.
  RunResult Take(Clock::time_point window_start) {
    std::lock_guard<std::mutex> lock(mu_);
    result_.span_s = std::max(0.0, std::chrono::duration<double>(last_answer_ - window_start).count());
    return std::move(result_);
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::int64_t open_ = 0;
  Clock::time_point last_answer_{};
  RunResult result_;
};

// Picks a call kind by the scenario's shares.
class Mix {
 public:
  explicit Mix(const Scenario& s) {
    double total = 0.0;
    for (const double share : s.mix) total += share;
    double sum = 0.0;
    for (const double share : s.mix) cumulative_.push_back(sum += share / total);
  }
  CallKind Pick(Rng& rng) const {
    const double u = rng.Uniform(0.0, 1.0);
    for (std::size_t i = 0; i < cumulative_.size(); ++i) {
      if (u < cumulative_[i]) return static_cast<CallKind>(i);
    }
    // u within rounding of 1: the last kind with a share.
    for (std::size_t i = cumulative_.size(); i-- > 0;) {
      if (i == 0 || cumulative_[i] > cumulative_[i - 1]) return static_cast<CallKind>(i);
    }
    return CallKind::kGetSession;
  }

 private:
  std::vector<double> cumulative_;
};

// The end of a run: the window's usage, every open call drained (at most
// a deadline and 10 s more), the results.
RunResult Finish(Recorder& recorder, ProcessSampler& sampler, const Scenario& s, const char* mode,
                 Clock::time_point measured, const RunOptions& options, std::uint64_t sent) {
  const ServerUsage usage = sampler.Stop();
  recorder.Drain(std::chrono::duration<double>(s.load.deadline_s + 10.0));
  RunResult r = recorder.Take(measured);
  r.scenario = s.name;
  r.mode = mode;
  r.window_s = options.duration_s;
  r.sent = sent;
  r.server = usage;
  return r;
}

std::chrono::nanoseconds Seconds(double s) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::duration<double>(s));
}

}  // namespace

void RpcStats::Add(const CallResult& r) {
  latency.Record(r.latency_ns);
  const std::string code = CodeName(r.code);
  ++codes[code];
  latency_by_code[code].Record(r.latency_ns);
  if (!r.outcome.empty()) ++outcomes[r.outcome];
  if (r.server_ns >= 0) overhead.Record(r.latency_ns - r.server_ns);
}

std::uint64_t RpcStats::ok() const {
  const auto it = codes.find("OK");
  return it == codes.end() ? 0 : it->second;
}

RunResult RunOpen(Workload& workload, double rate_per_s, const RunOptions& options) {
  const Scenario& s = workload.scenario();
  Rng rng(static_cast<std::uint64_t>(s.load.seed) ^ 0x9e3779b97f4a7c15ull ^ static_cast<std::uint64_t>(rate_per_s * 1e3));
  const Mix mix(s);
  Recorder recorder;
  ProcessSampler sampler(options.server_pid);
  const Clock::time_point start = Clock::now() + std::chrono::milliseconds(20);
  const Clock::time_point measured = start + Seconds(options.warmup_s);
  const Clock::time_point end = measured + Seconds(options.duration_s);
  bool sampling = false;
  std::int64_t max_lag_ns = 0;
  std::uint64_t sent = 0;
  Clock::time_point t = start;
  for (;;) {
    // Poisson arrivals: exponential gaps of mean 1 / rate.
    const double gap_s =
        s.load.arrivals == "uniform" ? 1.0 / rate_per_s : -std::log(1.0 - rng.Uniform(0.0, 1.0)) / rate_per_s;
    t += Seconds(gap_s);
    if (t >= end) break;
    if (!sampling && t >= measured) {
      std::this_thread::sleep_until(measured);
      sampler.Start();
      sampling = true;
    }
    std::this_thread::sleep_until(t);
    const bool counted = t >= measured;
    if (counted) {
      max_lag_ns = std::max<std::int64_t>(max_lag_ns, std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - t).count());
      ++sent;
    }
    const CallKind kind = mix.Pick(rng);
    const auto session = static_cast<std::size_t>(rng.UniformInt(0, static_cast<std::int64_t>(workload.session_count()) - 1));
    recorder.Opened();
    // Latency counts from t, the scheduled send, not from when it went out.
    workload.Start(kind, session, t, [&recorder, counted](const CallResult& r) { recorder.Record(r, counted); });
  }
  std::this_thread::sleep_until(end);
  RunResult r = Finish(recorder, sampler, s, "open", measured, options, sent);
  r.offered_per_s = rate_per_s;
  r.max_send_lag_ns = max_lag_ns;
  return r;
}

RunResult RunClosed(Workload& workload, int concurrency, const RunOptions& options) {
  const Scenario& s = workload.scenario();
  Recorder recorder;
  ProcessSampler sampler(options.server_pid);
  const Clock::time_point start = Clock::now();
  const Clock::time_point measured = start + Seconds(options.warmup_s);
  const Clock::time_point end = measured + Seconds(options.duration_s);
  std::mutex rng_mu;
  Rng rng(static_cast<std::uint64_t>(s.load.seed));
  const Mix mix(s);
  std::atomic<std::uint64_t> sent{0};
  // Each caller sends its next call from the callback of its last.
  std::function<void()> next = [&] {
    const Clock::time_point now = Clock::now();
    if (now >= end) return;
    CallKind kind;
    std::size_t session;
    {
      std::lock_guard<std::mutex> lock(rng_mu);
      kind = mix.Pick(rng);
      session = static_cast<std::size_t>(rng.UniformInt(0, static_cast<std::int64_t>(workload.session_count()) - 1));
    }
    const bool counted = now >= measured;
    if (counted) ++sent;
    recorder.Opened();
    workload.Start(kind, session, now, [&recorder, &next, counted](const CallResult& r) {
      // The next call opens before this one closes, so that the count of
      // open calls reaches 0 only once every caller has stopped.
      if (r.last) next();
      recorder.Record(r, counted);
    });
  };
  for (int i = 0; i < concurrency; ++i) next();
  std::this_thread::sleep_until(measured);
  sampler.Start();
  std::this_thread::sleep_until(end);
  RunResult r = Finish(recorder, sampler, s, "closed", measured, options, sent.load());
  r.concurrency = concurrency;
  return r;
}

SweepResult RunSweep(Workload& workload, const RunOptions& options) {
  const Scenario::Sweep& sw = workload.scenario().sweep;
  SweepResult out;
  RunOptions step = options;
  step.duration_s = sw.step_s;
  double rate = sw.start_per_s;
  for (int k = 0; k < sw.steps; ++k, rate *= sw.factor) {
    RunResult r = RunOpen(workload, rate, step);
    const double achieved = r.ok_per_s();
    const double failed =
        r.total.latency.count() ? 1.0 - static_cast<double>(r.total.ok()) / static_cast<double>(r.total.latency.count()) : 1.0;
    out.saturation_per_s = std::max(out.saturation_per_s, achieved);
    // Against the rate actually drawn (Poisson counts vary by their root).
    const bool behind = achieved < 0.9 * r.sent_per_s();
    out.steps.push_back(std::move(r));
    if (behind || failed > 0.01) break;
  }
  return out;
}

namespace {

std::string CountsJson(const std::map<std::string, std::uint64_t>& counts) {
  std::vector<std::string> parts;
  for (const auto& [name, n] : counts) parts.push_back(absl::StrFormat("%s: %d", JsonString(name), n));
  return "{" + absl::StrJoin(parts, ", ") + "}";
}

std::string DistributionJson(const LatencyHistogram& h) {
  std::vector<std::string> parts;
  for (const double p : {10.0, 25.0, 50.0, 75.0, 90.0, 95.0, 99.0, 99.9}) {
    parts.push_back(absl::StrFormat("{\"percentage\": %g, \"latency\": %d}", p, h.Percentile(p)));
  }
  return "[" + absl::StrJoin(parts, ", ") + "]";
}

std::string StatsJson(const RpcStats& s, double window_s, const std::string& indent) {
  std::string out = "{\n";
  absl::StrAppendFormat(&out, "%s  \"count\": %d,\n", indent, s.latency.count());
  absl::StrAppendFormat(&out, "%s  \"rps\": %.3f,\n", indent, window_s > 0 ? static_cast<double>(s.latency.count()) / window_s : 0.0);
  absl::StrAppendFormat(&out, "%s  \"average\": %.0f,\n", indent, s.latency.mean_ns());
  absl::StrAppendFormat(&out, "%s  \"fastest\": %d,\n", indent, s.latency.min_ns());
  absl::StrAppendFormat(&out, "%s  \"slowest\": %d,\n", indent, s.latency.max_ns());
  absl::StrAppendFormat(&out, "%s  \"latencyDistribution\": %s,\n", indent, DistributionJson(s.latency));
  absl::StrAppendFormat(&out, "%s  \"statusCodeDistribution\": %s,\n", indent, CountsJson(s.codes));
  absl::StrAppendFormat(&out, "%s  \"outcomeDistribution\": %s,\n", indent, CountsJson(s.outcomes));
  std::vector<std::string> by_code;
  for (const auto& [code, h] : s.latency_by_code) {
    by_code.push_back(absl::StrFormat("%s: {\"count\": %d, \"latencyDistribution\": %s}", JsonString(code), h.count(),
                                      DistributionJson(h)));
  }
  absl::StrAppendFormat(&out, "%s  \"latencyByCode\": {%s}", indent, absl::StrJoin(by_code, ", "));
  if (s.overhead.count() > 0) {
    absl::StrAppendFormat(&out, ",\n%s  \"overhead\": {\"count\": %d, \"latencyDistribution\": %s}", indent,
                          s.overhead.count(), DistributionJson(s.overhead));
  }
  return out + "\n" + indent + "}";
}

}  // namespace

std::string ToJson(const RunResult& r) {
  std::string out = "{\n";
  absl::StrAppendFormat(&out, "  \"scenario\": %s,\n  \"mode\": %s,\n", JsonString(r.scenario), JsonString(r.mode));
  absl::StrAppendFormat(&out, "  \"offered_rps\": %.3f,\n  \"concurrency\": %d,\n  \"window_s\": %.3f,\n  \"span_s\": %.3f,\n",
                        r.offered_per_s, r.concurrency, r.window_s, r.span_s);
  absl::StrAppendFormat(&out, "  \"sent\": %d,\n  \"ok_rps\": %.3f,\n  \"max_send_lag_ns\": %d,\n", r.sent, r.ok_per_s(),
                        r.max_send_lag_ns);
  absl::StrAppendFormat(&out, "  \"streams\": %d,\n  \"streams_dropped\": %d,\n  \"stream_ends\": %s,\n", r.streams,
                        r.streams_dropped, CountsJson(r.stream_ends));
  const std::string total = StatsJson(r.total, r.window_s, "");
  out += total.substr(2, total.size() - 4) + ",\n";  // the totals at the top level, as load tools write them
  out += "  \"rpcs\": {";
  bool first = true;
  for (const auto& [name, stats] : r.rpcs) {
    absl::StrAppendFormat(&out, "%s\n    %s: %s", first ? "" : ",", JsonString(name), StatsJson(stats, r.window_s, "    "));
    first = false;
  }
  out += "\n  },\n";
  absl::StrAppendFormat(&out,
                        "  \"server\": {\"sampled\": %s, \"cpu_s\": %.3f, \"cpu_cores\": %.3f, \"rss_start_bytes\": %d, "
                        "\"rss_end_bytes\": %d, \"rss_max_bytes\": %d}\n}\n",
                        r.server.sampled ? "true" : "false", r.server.cpu_s, r.server.cpu_cores, r.server.rss_start_bytes,
                        r.server.rss_end_bytes, r.server.rss_max_bytes);
  return out;
}

std::string ToJson(const SweepResult& s) {
  std::vector<std::string> steps;
  for (const RunResult& r : s.steps) {
    std::string step = ToJson(r);
    steps.push_back(step.substr(0, step.size() - 1));  // without its final newline
  }
  return absl::StrFormat("{\n\"saturation_ok_rps\": %.3f,\n\"steps\": [\n%s\n]\n}\n", s.saturation_per_s,
                         absl::StrJoin(steps, ",\n"));
}

std::string ToSvg(const SweepResult& s, const std::string& title) {
  constexpr double kW = 720, kH = 440, kLeft = 70, kRight = 160, kTop = 40, kBottom = 60;
  double x_max = 0.0, y_min = 1e300, y_max = 0.0;
  for (const RunResult& r : s.steps) {
    x_max = std::max(x_max, r.ok_per_s());
    for (const double p : {50.0, 90.0, 99.0}) {
      const double ms = static_cast<double>(r.total.latency.Percentile(p)) * 1e-6;
      if (ms > 0) {
        y_min = std::min(y_min, ms);
        y_max = std::max(y_max, ms);
      }
    }
  }
  if (!(x_max > 0) || !(y_max > 0)) x_max = 1, y_min = 1, y_max = 10;
  const double lo = std::floor(std::log10(y_min)), hi = std::ceil(std::log10(y_max)) + (y_min == y_max ? 1 : 0);
  // Round ticks: a step of 1, 2 or 5 times a power of ten, at most 6 of them.
  const double raw_step = x_max * 1.1 / 6.0;
  const double decade = std::pow(10.0, std::floor(std::log10(raw_step)));
  const double step = raw_step <= decade ? decade : raw_step <= 2 * decade ? 2 * decade : raw_step <= 5 * decade ? 5 * decade : 10 * decade;
  const double x_top = step * std::ceil(x_max * 1.1 / step);
  const auto X = [&](double v) { return kLeft + v / x_top * (kW - kLeft - kRight); };
  const auto Y = [&](double ms) { return kH - kBottom - (std::log10(ms) - lo) / (hi - lo) * (kH - kTop - kBottom); };
  std::string svg = absl::StrFormat(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"%g\" height=\"%g\" font-family=\"sans-serif\" "
      "font-size=\"12\">\n<rect width=\"100%%\" height=\"100%%\" fill=\"white\"/>\n"
      "<text x=\"%g\" y=\"22\" font-size=\"15\">%s</text>\n",
      kW, kH, kLeft, title);
  // Axes, decade lines and their labels.
  absl::StrAppendFormat(&svg, "<line x1=\"%g\" y1=\"%g\" x2=\"%g\" y2=\"%g\" stroke=\"black\"/>\n", kLeft, kH - kBottom,
                        kW - kRight, kH - kBottom);
  absl::StrAppendFormat(&svg, "<line x1=\"%g\" y1=\"%g\" x2=\"%g\" y2=\"%g\" stroke=\"black\"/>\n", kLeft, kTop, kLeft,
                        kH - kBottom);
  for (double e = lo; e <= hi; e += 1) {
    const double ms = std::pow(10.0, e);
    absl::StrAppendFormat(&svg,
                          "<line x1=\"%g\" y1=\"%g\" x2=\"%g\" y2=\"%g\" stroke=\"#ddd\"/><text x=\"%g\" y=\"%g\" "
                          "text-anchor=\"end\">%g ms</text>\n",
                          kLeft, Y(ms), kW - kRight, Y(ms), kLeft - 6, Y(ms) + 4, ms);
  }
  for (double v = 0.0; v <= x_top + 1e-9 * x_top; v += step) {
    absl::StrAppendFormat(&svg, "<text x=\"%g\" y=\"%g\" text-anchor=\"middle\">%g</text>\n", X(v), kH - kBottom + 18, v);
  }
  absl::StrAppendFormat(&svg, "<text x=\"%g\" y=\"%g\" text-anchor=\"middle\">OK answers per second</text>\n",
                        (kLeft + kW - kRight) / 2, kH - 18);
  const std::vector<std::pair<double, const char*>> lines = {{50.0, "#1f77b4"}, {90.0, "#2ca02c"}, {99.0, "#d62728"}};
  int row = 0;
  for (const auto& [p, color] : lines) {
    std::vector<std::string> points;
    for (const RunResult& r : s.steps) {
      const double ms = static_cast<double>(r.total.latency.Percentile(p)) * 1e-6;
      if (ms > 0) points.push_back(absl::StrFormat("%.1f,%.1f", X(r.ok_per_s()), Y(ms)));
    }
    absl::StrAppendFormat(&svg, "<polyline fill=\"none\" stroke=\"%s\" stroke-width=\"2\" points=\"%s\"/>\n", color,
                          absl::StrJoin(points, " "));
    for (const std::string& pt : points) {
      const auto comma = pt.find(',');
      absl::StrAppendFormat(&svg, "<circle cx=\"%s\" cy=\"%s\" r=\"3\" fill=\"%s\"/>\n", pt.substr(0, comma),
                            pt.substr(comma + 1), color);
    }
    absl::StrAppendFormat(&svg, "<text x=\"%g\" y=\"%g\" fill=\"%s\">p%g</text>\n", kW - kRight + 12, kTop + 16 + 18 * row++,
                          color, p);
  }
  absl::StrAppendFormat(&svg, "<text x=\"%g\" y=\"%g\">saturation %.1f/s</text>\n", kW - kRight + 12, kTop + 16 + 18 * row,
                        s.saturation_per_s);
  return svg + "</svg>\n";
}

std::string Summary(const RunResult& r) {
  std::string out = absl::StrFormat("%s (%s", r.scenario, r.mode);
  if (r.mode == "open") absl::StrAppendFormat(&out, ", offered %.1f/s", r.offered_per_s);
  if (r.mode == "closed") absl::StrAppendFormat(&out, ", %d callers", r.concurrency);
  absl::StrAppendFormat(&out, "): %d calls in %.1f s, %.1f OK/s", r.total.latency.count(), r.window_s, r.ok_per_s());
  if (r.server.sampled) {
    absl::StrAppendFormat(&out, "; aloftd %.2f cores, RSS %.1f -> %.1f MiB (max %.1f)", r.server.cpu_cores,
                          static_cast<double>(r.server.rss_start_bytes) / (1 << 20),
                          static_cast<double>(r.server.rss_end_bytes) / (1 << 20),
                          static_cast<double>(r.server.rss_max_bytes) / (1 << 20));
  }
  if (r.streams > 0) absl::StrAppendFormat(&out, "; %d streams, %d dropped", r.streams, r.streams_dropped);
  out += "\n";
  absl::StrAppendFormat(&out, "  %-36s %8s %9s %9s %9s %9s %9s  %s\n", "rpc", "count", "p50 ms", "p90 ms", "p99 ms",
                        "p99.9 ms", "max ms", "codes");
  for (const auto& [name, s] : r.rpcs) {
    std::vector<std::string> codes;
    for (const auto& [code, n] : s.codes) codes.push_back(absl::StrFormat("%s %d", code, n));
    for (const auto& [outcome, n] : s.outcomes) codes.push_back(absl::StrFormat("%s %d", outcome, n));
    absl::StrAppendFormat(&out, "  %-36s %8d %9.3f %9.3f %9.3f %9.3f %9.3f  %s\n", name, s.latency.count(),
                          static_cast<double>(s.latency.Percentile(50)) * 1e-6, static_cast<double>(s.latency.Percentile(90)) * 1e-6,
                          static_cast<double>(s.latency.Percentile(99)) * 1e-6,
                          static_cast<double>(s.latency.Percentile(99.9)) * 1e-6, static_cast<double>(s.latency.max_ns()) * 1e-6,
                          absl::StrJoin(codes, ", "));
    if (s.latency_by_code.size() > 1) {
      for (const auto& [code, h] : s.latency_by_code) {
        absl::StrAppendFormat(&out, "  %-36s %8d %9.3f %9.3f %9.3f %9.3f %9.3f\n", "  " + code, h.count(),
                              static_cast<double>(h.Percentile(50)) * 1e-6, static_cast<double>(h.Percentile(90)) * 1e-6,
                              static_cast<double>(h.Percentile(99)) * 1e-6, static_cast<double>(h.Percentile(99.9)) * 1e-6,
                              static_cast<double>(h.max_ns()) * 1e-6);
      }
    }
    if (s.overhead.count() > 0) {
      absl::StrAppendFormat(&out, "  %-36s %8d %9.3f %9.3f %9.3f\n", "  less server time", s.overhead.count(),
                            static_cast<double>(s.overhead.Percentile(50)) * 1e-6,
                            static_cast<double>(s.overhead.Percentile(90)) * 1e-6,
                            static_cast<double>(s.overhead.Percentile(99)) * 1e-6);
    }
  }
  return out;
}

}  // namespace aloft::load
