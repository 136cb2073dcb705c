#include <cmath>
#include <fstream>
#include <limits>
#include <optional>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "clients/sim/sensors.h"
#include "clients/sim/world.h"
#include "clients/cpp/cloud_io.h"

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

namespace aloft::sim {
namespace {

// The voxel traversal against the slow obvious march (1 mm steps, asking
// SolidAt), and the voxel world of a forest's surface cloud against the
// forest's boxes: most rays hit at nearly the same distance (grazing rays
// and pillar tops differ: surface voxels stand out of a face, and the
// cloud is hollow), and the distance field never claims more clearance
// than the boxes leave nor much less.
TEST(VoxelWorldTest, APointCloudWorldMatchesTheBoxesItSamples) {
  ForestOptions options;
  options.bounds = {Vec3(0, 0, 0), Vec3(30, 20, 5)};
  options.pillar_count = 60;
  options.surface_spacing_m = 0.05;  // dense: every surface voxel holds a point
  Rng rng(11);
  const Forest forest = GenerateForest(options, rng);
  const World boxes = World::FromForest(forest, options.bounds, false);
  const double res = 0.1;
  auto voxels = World::FromPoints(forest.cloud, options.bounds, res, false);
  ASSERT_TRUE(voxels.ok()) << voxels.status();
  EXPECT_TRUE(voxels->has_voxels());
  Rng sample(12);
  int hits = 0, close = 0, marched = 0;
  for (int i = 0; i < 3000; ++i) {
    const Vec3 origin = sample.UniformInBox({Vec3(1, 1, 0.5), Vec3(29, 19, 4.5)});
    if (boxes.Distance(origin) < 0.3 || voxels->SolidAt(origin)) continue;
    const Vec3 dir = Vec3(sample.Normal(), sample.Normal(), 0.3 * sample.Normal()).normalized();
    const auto b = voxels->RayCast(origin, dir, 6.0, {});
    if (i % 10 == 0) {
      std::optional<double> slow;
      for (double t = 0.0; t <= 6.0 && !slow; t += 1e-3) {
        if (voxels->SolidAt(origin + t * dir)) slow = t;
      }
      ASSERT_EQ(b.has_value(), slow.has_value()) << i;
      if (b) {
        EXPECT_NEAR(*b, *slow, 1.5e-3) << i;
      }
      ++marched;
    }
    const auto a = boxes.RayCast(origin, dir, 6.0, boxes.Near(origin, 6.0));
    if (a && *a < 5.5) {
      ++hits;
      if (b && std::abs(*b - *a) <= std::sqrt(3.0) * res) ++close;
    }
    const double d_boxes = boxes.Distance(origin), d_voxels = voxels->Distance(origin);
    EXPECT_LE(d_voxels, d_boxes + 1e-9) << "a lower bound, point " << i;
    if (d_boxes < 2.5) {
      EXPECT_GE(d_voxels, d_boxes - 2.0 * std::sqrt(3.0) * res) << i;
    }
  }
  EXPECT_GT(marched, 200);
  EXPECT_GT(hits, 500);
  EXPECT_GT(close, 0.9 * hits) << close << " of " << hits;
}

TEST(VoxelWorldTest, FilesLoadByExtensionAndBadOnesAreRefused) {
  ForestOptions options;
  options.bounds = {Vec3(0, 0, 0), Vec3(10, 10, 3)};
  options.pillar_count = 5;
  Rng rng(13);
  const Forest forest = GenerateForest(options, rng);
  const std::string pcd = ::testing::TempDir() + "/sim_world_test.pcd";
  ASSERT_TRUE(client::WritePointCloudFile(pcd, forest.cloud).ok());
  auto world = World::FromFile(pcd, 0.1);
  ASSERT_TRUE(world.ok()) << world.status();
  EXPECT_TRUE(world->has_voxels());
  EXPECT_EQ(world->bounds().min_m.z(), 0.0);
  const Pillar& p = forest.pillars.front();
  EXPECT_EQ(world->Distance(p.center_m + Vec3(0.5 * p.width_m, 0, 0.5 * p.height_m)), 0.0) << "on a face";
  EXPECT_EQ(World::FromFile("/nonexistent.pcd", 0.1).status().code(), absl::StatusCode::kNotFound);
  EXPECT_FALSE(World::FromPoints({}, options.bounds, 0.1).ok());
  const std::string bad = ::testing::TempDir() + "/sim_world_test.bt";
  std::ofstream(bad) << "not an octomap";
  EXPECT_FALSE(World::FromFile(bad, 0.1).ok());
}

}  // namespace
}  // namespace aloft::sim

#include "clients/sim/flight.h"

namespace aloft::sim {
namespace {

TEST(RacingWorldTest, RingsAreSolidAndTheCameraSeesThem) {
  ForestScenario scenario = RacingScenario();
  scenario.forest.pillar_count = 0;  // rings alone
  const World world = BuildWorld(scenario, 5);
  ASSERT_TRUE(world.has_voxels());
  EXPECT_FALSE(world.SolidAt(scenario.start_m));
  EXPECT_FALSE(world.SolidAt(scenario.goal_m));
  // Looking around from the middle of the volume: every return above the
  // camera (the ground is below it, and there is nothing else) lies on a
  // ring.
  DepthCameraOptions camera;
  camera.max_range_m = 10.0;
  camera.noise_m_per_m2 = 0.0;
  Rng rng(6);
  std::size_t above = 0;
  for (int k = 0; k < 8; ++k) {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.linear() = Eigen::AngleAxisd(k * M_PI / 4, Vec3::UnitZ()).toRotationMatrix() * BodyFromOptical();
    pose.translation() = Vec3(10, 10, 1.5);
    const bridge::DepthImage image = RenderDepth(world, pose, camera, rng);
    const auto points = bridge::DepthToPoints(image, IntrinsicsOf(camera));
    ASSERT_TRUE(points.ok());
    for (const Point3f& p : *points) {
      const Vec3 w = pose * p.cast<double>();
      if (w.z() > 1.6) {
        ++above;
        EXPECT_TRUE(world.Distance(w) < 0.2) << "a return lies on a ring";
      }
    }
  }
  EXPECT_GT(above, 100u);
}

}  // namespace
}  // namespace aloft::sim
