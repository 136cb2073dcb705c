#include "planners/corridor/taught_corridor.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "tests/planners/forest_scene.h"

namespace aloft {
namespace {

EsdfMap Hall() { return testing::PillarHall(); }
Vec3 Weave(double x) { return testing::HallWeave(x); }

ConvexClusterOptions Options() {
  ConvexClusterOptions o;
  o.robot_radius_m = 0.2;
  o.max_half_extent_m = 2.0;
  return o;
}

// Consecutive polytopes share a voxel of the later one's cluster.
bool Overlap(const ConvexCluster& a, const ConvexCluster& b, const EsdfMap& esdf) {
  for (const Index3& g : b.voxels) {
    if (PolytopeHolds(a.polytope, esdf.CenterOf(g))) return true;
  }
  return false;
}

TEST(TaughtCorridorTest, ForwardTeachingGrowsAConnectedCorridorThatHoldsThePath) {
  const EsdfMap esdf = Hall();
  TaughtCorridor corridor(Options());
  std::vector<Vec3> poses;
  for (double x = 0.5; x <= 11.5; x += 0.05) poses.push_back(Weave(x));
  int pushed = 0;
  for (const Vec3& p : poses) {
    auto step = corridor.Add(esdf, p);
    ASSERT_TRUE(step.ok()) << step.status() << " at x = " << p.x();
    pushed += *step == TeachStep::kPushed;
    EXPECT_NE(*step, TeachStep::kPopped) << "a forward path has no loop";
  }
  const auto& polys = corridor.polytopes();
  ASSERT_EQ(static_cast<int>(polys.size()), pushed);
  EXPECT_GE(polys.size(), 3u) << "the weave leaves each polytope";
  EXPECT_LE(polys.size(), 20u);
  for (std::size_t k = 0; k + 1 < polys.size(); ++k) EXPECT_TRUE(Overlap(polys[k], polys[k + 1], esdf)) << k;
  // Without loops every pose lies in a polytope of the corridor.
  for (const Vec3& p : poses) {
    bool held = false;
    for (const ConvexCluster& c : polys) held |= PolytopeHolds(c.polytope, p, 1e-9);
    EXPECT_TRUE(held) << "x = " << p.x();
  }
}

TEST(TaughtCorridorTest, ALoopInTheTaughtPathIsRemoved) {
  const EsdfMap esdf = Hall();
  TaughtCorridor forward(Options()), looped(Options());
  std::vector<std::size_t> count_at;  // forward corridor size after each pose
  std::vector<double> xs;
  for (double x = 0.5; x <= 11.5; x += 0.05) xs.push_back(x);
  for (const double x : xs) {
    ASSERT_TRUE(forward.Add(esdf, Weave(x)).ok());
    count_at.push_back(forward.polytopes().size());
  }
  // Forward to x = 6, back to x = 2, forward to the end.
  int popped = 0;
  std::size_t after_back = 0;
  for (const double x : xs) {
    if (x > 6.0) break;
    ASSERT_TRUE(looped.Add(esdf, Weave(x)).ok());
  }
  for (double x = 6.0; x >= 2.0; x -= 0.05) {
    auto step = looped.Add(esdf, Weave(x));
    ASSERT_TRUE(step.ok());
    popped += *step == TeachStep::kPopped;
  }
  after_back = looped.polytopes().size();
  for (const double x : xs) {
    if (x < 2.0) continue;
    ASSERT_TRUE(looped.Add(esdf, Weave(x)).ok());
  }
  EXPECT_GT(popped, 0);
  const std::size_t at_two = count_at[static_cast<std::size_t>(std::lround((2.0 - 0.5) / 0.05))];
  EXPECT_LE(after_back, at_two + 1) << "the way back popped the polytopes the way out pushed";
  EXPECT_LE(looped.polytopes().size(), forward.polytopes().size() + 2);
  for (std::size_t k = 0; k + 1 < looped.polytopes().size(); ++k) {
    EXPECT_TRUE(Overlap(looped.polytopes()[k], looped.polytopes()[k + 1], esdf)) << k;
  }
}

TEST(TaughtCorridorTest, SampledPolylinesKeepTheCornersAndTheSpacing) {
  const std::vector<Vec3> corners = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(1, 0.12, 0)};
  const std::vector<Vec3> poses = SamplePolyline(corners, 0.05);
  ASSERT_EQ(poses.size(), 1u + 20u + 3u);
  EXPECT_EQ(poses.front(), corners[0]);
  EXPECT_LT((poses[20] - corners[1]).norm(), 1e-12);
  EXPECT_EQ(poses.back(), corners[2]);
  for (std::size_t i = 1; i < poses.size(); ++i) EXPECT_LE((poses[i] - poses[i - 1]).norm(), 0.05 + 1e-12);
  EXPECT_TRUE(SamplePolyline({}, 0.05).empty());
}

TEST(TaughtCorridorTest, ABadPoseIsRefusedAndLosesNothing) {
  const EsdfMap esdf = Hall();
  TaughtCorridor corridor(Options());
  for (double x = 0.5; x <= 3.0; x += 0.05) ASSERT_TRUE(corridor.Add(esdf, Weave(x)).ok());
  const std::size_t before = corridor.polytopes().size();
  const int poses = corridor.poses();
  EXPECT_EQ(corridor.Add(esdf, Vec3(3.0, 3.0, 1.5)).status().code(), absl::StatusCode::kFailedPrecondition)
      << "inside the first pillar";
  EXPECT_EQ(corridor.Add(esdf, Vec3(NAN, 2.0, 1.5)).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(corridor.Add(esdf, Vec3(30, 1.0, 1.5)).status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(corridor.polytopes().size(), before);
  EXPECT_EQ(corridor.poses(), poses);
  EXPECT_TRUE(corridor.Add(esdf, Weave(3.05)).ok()) << "teaching goes on";
}

}  // namespace
}  // namespace aloft
