// Flying at the limits: the corridor planners with their defaults and with
// the single-shot defaults of chs. 4-5, side by side, on seeded maps of the
// forest-btraj family (50 x 50 x 5 m, 500 pillars 0.3-1.6 m wide), 10 maps x
// 10 start / goal pairs >= 40 m apart, robot radius 0.3 m, 2 m/s and 2 m/s^2
// norm limits.
//   ALOFT_BUILD_DIR=build-bench scripts/build.sh -DALOFT_BUILD_BENCHMARKS=ON
//   build-bench/tests/bench/limits_bench --benchmark_out=tests/bench/results/limits_bench.json
// range(0): voxel size in cm (FMM_BEZIER's ESDF; POINT_CLOUD_RRT's points
// are spaced the same); range(1): 0 FMM_BEZIER, 1 POINT_CLOUD_RRT;
// range(2): 1 the defaults, 0 the single-shot ones, 2 the defaults with
// limit_subdivisions = 2 (0.1 m only). ALOFT_BENCH_MAPS=N
// runs the first N maps only (a quick look, not a recorded figure).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <vector>

#include "planners/common/status.h"
#include "planners/map/forest.h"
#include "planners/map/kd_tree.h"
#include "planners/pipeline/fmm_bezier_planner.h"
#include "planners/pipeline/point_cloud_rrt_planner.h"
#include "tests/bench/percentile.h"

namespace aloft {
namespace {

using bench::Percentile;

constexpr int kPairsPerMap = 10;
constexpr double kRadius_m = 0.3;
constexpr double kMinDistance_m = 40.0;

int MapCount() {
  const char* env = std::getenv("ALOFT_BENCH_MAPS");
  return env != nullptr && std::atoi(env) > 0 ? std::atoi(env) : 10;
}

struct Scenario {
  EsdfMap esdf;
  KdTree tree;
  std::vector<std::pair<Vec3, Vec3>> pairs;
};

Scenario MakeScenario(std::uint64_t seed, double resolution_m) {
  ForestOptions fo;  // forest-btraj
  fo.surface_spacing_m = resolution_m;
  Rng rng(seed);
  Forest forest = GenerateForest(fo, rng);
  EsdfOptions eo;
  eo.resolution_m = resolution_m;
  const int cells = static_cast<int>(std::lround(50.0 / resolution_m));
  eo.dims = Index3(cells, cells, static_cast<int>(std::lround(5.0 / resolution_m)));
  EsdfMap esdf = *EsdfMap::Create(eo, Vec3::Zero());
  esdf.InsertHits(forest.cloud);
  esdf.Rebuild();
  KdTree tree(forest.cloud);
  Scenario s{std::move(esdf), std::move(tree), {}};
  // Free pairs (with room for both planners' margins) at 1-3 m height.
  const double clear_m = kRadius_m + std::sqrt(3.0) * resolution_m + 0.2;
  auto free_point = [&]() {
    while (true) {
      const Vec3 p = rng.UniformInBox({Vec3(1, 1, 1), Vec3(49, 49, 3)});
      if (s.esdf.DistanceAt(s.esdf.IndexOf(p)) >= clear_m && s.tree.NearestDistance(p) >= clear_m) return p;
    }
  };
  while (static_cast<int>(s.pairs.size()) < kPairsPerMap) {
    const Vec3 a = free_point(), b = free_point();
    if ((a - b).norm() >= kMinDistance_m) s.pairs.emplace_back(a, b);
  }
  return s;
}

Limits BenchLimits() {
  Limits l;
  l.max_speed_mps = 2.0;
  l.max_acceleration_mps2 = 2.0;
  return l;
}

const Box kBounds{Vec3(0, 0, 0), Vec3(50, 50, 5)};

// range(2): the planners' defaults, the single-shot planners of chs. 4-5,
// or the defaults with the limits on the halves of each hodograph.
constexpr int kSingleShot = 0, kDefaults = 1, kHalves = 2;

absl::StatusOr<PlanResult> PlanFmm(const Scenario& s, const State& start, const State& goal, int variant) {
  FmmBezierPlannerOptions o = variant == kSingleShot ? SingleShotFmmBezierOptions() : FmmBezierPlannerOptions{};
  o.limits = BenchLimits();
  o.robot_radius_m = kRadius_m;
  o.bezier.per_axis_limits = false;
  o.bezier.norm_limits = true;
  o.clearance_m = [&s](const Vec3& p) { return s.tree.NearestDistance(p) - kRadius_m; };
  o.bounds = kBounds;
  o.bezier.limit_subdivisions = variant == kHalves ? 2 : 1;
  ALOFT_ASSIGN_OR_RETURN(FmmBezierPlan plan, PlanFmmBezier(s.esdf, start, goal, o));
  return std::move(plan.result);
}

absl::StatusOr<PlanResult> PlanRrt(const Scenario& s, const State& start, const State& goal, int variant,
                                   std::uint64_t seed) {
  PointCloudRrtPlannerOptions o = variant == kSingleShot ? SingleShotPointCloudRrtOptions() : PointCloudRrtPlannerOptions{};
  o.limits = BenchLimits();
  o.robot_radius_m = kRadius_m;
  o.bezier.per_axis_limits = false;
  o.bezier.norm_limits = true;
  o.rrt.bounds = kBounds;
  o.bezier.limit_subdivisions = variant == kHalves ? 2 : 1;
  Rng rng(seed);
  ALOFT_ASSIGN_OR_RETURN(PointCloudRrtPlan plan, PlanPointCloudRrt(s.tree, start, goal, o, rng));
  return std::move(plan.result);
}

void BM_Limits(benchmark::State& state) {
  const double resolution_m = static_cast<double>(state.range(0)) / 100.0;
  const bool rrt = state.range(1) == 1;
  const int variant = static_cast<int>(state.range(2));
  std::vector<Scenario> scenarios;
  for (int m = 0; m < MapCount(); ++m) scenarios.push_back(MakeScenario(static_cast<std::uint64_t>(500 + m), resolution_m));
  std::map<std::string, std::vector<double>> stage_ms;
  std::vector<double> total_ms, duration_s, length_ratio, energy, stretches, pieces, solves, conic_ms;
  int planned = 0, success = 0, violations = 0, errors = 0, stretched = 0, infeasible = 0, no_path = 0;
  for (auto _ : state) {
    for (const Scenario& s : scenarios) {
      for (const auto& [a, b] : s.pairs) {
        State start, goal;
        start.position_m = a;
        goal.position_m = b;
        const auto t0 = std::chrono::steady_clock::now();
        auto result = rrt ? PlanRrt(s, start, goal, variant, static_cast<std::uint64_t>(planned) + 1)
                          : PlanFmm(s, start, goal, variant);
        const double ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        ++planned;
        if (!result.ok()) {
          ++errors;
          continue;
        }
        const PlanResult& r = *result;
        double verify_ms = 0.0;
        int stretch_count = 0;
        for (const StageTiming& t : r.timings) {
          if (t.stage == "verify") {
            verify_ms = 1e3 * t.seconds;
            continue;
          }
          if (t.stage.rfind("bezier_qp_stretch", 0) == 0) ++stretch_count;
          stage_ms[t.stage.rfind("bezier_qp", 0) == 0 ? "bezier_qp" : t.stage].push_back(1e3 * t.seconds);
        }
        total_ms.push_back(ms - verify_ms);  // planning, without the independent check
        int solve_count = 0;
        for (const SolverReport& sr : r.solver) {
          if (sr.solver == "conic") {
            ++solve_count;
            conic_ms.push_back(1e3 * sr.seconds);
          }
          if (sr.solver == "space_time") solve_count += sr.iterations;
        }
        solves.push_back(solve_count);
        if (!r.trajectory.empty()) pieces.push_back(static_cast<double>(r.trajectory.size()));
        stretches.push_back(stretch_count);
        stretched += stretch_count > 0;
        if (!r.trajectory.empty() && !r.verification.passed) ++violations;
        infeasible += r.outcome == Outcome::kInfeasible;
        no_path += r.outcome == Outcome::kNoPath;
        if (r.outcome != Outcome::kSuccess) {
          std::fprintf(stderr, "%s %.0f cm: %s\n", rrt ? "rrt" : "fmm", 100 * resolution_m, r.reason.c_str());
          continue;
        }
        ++success;
        duration_s.push_back(r.verification.duration_s);
        length_ratio.push_back(r.verification.length_m / (b - a).norm());
        energy.push_back(r.verification.jerk_energy);
      }
    }
  }
  state.counters["plans"] = planned;
  state.counters["success_pct"] = 100.0 * success / std::max(1, planned);
  state.counters["verified_violations"] = violations;
  state.counters["errors"] = errors;
  state.counters["infeasible"] = infeasible;
  state.counters["no_path"] = no_path;
  state.counters["stretched_plans"] = stretched;
  state.counters["duration_s_p50"] = Percentile(duration_s, 0.5);
  state.counters["duration_s_p90"] = Percentile(duration_s, 0.9);
  state.counters["length_ratio_p50"] = Percentile(length_ratio, 0.5);
  state.counters["jerk_energy_p50"] = Percentile(energy, 0.5);
  state.counters["pieces_p50"] = Percentile(pieces, 0.5);
  state.counters["programs_p50"] = Percentile(solves, 0.5);
  state.counters["first_program_ms_p50"] = Percentile(conic_ms, 0.5);
  state.counters["plan_ms_p50"] = Percentile(total_ms, 0.5);
  state.counters["plan_ms_p90"] = Percentile(total_ms, 0.9);
  for (const auto& [stage, v] : stage_ms) state.counters[stage + "_ms_p50"] = Percentile(v, 0.5);
}
BENCHMARK(BM_Limits)
    ->ArgNames({"voxel_cm", "rrt", "defaults"})
    ->ArgsProduct({{10, 20}, {0, 1}, {kDefaults, kSingleShot}})
    ->Args({10, 0, kHalves})
    ->Args({10, 1, kHalves})
    ->Unit(benchmark::kSecond)
    ->Iterations(1);

}  // namespace
}  // namespace aloft
