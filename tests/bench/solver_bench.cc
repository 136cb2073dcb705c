// Conic solver against Ipopt on thesis-shaped instances.
//   scripts/build.sh -DALOFT_BUILD_BENCHMARKS=ON && build/tests/bench/solver_bench
#include <benchmark/benchmark.h>

#include "../planners/solver/ipopt_oracle.h"
#include "../planners/solver/thesis_shapes.h"

namespace aloft::solver {
namespace {

ConicProblem Bezier(int order, bool spheres) {
  return testing::BuildBezierProblem(testing::BezierShape{20, order, 3.0, spheres}).Build().value();
}

ConicProblem TimeOptimal(int grid) {
  testing::TimeOptimalShape shape;
  shape.grid = grid;
  shape.boundary_speed_mps = 0.5;
  Affine time;
  return testing::BuildTimeOptimalProblem(shape, &time).Build().value();
}

void Report(benchmark::State& state, const ConicSolution& s) {
  state.counters["iterations"] = s.summary.iterations;
  state.counters["solved"] = s.summary.status == ConicStatus::kSolved ? 1 : 0;
}

// Bezier QP (eq. 4.13): 20 segments x 3 axes x order 6..10.
void BM_BezierQpConic(benchmark::State& state) {
  const ConicProblem p = Bezier(static_cast<int>(state.range(0)), false);
  ConicSolution s;
  for (auto _ : state) s = SolveConic(p).value();
  Report(state, s);
}
void BM_BezierQpIpopt(benchmark::State& state) {
  const ConicProblem p = Bezier(static_cast<int>(state.range(0)), false);
  for (auto _ : state) benchmark::DoNotOptimize(testing::SolveWithIpopt(p, 1e-8));
}
BENCHMARK(BM_BezierQpConic)->Arg(6)->Arg(8)->Arg(10)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_BezierQpIpopt)->Arg(6)->Arg(8)->Arg(10)->Unit(benchmark::kMillisecond)->Iterations(3);

// Bezier SOCP in spheres (eq. 5.19), order 6.
void BM_BezierSocpConic(benchmark::State& state) {
  const ConicProblem p = Bezier(6, true);
  ConicSolution s;
  for (auto _ : state) s = SolveConic(p).value();
  Report(state, s);
}
BENCHMARK(BM_BezierSocpConic)->Unit(benchmark::kMillisecond);

// Time-optimal SOCP (eq. 6.51): one path with `grid` points in total
// (10 pieces x K = 30 has 300).
void BM_TimeOptimalConic(benchmark::State& state) {
  const ConicProblem p = TimeOptimal(static_cast<int>(state.range(0)));
  ConicSolution s;
  for (auto _ : state) s = SolveConic(p).value();
  Report(state, s);
}
void BM_TimeOptimalIpopt(benchmark::State& state) {
  const ConicProblem p = TimeOptimal(static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(testing::SolveWithIpopt(p, 1e-8));
}
BENCHMARK(BM_TimeOptimalConic)->Arg(30)->Arg(300)->Arg(1000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_TimeOptimalIpopt)->Arg(30)->Arg(300)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace
}  // namespace aloft::solver
