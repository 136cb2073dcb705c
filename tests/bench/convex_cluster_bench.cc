// Convex-polytope corridors along taught paths (thesis Tables 7.1-7.2):
// corridor time per method and resolution, and the free space the
// polytopes capture against the cube corridor.
//   ALOFT_BUILD_DIR=build-bench scripts/build.sh -DALOFT_BUILD_BENCHMARKS=ON
//   build-bench/tests/bench/convex_cluster_bench --benchmark_out=tests/bench/results/convex_cluster_bench.json
// 5 seeded maps of the racing-trr family (DESIGN §7: 20 x 20 x 3 m, 300
// pillars 0.1-0.7 m wide, 40 tilted rings), a voxel occupied where it
// touches a solid; a taught path per map: the fast-marching path (shift
// 0.5 m) from the scenario's start to its goal (18 m apart), fed pose by
// pose (every 0.05 m) to the corridor of Alg. 10. Robot radius 0.1 m (with
// the traversability margin of one voxel diagonal, 0.2 m found no way
// through on any map at 0.25 m).
// range(0): voxel size in cm;
// range(1): 0 plain Alg. 5-6, 1 + cube initialization, 2 + initialization,
// outer-voxel selection and early termination (the default), 3 the same in
// the parallel rounds of Alg. 7-9 on 2 threads, 4 the same with Alg. 8 on
// the CUDA GPU (skipped, saying why, where none answers; the first
// cluster, which pays for the CUDA context, is inflated before the clock).
#include <benchmark/benchmark.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include "clients/sim/flight.h"
#include "planners/corridor/cubes.h"
#include "planners/corridor/taught_corridor.h"
#include "planners/pipeline/fmm_bezier_planner.h"
#include "planners/pipeline/gradient_planner.h"
#include "planners/pipeline/min_snap_planner.h"
#include "planners/pipeline/repeat_planner.h"
#include "planners/pipeline/repeat_replanner.h"
#include "planners/search/fast_marching.h"
#include "planners/search/line_of_sight.h"
#include "tests/bench/percentile.h"
#include "tests/planners/cuda_device.h"

namespace aloft {
namespace {

using bench::Percentile;

constexpr int kMaps = 5;
constexpr double kRadius_m = 0.1;

struct Scene {
  EsdfMap esdf;
  std::vector<Vec3> taught;
  std::vector<GridPathNode> path;
};

Scene MakeScene(std::uint64_t seed, double resolution_m) {
  const sim::ForestScenario scenario = sim::RacingScenario();
  const sim::World world = sim::BuildWorld(scenario, seed);
  const Box& bounds = scenario.forest.bounds;
  EsdfOptions eo;
  eo.resolution_m = resolution_m;
  eo.dims = ((bounds.max_m - bounds.min_m) / resolution_m).array().round().cast<int>();
  EsdfMap esdf = *EsdfMap::Create(eo, bounds.min_m);
  Index3 g;
  const Index3 lo = esdf.window_min();
  for (g.z() = lo.z(); g.z() < lo.z() + eo.dims.z(); ++g.z()) {
    for (g.y() = lo.y(); g.y() < lo.y() + eo.dims.y(); ++g.y()) {
      for (g.x() = lo.x(); g.x() < lo.x() + eo.dims.x(); ++g.x()) {
        // Occupied where the voxel's cube touches a solid.
        const bool solid = world.Distance(esdf.CenterOf(g)) <= 0.5 * std::sqrt(3.0) * resolution_m;
        esdf.SetState(g, solid ? VoxelState::kOccupied : VoxelState::kFree);
      }
    }
  }
  esdf.Rebuild();
  GridSearchOptions so;
  so.robot_radius_m = kRadius_m;
  so.tanh_shift_m = 0.5;
  auto found = FastMarch(esdf, scenario.start_m, scenario.goal_m, so);
  Scene s{std::move(esdf), {}, {}};
  if (!found.ok() || found->status != GridSearchStatus::kReached) {
    std::fprintf(stderr, "map %llu at %.2f m: no taught path (%s)\n", static_cast<unsigned long long>(seed), resolution_m,
                 found.ok() ? "unreachable" : found.status().ToString().c_str());
    return s;
  }
  s.path = found->path;
  std::vector<Vec3> nodes;
  for (const GridPathNode& node : s.path) nodes.push_back(node.position_m);
  s.taught = SamplePolyline(nodes, 0.05);  // a pose every 0.05 m
  return s;
}

void BM_TaughtCorridor(benchmark::State& state) {
  const double resolution_m = static_cast<double>(state.range(0)) / 100.0;
  const int method = static_cast<int>(state.range(1));
  ConvexClusterOptions o;
  o.robot_radius_m = kRadius_m;
  o.cube_initialization = method >= 1;
  o.outer_selection = o.early_termination = method >= 2;
  o.threads = method == 3 ? 2 : 1;
  if (method == 4) {
    const auto device = testing::CudaDeviceOrWhyNot();
    if (!device.ok()) {
      state.SkipWithError(device.status().ToString().c_str());
      for (auto _ : state) {
      }
      return;
    }
    o.device = *device;
  }
  std::vector<Scene> scenes;
  for (int m = 0; m < kMaps; ++m) scenes.push_back(MakeScene(static_cast<std::uint64_t>(700 + m), resolution_m));
  if (!scenes.front().taught.empty()) {
    TaughtCorridor warm_up(o);
    (void)warm_up.Add(scenes.front().esdf, scenes.front().taught.front());
  }
  std::vector<double> corridor_ms, polytope_ms, polytopes, captured_m3, cubes_m3, path_m;
  int failed = 0;
  for (auto _ : state) {
    for (const Scene& s : scenes) {
      if (s.taught.empty()) {
        ++failed;
        continue;
      }
      TaughtCorridor corridor(o);
      const auto t0 = std::chrono::steady_clock::now();
      bool ok = true;
      for (const Vec3& p : s.taught) {
        const absl::StatusOr<TeachStep> step = corridor.Add(s.esdf, p);
        if (!step.ok()) {
          std::fprintf(stderr, "pose refused: %s\n", step.status().ToString().c_str());
          ok = false;
          break;
        }
      }
      const double ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      if (!ok) {
        ++failed;
        continue;
      }
      corridor_ms.push_back(ms);
      polytopes.push_back(static_cast<double>(corridor.polytopes().size()));
      polytope_ms.push_back(ms / static_cast<double>(corridor.polytopes().size()));
      // Free space captured: the clusters' voxels (Table 7.2), against the
      // cube corridor of ch. 4 along the same path.
      const double voxel_m3 = resolution_m * resolution_m * resolution_m;
      double voxels = 0.0;
      for (const ConvexCluster& c : corridor.polytopes()) voxels += static_cast<double>(c.voxels.size());
      captured_m3.push_back(voxels * voxel_m3);
      CubeCorridorOptions co;
      co.robot_radius_m = kRadius_m;
      auto cubes = BuildCubeCorridor(s.esdf, s.path, co);
      if (cubes.ok()) {
        double cube_voxels = 0.0;
        for (std::size_t j = 0; j < cubes->lo.size(); ++j) {
          cube_voxels += static_cast<double>((cubes->hi[j] - cubes->lo[j] + Index3::Ones()).prod());
        }
        cubes_m3.push_back(cube_voxels * voxel_m3);
      }
      double length = 0.0;
      for (std::size_t k = 1; k < s.taught.size(); ++k) length += (s.taught[k] - s.taught[k - 1]).norm();
      path_m.push_back(length);
    }
  }
  state.counters["paths"] = static_cast<double>(corridor_ms.size());
  state.counters["failed"] = failed;
  state.counters["taught_m_p50"] = Percentile(path_m, 0.5);
  state.counters["corridor_ms_p50"] = Percentile(corridor_ms, 0.5);
  state.counters["corridor_ms_max"] = Percentile(corridor_ms, 1.0);
  state.counters["polytope_ms_p50"] = Percentile(polytope_ms, 0.5);
  state.counters["polytopes_p50"] = Percentile(polytopes, 0.5);
  state.counters["captured_m3_p50"] = Percentile(captured_m3, 0.5);
  state.counters["cube_corridor_m3_p50"] = Percentile(cubes_m3, 0.5);
}
// Table 7.3: the repeat trajectory through the taught corridor
// (PlanRepeatTrajectory: polytopes, space-time) against FMM_BEZIER's
// defaults (the cube corridor, space-time), the gradient planner (ch. 3)
// from the taught path's corners and min-snap through them, between the
// same start and goal on the same map; rest to rest, 2 m/s and 2 m/s^2
// norm limits, all verified against the map's ESDF clearance (a plan
// that fails verification counts as failed). range(0): voxel size in cm.
// The scene's taught path to the polytope corridor and the repeat
// trajectory through it, rest to rest, verified against the scene's ESDF;
// the time includes the corridor.
struct TaughtRepeat {
  absl::StatusOr<RepeatPlan> plan = absl::InternalError("not planned");
  std::size_t polytopes = 0;
  double ms = 0.0;
};
TaughtRepeat TeachAndRepeat(const Scene& s, const Limits& limits) {
  TaughtRepeat out;
  ConvexClusterOptions co;
  co.robot_radius_m = kRadius_m;
  TaughtCorridor corridor(co);
  const auto t0 = std::chrono::steady_clock::now();
  bool ok = true;
  for (const Vec3& p : s.taught) ok = ok && corridor.Add(s.esdf, p).ok();
  std::vector<Polytope> polys;
  for (const ConvexCluster& c : corridor.polytopes()) polys.push_back(c.polytope);
  RepeatPlannerOptions ro;
  ro.limits = limits;
  ro.clearance_m = [&s](const Vec3& p) { return s.esdf.ClearanceLowerBound(p) - kRadius_m; };
  ro.bounds = s.esdf.WindowBounds();
  State start, goal;
  start.position_m = s.taught.front();
  goal.position_m = s.taught.back();
  if (ok) out.plan = PlanRepeatTrajectory(polys, start, goal, ro);
  out.ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  out.polytopes = polys.size();
  return out;
}

void BM_Repeat(benchmark::State& state) {
  const double resolution_m = static_cast<double>(state.range(0)) / 100.0;
  std::vector<Scene> scenes;
  for (int m = 0; m < kMaps; ++m) scenes.push_back(MakeScene(static_cast<std::uint64_t>(700 + m), resolution_m));
  Limits limits;
  limits.max_speed_mps = 2.0;
  limits.max_acceleration_mps2 = 2.0;
  std::map<std::string, std::vector<double>> metric;
  std::map<std::string, int> successes;  // verified plans per planner
  int planned = 0, failed = 0, violations = 0;
  for (auto _ : state) {
    for (const Scene& s : scenes) {
      if (s.taught.empty()) continue;
      ++planned;
      const auto clearance = [&s](const Vec3& p) { return s.esdf.ClearanceLowerBound(p) - kRadius_m; };
      const TaughtRepeat taught = TeachAndRepeat(s, limits);
      const absl::StatusOr<RepeatPlan>& repeat = taught.plan;
      State start, goal;
      start.position_m = s.taught.front();
      goal.position_m = s.taught.back();
      FmmBezierPlannerOptions fo;
      fo.limits = limits;
      fo.robot_radius_m = kRadius_m;
      fo.bezier.per_axis_limits = false;
      fo.bezier.norm_limits = true;
      fo.clearance_m = clearance;
      fo.bounds = s.esdf.WindowBounds();
      const auto t1 = std::chrono::steady_clock::now();
      auto cubes = PlanFmmBezier(s.esdf, start, goal, fo);
      const double cubes_ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
      const auto record = [&](const std::string& name, const absl::StatusOr<PlanResult>& r, double ms, double pieces) {
        if (!r.ok() || r->outcome != Outcome::kSuccess) {
          ++failed;
          std::fprintf(stderr, "%s: %s\n", name.c_str(), r.ok() ? r->reason.c_str() : r.status().ToString().c_str());
          return;
        }
        ++successes[name];
        violations += !r->verification.passed;
        metric[name + "_duration_s"].push_back(r->verification.duration_s);
        metric[name + "_length_m"].push_back(r->verification.length_m);
        metric[name + "_jerk_energy"].push_back(r->verification.jerk_energy);
        metric[name + "_plan_ms"].push_back(ms);
        metric[name + "_pieces"].push_back(pieces);
      };
      record("repeat", repeat.ok() ? absl::StatusOr<PlanResult>(repeat->result) : absl::StatusOr<PlanResult>(repeat.status()),
             taught.ms, static_cast<double>(taught.polytopes));
      record("cubes", cubes.ok() ? absl::StatusOr<PlanResult>(cubes->result) : absl::StatusOr<PlanResult>(cubes.status()),
             cubes_ms, cubes.ok() ? static_cast<double>(cubes->corridor.boxes.size()) : 0.0);
      // The taught path's corners (shortened in line of sight): the
      // gradient planner's initial path and min-snap's waypoints.
      std::vector<int> corner_index;
      const std::vector<GridPathNode> shortened =
          ShortenGridPath(s.esdf, s.path, kRadius_m, -1.0, limits.max_speed_mps, &corner_index);
      std::vector<Vec3> corners;
      for (std::size_t k = 1; k + 1 < corner_index.size(); ++k) {
        corners.push_back(shortened[static_cast<std::size_t>(corner_index[k])].position_m);
      }
      GradientPlannerOptions go;
      go.limits = limits;
      go.search.robot_radius_m = kRadius_m;
      go.clearance_m = clearance;
      go.bounds = s.esdf.WindowBounds();
      EsdfDistance distance(s.esdf, kRadius_m);
      const auto t2 = std::chrono::steady_clock::now();
      auto gradient = PlanGradient({start, goal, corners}, &s.esdf, distance, go);
      const double gradient_ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t2).count();
      record("gradient",
             gradient.ok() ? absl::StatusOr<PlanResult>(gradient->result) : absl::StatusOr<PlanResult>(gradient.status()),
             gradient_ms, gradient.ok() ? static_cast<double>(gradient->result.trajectory.size()) : 0.0);
      MinSnapPlannerOptions mo;
      mo.limits = limits;
      mo.verify.clearance_m = clearance;
      mo.verify.bounds = s.esdf.WindowBounds();
      const auto t3 = std::chrono::steady_clock::now();
      auto snap = PlanMinSnap({start, goal, corners}, mo, StopCondition());
      const double snap_ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t3).count();
      record("min_snap", snap, snap_ms, static_cast<double>(corners.size() + 1));
      double taught_m = 0.0;
      for (std::size_t k = 1; k < s.taught.size(); ++k) taught_m += (s.taught[k] - s.taught[k - 1]).norm();
      metric["taught_m"].push_back(taught_m);
    }
  }
  state.counters["plans"] = planned;
  state.counters["failed"] = failed;
  state.counters["verified_violations"] = violations;
  for (const auto& [name, v] : metric) state.counters[name + "_p50"] = Percentile(v, 0.5);
  for (const auto& [name, n] : successes) state.counters[name + "_verified"] = n;
}
BENCHMARK(BM_Repeat)->ArgNames({"voxel_cm"})->Arg(20)->Arg(15)->Unit(benchmark::kMillisecond)->Iterations(1);

// Local replanning (thesis §7.4.3-7.4.4) at a 0.1 m local map: the repeat
// trajectory of BM_Repeat at 0.2 m on each map, then, one at a time, a
// column 0.4 m square from floor to ceiling stood on it at 20, 40, 60 and
// 80 % of its duration (set in the 0.1 m ESDF, which updates
// incrementally), and the vehicle on the trajectory 2, 2.5 or 3 s before
// it (the column just seen by a 5 m sensor at up to 2 m/s):
// ReplanRepeatWindow's wall time per replan, and whether its local
// trajectory was verified (clearance on the updated map, limits, C2,
// bounds) and rejoins.
void BM_LocalReplan(benchmark::State& state) {
  Limits limits;
  limits.max_speed_mps = 2.0;
  limits.max_acceleration_mps2 = 2.0;
  std::vector<double> replan_ms, refinements, retimes, slower_s;
  std::map<std::string, std::vector<double>> stage_ms;
  int trials = 0, replanned = 0, verified = 0, rejoined = 0, not_blocked = 0;
  for (auto _ : state) {
    for (int m = 0; m < kMaps; ++m) {
      const std::uint64_t seed = static_cast<std::uint64_t>(700 + m);
      const Scene coarse = MakeScene(seed, 0.2);
      if (coarse.taught.empty()) continue;
      const TaughtRepeat taught = TeachAndRepeat(coarse, limits);
      const absl::StatusOr<RepeatPlan>& repeat = taught.plan;
      if (!repeat.ok() || repeat->result.outcome != Outcome::kSuccess) continue;
      const PiecewisePolynomial& global = repeat->result.trajectory;
      Scene local = MakeScene(seed, 0.1);
      const auto clearance = [&local](const Vec3& p) { return local.esdf.ClearanceLowerBound(p) - kRadius_m; };
      RepeatReplanOptions o;
      o.limits = limits;
      o.robot_radius_m = kRadius_m;
      o.bounds = local.esdf.WindowBounds();
      o.expected_clearance_m = 0.25 + 1.5 * 0.1;  // the server's d0 at 0.1 m
      for (const double fraction : {0.2, 0.4, 0.6, 0.8}) {
        const double hit_s = fraction * global.Duration();
        // The column's voxels, remembered to be cleared again.
        const Index3 c = local.esdf.IndexOf(global.Evaluate(hit_s));
        std::vector<std::pair<Index3, VoxelState>> before;
        for (int z = local.esdf.window_min().z(); z < local.esdf.window_min().z() + local.esdf.dims().z(); ++z) {
          for (int dx = -2; dx <= 1; ++dx) {
            for (int dy = -2; dy <= 1; ++dy) {
              const Index3 g(c.x() + dx, c.y() + dy, z);
              before.emplace_back(g, local.esdf.State(g));
              local.esdf.SetState(g, VoxelState::kOccupied);
            }
          }
        }
        local.esdf.Update();
        for (const double lead_s : {2.0, 2.5, 3.0}) {
          const double t = std::max(0.0, hit_s - lead_s);
          const State current = global.StateAt(t);
          ++trials;
          const auto t0 = std::chrono::steady_clock::now();
          auto r = ReplanRepeatWindow(global, t, current, local.esdf, clearance, o);
          const double ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
          if (!r.ok()) {
            std::fprintf(stderr, "map %d at %.0f %%: %s\n", m, 100 * fraction, r.status().ToString().c_str());
            continue;
          }
          if (!r->replanned) {
            ++not_blocked;  // the column fell where the trajectory already kept clear of it
            continue;
          }
          ++replanned;
          replan_ms.push_back(ms);
          for (const StageTiming& st : r->result.timings) stage_ms[st.stage].push_back(1e3 * st.seconds);
          if (r->bspline) stage_ms["solver_iterations"].push_back(r->bspline->solver_iterations);
          if (r->bspline) {
            refinements.push_back(r->bspline->refinements);
            retimes.push_back(r->bspline->retimes);
          }
          if (r->result.outcome != Outcome::kSuccess) {
            std::fprintf(stderr, "map %d at %.0f %%, %.1f s ahead: %s\n", m, 100 * fraction, lead_s,
                         r->result.reason.c_str());
            continue;
          }
          ++verified;
          const PiecewisePolynomial& l = r->result.trajectory;
          bool joins = true;
          for (int order = 0; order <= 2; ++order) {
            joins = joins && (l.Evaluate(l.Duration(), order) - global.Evaluate(r->rejoin_time_s, order)).norm() < 1e-6;
          }
          rejoined += joins;
          slower_s.push_back(l.Duration() - r->window_s);
        }
        for (const auto& [g, s] : before) local.esdf.SetState(g, s);
        local.esdf.Update();
      }
    }
  }
  state.counters["trials"] = trials;
  state.counters["not_blocked"] = not_blocked;
  state.counters["replanned"] = replanned;
  state.counters["verified"] = verified;
  state.counters["rejoined"] = rejoined;
  state.counters["replan_ms_p50"] = Percentile(replan_ms, 0.5);
  state.counters["replan_ms_p90"] = Percentile(replan_ms, 0.9);
  state.counters["replan_ms_max"] = Percentile(replan_ms, 1.0);
  state.counters["refinements_p50"] = Percentile(refinements, 0.5);
  state.counters["retimes_p50"] = Percentile(retimes, 0.5);
  state.counters["slower_s_p50"] = Percentile(slower_s, 0.5);
  for (const auto& [name, v] : stage_ms) state.counters[name + "_p50"] = Percentile(v, 0.5);
}
BENCHMARK(BM_LocalReplan)->Unit(benchmark::kMillisecond)->Iterations(1);

BENCHMARK(BM_TaughtCorridor)
    ->ArgNames({"voxel_cm", "method"})
    ->Args({25, 0})
    ->Args({25, 1})
    ->Args({25, 2})
    ->Args({20, 0})
    ->Args({20, 1})
    ->Args({20, 2})
    ->Args({25, 3})
    ->Args({20, 3})
    ->Args({15, 1})
    ->Args({15, 2})
    ->Args({15, 3})
    ->Args({10, 2})
    ->Args({10, 3})
    ->Args({25, 4})
    ->Args({20, 4})
    ->Args({15, 4})
    ->Args({10, 4})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

}  // namespace
}  // namespace aloft
