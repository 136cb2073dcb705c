#include "planners/map/esdf.h"

#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace aloft {
namespace {

EsdfMap MakeMap(const Index3& dims, UnknownAs unknown_as, const Index3& window_min = Index3::Zero(),
                double resolution_m = 0.1, double max_distance_m = 0.0, double max_inside_distance_m = 0.0) {
  EsdfOptions options;
  options.max_distance_m = max_distance_m;
  options.max_inside_distance_m = max_inside_distance_m;
  options.dims = dims;
  options.resolution_m = resolution_m;
  options.unknown_as = unknown_as;
  auto map = EsdfMap::Create(options, Vec3::Zero());
  EXPECT_TRUE(map.ok()) << map.status();
  map->SlideToIndex(window_min);
  return *std::move(map);
}

template <typename Fn>
void ForEachVoxel(const EsdfMap& map, Fn&& fn) {
  const Index3& n = map.dims();
  Index3 g;
  for (g.z() = map.window_min().z(); g.z() < map.window_min().z() + n.z(); ++g.z()) {
    for (g.y() = map.window_min().y(); g.y() < map.window_min().y() + n.y(); ++g.y()) {
      for (g.x() = map.window_min().x(); g.x() < map.window_min().x() + n.x(); ++g.x()) fn(g);
    }
  }
}

void RandomStates(EsdfMap& map, double occupied_fraction, double unknown_fraction, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  ForEachVoxel(map, [&](const Index3& g) {
    const double r = u(rng);
    map.SetState(g, r < occupied_fraction                      ? VoxelState::kOccupied
                    : r < occupied_fraction + unknown_fraction ? VoxelState::kUnknown
                                                               : VoxelState::kFree);
  });
}

// Brute force: the squared distance from every voxel to the nearest voxel of
// the other kind, over all pairs.
std::vector<std::int64_t> BruteForceSigned(const EsdfMap& map) {
  std::vector<Index3> voxels;
  ForEachVoxel(map, [&](const Index3& g) { voxels.push_back(g); });
  std::vector<std::int64_t> out;
  out.reserve(voxels.size());
  for (const Index3& g : voxels) {
    const bool obstacle = map.IsObstacle(g);
    std::int64_t best = std::numeric_limits<std::int64_t>::max();
    for (const Index3& h : voxels) {
      if (map.IsObstacle(h) == obstacle) continue;
      best = std::min<std::int64_t>(best, (g - h).cast<std::int64_t>().squaredNorm());
    }
    best = std::min<std::int64_t>(best, map.squared_cap_voxels(obstacle));
    out.push_back(obstacle ? -best : best);
  }
  return out;
}

std::vector<std::int64_t> Field(const EsdfMap& map) {
  std::vector<std::int64_t> out;
  ForEachVoxel(map, [&](const Index3& g) { out.push_back(map.SignedSquaredDistanceVoxels(g)); });
  return out;
}

// The same window and states in a fresh map, computed by the batch transform.
std::vector<std::int64_t> BatchReference(const EsdfMap& map) {
  EsdfMap fresh = MakeMap(map.dims(), map.options().unknown_as, map.window_min(), map.resolution_m(),
                          map.options().max_distance_m, map.options().max_inside_distance_m);
  ForEachVoxel(map, [&](const Index3& g) { fresh.SetState(g, map.State(g)); });
  fresh.Rebuild();
  return Field(fresh);
}

TEST(EsdfTest, BatchTransformEqualsBruteForceOnRandomGrids) {
  std::mt19937 rng(7);
  const std::vector<Index3> shapes = {{13, 9, 7}, {1, 20, 5}, {16, 16, 16}, {30, 1, 1}, {5, 6, 1}, {2, 2, 2}};
  int checked = 0;
  for (const Index3& dims : shapes) {
    for (const UnknownAs unknown_as : {UnknownAs::kFree, UnknownAs::kOccupied}) {
      for (const double density : {0.002, 0.05, 0.3, 0.9}) {
        // Untruncated; truncated at 0.35 m = 3.5 voxels; and with a shallower
        // cap of 0.2 m inside obstacles.
        const double max_distance_m = checked % 3 ? 0.35 : 0.0;
        const double max_inside_distance_m = checked % 3 == 2 ? 0.2 : 0.0;
        EsdfMap map = MakeMap(dims, unknown_as, Index3(-3, 5, 2), 0.1, max_distance_m, max_inside_distance_m);
        RandomStates(map, density, 0.1, rng);
        map.Rebuild();
        ASSERT_EQ(Field(map), BruteForceSigned(map))
            << "dims " << dims.transpose() << " density " << density << " unknown_as "
            << static_cast<int>(unknown_as);
        double max_m = -std::numeric_limits<double>::infinity();
        ForEachVoxel(map, [&](const Index3& g) { max_m = std::max(max_m, map.DistanceAt(g)); });
        EXPECT_EQ(map.MaxDistance(), max_m);
        // The squared threshold is the metres test without square roots.
        for (const double d : {-0.5, -0.15, 0.0, 0.05, 0.1, 0.17, 0.3, 0.35, 0.36, 0.5, 5.0}) {
          const std::int32_t threshold = map.SquaredThreshold(d);
          ForEachVoxel(map, [&](const Index3& g) {
            ASSERT_EQ(map.DistanceAt(g) >= d, map.SignedSquaredDistanceVoxels(g) >= threshold)
                << "d " << d << " at " << g.transpose();
          });
        }
        ++checked;
      }
    }
  }
  EXPECT_EQ(checked, 48);
}

TEST(EsdfTest, EmptyAndFullWindowsReportNoSite) {
  EsdfMap empty = MakeMap({8, 8, 8}, UnknownAs::kFree);
  empty.Rebuild();
  EXPECT_EQ(empty.SignedSquaredDistanceVoxels({3, 3, 3}), EsdfMap::kNoSite);
  EXPECT_NEAR(empty.DistanceAt({3, 3, 3}), std::sqrt(3.0 * 64) * 0.1, 1e-12);  // capped at the diagonal
  EsdfMap full = MakeMap({8, 8, 8}, UnknownAs::kOccupied);
  full.Rebuild();
  EXPECT_EQ(full.SignedSquaredDistanceVoxels({3, 3, 3}), -EsdfMap::kNoSite);
  EXPECT_LT(full.DistanceAt({3, 3, 3}), 0.0);
}

TEST(EsdfTest, IncrementalUpdateEqualsBatchAfterRandomFlips) {
  std::mt19937 rng(11);
  struct Case {
    UnknownAs unknown_as;
    double max_distance_m, max_inside_distance_m;
  };
  for (const Case& c : {Case{UnknownAs::kFree, 0.0, 0.0}, Case{UnknownAs::kOccupied, 0.0, 0.0},
                        Case{UnknownAs::kFree, 0.45, 0.0}, Case{UnknownAs::kOccupied, 0.45, 0.25}}) {
    EsdfMap map = MakeMap({24, 20, 12}, c.unknown_as, Index3(4, -7, 0), 0.1, c.max_distance_m, c.max_inside_distance_m);
    RandomStates(map, 0.02, 0.2, rng);
    map.Update();  // first update is a full build
    std::uniform_int_distribution<int> ix(0, 23), iy(0, 19), iz(0, 11), kind(0, 2), count(1, 40);
    for (int round = 0; round < 60; ++round) {
      const int flips = count(rng);
      for (int f = 0; f < flips; ++f) {
        const Index3 g = map.window_min() + Index3(ix(rng), iy(rng), iz(rng));
        map.SetState(g, static_cast<VoxelState>(kind(rng)));
      }
      const EsdfUpdateStats stats = map.Update();
      ASSERT_EQ(Field(map), BatchReference(map)) << "round " << round;
      EXPECT_FALSE(map.HasPendingChanges());
      EXPECT_LE(stats.changed_voxels, static_cast<std::size_t>(flips));
    }
  }
}

TEST(EsdfTest, IncrementalUpdateTouchesOnlyAffectedLines) {
  EsdfMap map = MakeMap({40, 40, 20}, UnknownAs::kFree);
  // A wall at x = 20 keeps distant voxels' nearest obstacles elsewhere.
  ForEachVoxel(map, [&](const Index3& g) {
    map.SetState(g, g.x() == 20 || g.x() == 5 ? VoxelState::kOccupied : VoxelState::kFree);
  });
  const EsdfUpdateStats full = map.Rebuild();
  EXPECT_EQ(full.lines_recomputed, 40u * 20 + 40u * 20 + 40u * 40);
  map.SetState({12, 12, 10}, VoxelState::kOccupied);
  const EsdfUpdateStats one = map.Update();
  EXPECT_EQ(one.changed_voxels, 1u);
  EXPECT_LT(one.lines_recomputed, full.lines_recomputed / 4);
  EXPECT_GT(one.distances_changed, 0u);
  EXPECT_EQ(Field(map), BatchReference(map));
  // Setting a voxel to the state it has changes nothing.
  map.SetState({12, 12, 10}, VoxelState::kOccupied);
  EXPECT_EQ(map.Update().lines_recomputed, 0u);
}

TEST(EsdfTest, SlidingWindowKeepsOverlapAndEqualsBatch) {
  std::mt19937 rng(5);
  EsdfMap map = MakeMap({20, 16, 10}, UnknownAs::kOccupied, Index3(0, 0, 0), 0.1, 0.5, 0.2);
  RandomStates(map, 0.03, 0.0, rng);
  map.Update();
  std::uniform_int_distribution<int> shift(-6, 6), ix(0, 19), iy(0, 15), iz(0, 9);
  for (int step = 0; step < 40; ++step) {
    // Remember the states of the voxels that stay.
    const Index3 old_min = map.window_min();
    std::vector<std::pair<Index3, VoxelState>> before;
    ForEachVoxel(map, [&](const Index3& g) { before.emplace_back(g, map.State(g)); });
    const Index3 d(shift(rng), shift(rng), step % 5 == 0 ? shift(rng) : 0);
    map.SlideToIndex(old_min + d);
    for (const auto& [g, s] : before) {
      if (map.InWindow(g)) {
        ASSERT_EQ(map.State(g), s);
      }
    }
    ForEachVoxel(map, [&](const Index3& g) {
      const bool was_inside = ((g - old_min).array() >= 0).all() && ((g - old_min).array() < map.dims().array()).all();
      if (!was_inside) {
        ASSERT_EQ(map.State(g), VoxelState::kUnknown);
      }
    });
    for (int f = 0; f < 10; ++f) {
      map.SetState(map.window_min() + Index3(ix(rng), iy(rng), iz(rng)),
                   f % 2 ? VoxelState::kFree : VoxelState::kOccupied);
    }
    map.Update();
    ASSERT_EQ(Field(map), BatchReference(map)) << "step " << step;
  }
  // A jump farther than the window forgets everything.
  map.SlideToIndex(map.window_min() + Index3(100, 0, 0));
  ForEachVoxel(map, [&](const Index3& g) { ASSERT_EQ(map.State(g), VoxelState::kUnknown); });
  map.Update();
  EXPECT_EQ(Field(map), BatchReference(map));
}

TEST(EsdfTest, TrilinearQueryInterpolatesCentresAndGradientMatchesFiniteDifferences) {
  EsdfMap map = MakeMap({30, 30, 30}, UnknownAs::kFree, Index3::Zero(), 0.2);
  map.SetState({15, 15, 15}, VoxelState::kOccupied);
  map.SetState({8, 20, 12}, VoxelState::kOccupied);
  map.Rebuild();
  // At a centre the interpolant is the voxel's value.
  const auto at_centre = map.Query(map.CenterOf({18, 15, 15}));
  ASSERT_TRUE(at_centre.has_value());
  EXPECT_NEAR(at_centre->distance_m, 3 * 0.2, 1e-12);
  EXPECT_NEAR(at_centre->gradient.x(), 1.0, 0.05);  // away from the obstacle at +x
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(1.0, 5.0);
  for (int i = 0; i < 200; ++i) {
    const Vec3 p(u(rng), u(rng), u(rng));
    const auto s = map.Query(p);
    ASSERT_TRUE(s.has_value());
    // Central differences that stay inside one interpolation cell are exact
    // for a multilinear function; use a small step and skip cell faces.
    const double h = 1e-6;
    for (int a = 0; a < 3; ++a) {
      const double cell = (p[a] / 0.2 - 0.5) - std::floor(p[a] / 0.2 - 0.5);
      if (cell < 1e-4 || cell > 1 - 1e-4) continue;
      Vec3 e = Vec3::Zero();
      e[a] = h;
      const double fd = (map.Query(p + e)->distance_m - map.Query(p - e)->distance_m) / (2 * h);
      EXPECT_NEAR(s->gradient[a], fd, 1e-6) << "axis " << a << " at " << p.transpose();
    }
  }
  EXPECT_FALSE(map.Query(Vec3(-0.01, 1, 1)).has_value());
  EXPECT_FALSE(map.Query(Vec3(1, 1, 6.01)).has_value());
  EXPECT_FALSE(map.Query(Vec3(1, std::nan(""), 1)).has_value());
  // Between the last centre and the face the value is clamped.
  const auto edge = map.Query(Vec3(0.01, 3.0, 3.0));
  ASSERT_TRUE(edge.has_value());
  EXPECT_EQ(edge->gradient.x(), 0.0);
}

TEST(EsdfTest, ScanInsertionRayCastsHitsAndMisses) {
  EsdfMap map = MakeMap({60, 40, 20}, UnknownAs::kOccupied, Index3::Zero(), 0.1);
  const Vec3 origin(0.55, 2.05, 1.05);
  // A wall at x = 4 m in front of the sensor.
  std::vector<Point3f> wall;
  for (double y = 1.0; y <= 3.0; y += 0.05) {
    for (double z = 0.5; z <= 1.5; z += 0.05) wall.emplace_back(4.02f, static_cast<float>(y), static_cast<float>(z));
  }
  EXPECT_EQ(map.InsertScan(origin, wall, 10.0), 0u);
  EXPECT_EQ(map.State(map.IndexOf(Vec3(4.02, 2.0, 1.0))), VoxelState::kOccupied);
  EXPECT_EQ(map.State(map.IndexOf(Vec3(2.0, 2.05, 1.05))), VoxelState::kFree);   // on the rays
  EXPECT_EQ(map.State(map.IndexOf(Vec3(5.0, 2.0, 1.0))), VoxelState::kUnknown);  // behind the wall
  EXPECT_EQ(map.State(map.IndexOf(Vec3(2.0, 0.2, 1.0))), VoxelState::kUnknown);  // never seen
  map.Update();
  EXPECT_EQ(map.Query(Vec3(2.0, 2.05, 1.05))->distance_m > 0.0, true);

  // A phantom point seen once is cleared by rays through it: with OctoMap's
  // model a hit (+0.847) needs three misses (-0.405 each) to fall below 0.
  const Point3f phantom(2.03f, 0.52f, 1.03f);  // in a voxel no ray crossed yet
  map.InsertScan(origin, {phantom}, 10.0);
  const Index3 g = map.IndexOf(phantom.cast<double>());
  ASSERT_EQ(map.State(g), VoxelState::kOccupied);
  const Point3f behind = (origin + 2.0 * (phantom.cast<double>() - origin)).cast<float>();
  for (int k = 1; k <= 3; ++k) {
    map.InsertScan(origin, {behind}, 10.0);
    EXPECT_EQ(map.State(g), k < 3 ? VoxelState::kOccupied : VoxelState::kFree) << "after " << k << " misses";
  }
  // Beyond the range: a ray of max length, no hit.
  const Point3f far(5.5f, 2.0f, 1.0f);
  map.InsertScan(origin, {far}, 2.0);
  EXPECT_NE(map.State(map.IndexOf(far.cast<double>())), VoxelState::kOccupied);
  EXPECT_EQ(map.State(map.IndexOf(Vec3(2.4, 2.04, 1.05))), VoxelState::kFree);
  // Non-finite points are skipped and counted.
  EXPECT_EQ(map.InsertScan(origin, {Point3f(std::nanf(""), 0, 0), far}, 10.0), 1u);
  // The incremental field after all this still equals the batch one.
  map.Update();
  EXPECT_EQ(Field(map), BatchReference(map));
}

TEST(EsdfTest, ClearanceLowerBoundIsBelowTheBruteForceDistanceToObstacleCubesAndClose) {
  // Random sparse obstacles; at random points anywhere in the window the
  // bound never exceeds the distance to the nearest obstacle voxel's cube
  // (brute force over every obstacle), and stays within two voxel
  // diagonals of it.
  std::mt19937 rng(7);
  EsdfMap map = MakeMap(Index3(14, 12, 10), UnknownAs::kFree, Index3(3, -2, 1), 0.1);
  RandomStates(map, 0.03, 0.0, rng);
  map.Rebuild();
  std::vector<Box> cubes;
  ForEachVoxel(map, [&](const Index3& g) {
    if (!map.IsObstacle(g)) return;
    const Vec3 c = map.CenterOf(g);
    cubes.push_back({c - Vec3::Constant(0.05), c + Vec3::Constant(0.05)});
  });
  ASSERT_GT(cubes.size(), 10u);
  const Box window = map.WindowBounds();
  std::uniform_real_distribution<double> u(0.0, 1.0);
  double worst_gap = 0.0;
  for (int k = 0; k < 3000; ++k) {
    const Vec3 p = window.min_m + (window.max_m - window.min_m).cwiseProduct(Vec3(u(rng), u(rng), u(rng)));
    double exact = std::numeric_limits<double>::infinity();
    for (const Box& b : cubes) exact = std::min(exact, (p.cwiseMax(b.min_m).cwiseMin(b.max_m) - p).norm());
    const double bound = map.ClearanceLowerBound(p);
    ASSERT_LE(bound, exact + 1e-12) << p.transpose();
    worst_gap = std::max(worst_gap, exact - bound);
  }
  EXPECT_LE(worst_gap, 2 * std::sqrt(3.0) * 0.1);
  // Outside the window nothing is known.
  EXPECT_EQ(map.ClearanceLowerBound(window.max_m + Vec3::Constant(0.01)), -std::numeric_limits<double>::infinity());
}

TEST(EsdfTest, RejectsBadOptions) {
  EsdfOptions options;
  options.resolution_m = 0.0;
  EXPECT_EQ(EsdfMap::Create(options, Vec3::Zero()).status().code(), absl::StatusCode::kInvalidArgument);
  options.resolution_m = std::nan("");
  EXPECT_EQ(EsdfMap::Create(options, Vec3::Zero()).status().code(), absl::StatusCode::kInvalidArgument);
  options.resolution_m = 0.1;
  options.dims = Index3(10, 0, 10);
  EXPECT_EQ(EsdfMap::Create(options, Vec3::Zero()).status().code(), absl::StatusCode::kInvalidArgument);
  options.dims = Index3(10, 10, 10);
  EXPECT_EQ(EsdfMap::Create(options, Vec3(0, std::nan(""), 0)).status().code(), absl::StatusCode::kInvalidArgument);
  options.max_distance_m = -1.0;
  EXPECT_EQ(EsdfMap::Create(options, Vec3::Zero()).status().code(), absl::StatusCode::kInvalidArgument);
  options.max_distance_m = 0.0;
  options.occupancy.hit_log_odds = -1.0f;
  EXPECT_EQ(EsdfMap::Create(options, Vec3::Zero()).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace aloft
