// Costs of the foundation's planning path: closed-form min-snap, segment-time
// refinement, the verifier's certified bounds, and brute-force clearance.
//   scripts/build.sh -DALOFT_BUILD_BENCHMARKS=ON && build/tests/bench/trajectory_bench
#include <benchmark/benchmark.h>

#include "planners/map/forest.h"
#include "planners/optimize/min_snap.h"
#include "planners/pipeline/min_snap_planner.h"
#include "planners/trajectory/verify.h"

namespace aloft {
namespace {

MinSnapProblem Zigzag(int pieces) {
  MinSnapProblem p;
  p.start.position_m = Vec3(0, 0, 1);
  for (int i = 1; i < pieces; ++i) p.waypoints_m.push_back(Vec3(3.0 * i, (i % 2) ? 2.0 : -2.0, 1.5));
  p.goal.position_m = Vec3(3.0 * pieces, 0, 1);
  p.durations_s.assign(static_cast<std::size_t>(pieces), 2.0);
  return p;
}

void BM_SolveMinSnap(benchmark::State& state) {
  const MinSnapProblem p = Zigzag(static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(SolveMinSnap(p));
}
BENCHMARK(BM_SolveMinSnap)->Arg(4)->Arg(16)->Arg(64)->Unit(benchmark::kMicrosecond);

void BM_RefineSegmentTimes(benchmark::State& state) {
  for (auto _ : state) {
    MinSnapProblem p = Zigzag(static_cast<int>(state.range(0)));
    benchmark::DoNotOptimize(RefineSegmentTimes(p));
  }
}
BENCHMARK(BM_RefineSegmentTimes)->Arg(4)->Arg(16)->Unit(benchmark::kMillisecond);

void BM_VerifyLimits(benchmark::State& state) {
  const auto traj = SolveMinSnap(Zigzag(static_cast<int>(state.range(0))))->trajectory;
  VerifyOptions options;
  options.limits = {10, 10, 0};
  for (auto _ : state) benchmark::DoNotOptimize(Verify(traj, options));
}
BENCHMARK(BM_VerifyLimits)->Arg(4)->Arg(16)->Arg(64)->Unit(benchmark::kMicrosecond);

// Clearance against a raw cloud by linear scan (what the server does until
// the map layers provide a kd-tree / ESDF).
void BM_VerifyClearanceBruteForce(benchmark::State& state) {
  ForestOptions fo;
  fo.bounds = {Vec3(0, -10, 0), Vec3(50, 10, 5)};
  fo.pillar_count = static_cast<int>(state.range(0));
  Rng rng(1);
  RawPointStore store;
  store.Append(GenerateForest(fo, rng).cloud);
  const auto traj = SolveMinSnap(Zigzag(16))->trajectory;
  VerifyOptions options;
  options.check_limits = false;
  options.clearance_m = [&](const Vec3& p) { return store.NearestDistanceBruteForce(p); };
  options.min_clearance_m = -1e9;
  for (auto _ : state) benchmark::DoNotOptimize(Verify(traj, options));
  state.counters["points"] = static_cast<double>(store.size());
}
BENCHMARK(BM_VerifyClearanceBruteForce)->Arg(50)->Arg(200)->Unit(benchmark::kMillisecond);

void BM_PlanMinSnap(benchmark::State& state) {
  const MinSnapProblem p = Zigzag(static_cast<int>(state.range(0)));
  MinSnapPlannerInput in{p.start, p.goal, p.waypoints_m};
  MinSnapPlannerOptions options;
  options.limits = {2, 2, 0};
  for (auto _ : state) benchmark::DoNotOptimize(PlanMinSnap(in, options, StopCondition()));
}
BENCHMARK(BM_PlanMinSnap)->Arg(4)->Arg(16)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace aloft
