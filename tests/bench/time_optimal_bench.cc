// Time-optimal re-timing (thesis ch. 6) on 10-segment minimum-snap curves,
// by the SOCP and by reachability, side by side in one run.
//   scripts/build.sh -DALOFT_BUILD_BENCHMARKS=ON && build/tests/bench/time_optimal_bench
// Curves: tests/planners/optimize/time_optimal_curves.h.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <vector>

#include <spdlog/sinks/null_sink.h>

#include <benchmark/benchmark.h>

#include "clients/cpp/client.h"
#include "planners/common/rng.h"
#include "planners/optimize/time_optimal.h"
#include "planners/pipeline/min_snap_planner.h"
#include "planners/trajectory/verify.h"
#include "server/convert/convert.h"
#include "server/server.h"
#include "tests/planners/optimize/time_optimal_curves.h"

namespace aloft {
namespace {

PiecewisePolynomial Curve(std::uint64_t seed) { return testing_curves::TimeOptimalBenchCurve(seed); }

TimeOptimalOptions Options(int k, TimeOptimalOptions::LimitKind kind,
                           TimeOptimalMethod method = TimeOptimalMethod::kSocp) {
  TimeOptimalOptions o;
  o.limits = {2, 2, 0};
  o.cells_per_piece = k;
  o.limit_kind = kind;
  o.method = method;
  o.socp_fallback = false;  // the SOCP rows are the SOCP's, at every K
  return o;
}

void BM_TimeOptimal(benchmark::State& state) {
  const auto kind = state.range(1) ? TimeOptimalOptions::LimitKind::kPerAxis : TimeOptimalOptions::LimitKind::kNorm;
  const PiecewisePolynomial curve = Curve(1);
  const TimeOptimalOptions o = Options(static_cast<int>(state.range(0)), kind);
  TimeOptimalResult r;
  for (auto _ : state) r = OptimizeTime(curve, o).value();
  state.counters["solved"] = r.solver.status == solver::ConicStatus::kSolved ? 1 : 0;
  state.counters["iterations"] = r.solver.iterations;
  state.counters["optimal_s"] = r.total_time_s;
  state.counters["heuristic_s"] = curve.Duration();
  state.counters["kkt_rows"] = r.solver.kkt_dimension;
  state.counters["solves"] = r.solver.triangular_solves;
  state.counters["setup_ms"] = 1e3 * r.solver.setup_seconds;
}
BENCHMARK(BM_TimeOptimal)->ArgsProduct({{10, 30, 50, 80}, {0, 1}})->Unit(benchmark::kMillisecond);

// Reachability on the same curve: arg 0 K, arg 1 per-axis limits.
void BM_Reachability(benchmark::State& state) {
  const auto kind = state.range(1) ? TimeOptimalOptions::LimitKind::kPerAxis : TimeOptimalOptions::LimitKind::kNorm;
  const PiecewisePolynomial curve = Curve(1);
  const TimeOptimalOptions o = Options(static_cast<int>(state.range(0)), kind, TimeOptimalMethod::kReachability);
  TimeOptimalResult r;
  for (auto _ : state) r = OptimizeTime(curve, o).value();
  state.counters["solved"] = r.solved ? 1 : 0;
  state.counters["optimal_s"] = r.total_time_s;
  state.counters["evaluations"] = r.reach_evaluations;
  state.counters["cells"] = static_cast<double>(r.profile.size());
  state.counters["polished"] = r.solver.message.empty() ? 0 : 1;
}
BENCHMARK(BM_Reachability)->ArgsProduct({{10, 30, 50, 80, 100, 150, 300}, {0, 1}})->Unit(benchmark::kMillisecond);

// Both methods on the 20 curves at K (arg 0), limit kind (arg 1), in the
// same run: each one's mean time per re-timing (best of 5 per curve), the
// ratio, and the relative differences of the durations (reachability less
// SOCP: negative where the SOCP's margin costs it).
void BM_MethodsSideBySide(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0));
  const auto kind = state.range(1) ? TimeOptimalOptions::LimitKind::kPerAxis : TimeOptimalOptions::LimitKind::kNorm;
  const auto best_of = [](auto&& run) {
    double best = 1e9;
    for (int rep = 0; rep < 5; ++rep) {
      const auto t0 = std::chrono::steady_clock::now();
      run();
      best = std::min(best, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    return best;
  };
  for (auto _ : state) {
    double socp_s = 0, reach_s = 0, worst = -1, best = 1;
    int solved = 0;
    const int curves = 20;
    for (int c = 0; c < curves; ++c) {
      const PiecewisePolynomial curve = Curve(100 + static_cast<std::uint64_t>(c));
      TimeOptimalResult socp, reach;
      socp_s += best_of([&] { socp = OptimizeTime(curve, Options(k, kind)).value(); });
      reach_s += best_of([&] { reach = OptimizeTime(curve, Options(k, kind, TimeOptimalMethod::kReachability)).value(); });
      solved += socp.solved && reach.solved;
      const double rel = reach.total_time_s / socp.total_time_s - 1;
      worst = std::max(worst, rel);
      best = std::min(best, rel);
    }
    state.counters["socp_ms"] = 1e3 * socp_s / curves;
    state.counters["reach_ms"] = 1e3 * reach_s / curves;
    state.counters["speedup"] = socp_s / reach_s;
    state.counters["reach_minus_socp_max"] = worst;
    state.counters["reach_minus_socp_min"] = best;
    state.counters["both_solved"] = solved;
  }
}
BENCHMARK(BM_MethodsSideBySide)->ArgsProduct({{10, 30, 100, 300}, {0, 1}})->Iterations(1)->Unit(benchmark::kSecond);

// Fine grids: a 36 m line, rest to rest at 2 m/s and 2 m/s^2 (19 s
// exactly), at arg 0 cells, by each method (arg 1: 0 reachability, 1 the
// SOCP without its fallback). The duration's excess over 19 s, and whether
// it solved.
void BM_FineGrid(benchmark::State& state) {
  PolynomialPiece p{1.0, CoeffMatrix::Zero(3, 2)};
  p.coeffs(0, 1) = 36;
  const PiecewisePolynomial line({p});
  TimeOptimalOptions o = Options(static_cast<int>(state.range(0)), TimeOptimalOptions::LimitKind::kNorm,
                                 state.range(1) ? TimeOptimalMethod::kSocp : TimeOptimalMethod::kReachability);
  TimeOptimalResult r;
  for (auto _ : state) r = OptimizeTime(line, o).value();
  state.counters["solved"] = r.solved ? 1 : 0;
  state.counters["duration_s"] = r.total_time_s;
  state.counters["excess_over_19_s"] = r.solved ? r.total_time_s - 19.0 : -1;
  state.counters["objective"] = r.solver.primal_objective;
}
BENCHMARK(BM_FineGrid)
    ->ArgsProduct({{200, 1000, 5000, 10000}, {0, 1}})
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond);

// Through the API: OptimizeTime on an in-process aloftd over loopback, the
// 20 curves at K = 30, 5 calls each; p50 and p90 of the call (the verifier
// and the conversions included), per method (arg 0: 0 reachability, 1 SOCP)
// and limit kind (arg 1).
void BM_OptimizeTimeRpc(benchmark::State& state) {
  auto config = server::ParseConfig("", {"listen_address=127.0.0.1:0"});
  auto server = server::AloftServer::Start(*config, std::make_shared<spdlog::logger>(
                                                        "bench", std::make_shared<spdlog::sinks::null_sink_mt>()));
  if (!server.ok()) return state.SkipWithError(std::string(server.status().message()).c_str());
  client::Client client = client::Client::Connect("127.0.0.1:" + std::to_string((*server)->port()));
  v1::SessionParams params;
  params.set_resolution_m(0.2);
  convert::ToProto(Vec3(0, 0, 0), params.mutable_bounds()->mutable_min_m());
  convert::ToProto(Vec3(50, 50, 5), params.mutable_bounds()->mutable_max_m());
  params.mutable_limits()->set_max_speed_mps(2);
  params.mutable_limits()->set_max_acceleration_mps2(2);
  auto session = client.CreateSession(params);
  if (!session.ok()) return state.SkipWithError(std::string(session.status().message()).c_str());
  std::vector<double> ms;
  int success = 0;
  for (auto _ : state) {
    for (int c = 0; c < 20; ++c) {
      v1::OptimizeTimeRequest req;
      req.set_session_id(session->session_id());
      convert::ToProto(Curve(100 + static_cast<std::uint64_t>(c)), req.mutable_trajectory());
      req.set_grid_points(30);
      req.set_limit_kind(state.range(1) ? v1::PER_AXIS : v1::NORM);
      req.set_method(state.range(0) ? v1::SOCP : v1::REACHABILITY);
      for (int rep = 0; rep < 5; ++rep) {
        const auto t0 = std::chrono::steady_clock::now();
        auto resp = client.OptimizeTime(req);
        ms.push_back(1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
        success += resp.ok() && resp->envelope().outcome() == v1::SUCCESS;
      }
    }
  }
  std::sort(ms.begin(), ms.end());
  state.counters["p50_ms"] = ms[ms.size() / 2];
  state.counters["p90_ms"] = ms[ms.size() * 9 / 10];
  state.counters["calls"] = static_cast<double>(ms.size());
  state.counters["success"] = success;
  (*server)->Shutdown(std::chrono::seconds(0));
}
BENCHMARK(BM_OptimizeTimeRpc)->ArgsProduct({{0, 1}, {0, 1}})->Iterations(1)->Unit(benchmark::kSecond);

// Durations over 20 curves: optimal against the heuristic allocation, norm
// against per-axis limits, and the certified maxima of the result.
void BM_DurationSummary(benchmark::State& state) {
  for (auto _ : state) {
    double ratio = 0, axis_over_norm = 0, worst_excess = 0;
    int solved = 0;
    const int curves = 20;
    for (int c = 0; c < curves; ++c) {
      const PiecewisePolynomial curve = Curve(100 + static_cast<std::uint64_t>(c));
      const auto norm = OptimizeTime(curve, Options(30, TimeOptimalOptions::LimitKind::kNorm)).value();
      const auto axis = OptimizeTime(curve, Options(30, TimeOptimalOptions::LimitKind::kPerAxis)).value();
      solved += norm.solver.status == solver::ConicStatus::kSolved;
      ratio += norm.total_time_s / curve.Duration();
      axis_over_norm += axis.total_time_s / norm.total_time_s;
      VerifyOptions v;
      v.check_limits = false;
      const auto rep = Verify(norm.trajectory, v);
      worst_excess = std::max({worst_excess, rep.max_speed_mps / 2 - 1, rep.max_acceleration_mps2 / 2 - 1});
    }
    state.counters["optimal_over_heuristic"] = ratio / curves;
    state.counters["per_axis_over_norm"] = axis_over_norm / curves;
    state.counters["worst_limit_excess"] = worst_excess;
    state.counters["fully_solved"] = solved;
  }
}
BENCHMARK(BM_DurationSummary)->Iterations(1)->Unit(benchmark::kSecond);

// The margin and the check against the caller's limits, over the same 20
// curves, per K and limit kind (0 norm, 1 per axis): the verifier's worst
// excess over the limits anywhere on the trajectory, the check's own
// (limit_excess, from the cell bounds), how many programs needed the second
// solve, how many ended at reduced accuracy, and the mean iterations.
void BM_LimitCheck(benchmark::State& state) {
  const int k = static_cast<int>(state.range(0));
  const bool per_axis = state.range(1) != 0;
  const auto kind = per_axis ? TimeOptimalOptions::LimitKind::kPerAxis : TimeOptimalOptions::LimitKind::kNorm;
  for (auto _ : state) {
    double verifier_excess = -1, check_excess = -1, iterations = 0;
    int second_solves = 0, inaccurate = 0;
    const int curves = 20;
    for (int c = 0; c < curves; ++c) {
      const auto r = OptimizeTime(Curve(100 + static_cast<std::uint64_t>(c)), Options(k, kind)).value();
      VerifyOptions v;
      v.check_limits = false;
      const auto rep = Verify(r.trajectory, v);
      const double speed = per_axis ? rep.max_abs_velocity_mps.maxCoeff() : rep.max_speed_mps;
      const double accel = per_axis ? rep.max_abs_acceleration_mps2.maxCoeff() : rep.max_acceleration_mps2;
      verifier_excess = std::max({verifier_excess, speed / 2 - 1, accel / 2 - 1});
      check_excess = std::max(check_excess, r.limit_excess);
      second_solves += r.solver.message.find("re-solved") != std::string::npos;
      inaccurate += r.solver.status != solver::ConicStatus::kSolved;
      iterations += r.solver.iterations;
    }
    state.counters["verifier_excess"] = verifier_excess;
    state.counters["check_excess"] = check_excess;
    state.counters["second_solves"] = second_solves;
    state.counters["not_fully_solved"] = inaccurate;
    state.counters["mean_iterations"] = iterations / curves;
  }
}
BENCHMARK(BM_LimitCheck)->ArgsProduct({{10, 30, 50, 80, 150}, {0, 1}})->Iterations(1)->Unit(benchmark::kSecond);

}  // namespace
}  // namespace aloft
