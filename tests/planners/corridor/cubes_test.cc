#include "planners/corridor/cubes.h"

#include <cmath>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "tests/planners/forest_scene.h"

namespace aloft {
namespace {

using Scene = testing::ForestScene;

// A 20 x 10 x 4 m forest, 70 pillars, a lane 0.8 m clear along y = 5.
Scene MakeScene(std::uint64_t seed) { return testing::MakeForestScene(Vec3(20, 10, 4), 70, 0.8, seed); }

double BoxPointDistance(const Box& b, const Vec3& p) {
  return (b.min_m - p).cwiseMax(p - b.max_m).cwiseMax(0.0).norm();
}

TEST(CubeCorridorTest, BoxesHoldThePathStayClearOfEveryPointAndOverlap) {
  const double radius_m = 0.25;
  for (const std::uint64_t seed : {1, 2, 3, 4, 5}) {
    Scene s = MakeScene(seed);
    GridSearchOptions so;
    so.robot_radius_m = radius_m;
    auto path = FastMarch(s.esdf, Vec3(1, 5, 1.5), Vec3(19, 5, 1.5), so);
    ASSERT_TRUE(path.ok()) << path.status();
    ASSERT_EQ(path->status, GridSearchStatus::kReached) << seed;
    CubeCorridorOptions co;
    co.robot_radius_m = radius_m;
    auto c = BuildCubeCorridor(s.esdf, path->path, co);
    ASSERT_TRUE(c.ok()) << c.status();
    ASSERT_GE(c->boxes.size(), 2u);
    ASSERT_EQ(c->durations_s.size(), c->boxes.size());

    // Every path node lies in a box; node k in box j for first_node[j] <= k.
    for (std::size_t k = 0; k < path->path.size(); ++k) {
      bool inside = false;
      for (const Box& b : c->boxes) inside |= b.Contains(path->path[k].position_m);
      EXPECT_TRUE(inside) << "seed " << seed << " node " << k;
    }
    // No voxel of a box is blocked, and, independently of the ESDF, every
    // point of the cloud is at least the robot radius from every box.
    for (std::size_t j = 0; j < c->boxes.size(); ++j) {
      Index3 g;
      for (g.z() = c->lo[j].z(); g.z() <= c->hi[j].z(); ++g.z()) {
        for (g.y() = c->lo[j].y(); g.y() <= c->hi[j].y(); ++g.y()) {
          for (g.x() = c->lo[j].x(); g.x() <= c->hi[j].x(); ++g.x()) {
            ASSERT_FALSE(s.esdf.IsObstacle(g)) << "seed " << seed << " box " << j;
          }
        }
      }
      double nearest = std::numeric_limits<double>::infinity();
      for (const Point3f& p : s.forest.cloud) nearest = std::min(nearest, BoxPointDistance(c->boxes[j], p.cast<double>()));
      EXPECT_GE(nearest, radius_m) << "seed " << seed << " box " << j;
      EXPECT_GT(c->durations_s[j], 0.0);
    }
    // Consecutive boxes overlap in a volume (at least one voxel); none is
    // inside its successor.
    for (std::size_t j = 0; j + 1 < c->boxes.size(); ++j) {
      const Vec3 lo = c->boxes[j].min_m.cwiseMax(c->boxes[j + 1].min_m);
      const Vec3 hi = c->boxes[j].max_m.cwiseMin(c->boxes[j + 1].max_m);
      EXPECT_GE((hi - lo).minCoeff(), 0.2 - 1e-9) << "seed " << seed << " boxes " << j << ", " << j + 1;
      const bool inside_next = (c->lo[j].array() >= c->lo[j + 1].array()).all() &&
                               (c->hi[j].array() <= c->hi[j + 1].array()).all();
      EXPECT_FALSE(inside_next);
    }
    // The boxes' times add up to the arrival time at the goal.
    double total = 0.0;
    for (const double d : c->durations_s) total += d;
    EXPECT_NEAR(total, path->path.back().arrival_s, 1e-9);
    // Inflation made them larger than the initial cubes: most span several voxels.
    std::size_t big = 0;
    for (std::size_t j = 0; j < c->boxes.size(); ++j) big += (c->hi[j] - c->lo[j]).minCoeff() >= 2 ? 1 : 0;
    EXPECT_GT(big, c->boxes.size() / 2);
  }
}

TEST(CubeCorridorTest, InflationIsMaximalOnEveryFace) {
  // In an empty room the box of any node grows to the walls on all six faces
  // (up to the traversability margin) - including the last face tried.
  const EsdfMap esdf = testing::GridScene(Index3(30, 20, 10), 0.2, [](const Index3& g) {
    return g.x() == 0 || g.x() == 29 || g.y() == 0 || g.y() == 19 || g.z() == 0 || g.z() == 9;
  });
  CubeCorridorOptions co;
  co.margin_m = 0.0;
  const std::vector<GridPathNode> node = {{Index3(10, 10, 5), esdf.CenterOf(Index3(10, 10, 5)), 0.0}};
  auto c = BuildCubeCorridor(esdf, node, co);
  ASSERT_TRUE(c.ok()) << c.status();
  ASSERT_EQ(c->boxes.size(), 1u);
  EXPECT_EQ(c->lo[0], Index3(1, 1, 1));
  EXPECT_EQ(c->hi[0], Index3(28, 18, 8));
}

TEST(CubeCorridorTest, RejectsBrokenPaths) {
  Scene s = MakeScene(1);
  CubeCorridorOptions co;
  EXPECT_EQ(BuildCubeCorridor(s.esdf, {}, co).status().code(), absl::StatusCode::kInvalidArgument);
  const Index3 a = s.esdf.IndexOf(Vec3(1, 5, 1.5));
  const std::vector<GridPathNode> jump = {{a, s.esdf.CenterOf(a), 0.0}, {a + Index3(2, 0, 0), Vec3::Zero(), 1.0}};
  EXPECT_EQ(BuildCubeCorridor(s.esdf, jump, co).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace aloft
