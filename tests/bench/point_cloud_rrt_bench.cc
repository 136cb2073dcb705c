// The setup of thesis tables 5.1-5.2: forest-pointcloud maps (DESIGN §7:
// 100 x 100 x 10 m, pillars 0.6-3.2 m wide, 1-10 m tall) at the tables'
// density of 500 trees (pillars) a map, 10 seeded maps x 40 random goals at
// least 40 m from the start, a 50 ms front-end budget (1 s for the whole
// plan), v 2 m/s and a 2 m/s^2 per axis, average speed 1 m/s for the
// allocation. One tree per goal (each goal is a new mission). Counters:
// success rates (path, trajectory), verified violations, path and
// trajectory time p50/p90, length, spheres per corridor.
//   scripts/build.sh -DALOFT_BUILD_BENCHMARKS=ON && build/tests/bench/point_cloud_rrt_bench
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <optional>
#include <vector>

#include "planners/map/forest.h"
#include "planners/map/kd_tree.h"
#include "planners/pipeline/point_cloud_rrt_planner.h"
#include "tests/bench/percentile.h"

namespace aloft {
namespace {

using bench::Percentile;

// Cells (of `cell_m`) reachable from the start's cell, two ways:
// - kCertain: through face neighbours whose centres are at least
//   clearance_m + cell_m / 2 from every point. The straight moves between
//   such centres keep clearance_m, so a goal in a reached cell certainly has
//   a path for a robot of that clearance (a goal outside may still have one
//   through narrower gaps).
// - kPossible: through all 26 neighbours whose centres are at least
//   clearance_m - (sqrt(3) / 2) cell_m from every point. Every cell that a
//   path of clearance_m crosses has such a centre, and consecutive cells of
//   a path are neighbours, so a goal outside the reached cells certainly has
//   no path of that clearance within the bounds: no planner can reach it.
using Cell3 = Eigen::Vector3i;

class Reachable {
 public:
  enum class Mode { kCertain, kPossible };
  Reachable(const KdTree& map, const Box& bounds, double cell_m, double clearance_m, const Vec3& start, Mode mode)
      : bounds_(bounds), cell_m_(cell_m) {
    for (int a = 0; a < 3; ++a) n_[a] = static_cast<int>(std::floor((bounds.max_m[a] - bounds.min_m[a]) / cell_m));
    state_.assign(static_cast<std::size_t>(n_[0]) * n_[1] * n_[2], 0);  // 0 unknown, 1 blocked, 2 reached
    const bool certain = mode == Mode::kCertain;
    const double need = certain ? clearance_m + 0.5 * cell_m : clearance_m - 0.5 * std::sqrt(3.0) * cell_m;
    std::vector<Cell3> steps;
    for (int dz = -1; dz <= 1; ++dz) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const int moved = std::abs(dx) + std::abs(dy) + std::abs(dz);
          if (moved == 1 || (!certain && moved > 1)) steps.emplace_back(dx, dy, dz);
        }
      }
    }
    auto free = [&](const Cell3& c) {
      std::uint8_t& st = state_[Linear(c)];
      if (st == 0) st = map.NearestDistance(Center(c)) >= need ? 3 : 1;  // 3: free, not yet reached
      return st == 3;
    };
    std::vector<Cell3> stack;
    const Cell3 s0 = CellOf(start);
    if (Inside(s0) && free(s0)) {
      state_[Linear(s0)] = 2;
      stack.push_back(s0);
    }
    while (!stack.empty()) {
      const Cell3 c = stack.back();
      stack.pop_back();
      for (const Cell3& step : steps) {
        const Cell3 m = c + step;
        if (!Inside(m) || !free(m)) continue;
        state_[Linear(m)] = 2;
        stack.push_back(m);
      }
    }
  }
  bool Holds(const Vec3& p) const {
    const Cell3 c = CellOf(p);
    return Inside(c) && state_[Linear(c)] == 2;
  }

 private:
  Cell3 CellOf(const Vec3& p) const {
    return ((p - bounds_.min_m) / cell_m_).array().floor().cast<int>().matrix();
  }
  Vec3 Center(const Cell3& c) const { return bounds_.min_m + (c.cast<double>().array() + 0.5).matrix() * cell_m_; }
  bool Inside(const Cell3& c) const { return (c.array() >= 0).all() && c[0] < n_[0] && c[1] < n_[1] && c[2] < n_[2]; }
  std::size_t Linear(const Cell3& c) const {
    return static_cast<std::size_t>(c[0]) + static_cast<std::size_t>(n_[0]) * (c[1] + static_cast<std::size_t>(n_[1]) * c[2]);
  }
  Box bounds_;
  double cell_m_;
  int n_[3];
  std::vector<std::uint8_t> state_;
};

void BM_Tables51to52(benchmark::State& state) {
  std::vector<double> path_ms, traj_ms, length, spheres, joined, socp_iterations, attempts, jerk_energy;
  int plans = 0, paths = 0, trajectories = 0, violations = 0, path_timeouts = 0, path_exhausted = 0;
  int reached_second_call = 0, reached_third_call = 0;
  int reachable = 0, paths_reachable = 0, trajectories_reachable = 0;
  int possible = 0, trajectories_possible = 0;
  for (auto _ : state) {
    for (int m = 0; m < 10; ++m) {
      ForestOptions fo = ForestPointcloudFamily();
      fo.pillar_count = 500;  // the tables' density
      Rng forest_rng(static_cast<std::uint64_t>(200 + m));
      const Forest forest = GenerateForest(fo, forest_rng);
      const KdTree map(forest.cloud);
      // Goals from their own stream, the planner from another: every
      // configuration meets the same start and goals.
      Rng rng(static_cast<std::uint64_t>(300 + m));
      Rng planner_rng(static_cast<std::uint64_t>(700 + m));
      auto free_point = [&]() {
        while (true) {
          const Vec3 p = rng.UniformInBox({Vec3(2, 2, 1), Vec3(98, 98, 4)});
          // Free space: clear of the points and not inside a (hollow,
          // sealed) pillar; a wide pillar's inside is far from its walls.
          if (map.NearestDistance(p) >= 0.8 && !InsideAnyPillar(forest, p)) return p;
        }
      };
      const Vec3 start = free_point();
      // Robot radius 0.3 m plus the 0.05 m margin, on 0.25 m cells.
      const Box bounds{Vec3(0, 0, 0.5), Vec3(100, 100, 9.5)};
      const Reachable certified(map, bounds, 0.25, 0.35, start, Reachable::Mode::kCertain);
      const Reachable feasible(map, bounds, 0.25, 0.35, start, Reachable::Mode::kPossible);
      for (int k = 0; k < 40; ++k) {
        Vec3 goal = free_point();
        while ((goal - start).norm() < 40.0) goal = free_point();
        PointCloudRrtPlannerOptions o = SingleShotPointCloudRrtOptions();  // the thesis' planner (limits_bench: the defaults)
        o.limits.max_speed_mps = 2.0;
        o.limits.max_acceleration_mps2 = 2.0;
        o.robot_radius_m = 0.3;
        o.average_speed_mps = 1.0;
        o.bezier.per_axis_limits = true;  // as the thesis
        o.bezier.order = static_cast<int>(state.range(0));
        o.min_order = static_cast<int>(state.range(1));
        o.rrt.retract_small_spheres = state.range(2) != 0;
        o.rrt.bounds = {Vec3(0, 0, 0.5), Vec3(100, 100, 9.5)};
        o.rrt.stop = StopCondition::Timeout(std::chrono::milliseconds(50));
        o.stop = StopCondition::Timeout(std::chrono::seconds(1));
        State s, g;
        s.position_m = start;
        g.position_m = goal;
        ++plans;
        const bool goal_reachable = certified.Holds(goal);
        const bool goal_possible = feasible.Holds(goal);
        reachable += goal_reachable;
        possible += goal_possible;
        // The tree is kept: when the first 50 ms call runs out, the next
        // calls (the next planning cycles) refine the same tree, as the
        // anytime planner of §5.3.2 does; up to three calls.
        std::optional<SafeRegionTree> kept;
        auto plan = PlanPointCloudRrt(map, s, g, o, planner_rng, &kept);
        if (!plan.ok()) continue;
        int calls = 1;
        while (!plan->tree.reached && calls < 3) {
          o.rrt.stop = StopCondition::Timeout(std::chrono::milliseconds(50));
          o.stop = StopCondition::Timeout(std::chrono::seconds(1));
          auto again = PlanPointCloudRrt(map, s, g, o, planner_rng, &kept);
          if (!again.ok()) break;
          ++calls;
          if (again->tree.reached) ++(calls == 2 ? reached_second_call : reached_third_call);
          plan = std::move(again);
        }
        const PlanResult& r = plan->result;
        for (const StageTiming& t : r.timings) {
          if (t.stage == "safe_region_rrt") path_ms.push_back(1e3 * t.seconds);
          if (t.stage.rfind("bezier_qp", 0) == 0) traj_ms.push_back(1e3 * t.seconds);
        }
        // The path time is the last call's (all calls: 50 ms each at most).
        if (calls > 1 || r.outcome == Outcome::kBestEffortTimeout) {
          ++path_timeouts;  // the first call ran out of budget
        } else if (!plan->tree.reached) {
          ++path_exhausted;
        }
        if (!plan->tree.reached) continue;
        ++paths;
        paths_reachable += goal_reachable;
        spheres.push_back(static_cast<double>(plan->tree.corridor.size()));
        joined.push_back(static_cast<double>(plan->corridor.size()));
        attempts.push_back(static_cast<double>(r.solver.size()));
        for (const SolverReport& sr : r.solver) socp_iterations.push_back(sr.iterations);
        if (!r.trajectory.empty() && !r.verification.passed) ++violations;
        if (r.outcome != Outcome::kSuccess) continue;
        ++trajectories;
        trajectories_reachable += goal_reachable;
        trajectories_possible += goal_possible;
        length.push_back(r.verification.length_m);
        jerk_energy.push_back(r.verification.jerk_energy);
      }
    }
  }
  state.counters["plans"] = plans;
  state.counters["path_timeouts"] = path_timeouts;    // the 50 ms budget ran out
  state.counters["path_exhausted"] = path_exhausted;  // node or iteration cap
  state.counters["path_first_call_pct"] = 100.0 * (paths - reached_second_call - reached_third_call) / std::max(1, plans);
  state.counters["reached_second_call"] = reached_second_call;
  state.counters["reached_third_call"] = reached_third_call;
  state.counters["path_success_pct"] = 100.0 * paths / std::max(1, plans);
  state.counters["trajectory_success_pct"] = 100.0 * trajectories / std::max(1, plans);
  state.counters["verified_violations"] = violations;
  // Over the goals a flood fill certifies reachable (Reachable above).
  state.counters["certified_reachable_goals"] = reachable;
  state.counters["path_success_reachable_pct"] = 100.0 * paths_reachable / std::max(1, reachable);
  state.counters["trajectory_success_reachable_pct"] = 100.0 * trajectories_reachable / std::max(1, reachable);
  // Over the goals a path can reach at all (the rest certainly cannot be).
  state.counters["certified_unreachable_goals"] = plans - possible;
  state.counters["trajectory_success_possible_pct"] = 100.0 * trajectories_possible / std::max(1, possible);
  state.counters["path_ms_p50"] = Percentile(path_ms, 0.5);
  state.counters["path_ms_p90"] = Percentile(path_ms, 0.9);
  state.counters["trajectory_ms_p50"] = Percentile(traj_ms, 0.5);
  state.counters["trajectory_ms_p90"] = Percentile(traj_ms, 0.9);
  state.counters["length_m_p50"] = Percentile(length, 0.5);
  state.counters["jerk_energy_p50"] = Percentile(jerk_energy, 0.5);
  state.counters["spheres_p50"] = Percentile(spheres, 0.5);
  state.counters["corridor_spheres_p50"] = Percentile(joined, 0.5);  // resampled (ResampleCorridor)
  state.counters["socp_attempts_p90"] = Percentile(attempts, 0.9);
  state.counters["socp_iterations_p50"] = Percentile(socp_iterations, 0.5);
}
// Args: the (highest) order, the lowest for per-segment orders (0: uniform;
// the default 4), and whether the tree retracts too-small spheres (the
// default: 1).
BENCHMARK(BM_Tables51to52)
    ->ArgNames({"order", "min_order", "retract"})
    ->Args({6, 4, 1})
    ->Args({6, 0, 1})
    ->Args({6, 5, 1})
    ->Args({6, 3, 1})
    ->Args({8, 4, 1})
    ->Args({6, 4, 0})
    ->Unit(benchmark::kSecond)
    ->Iterations(1);

}  // namespace
}  // namespace aloft
