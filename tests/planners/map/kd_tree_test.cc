#include "planners/map/kd_tree.h"

#include <algorithm>
#include <cmath>

#include <gtest/gtest.h>

#include "planners/common/rng.h"
#include "planners/map/forest.h"

namespace aloft {
namespace {

std::vector<Point3f> RandomPoints(Rng& rng, std::size_t n) {
  std::vector<Point3f> p;
  for (std::size_t i = 0; i < n; ++i) {
    p.emplace_back(static_cast<float>(rng.Uniform(-10, 10)), static_cast<float>(rng.Uniform(-10, 10)),
                   static_cast<float>(rng.Uniform(0, 5)));
  }
  return p;
}

TEST(KdTreeTest, NearestMatchesLinearScan) {
  Rng rng(1);
  for (std::size_t n : {1u, 7u, 9u, 100u, 5000u}) {
    const std::vector<Point3f> points = RandomPoints(rng, n);
    RawPointStore brute;
    brute.Append(points);
    const KdTree tree(points);
    for (int q = 0; q < 300; ++q) {
      const Vec3 query(rng.Uniform(-12, 12), rng.Uniform(-12, 12), rng.Uniform(-1, 6));
      const auto [d, index] = tree.Nearest(query);
      // The linear scan works in float: agree to its rounding.
      EXPECT_NEAR(d, brute.NearestDistanceBruteForce(query), 1e-5 * (1 + d));
      ASSERT_GE(index, 0);
      EXPECT_NEAR((tree.points()[index].cast<double>() - query).norm(), d, 1e-12);
    }
  }
  EXPECT_TRUE(std::isinf(KdTree().NearestDistance(Vec3::Zero())));
}

TEST(KdTreeTest, DegenerateSetsMatchLinearScan) {
  // Duplicates beyond a leaf's size, a flat sheet, a line, and a cluster
  // far smaller than the set's extent (cells of 2^-16 of it).
  Rng rng(4);
  std::vector<std::vector<Point3f>> sets;
  sets.push_back(std::vector<Point3f>(50, Point3f(1, 2, 3)));
  std::vector<Point3f> sheet, line, cluster;
  for (int i = 0; i < 900; ++i) {
    sheet.emplace_back(static_cast<float>(rng.Uniform(0, 30)), static_cast<float>(rng.Uniform(0, 30)), 1.0f);
    line.emplace_back(static_cast<float>(0.01 * i), 2.0f, 3.0f);
    cluster.emplace_back(static_cast<float>(rng.Uniform(0, 1e-4)), static_cast<float>(rng.Uniform(0, 1e-4)),
                         static_cast<float>(rng.Uniform(0, 1e-4)));
  }
  cluster.emplace_back(100.0f, 100.0f, 100.0f);
  sets.push_back(sheet);
  sets.push_back(line);
  sets.push_back(cluster);
  for (const auto& points : sets) {
    RawPointStore brute;
    brute.Append(points);
    const KdTree tree(points);
    ASSERT_EQ(tree.size(), points.size());
    for (int q = 0; q < 200; ++q) {
      const Vec3 query = points[static_cast<std::size_t>(rng.UniformInt(0, static_cast<std::int64_t>(points.size()) - 1))]
                             .cast<double>() +
                         Vec3(rng.Normal(), rng.Normal(), rng.Normal()) * 0.3;
      EXPECT_NEAR(tree.NearestDistance(query), brute.NearestDistanceBruteForce(query), 1e-5);
    }
  }
}

TEST(KdTreeTest, KNearestAndRadiusMatchLinearScan) {
  Rng rng(2);
  const KdTree tree(RandomPoints(rng, 3000));
  const auto& pts = tree.points();
  for (int q = 0; q < 100; ++q) {
    const Vec3 query(rng.Uniform(-10, 10), rng.Uniform(-10, 10), rng.Uniform(0, 5));
    std::vector<std::pair<double, std::int64_t>> all;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      all.emplace_back((pts[i].cast<double>() - query).norm(), static_cast<std::int64_t>(i));
    }
    std::sort(all.begin(), all.end());
    const auto knn = tree.KNearest(query, 10);
    ASSERT_EQ(knn.size(), 10u);
    for (std::size_t j = 0; j < 10; ++j) {
      EXPECT_NEAR((pts[knn[j]].cast<double>() - query).norm(), all[j].first, 1e-5) << j;
    }
    const double r = rng.Uniform(0.2, 2.0);
    auto within = tree.Radius(query, r);
    std::sort(within.begin(), within.end());
    std::vector<std::int64_t> expected;
    for (const auto& [d, i] : all) {
      if (d <= r - 1e-5) expected.push_back(i);
    }
    std::sort(expected.begin(), expected.end());
    // Every point clearly inside is found, nothing clearly outside is.
    EXPECT_TRUE(std::includes(within.begin(), within.end(), expected.begin(), expected.end()));
    for (std::int64_t i : within) EXPECT_LE((pts[i].cast<double>() - query).norm(), r + 1e-5);
  }
  EXPECT_EQ(tree.KNearest(Vec3::Zero(), 5000).size(), 3000u);
}

// Points inserted scan by scan are indexed as if built at once: the same
// nearest distances, k nearest and radius sets as a linear scan over all of
// them, at most log2(n / batch) + 1 trees, and OriginalIndex in arrival order.
TEST(KdTreeTest, InsertedBatchesMatchLinearScan) {
  Rng rng(5);
  KdTree tree;
  std::vector<Point3f> all;
  for (int batch = 0; batch < 60; ++batch) {
    // Mostly scan-sized batches, some tiny, one large.
    const std::size_t n = batch == 30 ? 4000 : (batch % 7 == 0 ? 1 : static_cast<std::size_t>(rng.UniformInt(20, 200)));
    const std::vector<Point3f> points = RandomPoints(rng, n);
    all.insert(all.end(), points.begin(), points.end());
    tree.Insert(points);
    ASSERT_EQ(tree.size(), all.size());
    EXPECT_LE(tree.tree_count(), static_cast<std::size_t>(std::log2(static_cast<double>(all.size()))) + 1);
    RawPointStore brute;
    brute.Append(all);
    for (int q = 0; q < 20; ++q) {
      const Vec3 query(rng.Uniform(-12, 12), rng.Uniform(-12, 12), rng.Uniform(-1, 6));
      const double d = tree.NearestDistance(query);
      EXPECT_NEAR(d, brute.NearestDistanceBruteForce(query), 1e-5 * (1 + d));
      const double bounded = tree.NearestWithin(query, 1.0);
      if (d <= 1.0 - 1e-5) {
        EXPECT_NEAR(bounded, d, 1e-5 * (1 + d));
      } else if (d >= 1.0 + 1e-5) {
        EXPECT_TRUE(std::isinf(bounded));
      }
      std::vector<double> dists;
      for (const Point3f& p : all) dists.push_back((p.cast<double>() - query).norm());
      std::sort(dists.begin(), dists.end());
      const auto knn = tree.KNearest(query, 5);
      ASSERT_EQ(knn.size(), std::min<std::size_t>(5, all.size()));
      for (std::size_t j = 0; j < knn.size(); ++j) {
        EXPECT_NEAR((tree.points()[knn[j]].cast<double>() - query).norm(), dists[j], 1e-5);
      }
      const double r = 1.5;
      const auto within = tree.Radius(query, r);
      const auto clearly_inside = std::count_if(dists.begin(), dists.end(), [&](double x) { return x <= r - 1e-5; });
      const auto maybe_inside = std::count_if(dists.begin(), dists.end(), [&](double x) { return x <= r + 1e-5; });
      EXPECT_GE(static_cast<std::ptrdiff_t>(within.size()), clearly_inside);
      EXPECT_LE(static_cast<std::ptrdiff_t>(within.size()), maybe_inside);
    }
  }
  for (std::size_t i = 0; i < tree.size(); ++i) {
    ASSERT_EQ(tree.points()[i], all[tree.OriginalIndex(i)]) << i;
  }
  // Build replaces everything with one tree.
  tree.Build(RandomPoints(rng, 10));
  EXPECT_EQ(tree.size(), 10u);
  EXPECT_EQ(tree.tree_count(), 1u);
}

TEST(KdTreeTest, ForestCloud) {
  ForestOptions fo;
  fo.pillar_count = 100;
  Rng rng(3);
  const Forest forest = GenerateForest(fo, rng);
  RawPointStore brute;
  brute.Append(forest.cloud);
  const KdTree tree(forest.cloud);
  for (int q = 0; q < 200; ++q) {
    const Vec3 query = rng.UniformInBox(fo.bounds);
    const double d = tree.NearestDistance(query);
    EXPECT_NEAR(d, brute.NearestDistanceBruteForce(query), 1e-5 * (1 + d));  // float scan
  }
}

}  // namespace
}  // namespace aloft
