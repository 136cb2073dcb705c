// Map layers on forest scenes: kd-tree build and queries, batch ESDF, and
// the sliding local map fed by depth frames along a flight.
//   scripts/build.sh -DALOFT_BUILD_BENCHMARKS=ON && build/tests/bench/map_bench
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "planners/map/esdf.h"
#include "planners/map/forest.h"
#include "planners/map/kd_tree.h"
#include "planners/map/occupancy.h"
#include "planners/map/point_map.h"
#include "planners/map/raw_points.h"
#include "tests/bench/percentile.h"

namespace aloft {
namespace {

using bench::Percentile;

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

// The raw layer taking scans (RawPointStore: density limit, then the
// kd-tree's logarithmic-method insertion) on top of the 894 k-point forest
// of BM_KdTreeBuild/20: 2000 scans of 2000 points each, half of them new
// (uniform in the volume), half repeats of points already kept (merged).
// Before the layer grew its tree, every scan rebuilt it over all points
// (BM_KdTreeBuild: 65 ms at this size).
void BM_RawLayerScans(benchmark::State& state) {
  const std::vector<Point3f> cloud = Cloud(0.2);
  Rng rng(3);
  std::vector<double> scan_ms;
  std::size_t points = 0, trees = 0;
  for (auto _ : state) {
    RawPointStore raw(0.025);
    raw.Append(cloud);
    scan_ms.clear();
    for (int k = 0; k < 2000; ++k) {
      std::vector<Point3f> scan;
      for (int i = 0; i < 1000; ++i) {
        scan.push_back(rng.UniformInBox({Vec3(0, 0, 0), Vec3(100, 100, 5)}).cast<float>());
        scan.push_back(cloud[static_cast<std::size_t>(rng.UniformInt(0, static_cast<std::int64_t>(cloud.size()) - 1))]);
      }
      const auto t0 = std::chrono::steady_clock::now();
      raw.Commit(raw.Admit(scan));
      scan_ms.push_back(1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    points = raw.size();
    trees = raw.tree().tree_count();
  }
  state.counters["scan_ms_p50"] = Percentile(scan_ms, 0.5);
  state.counters["scan_ms_p99"] = Percentile(scan_ms, 0.99);
  state.counters["scan_ms_max"] = *std::max_element(scan_ms.begin(), scan_ms.end());
  double total = 0;
  for (double t : scan_ms) total += t;
  state.counters["scan_ms_mean"] = total / static_cast<double>(scan_ms.size());
  state.counters["points_after"] = static_cast<double>(points);
  state.counters["trees_after"] = static_cast<double>(trees);
}
BENCHMARK(BM_RawLayerScans)->Iterations(1)->Unit(benchmark::kSecond);

// The kd-tree rebuild the point map does after each scan (thesis §5.3.1:
// 8-10 ms for a 100 x 100 x 5 m map on an i7-5500U). The map: the
// forest-pointcloud family of DESIGN §7 (600 pillars 0.6-3.2 m wide), 5 m
// tall as in the thesis' figure, held at a density limit of range(0) cm.
void BM_PointMapTreeRebuild(benchmark::State& state) {
  ForestOptions fo = ForestPointcloudFamily();
  fo.bounds.max_m.z() = 5.0;  // pillars clipped at 5 m
  fo.surface_spacing_m = 0.1;
  Rng rng(1);
  const Forest forest = GenerateForest(fo, rng);
  PointMapOptions o;
  o.density_resolution_m = static_cast<double>(state.range(0)) / 100.0;
  PointMap map = *PointMap::Create(o);
  map.InsertPermanent(forest.cloud);
  for (auto _ : state) benchmark::DoNotOptimize(KdTree(map.points()));
  state.counters["points"] = static_cast<double>(map.size());
}
BENCHMARK(BM_PointMapTreeRebuild)->Arg(20)->Arg(30)->Arg(50)->Unit(benchmark::kMillisecond);

// Batch ESDF of a 250 x 250 x 25 voxel grid: a 50 x 50 x 5 m forest at 0.2 m.
void BM_EsdfBatch(benchmark::State& state) {
  ForestOptions fo;
  fo.bounds = {Vec3(0, 0, 0), Vec3(50, 50, 5)};
  fo.pillar_count = 500;
  fo.surface_spacing_m = 0.1;
  Rng rng(1);
  const Forest forest = GenerateForest(fo, rng);
  EsdfOptions eo;
  eo.resolution_m = 0.2;
  eo.dims = Index3(250, 250, 25);
  EsdfMap map = *EsdfMap::Create(eo, Vec3::Zero());
  map.InsertHits(forest.cloud);
  for (auto _ : state) benchmark::DoNotOptimize(map.Rebuild());
  state.counters["voxels"] = static_cast<double>(map.voxel_count());
  state.counters["obstacles"] = static_cast<double>(map.ObstacleCount());
}
BENCHMARK(BM_EsdfBatch)->Unit(benchmark::kMillisecond);

// Distance along a ray to the first pillar or the ground; +inf if none.
double CastRay(const Forest& forest, const Vec3& o, const Vec3& d) {
  double best = d.z() < 0.0 ? -o.z() / d.z() : std::numeric_limits<double>::infinity();
  for (const Pillar& p : forest.pillars) {
    const Vec3 lo(p.center_m.x() - p.width_m / 2, p.center_m.y() - p.width_m / 2, 0.0);
    const Vec3 hi(p.center_m.x() + p.width_m / 2, p.center_m.y() + p.width_m / 2, p.height_m);
    double t0 = 0.0, t1 = best;
    for (int a = 0; a < 3 && t0 <= t1; ++a) {
      if (d[a] == 0.0) {
        if (o[a] < lo[a] || o[a] > hi[a]) t0 = t1 + 1.0;
        continue;
      }
      double ta = (lo[a] - o[a]) / d[a], tb = (hi[a] - o[a]) / d[a];
      if (ta > tb) std::swap(ta, tb);
      t0 = std::max(t0, ta);
      t1 = std::min(t1, tb);
    }
    if (t0 <= t1) best = t0;
  }
  return best;
}

// A 10 x 10 x 4 m local map at 0.1 m that slides with a vehicle flying at
// 2 m/s through a forest (recentred when 1 m off centre); each 30 Hz depth frame (86 x 58 degree field of
// view, 160 x 120 rays, 5 m range) is ray-cast in and the ESDF updated
// incrementally. range(0) / range(1): truncation outside / inside obstacles
// in decimetres (0: none / as outside). Counters: per-frame p50/p90 of the
// ESDF update alone and of slide + insertion + update.
void BM_LocalMapDepthFrame(benchmark::State& state) {
  ForestOptions fo;
  fo.bounds = {Vec3(0, 0, 0), Vec3(60, 20, 5)};
  fo.pillar_count = 150;
  fo.keep_clear_path_m = {Vec3(0, 10, 1.5), Vec3(60, 10, 1.5)};
  fo.keep_clear_m = 1.0;
  Rng rng(3);
  const Forest forest = GenerateForest(fo, rng);
  constexpr double kSpeed_mps = 2.0, kRate_hz = 30.0, kRange_m = 5.0;
  const int frames = 600;  // 40 m of flight
  // Precompute the frames so only map work is timed.
  std::vector<Vec3> origins;
  std::vector<std::vector<Point3f>> scans;
  const double hfov = 86.0 * M_PI / 180.0, vfov = 58.0 * M_PI / 180.0;
  for (int f = 0; f < frames; ++f) {
    const Vec3 o(5.0 + kSpeed_mps * f / kRate_hz, 10.0, 1.5);
    std::vector<Point3f> scan;
    for (int r = 0; r < 120; ++r) {
      for (int c = 0; c < 160; ++c) {
        const double yaw = -hfov / 2 + hfov * (c + 0.5) / 160, pitch = -vfov / 2 + vfov * (r + 0.5) / 120;
        const Vec3 d(std::cos(pitch) * std::cos(yaw), std::cos(pitch) * std::sin(yaw), std::sin(pitch));
        const double t = std::min(CastRay(forest, o, d), kRange_m + 1.0);  // no return: a point beyond range
        scan.push_back((o + t * d).cast<float>());
      }
    }
    origins.push_back(o);
    scans.push_back(std::move(scan));
  }
  std::vector<double> update_s, frame_s, changed, lines, dchanged, per_pass[3];
  for (auto _ : state) {
    EsdfOptions eo;
    eo.resolution_m = 0.1;
    eo.dims = Index3(100, 100, 40);
    eo.unknown_as = UnknownAs::kOccupied;  // local safety (thesis §3.3.3)
    eo.max_distance_m = static_cast<double>(state.range(0)) / 10.0;
    eo.max_inside_distance_m = static_cast<double>(state.range(1)) / 10.0;
    EsdfMap map = *EsdfMap::Create(eo, origins[0] - Vec3(5, 5, 1.5));
    map.Rebuild();
    for (int f = 0; f < frames; ++f) {
      const auto t0 = std::chrono::steady_clock::now();
      map.Recentre(origins[f], 1.0);
      map.InsertScan(origins[f], scans[f], kRange_m);
      const EsdfUpdateStats stats = map.Update();
      const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      if (f >= 30) {  // after the first second the map is in steady state
        update_s.push_back(stats.seconds);
        frame_s.push_back(total);
        changed.push_back(static_cast<double>(stats.changed_voxels));
        lines.push_back(static_cast<double>(stats.lines_recomputed));
        for (int a = 0; a < 3; ++a) per_pass[a].push_back(static_cast<double>(stats.lines_per_pass[a]));
        dchanged.push_back(static_cast<double>(stats.distances_changed));
      }
    }
  }
  state.counters["update_p50_ms"] = 1e3 * Percentile(update_s, 0.5);
  state.counters["update_p90_ms"] = 1e3 * Percentile(update_s, 0.9);
  state.counters["frame_p50_ms"] = 1e3 * Percentile(frame_s, 0.5);
  state.counters["frame_p90_ms"] = 1e3 * Percentile(frame_s, 0.9);
  state.counters["changed_voxels_p50"] = Percentile(changed, 0.5);
  state.counters["lines_p50"] = Percentile(lines, 0.5);
  state.counters["lines_x_p50"] = Percentile(per_pass[0], 0.5);
  state.counters["lines_y_p50"] = Percentile(per_pass[1], 0.5);
  state.counters["lines_z_p50"] = Percentile(per_pass[2], 0.5);
  state.counters["distances_changed_p50"] = Percentile(dchanged, 0.5);
  state.counters["frames"] = static_cast<double>(update_s.size());
}
// A VLP-16-like scan: 16 beams from -15 to +15 degrees, 0.4 degree azimuth
// steps (900 per turn), 14 400 rays, 30 m range, in the 100 x 100 x 5 m forest.
struct LidarScan {
  Forest forest;
  Vec3 origin;
  std::vector<Point3f> points;
};
LidarScan MakeLidarScan() {
  ForestOptions fo;
  fo.bounds = {Vec3(0, 0, 0), Vec3(100, 100, 5)};
  fo.pillar_count = 2000;
  fo.max_height_m = 5.0;
  fo.surface_spacing_m = 0.1;
  fo.keep_clear_path_m = {Vec3(50, 0, 1.5), Vec3(50, 100, 1.5)};
  Rng rng(1);
  LidarScan scan{GenerateForest(fo, rng), Vec3(50, 50, 1.5), {}};
  for (int beam = 0; beam < 16; ++beam) {
    const double pitch = (-15.0 + 2.0 * beam) * M_PI / 180.0;
    for (int a = 0; a < 900; ++a) {
      const double yaw = a * 0.4 * M_PI / 180.0;
      const Vec3 d(std::cos(pitch) * std::cos(yaw), std::cos(pitch) * std::sin(yaw), std::sin(pitch));
      const double t = std::min(CastRay(scan.forest, scan.origin, d), 31.0);
      scan.points.push_back((scan.origin + t * d).cast<float>());
    }
  }
  return scan;
}

// range(0): resolution in cm; range(1): 0 = into an empty tree, 1 = into a
// tree that already holds this scan (steady state: no new nodes).
void BM_OccupancyLidarScan(benchmark::State& state) {
  const LidarScan scan = MakeLidarScan();
  const double res = static_cast<double>(state.range(0)) / 100.0;
  OccupancyMap warm = *OccupancyMap::Create(res);
  warm.InsertScan(scan.origin, scan.points, 30.0);
  for (auto _ : state) {
    if (state.range(1) == 0) {
      state.PauseTiming();
      OccupancyMap map = *OccupancyMap::Create(res);
      state.ResumeTiming();
      map.InsertScan(scan.origin, scan.points, 30.0);
      benchmark::DoNotOptimize(map.LeafCount());
    } else {
      warm.InsertScan(scan.origin, scan.points, 30.0);
    }
  }
  state.counters["rays"] = static_cast<double>(scan.points.size());
}
BENCHMARK(BM_OccupancyLidarScan)->Args({20, 0})->Args({20, 1})->Args({10, 1})->Unit(benchmark::kMillisecond);

// The same scan into the dense grid (60 x 60 x 5 m window at 0.2 / 0.1 m).
void BM_DenseGridLidarScan(benchmark::State& state) {
  const LidarScan scan = MakeLidarScan();
  EsdfOptions eo;
  eo.resolution_m = static_cast<double>(state.range(0)) / 100.0;
  eo.dims = (Vec3(60, 60, 5) / eo.resolution_m).cast<int>();
  for (auto _ : state) {
    state.PauseTiming();
    EsdfMap map = *EsdfMap::Create(eo, Vec3(20, 20, 0));
    state.ResumeTiming();
    map.InsertScan(scan.origin, scan.points, 30.0);
    benchmark::DoNotOptimize(map.HasPendingChanges());
  }
  state.counters["rays"] = static_cast<double>(scan.points.size());
}
BENCHMARK(BM_DenseGridLidarScan)->Arg(20)->Arg(10)->Unit(benchmark::kMillisecond);

// The point map's per-scan update (eq. 5.1 weights, density limit, kd-tree
// rebuild) with the forest already mapped at 0.2 m.
void BM_PointMapLidarScan(benchmark::State& state) {
  const LidarScan scan = MakeLidarScan();
  PointMapOptions o;
  o.density_resolution_m = 0.2;
  PointMap map = *PointMap::Create(o);
  map.InsertScan(scan.origin, scan.forest.cloud);
  for (auto _ : state) benchmark::DoNotOptimize(map.InsertScan(scan.origin, scan.points));
  state.counters["map_points"] = static_cast<double>(map.size());
}
BENCHMARK(BM_PointMapLidarScan)->Unit(benchmark::kMillisecond);

BENCHMARK(BM_LocalMapDepthFrame)
    ->Args({0, 0})
    ->Args({20, 0})
    ->Args({10, 0})
    ->Args({10, 3})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

}  // namespace
}  // namespace aloft
