#include "planners/search/fast_marching.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include <gtest/gtest.h>

#include "tests/planners/forest_scene.h"

namespace aloft {
namespace {

EsdfMap EmptyMap(const Index3& dims, double res) {
  return testing::GridScene(dims, res, [](const Index3&) { return false; });
}

// A 20 x 10 x 4 m forest at 0.2 m (the forest-btraj pillars, fewer of them).
EsdfMap ForestMap(std::uint64_t seed, int pillars = 60) {
  return testing::MakeForestScene(Vec3(20, 10, 4), pillars, 1.0, seed).esdf;
}

GridSearchOptions Uniform(double speed_mps) {
  GridSearchOptions o;
  o.max_speed_mps = speed_mps;
  o.speed_of_clearance = [speed_mps](double) { return speed_mps; };
  o.use_heuristic = false;
  o.keep_arrival_field = true;
  return o;
}

// Largest relative error of the arrival times against |x - s| / v over the
// accepted voxels at least min_distance_m from the source.
double MaxRelativeError(const EsdfMap& map, const GridSearchResult& r, const Vec3& source, double v,
                        double min_distance_m) {
  double worst = 0.0;
  const Index3 n = map.dims();
  for (std::size_t i = 0; i < r.arrival_s.size(); ++i) {
    if (!r.accepted(i)) continue;
    const Index3 l(static_cast<int>(i % n.x()), static_cast<int>((i / n.x()) % n.y()),
                   static_cast<int>(i / (static_cast<std::size_t>(n.x()) * n.y())));
    const double d = (map.CenterOf(map.window_min() + l) - source).norm();
    if (d < min_distance_m) continue;
    worst = std::max(worst, std::abs(r.arrival_s[i] - d / v) / (d / v));
  }
  return worst;
}

TEST(FastMarchingTest, ArrivalTimesMatchTheAnalyticSolutionOnAUniformField) {
  // A point source in a uniform field: T(x) = |x - s| / v. First-order
  // fast marching overestimates off the axes (most on the diagonals near
  // the source); at a fixed distance the error shrinks with h.
  double previous = 1.0;
  for (const int cells : {21, 41}) {
    const double res = 2.0 / cells;
    EsdfMap map = EmptyMap(Index3(cells, cells, cells), res);
    const Vec3 source = map.CenterOf(Index3(cells / 2, cells / 2, cells / 2));
    const Vec3 corner = map.CenterOf(Index3(0, 0, 0));
    auto r = FastMarch(map, source, corner, Uniform(1.5));
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->status, GridSearchStatus::kReached);
    // Along an axis the scheme is exact.
    const Index3 on_axis(cells - 1, cells / 2, cells / 2);
    const std::size_t i = static_cast<std::size_t>(on_axis.x()) +
                          static_cast<std::size_t>(cells) * (on_axis.y() + static_cast<std::size_t>(cells) * on_axis.z());
    ASSERT_TRUE(r->accepted(i));
    EXPECT_NEAR(r->arrival_s[i], (cells - 1 - cells / 2) * res / 1.5, 1e-9);
    const double error = MaxRelativeError(map, *r, source, 1.5, 0.8);
    EXPECT_LT(error, 0.15) << cells;
    EXPECT_LT(error, previous) << cells;
    previous = error;
  }
}

TEST(FastMarchingTest, PathIsFaceConnectedAndMonotoneInArrivalTime) {
  EsdfMap map = ForestMap(3);
  GridSearchOptions o;
  o.robot_radius_m = 0.2;
  auto r = FastMarch(map, Vec3(1, 5, 1.5), Vec3(19, 5, 1.5), o);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->status, GridSearchStatus::kReached);
  ASSERT_GE(r->path.size(), 2u);
  EXPECT_EQ(r->path.front().voxel, map.IndexOf(Vec3(1, 5, 1.5)));
  EXPECT_EQ(r->path.back().voxel, map.IndexOf(Vec3(19, 5, 1.5)));
  EXPECT_EQ(r->path.front().arrival_s, 0.0);
  const double margin = std::sqrt(3.0) * 0.2;
  for (std::size_t k = 0; k < r->path.size(); ++k) {
    EXPECT_GE(map.DistanceAt(r->path[k].voxel), 0.2 + margin) << k;
    if (k == 0) continue;
    EXPECT_EQ((r->path[k].voxel - r->path[k - 1].voxel).cwiseAbs().sum(), 1) << k;
    EXPECT_GT(r->path[k].arrival_s, r->path[k - 1].arrival_s) << k;
  }
}

// The coarse-to-fine wave: the same guarantees as the full-resolution path
// (face-connected traversable voxels from the start's to the goal's, no
// voxel twice, arrival times increasing) for several block sizes, with far
// fewer cells accepted than the full-resolution wave.
TEST(FastMarchingTest, CoarseWaveGivesAValidPathForFewerCells) {
  EsdfMap map = ForestMap(3);
  const Vec3 start(1, 5, 1.5), goal(19, 5, 1.5);
  GridSearchOptions fine;
  fine.robot_radius_m = 0.2;
  auto reference = FastMarch(map, start, goal, fine);
  ASSERT_TRUE(reference.ok() && reference->status == GridSearchStatus::kReached);
  const double margin = std::sqrt(3.0) * 0.2;
  for (const int c : {2, 3, 4}) {
    GridSearchOptions o = fine;
    o.coarsening = c;
    auto r = FastMarch(map, start, goal, o);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->status, GridSearchStatus::kReached) << "coarsening " << c;
    EXPECT_GT(r->coarse_expanded, 0u);
    EXPECT_GT(r->coarsening, 1) << "the blocks found the way";
    EXPECT_LT(r->expanded, reference->expanded / 3) << "coarsening " << c;
    ASSERT_GE(r->path.size(), 2u);
    EXPECT_EQ(r->path.front().voxel, map.IndexOf(start));
    EXPECT_EQ(r->path.back().voxel, map.IndexOf(goal));
    std::vector<Index3> seen;
    for (std::size_t k = 0; k < r->path.size(); ++k) {
      EXPECT_GE(map.DistanceAt(r->path[k].voxel), 0.2 + margin) << "coarsening " << c << " node " << k;
      EXPECT_EQ(std::count(seen.begin(), seen.end(), r->path[k].voxel), 0) << "voxel twice at " << k;
      seen.push_back(r->path[k].voxel);
      if (k == 0) continue;
      EXPECT_EQ((r->path[k].voxel - r->path[k - 1].voxel).cwiseAbs().sum(), 1) << k;
      EXPECT_GT(r->path[k].arrival_s, r->path[k - 1].arrival_s) << k;
    }
  }
}

// A wall with a one-voxel gap off every block's axis lines: the blocks find
// no way (4, then 2 voxels), the full-resolution wave does.
TEST(FastMarchingTest, CoarseWaveFallsBackWhereBlocksCloseAGap) {
  // A wall at x = 20 across y and z, open only at y = 8 (the blocks' lines
  // run at y = 4k + 2 and 2k + 1).
  EsdfMap map = testing::GridScene(Index3(40, 20, 10), 0.2, [](const Index3& g) { return g.x() == 20 && g.y() != 8; });
  GridSearchOptions o;
  o.margin_m = 0.0;  // the gap's centre voxels have clearance 0.2 m (one voxel)
  o.robot_radius_m = 0.0;
  o.coarsening = 4;
  const Vec3 start(1.0, 1.9, 1.0), goal(7.0, 1.9, 1.0);
  auto r = FastMarch(map, start, goal, o);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->status, GridSearchStatus::kReached);
  EXPECT_GT(r->coarse_expanded, 0u);
  EXPECT_GT(r->expanded, r->coarse_expanded);  // the full-resolution wave ran too
  EXPECT_EQ(r->coarsening, 1);
  bool crossed = false;
  for (const GridPathNode& n : r->path) {
    EXPECT_GE(map.DistanceAt(n.voxel), 0.0);
    crossed = crossed || n.voxel.x() == 20;
  }
  EXPECT_TRUE(crossed);
  o.coarsening = 0;
  EXPECT_EQ(FastMarch(map, start, goal, o).status().code(), absl::StatusCode::kInvalidArgument);
}

// Search bounds: a wall from the floor to z = 1.2 m across the whole
// width; over it is the only way. Bounds that end below its top leave no
// way at every block size; bounds above it keep every path voxel's centre
// inside. An end outside the bounds is OUT_OF_RANGE.
TEST(FastMarchingTest, BoundsCloseTheWayOverAWall) {
  EsdfMap map = testing::GridScene(Index3(40, 20, 20), 0.2, [](const Index3& g) { return g.x() == 20 && g.z() <= 6; });
  const Vec3 start(1.0, 2.0, 0.5), goal(7.0, 2.0, 0.5);
  for (const int c : {1, 4}) {
    GridSearchOptions o;
    o.robot_radius_m = 0.2;
    o.coarsening = c;
    auto free_way = FastMarch(map, start, goal, o);
    ASSERT_TRUE(free_way.ok()) << free_way.status();
    ASSERT_EQ(free_way->status, GridSearchStatus::kReached);
    o.bounds = Box{Vec3(0, 0, 0), Vec3(8, 4, 1.5)};
    auto low = FastMarch(map, start, goal, o);
    ASSERT_TRUE(low.ok()) << low.status();
    EXPECT_EQ(low->status, GridSearchStatus::kUnreachable) << "coarsening " << c;
    o.bounds = Box{Vec3(0, 0, 0), Vec3(8, 4, 2.5)};
    auto high = FastMarch(map, start, goal, o);
    ASSERT_TRUE(high.ok()) << high.status();
    ASSERT_EQ(high->status, GridSearchStatus::kReached) << "coarsening " << c;
    for (const GridPathNode& n : high->path) EXPECT_TRUE(o.bounds->Contains(n.position_m)) << n.position_m.transpose();
    o.bounds = Box{Vec3(0, 0, 1.0), Vec3(8, 4, 2.5)};
    EXPECT_EQ(FastMarch(map, start, goal, o).status().code(), absl::StatusCode::kOutOfRange);
  }
}

TEST(FastMarchingTest, HeuristicExpandsLessAndAgreesWithThePlainWave) {
  EsdfMap map = ForestMap(5);
  GridSearchOptions plain;
  plain.use_heuristic = false;
  plain.keep_arrival_field = true;
  GridSearchOptions driven;
  driven.use_heuristic = true;
  driven.keep_arrival_field = true;
  const Vec3 start(1, 5, 1.5), goal(19, 5, 1.5);
  auto a = FastMarch(map, start, goal, plain);
  auto b = FastMarch(map, start, goal, driven);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(a->status, GridSearchStatus::kReached);
  ASSERT_EQ(b->status, GridSearchStatus::kReached);
  EXPECT_LT(b->expanded, a->expanded);
  // The driven wave accepts voxels in order of T + h instead of T, so a
  // voxel can be accepted before a face neighbour with a slightly smaller
  // time and miss it in its upwind update; the difference then propagates
  // downstream. No positive heuristic avoids this (the time difference
  // between face neighbours has no lower bound), so the driven times are
  // close to the exact wave's, never earlier, not equal.
  std::size_t compared = 0, exact = 0;
  double worst = 0.0;
  for (std::size_t i = 0; i < b->arrival_s.size(); ++i) {
    if (!b->accepted(i)) continue;
    ASSERT_TRUE(a->accepted(i)) << i;
    const double rel = std::abs(a->arrival_s[i] - b->arrival_s[i]) / std::max(1.0, a->arrival_s[i]);
    worst = std::max(worst, rel);
    exact += rel < 1e-12 ? 1 : 0;
    ++compared;
    EXPECT_GE(b->arrival_s[i], a->arrival_s[i] - 1e-9);  // never earlier than the exact wave
  }
  EXPECT_GT(compared, 1000u);
  EXPECT_LT(worst, 0.05);
  EXPECT_NEAR(a->path.back().arrival_s, b->path.back().arrival_s, 0.005 * a->path.back().arrival_s);
  std::printf("heuristic wave: %zu of %zu voxels exact, worst relative difference %.4f, goal %.4f vs %.4f s\n", exact,
              compared, worst, b->path.back().arrival_s, a->path.back().arrival_s);
}

TEST(FastMarchingTest, WeightedHeuristicTradesOptimalityForExpansions) {
  EsdfMap map = ForestMap(5);
  GridSearchOptions exact;
  GridSearchOptions weighted;
  weighted.heuristic_weight = 10.0;
  const Vec3 start(1, 5, 1.5), goal(19, 5, 1.5);
  auto a = FastMarch(map, start, goal, exact);
  auto b = FastMarch(map, start, goal, weighted);
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(b->status, GridSearchStatus::kReached);
  EXPECT_LT(b->expanded, a->expanded / 3);
  EXPECT_GE(b->path.back().arrival_s, a->path.back().arrival_s - 1e-9);
  EXPECT_LE(b->path.back().arrival_s, 10.0 * a->path.back().arrival_s);
  for (std::size_t k = 1; k < b->path.size(); ++k) EXPECT_GT(b->path[k].arrival_s, b->path[k - 1].arrival_s);
  std::printf("weight 10: %zu vs %zu voxels, arrival %.2f vs %.2f s\n", b->expanded, a->expanded,
              b->path.back().arrival_s, a->path.back().arrival_s);
  weighted.heuristic_weight = 0.5;
  EXPECT_EQ(FastMarch(map, start, goal, weighted).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(FastMarchingTest, AStarBaselineFindsAValidPath) {
  EsdfMap map = ForestMap(3);
  GridSearchOptions o;
  o.robot_radius_m = 0.2;
  auto r = AStar(map, Vec3(1, 5, 1.5), Vec3(19, 5, 1.5), o);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->status, GridSearchStatus::kReached);
  for (std::size_t k = 1; k < r->path.size(); ++k) {
    EXPECT_LE((r->path[k].voxel - r->path[k - 1].voxel).cwiseAbs().maxCoeff(), 1);
    EXPECT_GT(r->path[k].arrival_s, r->path[k - 1].arrival_s);
    EXPECT_GE(map.DistanceAt(r->path[k].voxel), 0.2 + std::sqrt(3.0) * 0.2);
  }
  // On a uniform field A* finds the shortest 26-neighbour path, whose length
  // is known in closed form; fast marching's time is nearer the straight line.
  EsdfMap empty = EmptyMap(Index3(40, 20, 10), 0.2);
  const Vec3 s(0.5, 0.5, 0.5), g(7.3, 3.1, 1.5);
  auto astar = AStar(empty, s, g, Uniform(1.0));
  auto fmm = FastMarch(empty, s, g, Uniform(1.0));
  ASSERT_TRUE(astar.ok() && fmm.ok());
  const double straight = (empty.CenterOf(empty.IndexOf(g)) - empty.CenterOf(empty.IndexOf(s))).norm();
  Eigen::Vector3d d = (empty.IndexOf(g) - empty.IndexOf(s)).cast<double>().cwiseAbs();
  std::sort(d.data(), d.data() + 3);  // c <= b <= a
  const double grid_shortest =
      0.2 * (d[0] * std::sqrt(3.0) + (d[1] - d[0]) * std::sqrt(2.0) + (d[2] - d[1]));
  EXPECT_NEAR(astar->path.back().arrival_s, grid_shortest, 1e-9);
  EXPECT_LE(std::abs(fmm->path.back().arrival_s - straight), 0.06 * straight);
}

TEST(FastMarchingTest, BadEndpointsAndUnreachableGoals) {
  EsdfMap map = EmptyMap(Index3(30, 30, 10), 0.2);
  // A closed box of occupied voxels around the goal.
  for (int x = 18; x <= 24; ++x) {
    for (int y = 18; y <= 24; ++y) {
      for (int z = 0; z <= 9; ++z) {
        if (x == 18 || x == 24 || y == 18 || y == 24) map.SetState(Index3(x, y, z), VoxelState::kOccupied);
      }
    }
  }
  map.Update();
  GridSearchOptions o;
  auto r = FastMarch(map, Vec3(1, 1, 1), map.CenterOf(Index3(21, 21, 5)), o);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->status, GridSearchStatus::kUnreachable);
  EXPECT_TRUE(r->path.empty());
  EXPECT_EQ(AStar(map, Vec3(1, 1, 1), map.CenterOf(Index3(21, 21, 5)), o)->status, GridSearchStatus::kUnreachable);
  EXPECT_EQ(FastMarch(map, Vec3(-1, 1, 1), Vec3(2, 2, 1), o).status().code(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(FastMarch(map, Vec3(1, 1, 1), Vec3(2, 2, 9), o).status().code(), absl::StatusCode::kOutOfRange);
  EXPECT_EQ(FastMarch(map, map.CenterOf(Index3(18, 20, 5)), Vec3(1, 1, 1), o).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(FastMarch(map, Vec3(1, std::nan(""), 1), Vec3(1, 1, 1), o).status().code(),
            absl::StatusCode::kInvalidArgument);
  // A stop condition that has already fired stops the wave.
  GridSearchOptions stopped;
  stopped.stop = StopCondition::Timeout(std::chrono::nanoseconds(0));
  stopped.use_heuristic = false;
  EXPECT_EQ(FastMarch(map, Vec3(1, 1, 1), Vec3(2, 5, 1), stopped)->status, GridSearchStatus::kStopped);
}

TEST(FastMarchingTest, SpeedFollowsEquation42) {
  GridSearchOptions o;
  o.max_speed_mps = 2.0;
  EXPECT_EQ(GridSpeed(o, -0.1), 0.0);
  EXPECT_NEAR(GridSpeed(o, std::exp(1.0)), 1.0, 1e-12);  // half of v_m at d = e
  EXPECT_NEAR(GridSpeed(o, 20.0), 2.0, 1e-12);
  EXPECT_LT(GridSpeed(o, 0.5), GridSpeed(o, 1.0));
}

}  // namespace
}  // namespace aloft
