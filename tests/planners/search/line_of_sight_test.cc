#include "planners/search/line_of_sight.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "planners/common/rng.h"
#include "tests/planners/forest_scene.h"

namespace aloft {
namespace {

TEST(LineOfSightTest, VoxelLineIsFaceConnectedAndCoversTheSegment) {
  Rng rng(7);
  for (int trial = 0; trial < 300; ++trial) {
    const Index3 a(static_cast<int>(rng.Uniform(-20, 20)), static_cast<int>(rng.Uniform(-20, 20)),
                   static_cast<int>(rng.Uniform(-5, 5)));
    const Index3 b(static_cast<int>(rng.Uniform(-20, 20)), static_cast<int>(rng.Uniform(-20, 20)),
                   static_cast<int>(rng.Uniform(-5, 5)));
    const std::vector<Index3> line = VoxelLine(a, b);
    ASSERT_EQ(static_cast<int>(line.size()), (b - a).cwiseAbs().sum() + 1);
    EXPECT_EQ(line.front(), a);
    EXPECT_EQ(line.back(), b);
    for (std::size_t k = 1; k < line.size(); ++k) ASSERT_EQ((line[k] - line[k - 1]).cwiseAbs().sum(), 1);
    // Every point of the segment between the voxel centres (unit voxels,
    // centres at the integers) lies in a listed voxel.
    for (int i = 0; i <= 2000; ++i) {
      const Vec3 p = a.cast<double>() + (b - a).cast<double>() * (i / 2000.0);
      bool covered = false;
      for (const Index3& g : line) covered |= ((p - g.cast<double>()).cwiseAbs().array() <= 0.5 + 1e-9).all();
      ASSERT_TRUE(covered) << "trial " << trial << " sample " << i;
    }
  }
}

// Distance from p to the nearest occupied voxel (as a solid cube), by brute
// force over the window.
double BruteForceClearance(const EsdfMap& esdf, const Vec3& p) {
  const double half = 0.5 * esdf.resolution_m();
  double best = std::numeric_limits<double>::infinity();
  Index3 g;
  const Index3 lo = esdf.window_min(), hi = esdf.window_min() + esdf.dims();
  for (g.z() = lo.z(); g.z() < hi.z(); ++g.z()) {
    for (g.y() = lo.y(); g.y() < hi.y(); ++g.y()) {
      for (g.x() = lo.x(); g.x() < hi.x(); ++g.x()) {
        if (esdf.State(g) != VoxelState::kOccupied) continue;
        const Vec3 outside = ((p - esdf.CenterOf(g)).cwiseAbs().array() - half).cwiseMax(0.0).matrix();
        best = std::min(best, outside.norm());
      }
    }
  }
  return best;
}

TEST(LineOfSightTest, ShortenedPathsKeepTheClearanceAndAreNoLonger) {
  constexpr double kRadius_m = 0.25;
  int shortened = 0;
  for (const std::uint64_t seed : {1, 2, 3}) {
    const testing::ForestScene scene = testing::MakeForestScene(Vec3(16, 10, 3), 45, 0.9, seed);
    const EsdfMap& esdf = scene.esdf;
    GridSearchOptions so;
    so.robot_radius_m = kRadius_m;
    auto search = FastMarch(esdf, Vec3(1, 5, 1.5), Vec3(15, 5, 1.5), so);
    ASSERT_TRUE(search.ok()) << search.status();
    ASSERT_EQ(search->status, GridSearchStatus::kReached);
    std::vector<int> corners;
    const std::vector<GridPathNode> path = ShortenGridPath(esdf, search->path, kRadius_m, -1.0, 2.0, &corners);
    ASSERT_GE(path.size(), 2u);
    EXPECT_EQ(path.front().voxel, search->path.front().voxel);
    EXPECT_EQ(path.back().voxel, search->path.back().voxel);
    const auto length = [](const std::vector<Vec3>& points) {
      double l = 0.0;
      for (std::size_t k = 1; k < points.size(); ++k) l += (points[k] - points[k - 1]).norm();
      return l;
    };
    std::vector<Vec3> before, polyline;
    for (const GridPathNode& n : search->path) before.push_back(n.position_m);
    for (const int c : corners) polyline.push_back(path[static_cast<std::size_t>(c)].position_m);
    EXPECT_LE(length(polyline), length(before));
    shortened += 2 * corners.size() < search->path.size();
    for (std::size_t k = 0; k < path.size(); ++k) {
      ASSERT_TRUE(Traversable(esdf, path[k].voxel, kRadius_m, -1.0)) << k;
      if (k > 0) {
        ASSERT_EQ((path[k].voxel - path[k - 1].voxel).cwiseAbs().sum(), 1);
        ASSERT_GT(path[k].arrival_s, path[k - 1].arrival_s);
      }
    }
    // The straight legs the curve follows keep the robot's sphere off every
    // occupied voxel, checked against all of them.
    for (std::size_t c = 0; c + 1 < corners.size(); ++c) {
      const Vec3 a = path[static_cast<std::size_t>(corners[c])].position_m;
      const Vec3 b = path[static_cast<std::size_t>(corners[c + 1])].position_m;
      const int samples = std::max(2, static_cast<int>((b - a).norm() / 0.1));
      for (int i = 0; i <= samples; i += 1) {
        const Vec3 p = a + (b - a) * (static_cast<double>(i) / samples);
        ASSERT_GE(BruteForceClearance(esdf, p), kRadius_m) << "seed " << seed << " leg " << c;
      }
    }
  }
  EXPECT_GE(shortened, 2) << "line of sight should cut most staircase nodes";
}

TEST(LineOfSightTest, BlockedLinesAreNotInSight) {
  const testing::ForestScene scene = testing::MakeForestScene(Vec3(10, 6, 3), 0, 0.0, 1);
  EsdfMap esdf = scene.esdf;
  const Index3 a = esdf.IndexOf(Vec3(1, 3, 1.5)), b = esdf.IndexOf(Vec3(9, 3, 1.5));
  EXPECT_TRUE(LineOfSight(esdf, a, b, 0.25, -1.0));
  esdf.SetState(esdf.IndexOf(Vec3(5, 3.3, 1.5)), VoxelState::kOccupied);
  esdf.Update();
  EXPECT_FALSE(LineOfSight(esdf, a, b, 0.25, -1.0));
  EXPECT_TRUE(LineOfSight(esdf, a, b, 0.0, 0.0)) << "a voxel 0.3 m aside only blocks a robot";
}

}  // namespace
}  // namespace aloft
