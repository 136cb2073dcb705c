// The setup of thesis table 4.1 on the forest-btraj family (DESIGN §7):
// 50 x 50 x 5 m, 500 square pillars 0.3-1.6 m wide and 1-6 m tall, 0.2 m
// grid; random start / goal pairs at least 40 m apart; v_max 2 m/s, a_max
// 2 m/s^2; average-speed settings 0.65, 1.0 and 1.5 m/s.
//   scripts/build.sh -DALOFT_BUILD_BENCHMARKS=ON && build/tests/bench/fmm_bezier_bench
// One benchmark per average speed (range(0) in cm/s) and heuristic weight
// (range(1)); counters give the
// success rate, verified violations, the curve's jerk energy, length,
// average speed and per-stage time p50/p90 in ms.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <string>
#include <vector>

#include "planners/map/forest.h"
#include "planners/map/kd_tree.h"
#include "planners/pipeline/fmm_bezier_planner.h"
#include "tests/bench/percentile.h"

namespace aloft {
namespace {

using bench::Percentile;

constexpr int kMaps = 10;
constexpr int kPairsPerMap = 10;
constexpr double kRadius_m = 0.2;

struct Scenario {
  Forest forest;
  EsdfMap esdf;
  KdTree tree;
  double esdf_build_s;
  std::vector<std::pair<Vec3, Vec3>> pairs;
};

Scenario MakeScenario(std::uint64_t seed) {
  ForestOptions fo;  // forest-btraj
  fo.surface_spacing_m = 0.1;
  Rng rng(seed);
  Forest forest = GenerateForest(fo, rng);
  EsdfOptions eo;
  eo.resolution_m = 0.2;
  eo.dims = Index3(250, 250, 25);
  EsdfMap esdf = *EsdfMap::Create(eo, Vec3::Zero());
  esdf.InsertHits(forest.cloud);
  const auto t0 = std::chrono::steady_clock::now();
  esdf.Rebuild();
  const double build_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  KdTree tree(forest.cloud);
  Scenario s{std::move(forest), std::move(esdf), std::move(tree), build_s, {}};
  // Free start / goal pairs at least 40 m apart, at 1-3 m height.
  const double margin = kRadius_m + std::sqrt(3.0) * 0.2;
  auto free_point = [&]() {
    while (true) {
      const Vec3 p = rng.UniformInBox({Vec3(1, 1, 1), Vec3(49, 49, 3)});
      if (s.esdf.DistanceAt(s.esdf.IndexOf(p)) >= margin + 0.2) return p;
    }
  };
  while (static_cast<int>(s.pairs.size()) < kPairsPerMap) {
    const Vec3 a = free_point(), b = free_point();
    if ((a - b).norm() >= 40.0) s.pairs.emplace_back(a, b);
  }
  return s;
}

void BM_Table41(benchmark::State& state) {
  const double average_speed_mps = static_cast<double>(state.range(0)) / 100.0;
  const double heuristic_weight = static_cast<double>(state.range(1));
  const int coarsening = static_cast<int>(state.range(2));
  std::vector<Scenario> scenarios;
  for (int m = 0; m < kMaps; ++m) scenarios.push_back(MakeScenario(static_cast<std::uint64_t>(100 + m)));
  std::map<std::string, std::vector<double>> stage_ms;
  std::vector<double> total_ms, energy, length, avg_speed, esdf_ms;
  int planned = 0, success = 0, violations = 0, no_path = 0, infeasible = 0;
  for (auto _ : state) {
    for (const Scenario& s : scenarios) {
      esdf_ms.push_back(1e3 * s.esdf_build_s);
      for (const auto& [a, b] : s.pairs) {
        FmmBezierPlannerOptions o = SingleShotFmmBezierOptions();  // the thesis' planner (limits_bench: the defaults)
        o.limits.max_speed_mps = 2.0;
        o.limits.max_acceleration_mps2 = 2.0;
        o.robot_radius_m = kRadius_m;
        o.average_speed_mps = average_speed_mps;
        o.bezier.per_axis_limits = true;  // as the thesis
        o.search.heuristic_weight = heuristic_weight;
        o.search.coarsening = coarsening;
        o.clearance_m = [&s](const Vec3& p) { return s.tree.NearestDistance(p) - kRadius_m; };
        State start, goal;
        start.position_m = a;
        goal.position_m = b;
        const auto t0 = std::chrono::steady_clock::now();
        auto plan = PlanFmmBezier(s.esdf, start, goal, o);
        const double ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        ++planned;
        if (!plan.ok()) continue;
        const PlanResult& r = plan->result;
        double verify_ms = 0.0;
        for (const StageTiming& t : r.timings) {
          if (t.stage == "verify") {
            verify_ms = 1e3 * t.seconds;
          } else {
            stage_ms[t.stage.rfind("bezier_qp", 0) == 0 ? "bezier_qp" : t.stage].push_back(1e3 * t.seconds);
          }
        }
        total_ms.push_back(ms - verify_ms);  // planning time, without the independent check
        if (r.outcome == Outcome::kNoPath) ++no_path;
        if (r.outcome == Outcome::kInfeasible) ++infeasible;
        if (!r.trajectory.empty() && !r.verification.passed) ++violations;
        if (r.outcome != Outcome::kSuccess) continue;
        ++success;
        energy.push_back(r.verification.jerk_energy);
        length.push_back(r.verification.length_m);
        avg_speed.push_back(r.verification.length_m / r.verification.duration_s);
      }
    }
  }
  state.counters["plans"] = planned;
  state.counters["success_pct"] = 100.0 * success / std::max(1, planned);
  state.counters["verified_violations"] = violations;
  state.counters["no_path"] = no_path;
  state.counters["infeasible"] = infeasible;
  state.counters["jerk_energy_p50"] = Percentile(energy, 0.5);
  state.counters["length_m_p50"] = Percentile(length, 0.5);
  state.counters["avg_speed_mps_p50"] = Percentile(avg_speed, 0.5);
  state.counters["plan_ms_p50"] = Percentile(total_ms, 0.5);
  state.counters["plan_ms_p90"] = Percentile(total_ms, 0.9);
  for (const auto& [stage, v] : stage_ms) {
    state.counters[stage + "_ms_p50"] = Percentile(v, 0.5);
    state.counters[stage + "_ms_p90"] = Percentile(v, 0.9);
  }
  state.counters["esdf_build_ms_p50"] = Percentile(esdf_ms, 0.5);
}
// range(0): average speed (cm/s); range(1): the fast-marching heuristic
// weight (1: the optimal wave); range(2): coarsening (4: the planner's
// default; 1: the wave on voxels alone).
BENCHMARK(BM_Table41)
    ->ArgNames({"cm_per_s", "weight", "coarsening"})
    ->Args({65, 1, 4})
    ->Args({100, 1, 4})
    ->Args({150, 1, 4})
    ->Args({100, 1, 1})
    ->Args({100, 10, 1})
    ->Args({100, 1, 2})
    ->Args({100, 1, 8})
    ->Unit(benchmark::kSecond)
    ->Iterations(1);

}  // namespace
}  // namespace aloft
