// The gradient planner of thesis ch. 3.
// - BM_Horizon5m: the speed target of the issue: 50 Newton iterations of the
//   full-cost stage for a 5 m horizon with the 0.15 m voxel cache (the
//   thesis' indoor setting: 5 m planning horizon, 0.15 m voxels, 25 ms
//   optimization budget), one core.
// - BM_Fig37_38: success rate against obstacle density on random maps,
//   20 x 20 x 10 m ("3-D": pillars of random height) and the same with
//   pillars through the whole height (a "2-D" map: obstacles are vertical
//   prisms, start and goal at one height), compared with CHOMP from a
//   straight line (100 points, 200 iterations, as in the thesis).
//   Success: collision-free (clearance >= 0 beyond the robot radius,
//   sampled every 2 cm on the curve or the CHOMP polyline); ours also
//   counts verified plans (margin 0.1 m and the limits certified).
// - BM_ForestBtrajFrontEnd: the front end on realistic maps: forest-btraj
//   (50 x 50 x 5 m, 500 pillars) on a 0.1 m ESDF, start and goal at least
//   40 m apart; the coarse-to-fine fast-marching wave the planner uses,
//   against A* over the 26-neighbour grid (its former front end) on the
//   same pairs, in the same run; the gradient stages' time; the plans kept
//   to the map bounds.
//   scripts/build.sh -DALOFT_BUILD_BENCHMARKS=ON && build/tests/bench/gradient_bench
#include <benchmark/benchmark.h>

#include <chrono>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "planners/common/timing.h"
#include "planners/map/esdf.h"
#include "planners/map/forest.h"
#include "planners/map/kd_tree.h"
#include "planners/pipeline/gradient_planner.h"
#include "tests/bench/chomp_baseline.h"
#include "tests/bench/percentile.h"

namespace aloft {
namespace {

using bench::Percentile;

constexpr double kRadius = 0.2;

struct Map {
  Forest forest;
  KdTree tree;
  EsdfMap esdf;
};

Map MakeMap(const Vec3& size_m, int pillars, bool full_height, double resolution_m, std::uint64_t seed) {
  ForestOptions fo;
  fo.bounds = {Vec3::Zero(), size_m};
  fo.pillar_count = pillars;
  fo.min_width_m = 0.3;
  fo.max_width_m = 1.0;
  fo.min_height_m = full_height ? size_m.z() : 1.0;
  fo.max_height_m = size_m.z();
  fo.surface_spacing_m = 0.1;
  fo.keep_clear_path_m.clear();
  Rng rng(seed);
  Forest forest = GenerateForest(fo, rng);
  KdTree tree(forest.cloud);
  EsdfOptions eo;
  eo.dims = (size_m / resolution_m).array().round().cast<int>();
  eo.resolution_m = resolution_m;
  EsdfMap esdf = *EsdfMap::Create(eo, Vec3::Zero());
  esdf.InsertHits(forest.cloud);
  esdf.Rebuild();
  return {std::move(forest), std::move(tree), std::move(esdf)};
}

State At(const Vec3& p) {
  State s;
  s.position_m = p;
  return s;
}

double TrajectoryClearance(const KdTree& tree, const PiecewisePolynomial& traj) {
  std::vector<Vec3> samples;
  const double duration = traj.Duration();
  const int n = std::max(2, static_cast<int>(std::ceil(traj.ArcLength() / 0.02)));
  for (int k = 0; k <= n; ++k) samples.push_back(traj.Evaluate(duration * k / n));
  return bench::PolylineClearance(tree, samples, kRadius);
}

// Milliseconds spent in the stages whose names start with `prefix`.
double StageMs(const PlanResult& r, const std::string& prefix) {
  double s = 0.0;
  for (const StageTiming& t : r.timings) {
    if (t.stage.rfind(prefix, 0) == 0) s += t.seconds;
  }
  return 1e3 * s;
}

// The options every benchmark here plans with: 2 m/s, 2 m/s^2, the robot
// radius, clearance verified against the points.
GradientPlannerOptions BenchOptions(const KdTree& tree) {
  GradientPlannerOptions o;
  o.limits = {2.0, 2.0, 0.0};
  o.search.robot_radius_m = kRadius;
  o.clearance_m = [&tree](const Vec3& p) { return tree.NearestDistance(p) - kRadius; };
  return o;
}

// A plan from a to b on the points (a fresh distance cache); nullopt when
// the planner refuses the pair, or finds no path (counted in *no_path).
// `path`: the corners of a given initial path (empty: the front end's).
std::optional<GradientPlan> PlanPair(const KdTree& tree, const EsdfMap& esdf, const Vec3& a, const Vec3& b,
                                     const GradientPlannerOptions& o, int* no_path, std::vector<Vec3> path = {}) {
  PointCloudDistanceOptions po;
  po.robot_radius_m = kRadius;
  PointCloudDistance distance(tree, po);
  auto plan = PlanGradient({At(a), At(b), std::move(path)}, &esdf, distance, o);
  if (!plan.ok()) return std::nullopt;
  if (plan->result.outcome == Outcome::kNoPath) {
    ++*no_path;
    return std::nullopt;
  }
  return *std::move(plan);
}

// p50 and p90 of `values` as counters name_p50 and name_p90.
void Percentiles(benchmark::State& state, const std::string& name, const std::vector<double>& values) {
  state.counters[name + "_p50"] = Percentile(values, 0.5);
  state.counters[name + "_p90"] = Percentile(values, 0.9);
}

void BM_Horizon5m(benchmark::State& state) {
  // A 6 x 6 x 3 m local map, 12 pillars, the path 5 m across it.
  const Map map = MakeMap(Vec3(6, 6, 3), 12, false, 0.15, 5);
  Rng rng(17);
  std::vector<double> ms;
  std::vector<double> pieces, candidates;
  int runs = 0;
  for (auto _ : state) {
    for (int k = 0; k < 20; ++k) {
      Vec3 a, b;
      do {
        a = rng.UniformInBox({Vec3(0.4, 0.4, 0.8), Vec3(1.0, 5.6, 2.2)});
        b = a + Vec3(5.0, rng.Uniform(-1.0, 1.0), rng.Uniform(-0.3, 0.3));
      } while (map.tree.NearestDistance(a) < 0.6 || map.tree.NearestDistance(b) < 0.6 || b.x() > 5.8 ||
               b.y() < 0.3 || b.y() > 5.7);
      GradientPlannerOptions o;
      o.limits = {2.0, 2.0, 0.0};
      o.search.robot_radius_m = kRadius;
      o.first_stage_iterations = 15;
      o.max_iterations = 50;
      PointCloudDistanceOptions po;
      po.robot_radius_m = kRadius;
      po.cache_voxel_m = 0.15;
      PointCloudDistance distance(map.tree, po);
      auto plan = PlanGradient({At(a), At(b), {}}, &map.esdf, distance, o);
      if (!plan.ok() || plan->result.outcome == Outcome::kNoPath) continue;
      // Re-run the second stage alone, from where it started, with the
      // convergence tests off.
      GradientOptimizerOptions opt;
      opt.cost = o.cost;
      opt.cost.limits = o.limits;
      const JointDerivatives& joints = plan->second_stage_start;
      const std::vector<double>& durations = plan->second_stage_durations_s;
      opt.cost.smoothness_reference = *MinimumSmoothness(joints, durations, opt.cost.smoothness_order);
      opt.max_iterations = 50;
      opt.newton.gradient_tolerance = 0.0;
      opt.newton.relative_cost_tolerance = -1.0;
      PointCloudDistance fresh(map.tree, po);  // a cold cache, as a new plan
      const auto t0 = std::chrono::steady_clock::now();
      auto s2b = OptimizeGradientTrajectory(joints, durations, kFreeAllDerivatives, opt, &fresh);
      const double elapsed_ms = 1e3 * SecondsSince(t0);
      if (!s2b.ok() || s2b->iterations != 50) continue;
      ms.push_back(elapsed_ms);
      candidates.push_back(static_cast<double>(fresh.candidate_checks()) / static_cast<double>(fresh.probes()));
      pieces.push_back(static_cast<double>(durations.size()));
      ++runs;
    }
  }
  state.counters["runs"] = runs;
  state.counters["pieces_p50"] = Percentile(pieces, 0.5);
  state.counters["candidates_per_probe_p50"] = Percentile(candidates, 0.5);
  state.counters["ms_50_iterations_p50"] = Percentile(ms, 0.5);
  state.counters["ms_50_iterations_p90"] = Percentile(ms, 0.9);
}
BENCHMARK(BM_Horizon5m)->Unit(benchmark::kMillisecond)->Iterations(1);

void BM_Fig37_38(benchmark::State& state) {
  const bool full_height = state.range(0) != 0;  // 1: the "2-D" maps
  const int pillars = static_cast<int>(state.range(1));
  int cases = 0, ours_free = 0, ours_verified = 0, chomp_free = 0, no_path = 0;
  std::vector<double> opt_ms, path_ms, chomp_ms;
  for (auto _ : state) {
    for (int m = 0; m < 3; ++m) {
      const Map map = MakeMap(Vec3(20, 20, 10), pillars, full_height, 0.1, static_cast<std::uint64_t>(40 + m));
      Rng rng(static_cast<std::uint64_t>(90 + m));
      auto free_point = [&](double z_lo, double z_hi) {
        for (;;) {
          const Vec3 p = rng.UniformInBox({Vec3(1, 1, z_lo), Vec3(19, 19, z_hi)});
          if (map.tree.NearestDistance(p) - kRadius >= 0.5) return p;
        }
      };
      for (int k = 0; k < 10; ++k) {
        Vec3 a = free_point(1.0, full_height ? 1.0 : 6.0), b = free_point(1.0, full_height ? 1.0 : 6.0);
        while ((b - a).norm() < 10.0) b = free_point(1.0, full_height ? 1.0 : 6.0);
        if (full_height) b.z() = a.z();
        const auto plan = PlanPair(map.tree, map.esdf, a, b, BenchOptions(map.tree), &no_path);
        if (!plan) continue;
        const PlanResult& r = plan->result;
        ++cases;
        path_ms.push_back(StageMs(r, "fast_marching"));
        opt_ms.push_back(StageMs(r, "gradient_stage"));
        if (!r.trajectory.empty() && TrajectoryClearance(map.tree, r.trajectory) >= 0.0) ++ours_free;
        if (r.outcome == Outcome::kSuccess) ++ours_verified;

        bench::ChompOptions co;
        co.robot_radius_m = kRadius;
        const auto t0 = std::chrono::steady_clock::now();
        const std::vector<Vec3> chomp = bench::RunChomp(map.tree, a, b, co);
        chomp_ms.push_back(1e3 * SecondsSince(t0));
        if (bench::PolylineClearance(map.tree, chomp, kRadius) >= 0.0) ++chomp_free;
      }
    }
  }
  state.counters["cases"] = cases;
  state.counters["no_path"] = no_path;
  state.counters["ours_free_pct"] = 100.0 * ours_free / std::max(1, cases);
  state.counters["ours_verified_pct"] = 100.0 * ours_verified / std::max(1, cases);
  state.counters["chomp_free_pct"] = 100.0 * chomp_free / std::max(1, cases);
  state.counters["front_end_ms_p50"] = Percentile(path_ms, 0.5);
  state.counters["opt_ms_p50"] = Percentile(opt_ms, 0.5);
  state.counters["opt_ms_p90"] = Percentile(opt_ms, 0.9);
  state.counters["chomp_ms_p50"] = Percentile(chomp_ms, 0.5);
}
BENCHMARK(BM_Fig37_38)
    ->ArgNames({"two_d", "pillars"})
    ->ArgsProduct({{1, 0}, {25, 50, 100, 200}})
    ->Unit(benchmark::kSecond)
    ->Iterations(1);

void BM_ForestBtrajFrontEnd(benchmark::State& state) {
  constexpr int kMaps = 3, kPairs = 10;
  const Box bounds{Vec3::Zero(), Vec3(50, 50, 5)};
  std::vector<double> wave_ms, astar_ms, opt_ms, opt_from_astar_ms, wave_length_m, astar_length_m;
  int cases = 0, verified = 0, inside = 0, no_path = 0;
  for (auto _ : state) {
    for (int m = 0; m < kMaps; ++m) {
      ForestOptions fo;  // forest-btraj, as fmm_bezier_bench
      fo.surface_spacing_m = 0.1;
      Rng rng(static_cast<std::uint64_t>(100 + m));
      const Forest forest = GenerateForest(fo, rng);
      const KdTree tree(forest.cloud);
      EsdfOptions eo;
      eo.resolution_m = 0.1;
      eo.dims = Index3(500, 500, 50);
      EsdfMap esdf = *EsdfMap::Create(eo, Vec3::Zero());
      esdf.InsertHits(forest.cloud);
      esdf.Rebuild();
      auto free_point = [&] {
        for (;;) {
          const Vec3 p = rng.UniformInBox({Vec3(1, 1, 1), Vec3(49, 49, 3)});
          if (tree.NearestDistance(p) - kRadius >= 0.5) return p;
        }
      };
      for (int k = 0; k < kPairs; ++k) {
        Vec3 a = free_point(), b = free_point();
        while ((a - b).norm() < 40.0) b = free_point();
        GradientPlannerOptions o = BenchOptions(tree);
        o.bounds = bounds;
        const auto plan = PlanPair(tree, esdf, a, b, o, &no_path);
        if (!plan) continue;
        const PlanResult& r = plan->result;
        ++cases;
        wave_ms.push_back(StageMs(r, "fast_marching"));
        opt_ms.push_back(StageMs(r, "gradient_stage"));
        if (r.outcome == Outcome::kSuccess) ++verified;
        if (r.verification.bounds_checked && r.verification.max_bounds_violation_m <= 0.0) ++inside;
        double length = 0.0;
        for (std::size_t i = 1; i < plan->initial_path_m.size(); ++i) {
          length += (plan->initial_path_m[i] - plan->initial_path_m[i - 1]).norm();
        }
        wave_length_m.push_back(length);
        // The former front end on the same pair: A* at one speed, shortcut.
        GridSearchOptions so = o.search;
        so.coarsening = 1;
        so.max_speed_mps = 2.0;
        so.speed_of_clearance = [](double) { return 2.0; };
        const auto t0 = std::chrono::steady_clock::now();
        const auto astar = AStar(esdf, a, b, so);
        astar_ms.push_back(1e3 * SecondsSince(t0));
        if (astar.ok() && astar->status == GridSearchStatus::kReached) {
          const std::vector<Vec3> corners = ShortcutGridPath(esdf, astar->path, kRadius, so.margin_m);
          double l = (corners.front() - a).norm() + (corners.back() - b).norm();
          for (std::size_t i = 1; i < corners.size(); ++i) l += (corners[i] - corners[i - 1]).norm();
          astar_length_m.push_back(l);
          // The gradient stages from A*'s path, for their time on the
          // former front end's output.
          int ignored = 0;
          const auto from_astar =
              PlanPair(tree, esdf, a, b, o, &ignored, std::vector<Vec3>(corners.begin() + 1, corners.end() - 1));
          if (from_astar) opt_from_astar_ms.push_back(StageMs(from_astar->result, "gradient_stage"));
        }
      }
    }
  }
  state.counters["cases"] = cases;
  state.counters["no_path"] = no_path;
  state.counters["verified_pct"] = 100.0 * verified / std::max(1, cases);
  state.counters["inside_bounds_pct"] = 100.0 * inside / std::max(1, cases);
  Percentiles(state, "wave_ms", wave_ms);
  Percentiles(state, "astar_ms", astar_ms);
  Percentiles(state, "opt_ms", opt_ms);
  Percentiles(state, "opt_from_astar_ms", opt_from_astar_ms);
  state.counters["wave_path_m_p50"] = Percentile(wave_length_m, 0.5);
  state.counters["astar_path_m_p50"] = Percentile(astar_length_m, 0.5);
}
BENCHMARK(BM_ForestBtrajFrontEnd)->Unit(benchmark::kSecond)->Iterations(1);

}  // namespace
}  // namespace aloft
