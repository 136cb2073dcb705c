// Time-optimal re-timing (thesis ch. 6) on 10-segment minimum-snap curves.
//   scripts/build.sh -DALOFT_BUILD_BENCHMARKS=ON && build/tests/bench/time_optimal_bench
// Curves: 11 seeded random points in the forest-btraj volume (50 x 50 x 5 m,
// consecutive points 4-8 m apart), minimum snap with the MIN_SNAP_WAYPOINTS
// planner's feasible heuristic timing (2 m/s, 2 m/s^2).
#include <cstdio>

#include <benchmark/benchmark.h>

#include "planners/common/rng.h"
#include "planners/optimize/time_optimal.h"
#include "planners/pipeline/min_snap_planner.h"
#include "planners/trajectory/verify.h"

namespace aloft {
namespace {

PiecewisePolynomial Curve(std::uint64_t seed) {
  Rng rng(seed);
  MinSnapPlannerInput in;
  Vec3 p(rng.Uniform(10, 40), rng.Uniform(10, 40), rng.Uniform(1, 4));
  in.start.position_m = p;
  for (int i = 0; i < 10; ++i) {
    Vec3 next;
    do {
      const double heading = rng.Uniform(0, 2 * M_PI), dist = rng.Uniform(4, 8);
      next = p + Vec3(dist * std::cos(heading), dist * std::sin(heading), rng.Uniform(-1, 1));
    } while (next.x() < 1 || next.x() > 49 || next.y() < 1 || next.y() > 49 || next.z() < 0.5 || next.z() > 4.5);
    (i < 9 ? in.waypoints_m.emplace_back(next) : in.goal.position_m) = next;
    p = next;
  }
  MinSnapPlannerOptions o;
  o.limits = {2, 2, 0};
  return PlanMinSnap(in, o, StopCondition())->trajectory;
}

TimeOptimalOptions Options(int k, TimeOptimalOptions::LimitKind kind) {
  TimeOptimalOptions o;
  o.limits = {2, 2, 0};
  o.cells_per_piece = k;
  o.limit_kind = kind;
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
