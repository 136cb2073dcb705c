#include "planners/map/point_map.h"

#include <cmath>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "planners/common/rng.h"

namespace aloft {
namespace {

// A wall x = 5, y in [-2, 2], z in [0, 2], sampled every 0.2 m, with a small
// deterministic jitter per scan (a real sensor never returns the same point).
std::vector<Point3f> Wall(int scan) {
  std::vector<Point3f> pts;
  const float jitter = 0.01f * static_cast<float>(scan % 3);
  for (int i = 0; i <= 20; ++i) {
    for (int j = 0; j <= 10; ++j) {
      pts.emplace_back(5.05f + jitter, -2.0f + 0.2f * static_cast<float>(i) + 0.05f, 0.2f * static_cast<float>(j) + 0.05f);
    }
  }
  return pts;
}

// A small box walking 1 m per scan along y at x = 3.
std::vector<Point3f> Walker(int scan) {
  std::vector<Point3f> pts;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      pts.emplace_back(3.05f + 0.2f * static_cast<float>(i), -6.0f + static_cast<float>(scan) + 0.2f * static_cast<float>(j) + 0.05f,
                       1.05f);
    }
  }
  return pts;
}

PointMap MakeMap() {
  PointMapOptions o;  // alpha 1, beta 3, lambda 0..10, initial 3
  auto map = PointMap::Create(o);
  EXPECT_TRUE(map.ok()) << map.status();
  return *std::move(map);
}

TEST(PointMapTest, StaticWallBecomesPermanentAndMovingObjectIsRemovedOnSchedule) {
  PointMap map = MakeMap();
  const Vec3 origin(0, 0, 1);
  const std::size_t wall_n = Wall(0).size(), walker_n = Walker(0).size();
  // Eq. 5.1 with alpha 1, beta 3, lambda 0..10, initial weight 3: a point
  // seen in every scan gains 2 per scan and is permanent after
  // ceil((10 - 3) / 2) = 4 further scans; a point never seen again loses 1
  // per scan and is removed after 3.
  const int kScansToPermanent = 4, kScansToRemoval = 3;
  for (int scan = 0; scan < 10; ++scan) {
    std::vector<Point3f> cloud = Wall(scan);
    const std::vector<Point3f> walker = Walker(scan);
    cloud.insert(cloud.end(), walker.begin(), walker.end());
    const PointMapUpdateStats stats = map.InsertScan(origin, cloud);
    // The walker's points added in scans scan-2..scan are alive.
    const std::size_t walkers_alive = walker_n * static_cast<std::size_t>(std::min(scan + 1, kScansToRemoval));
    EXPECT_EQ(map.size(), wall_n + walkers_alive) << "after scan " << scan;
    EXPECT_EQ(stats.removed, scan >= kScansToRemoval ? walker_n : 0u) << "scan " << scan;
    EXPECT_EQ(stats.became_permanent, scan == kScansToPermanent ? wall_n : 0u) << "scan " << scan;
    std::size_t permanent = 0;
    for (std::size_t i = 0; i < map.size(); ++i) permanent += map.permanent(i) ? 1 : 0;
    EXPECT_EQ(permanent, scan >= kScansToPermanent ? wall_n : 0u) << "scan " << scan;
  }
  // A permanent wall survives scans that no longer see it.
  for (int scan = 0; scan < 20; ++scan) map.InsertScan(origin, {});
  EXPECT_EQ(map.size(), wall_n);
}

TEST(PointMapTest, DensityLimitRejectsPointsInAnOccupiedVoxel) {
  PointMap map = MakeMap();
  const PointMapUpdateStats s = map.InsertScan(
      Vec3::Zero(), {Point3f(1.01f, 1.01f, 1.01f), Point3f(1.09f, 1.02f, 1.05f), Point3f(1.11f, 1.01f, 1.01f),
                     Point3f(std::nanf(""), 0.0f, 0.0f)});
  EXPECT_EQ(s.added, 2u);
  EXPECT_EQ(s.rejected_density, 1u);
  EXPECT_EQ(s.rejected_non_finite, 1u);
  EXPECT_EQ(map.size(), 2u);
}

TEST(PointMapTest, PointsOutOfRangeKeepTheirWeight) {
  PointMapOptions o;
  o.observe_range_m = 10.0;
  PointMap map = *PointMap::Create(o);
  map.InsertScan(Vec3::Zero(), {Point3f(5.0f, 0.0f, 0.0f)});
  ASSERT_EQ(map.size(), 1u);
  // The vehicle has moved 30 m away: scans there say nothing about the point.
  for (int i = 0; i < 10; ++i) map.InsertScan(Vec3(35, 0, 0), {Point3f(36.0f, 0.0f, 0.0f)});
  ASSERT_GE(map.size(), 1u);
  bool found = false;
  for (std::size_t i = 0; i < map.size(); ++i) {
    if ((map.points()[i] - Point3f(5.0f, 0.0f, 0.0f)).norm() < 1e-6f) {
      found = true;
      EXPECT_EQ(map.weight(i), o.initial_weight);
    }
  }
  EXPECT_TRUE(found);
}

TEST(PointMapTest, KdTreeMatchesLinearScanAfterUpdatesAndCrop) {
  PointMap map = MakeMap();
  Rng rng(9);
  for (int scan = 0; scan < 6; ++scan) {
    std::vector<Point3f> cloud;
    for (int i = 0; i < 3000; ++i) cloud.push_back(rng.UniformInBox({Vec3(-5, -5, 0), Vec3(5, 5, 3)}).cast<float>());
    map.InsertScan(Vec3(0, 0, 1), cloud);
  }
  EXPECT_GT(map.Crop({Vec3(-3, -3, 0), Vec3(3, 3, 3)}), 0u);
  for (const Point3f& p : map.points()) ASSERT_TRUE(Box({Vec3(-3, -3, 0), Vec3(3, 3, 3)}).Contains(p.cast<double>()));
  ASSERT_EQ(map.tree().size(), map.size());
  for (int q = 0; q < 300; ++q) {
    const Vec3 x = rng.UniformInBox({Vec3(-4, -4, -1), Vec3(4, 4, 4)});
    double best = std::numeric_limits<double>::infinity();
    for (const Point3f& p : map.points()) best = std::min(best, (p.cast<double>() - x).norm());
    EXPECT_NEAR(map.tree().NearestDistance(x), best, 1e-5);
  }
}

TEST(PointMapTest, RejectsBadOptions) {
  PointMapOptions o;
  o.beta = 0.5;  // below alpha: nothing could ever become permanent
  EXPECT_EQ(PointMap::Create(o).status().code(), absl::StatusCode::kInvalidArgument);
  o = PointMapOptions{};
  o.initial_weight = 11.0;
  EXPECT_EQ(PointMap::Create(o).status().code(), absl::StatusCode::kInvalidArgument);
  o = PointMapOptions{};
  o.density_resolution_m = std::nan("");
  EXPECT_EQ(PointMap::Create(o).status().code(), absl::StatusCode::kInvalidArgument);
  o = PointMapOptions{};
  o.delta_m = 0.0;
  EXPECT_EQ(PointMap::Create(o).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace aloft
