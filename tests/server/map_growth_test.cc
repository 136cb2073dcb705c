// A long mission's maps: scans of the same surfaces, streamed through the
// commit path that UploadPointCloud and Navigate share (AdmitPoints,
// CommitPoints), must reach a steady state in memory and in time per scan.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <vector>

#include <gtest/gtest.h>

#include "planners/common/rng.h"
#include "planners/map/forest.h"
#include "server/session.h"

namespace aloft::server {
namespace {

std::size_t MapBytes(const SessionMaps& maps) {
  return maps.raw.MemoryBytes() + maps.point_map->MemoryBytes() + maps.occupancy->MemoryBytes() +
         maps.esdf->MemoryBytes();
}

double Median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// 10 000 scans of 200 points each from a vehicle circling a 12 m x 12 m
// forest at 1 m/s, 10 scans a second (17 minutes of flight, 2 million
// points): each scan samples the pillar surfaces within 6 m of the vehicle,
// with 1 cm of range noise. Memory and time per scan are compared between
// the second and the last thousand scans.
TEST(MapGrowthTest, TenThousandScansAtConstantDensityKeepMemoryAndTimeFlat) {
  SessionParams params;
  params.bounds = {Vec3(0, 0, 0), Vec3(12, 12, 3)};
  params.resolution_m = 0.2;
  params.layers = {Layer::kRawPoints, Layer::kPointCloud, Layer::kOccupancy, Layer::kEsdf};
  auto made = MakeSessionMaps(params);
  ASSERT_TRUE(made.ok()) << made.status();
  SessionMaps maps = *std::move(made);

  ForestOptions fo;
  fo.bounds = params.bounds;
  fo.pillar_count = 12;
  fo.max_width_m = 0.8;
  fo.surface_spacing_m = 0.02;  // the surfaces the sensor samples from
  fo.keep_clear_path_m = {Vec3(6, 2, 1.5), Vec3(10, 6, 1.5), Vec3(6, 10, 1.5), Vec3(2, 6, 1.5), Vec3(6, 2, 1.5)};
  fo.keep_clear_m = 0.8;
  Rng rng(21);
  const Forest forest = GenerateForest(fo, rng);
  ASSERT_GT(forest.cloud.size(), 10000u);

  constexpr int kScans = 10000;
  constexpr int kWindow = 1000;
  constexpr int kPointsPerScan = 200;
  std::vector<double> scan_s;
  std::vector<std::size_t> bytes, raw_points;
  std::vector<Point3f> scan;
  std::vector<std::uint32_t> visible;
  for (int k = 0; k < kScans; ++k) {
    const double angle = 0.1 * k / 4.0;  // 1 m/s on a 4 m circle, 10 Hz
    const Vec3 origin(6 + 4 * std::cos(angle), 6 + 4 * std::sin(angle), 1.5);
    visible.clear();
    for (std::size_t i = 0; i < forest.cloud.size(); ++i) {
      if ((forest.cloud[i].cast<double>() - origin).squaredNorm() < 36.0) visible.push_back(static_cast<std::uint32_t>(i));
    }
    ASSERT_FALSE(visible.empty());
    scan.clear();
    for (int j = 0; j < kPointsPerScan; ++j) {
      const Vec3 p = forest.cloud[visible[static_cast<std::size_t>(
                                     rng.UniformInt(0, static_cast<std::int64_t>(visible.size()) - 1))]]
                         .cast<double>();
      const Vec3 ray = p - origin;
      scan.push_back((p + ray.normalized() * 0.01 * rng.Normal()).cast<float>());
    }
    PointBatch batch;
    batch.points = &scan;
    batch.sensor_origin_m = origin;
    const auto t0 = std::chrono::steady_clock::now();
    CommitPoints(params, batch, AdmitPoints(maps, batch), maps);
    scan_s.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    if ((k + 1) % kWindow == 0) {
      bytes.push_back(MapBytes(maps));
      raw_points.push_back(maps.raw.size());
    }
  }
  std::vector<double> window_median_ms;
  for (int w = 0; w < kScans / kWindow; ++w) {
    window_median_ms.push_back(
        1e3 * Median(std::vector<double>(scan_s.begin() + w * kWindow, scan_s.begin() + (w + 1) * kWindow)));
    std::printf("scans %5d-%5d: median %.3f ms/scan, maps %.2f MB, raw %zu points, merge offset %.4f m\n",
                w * kWindow + 1, (w + 1) * kWindow, window_median_ms.back(), static_cast<double>(bytes[static_cast<std::size_t>(w)]) / 1e6, raw_points[static_cast<std::size_t>(w)],
                maps.raw.max_offset_m());
  }
  // 2 million points came in; the raw layer keeps a small share of them,
  // more than raw_point_spacing_m apart, and has all but stopped growing
  // (a random packing closing its last gaps).
  const std::size_t received = static_cast<std::size_t>(kScans) * kPointsPerScan;
  EXPECT_LT(raw_points.back(), received / 50);
  EXPECT_LT(raw_points.back() - raw_points[raw_points.size() - 2], raw_points.back() / 100);
  EXPECT_LE(bytes.back(), bytes[1] + bytes[1] / 10) << "maps grow under repeated scans";
  // Time per scan: the last thousand no slower than the second (a 1.5x
  // allowance for a shared machine); a layer that rebuilt its index over
  // everything it holds would take several times longer by then.
  EXPECT_LE(window_median_ms.back(), 1.5 * window_median_ms[1]);
  EXPECT_LE(maps.raw.max_offset_m(), RawPointSpacing(params));
}

}  // namespace
}  // namespace aloft::server
