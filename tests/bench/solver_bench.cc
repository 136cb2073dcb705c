// Conic solver against Ipopt on thesis-shaped instances.
//   scripts/build.sh -DALOFT_BUILD_BENCHMARKS=ON && build/tests/bench/solver_bench
#include <benchmark/benchmark.h>

#include "../planners/solver/ipopt_oracle.h"
#include "../planners/solver/random_problems.h"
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
  state.counters["kkt_rows"] = s.summary.kkt_dimension;
  state.counters["solves"] = s.summary.triangular_solves;
  state.counters["setup_ms"] = 1e3 * s.summary.setup_seconds;
  state.counters["factor_ms"] = 1e3 * s.summary.factor_seconds;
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

// Robustness sweep (not a timing): 1000 random programs with known optima,
// the tests' generator; every third has rows scaled over 10^+-3. Counters:
// failures (neither solved nor solved at reduced accuracy, or the objective
// off the known optimum by more than 1e-4), reduced-accuracy endings, mean
// iterations and triangular solves per program.
void BM_RobustnessSweep(benchmark::State& state) {
  int failures = 0, inaccurate = 0;
  long iterations = 0, solves = 0;
  constexpr int kPrograms = 1000;
  for (auto _ : state) {
    Rng rng(4242);
    failures = inaccurate = 0;
    iterations = solves = 0;
    for (int trial = 0; trial < kPrograms; ++trial) {
      testing::RandomShape shape = testing::WellScaledShape(rng);
      if (trial % 3 == 2) shape.scale = 3.0;
      const testing::KnownProblem k = testing::RandomKnownProblem(rng, shape);
      const auto sol = SolveConic(k.problem);
      if (!sol.ok()) {
        ++failures;
        continue;
      }
      const ConicStatus status = sol->summary.status;
      const bool answered = status == ConicStatus::kSolved || status == ConicStatus::kSolvedInaccurate;
      const double err = std::abs(sol->summary.primal_objective - k.objective) / std::max(1.0, std::abs(k.objective));
      failures += !answered || err > 1e-4;
      inaccurate += status == ConicStatus::kSolvedInaccurate;
      iterations += sol->summary.iterations;
      solves += sol->summary.triangular_solves;
    }
  }
  state.counters["failures"] = failures;
  state.counters["inaccurate"] = inaccurate;
  state.counters["mean_iterations"] = static_cast<double>(iterations) / kPrograms;
  state.counters["mean_solves"] = static_cast<double>(solves) / kPrograms;
}
BENCHMARK(BM_RobustnessSweep)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace
}  // namespace aloft::solver
