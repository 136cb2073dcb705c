#include "clients/bridge/sensors.h"

#include <cmath>
#include <map>
#include <random>
#include <tuple>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace aloft::bridge {
namespace {

using ::testing::HasSubstr;

PinholeIntrinsics Camera(int w, int h, double f) { return {w, h, f, f, 0.5 * (w - 1), 0.5 * (h - 1)}; }

TEST(DepthToPointsTest, PixelsBackProjectThroughThePinhole) {
  // 4 x 3 image, f = 2 px, principal point (1.5, 1): pixel (3, 0) at 2 m is
  // ((3 - 1.5) 2 / 2, (0 - 1) 2 / 2, 2) = (1.5, -1, 2).
  DepthImage image{4, 3, 1.0, std::vector<float>(12, 0.0f)};
  image.depth[3] = 2.0f;
  image.depth[1 * 4 + 1] = 4.0f;
  image.depth[2 * 4 + 2] = std::nanf("");
  const auto points = DepthToPoints(image, Camera(4, 3, 2.0));
  ASSERT_TRUE(points.ok()) << points.status();
  ASSERT_EQ(points->size(), 2u);  // zeros and NaN are no return
  EXPECT_TRUE((*points)[0].isApprox(Point3f(1.5f, -1.0f, 2.0f)));
  EXPECT_TRUE((*points)[1].isApprox(Point3f(-1.0f, 0.0f, 4.0f)));
}

TEST(DepthToPointsTest, MillimetresAndMetresAgreeAndStrideSubsamples) {
  std::vector<std::uint16_t> mm(16 * 12);
  DepthImage metres{16, 12, 1.0, {}};
  for (std::size_t i = 0; i < mm.size(); ++i) {
    mm[i] = static_cast<std::uint16_t>(1000 + 7 * i);
    metres.depth.push_back(static_cast<float>(mm[i]) / 1000.0f);
  }
  const auto a = DepthToPoints(DepthImage::FromMillimetres(16, 12, mm.data()), Camera(16, 12, 10.0));
  const auto b = DepthToPoints(metres, Camera(16, 12, 10.0));
  ASSERT_TRUE(a.ok() && b.ok());
  ASSERT_EQ(a->size(), 192u);
  for (std::size_t i = 0; i < a->size(); ++i) EXPECT_LT(((*a)[i] - (*b)[i]).norm(), 1e-5f) << i;
  EXPECT_EQ(DepthToPoints(metres, Camera(16, 12, 10.0), 4)->size(), 12u);  // 4 columns x 3 rows

  EXPECT_THAT(DepthToPoints(metres, Camera(16, 10, 10.0)).status().message(), HasSubstr("intrinsics are for 16x10"));
  EXPECT_FALSE(DepthToPoints(metres, Camera(16, 12, 0.0)).ok());
  EXPECT_FALSE(DepthToPoints(metres, Camera(16, 12, 10.0), 0).ok());
}

// The slow obvious filter: crop, transform, then group by voxel key with
// the same float arithmetic PCL uses, and average.
struct Reference {
  std::map<std::tuple<int, int, int>, std::pair<Eigen::Vector3d, int>> voxels;
  std::vector<std::pair<Eigen::Vector3f, std::tuple<int, int, int>>> kept;
};

Reference BruteForce(const std::vector<Point3f>& points, const Eigen::Isometry3d& pose, const ScanFilterOptions& o) {
  Reference ref;
  const Eigen::Matrix3f r = pose.rotation().cast<float>();
  const Eigen::Vector3f t = pose.translation().cast<float>();
  const float inv = 1.0f / static_cast<float>(o.leaf_m);
  for (const Point3f& p : points) {
    if (!p.allFinite()) continue;
    const float inf_norm = p.cwiseAbs().maxCoeff();
    if (inf_norm > static_cast<float>(o.max_range_m) || inf_norm <= static_cast<float>(o.min_range_m)) continue;
    const Eigen::Vector3f w = r * p + t;
    const auto key = std::make_tuple(static_cast<int>(std::floor(w.x() * inv)), static_cast<int>(std::floor(w.y() * inv)),
                                     static_cast<int>(std::floor(w.z() * inv)));
    auto& v = ref.voxels.try_emplace(key, Eigen::Vector3d::Zero(), 0).first->second;
    v.first += w.cast<double>();
    v.second += 1;
    ref.kept.emplace_back(w, key);
  }
  return ref;
}

TEST(FilterScanTest, MatchesABruteForceCropAndVoxelAverage) {
  std::mt19937_64 rng(20);
  std::uniform_real_distribution<float> coord(-7.0f, 7.0f);
  std::vector<Point3f> points;
  for (int i = 0; i < 20000; ++i) points.emplace_back(coord(rng), coord(rng), coord(rng));
  for (int i = 0; i < 500; ++i) points.emplace_back(0.05f * coord(rng), 0.05f * coord(rng), 0.05f * coord(rng));
  points.emplace_back(std::nanf(""), 1.0f, 1.0f);
  const Eigen::Isometry3d pose = Eigen::Translation3d(3.2, -1.7, 1.1) *
                                 Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.3, -0.5, 0.8).normalized());
  ScanFilterOptions options;
  options.min_range_m = 0.2;
  options.max_range_m = 5.0;
  options.leaf_m = 0.25;

  const auto scan = FilterScan(points, pose, options);
  ASSERT_TRUE(scan.ok()) << scan.status();
  const Reference ref = BruteForce(points, pose, options);
  EXPECT_EQ(scan->input_points, points.size() - 1);
  EXPECT_EQ(scan->in_range_points, ref.kept.size());
  EXPECT_TRUE(scan->sensor_origin_m.isApprox(pose.translation()));
  ASSERT_EQ(scan->points_world.size(), ref.voxels.size());

  const float inv = 1.0f / static_cast<float>(options.leaf_m);
  std::map<std::tuple<int, int, int>, Eigen::Vector3f> got;
  for (const Point3f& p : scan->points_world) {
    // Each centroid lies in the voxel its points lay in.
    got[std::make_tuple(static_cast<int>(std::floor(p.x() * inv)), static_cast<int>(std::floor(p.y() * inv)),
                        static_cast<int>(std::floor(p.z() * inv)))] = p;
  }
  ASSERT_EQ(got.size(), ref.voxels.size());
  double max_offset = 0.0;
  for (const auto& [key, sum] : ref.voxels) {
    ASSERT_EQ(got.count(key), 1u);
    const Eigen::Vector3d centroid = sum.first / sum.second;
    EXPECT_LT((got[key].cast<double>() - centroid).norm(), 1e-4);
  }
  for (const auto& [w, key] : ref.kept) {
    max_offset = std::max(max_offset, static_cast<double>((w - got[key]).norm()));
  }
  EXPECT_NEAR(scan->max_offset_m, max_offset, 1e-5);
  EXPECT_LE(scan->max_offset_m, std::sqrt(3.0) * options.leaf_m);
}

// A depth camera looking at a wall 3 m away: the uplink carries one point a
// voxel instead of one a pixel.
TEST(FilterScanTest, ADepthImageOfAWallShrinksToOnePointAVoxel) {
  const PinholeIntrinsics k = Camera(160, 120, 80.0);
  DepthImage wall{160, 120, 1.0, std::vector<float>(160 * 120, 3.0f)};
  const auto points = DepthToPoints(wall, k);
  ASSERT_TRUE(points.ok());
  // Optical frame looking along world +x from (0, 0, 1.5).
  Eigen::Matrix3d world_from_optical;
  world_from_optical << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = world_from_optical;
  pose.translation() = Vec3(0, 0, 1.5);
  ScanFilterOptions options;
  options.leaf_m = 0.1;
  const auto scan = FilterScan(*points, pose, options);
  ASSERT_TRUE(scan.ok()) << scan.status();
  EXPECT_EQ(scan->in_range_points, 160u * 120u);
  // The wall spans 2 * 3 * 79.5 / 80 = 5.96 m by 2 * 3 * 59.5 / 80 = 4.46 m,
  // 60 x 45 voxels of 0.1 m (one more per axis where the edges straddle).
  EXPECT_GE(scan->points_world.size(), 60u * 45u);
  EXPECT_LE(scan->points_world.size(), 61u * 46u);
  EXPECT_LT(scan->points_world.size() * 6, scan->in_range_points);
  for (const Point3f& p : scan->points_world) EXPECT_NEAR(p.x(), 3.0f, 1e-4f);
}

TEST(FilterScanTest, RefusesBadOptionsAndPoses) {
  const std::vector<Point3f> points = {{1, 0, 0}};
  ScanFilterOptions bad;
  bad.max_range_m = 0.05;
  EXPECT_THAT(FilterScan(points, Eigen::Isometry3d::Identity(), bad).status().message(), HasSubstr("min_range_m"));
  bad = {};
  bad.leaf_m = 1e-4;
  EXPECT_THAT(Validate(bad).message(), HasSubstr("overflow"));
  bad = {};
  bad.leaf_m = std::nan("");
  EXPECT_FALSE(Validate(bad).ok());
  Eigen::Isometry3d nan_pose = Eigen::Isometry3d::Identity();
  nan_pose.translation().x() = std::nan("");
  EXPECT_FALSE(FilterScan(points, nan_pose, {}).ok());
  ScanFilterOptions keep_all;
  keep_all.leaf_m = 0.0;
  const auto scan = FilterScan(points, Eigen::Isometry3d(Eigen::Translation3d(0, 0, 2)), keep_all);
  ASSERT_TRUE(scan.ok());
  ASSERT_EQ(scan->points_world.size(), 1u);
  EXPECT_EQ(scan->points_world[0], Point3f(1, 0, 2));
  EXPECT_EQ(FilterScan({}, Eigen::Isometry3d::Identity(), {})->points_world.size(), 0u);
}

}  // namespace
}  // namespace aloft::bridge
