// kd-tree build and queries on forest clouds.
//   scripts/build.sh -DALOFT_BUILD_BENCHMARKS=ON && build/tests/bench/map_bench
#include <benchmark/benchmark.h>

#include "planners/map/forest.h"
#include "planners/map/kd_tree.h"

namespace aloft {
namespace {

// 100 x 100 x 5 m, pillars 0.3-1.6 m wide sampled every `spacing` m.
std::vector<Point3f> Cloud(double spacing) {
  ForestOptions fo;
  fo.bounds = {Vec3(0, 0, 0), Vec3(100, 100, 5)};
  fo.pillar_count = 2000;
  fo.max_height_m = 5.0;
  fo.surface_spacing_m = spacing;
  Rng rng(1);
  return GenerateForest(fo, rng).cloud;
}

void BM_KdTreeBuild(benchmark::State& state) {
  const std::vector<Point3f> cloud = Cloud(static_cast<double>(state.range(0)) / 100.0);
  for (auto _ : state) benchmark::DoNotOptimize(KdTree(cloud));
  state.counters["points"] = static_cast<double>(cloud.size());
}
BENCHMARK(BM_KdTreeBuild)->Arg(20)->Arg(10)->Unit(benchmark::kMillisecond);

void BM_KdTreeNearest(benchmark::State& state) {
  const KdTree tree(Cloud(0.2));
  Rng rng(2);
  std::vector<Vec3> queries;
  for (int i = 0; i < 4096; ++i) queries.push_back(rng.UniformInBox({Vec3(0, 0, 0), Vec3(100, 100, 5)}));
  std::size_t i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(tree.NearestDistance(queries[i++ & 4095]));
  state.counters["points"] = static_cast<double>(tree.size());
}
BENCHMARK(BM_KdTreeNearest)->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace aloft
