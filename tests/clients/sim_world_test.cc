#include <cmath>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "clients/sim/sensors.h"
#include "clients/sim/world.h"

namespace aloft::sim {
namespace {

World SmallForest(std::uint64_t seed) {
  ForestOptions options;
  options.bounds = {Vec3(0, 0, 0), Vec3(30, 20, 5)};
  options.pillar_count = 80;
  Rng rng(seed);
  return World::FromForest(GenerateForest(options, rng), options.bounds);
}

TEST(WorldTest, RayCastMatchesEveryBoxAndTheGround) {
  const World world = SmallForest(1);
  std::vector<int> all(world.solids().size());
  for (std::size_t i = 0; i < all.size(); ++i) all[i] = static_cast<int>(i);
  Rng rng(2);
  int hits = 0;
  for (int i = 0; i < 3000; ++i) {
    const Vec3 origin = rng.UniformInBox({Vec3(0, 0, 0.2), Vec3(30, 20, 4)});
    const Vec3 dir = Vec3(rng.Normal(), rng.Normal(), rng.Normal()).normalized();
    const auto fast = world.RayCast(origin, dir, 6.0, world.Near(origin, 6.0));
    // Slow: every box, and the ground, with no index.
    double slow = std::numeric_limits<double>::infinity();
    for (const Box& b : world.solids()) {
      if (auto t = RayBox(b, origin, dir)) slow = std::min(slow, *t);
    }
    if (dir.z() < 0) slow = std::min(slow, -origin.z() / dir.z());
    ASSERT_EQ(fast.has_value(), slow <= 6.0) << i;
    if (fast) {
      EXPECT_NEAR(*fast, slow, 1e-12);
      ++hits;
    }
  }
  EXPECT_GT(hits, 1000);
}

TEST(WorldTest, DistanceMatchesEveryBoxAndTheGround) {
  const World world = SmallForest(3);
  Rng rng(4);
  for (int i = 0; i < 3000; ++i) {
    const Vec3 p = rng.UniformInBox({Vec3(-5, -5, -0.5), Vec3(35, 25, 6)});
    double slow = std::max(0.0, p.z());
    for (const Box& b : world.solids()) slow = std::min(slow, DistanceToBox(b, p));
    EXPECT_NEAR(world.Distance(p), slow, 1e-12) << i;
  }
  const Box& first = world.solids().front();
  EXPECT_EQ(world.Distance(0.5 * (first.min_m + first.max_m)), 0.0);
}

// The simulator's camera model and the bridge's back-projection are the
// same pinhole: a wall 3 m ahead comes back as points on the wall.
TEST(DepthCameraTest, AWallComesBackOnTheWallThroughTheBridge) {
  const World world({Vec3(-20, -20, -20), Vec3(20, 20, 20)}, {{Vec3(3, -10, -10), Vec3(4, 10, 10)}}, false);
  DepthCameraOptions options;
  options.noise_m_per_m2 = 0.0;
  Eigen::Isometry3d world_from_optical = Eigen::Isometry3d::Identity();
  world_from_optical.linear() = BodyFromOptical();  // body axes = world axes
  world_from_optical.translation() = Vec3(0, 0, 1.5);
  Rng rng(5);
  const bridge::DepthImage image = RenderDepth(world, world_from_optical, options, rng);
  const auto points = bridge::DepthToPoints(image, IntrinsicsOf(options));
  ASSERT_TRUE(points.ok()) << points.status();
  ASSERT_EQ(points->size(), 160u * 120u);
  double max_error = 0.0;
  for (const Point3f& p : *points) {
    const Vec3 w = world_from_optical * p.cast<double>();
    max_error = std::max(max_error, std::abs(w.x() - 3.0));
  }
  EXPECT_LT(max_error, 1e-5);
  // The corners of the image are the corners of the field of view.
  const Vec3 corner = world_from_optical.linear() * (*points)[0].cast<double>();
  EXPECT_NEAR(std::atan2(corner.y(), corner.x()), 43.0 * M_PI / 180.0, 1e-6);
  EXPECT_NEAR(std::atan2(corner.z(), corner.x()), 29.0 * M_PI / 180.0, 1e-6);
}

TEST(DepthCameraTest, RangeNoiseHasTheConfiguredDeviation) {
  const World world({Vec3(-20, -20, -20), Vec3(20, 20, 20)}, {{Vec3(3, -10, -10), Vec3(4, 10, 10)}}, false);
  DepthCameraOptions options;  // sigma = 0.002 z^2 = 0.018 m at 3 m
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = BodyFromOptical();
  Rng rng(6);
  const bridge::DepthImage image = RenderDepth(world, pose, options, rng);
  double sum = 0.0, sum2 = 0.0;
  for (float z : image.depth) {
    sum += z - 3.0;
    sum2 += (z - 3.0) * (z - 3.0);
  }
  const double n = static_cast<double>(image.depth.size());
  EXPECT_NEAR(sum / n, 0.0, 0.001);
  EXPECT_NEAR(std::sqrt(sum2 / n), 0.018, 0.0018);
  // Beyond the range: no return.
  const World far({Vec3(-20, -20, -20), Vec3(20, 20, 20)}, {{Vec3(6, -10, -10), Vec3(7, 10, 10)}}, false);
  const bridge::DepthImage empty = RenderDepth(far, pose, options, rng);
  EXPECT_EQ(std::count(empty.depth.begin(), empty.depth.end(), 0.0f), static_cast<long>(empty.depth.size()));
}

TEST(LidarTest, DownwardBeamsHitTheGroundWithinRange) {
  const World world({Vec3(-20, -20, 0), Vec3(20, 20, 5)}, {}, true);
  LidarOptions options;
  options.noise_m = 0.0;
  const Eigen::Isometry3d pose(Eigen::Translation3d(0, 0, 1.0));
  Rng rng(7);
  const std::vector<Point3f> points = RenderLidar(world, pose, options, rng);
  // Beams every 2 degrees from -15: those at -15 ... -7 reach the ground
  // within 10 m from 1 m up (1 / sin 5.74 deg = 10 m).
  EXPECT_EQ(points.size(), 5u * 900u);
  for (const Point3f& p : points) EXPECT_NEAR(p.z() + 1.0f, 0.0f, 1e-5f);
}

TEST(SensorOptionsTest, AreValidated) {
  EXPECT_TRUE(Validate(DepthCameraOptions{}).ok());
  DepthCameraOptions camera;
  camera.horizontal_fov_rad = M_PI;
  EXPECT_FALSE(Validate(camera).ok());
  EXPECT_TRUE(Validate(LidarOptions{}).ok());
  LidarOptions lidar;
  lidar.beams = 0;
  EXPECT_FALSE(Validate(lidar).ok());
}

}  // namespace
}  // namespace aloft::sim
