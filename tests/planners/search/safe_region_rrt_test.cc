#include "planners/search/safe_region_rrt.h"

#include <cmath>
#include <limits>
#include <set>
#include <tuple>

#include <gtest/gtest.h>

#include "planners/map/forest.h"

namespace aloft {
namespace {

Forest MakeForest(std::uint64_t seed) {
  ForestOptions fo;
  fo.bounds = {Vec3(0, 0, 0), Vec3(20, 10, 4)};
  fo.pillar_count = 50;
  fo.max_height_m = 4.0;
  fo.surface_spacing_m = 0.15;
  Rng rng(seed);
  return GenerateForest(fo, rng);
}

double BruteNearest(const Forest& f, const Vec3& p) {
  double best = std::numeric_limits<double>::infinity();
  for (const Point3f& q : f.cloud) best = std::min(best, (q.cast<double>() - p).norm());
  return best;
}

// A point with at least 0.6 m clearance near x = x0 (scanning y).
Vec3 FreeNear(const Forest& f, double x0) {
  for (double y = 5.0; y < 10.0; y += 0.25) {
    for (const double yy : {y, 10.0 - y}) {
      const Vec3 p(x0, yy, 1.5);
      if (BruteNearest(f, p) >= 0.6) return p;
    }
  }
  return Vec3(x0, 5, 1.5);
}

SafeRegionRrtOptions Options() {
  SafeRegionRrtOptions o;
  o.bounds = {Vec3(0, 0, 0.3), Vec3(20, 10, 3.7)};
  o.margin_m = 0.3;
  return o;
}

TEST(SafeRegionRrtTest, TreeOfOverlappingFreeSpheresReachesTheGoal) {
  for (const std::uint64_t seed : {1, 2, 3}) {
    const Forest forest = MakeForest(seed);
    const KdTree tree(forest.cloud);
    Rng rng(seed + 10);
    const Vec3 start = FreeNear(forest, 0.5), goal = FreeNear(forest, 19.5);
    auto r = PlanSafeRegionRrt(tree, start, goal, Options(), rng);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_TRUE(r->reached) << "seed " << seed;
    // Every sphere is free by brute force against the cloud, every edge is
    // an overlap, and costs add up along the edges.
    for (std::size_t i = 0; i < r->tree.size(); ++i) {
      const SafeRegionNode& n = r->tree[i];
      EXPECT_LE(n.sphere.radius_m, BruteNearest(forest, n.sphere.center_m) - 0.3 + 1e-5) << i;
      if (n.parent < 0) continue;
      const SafeRegionNode& p = r->tree[static_cast<std::size_t>(n.parent)];
      const double d = (n.sphere.center_m - p.sphere.center_m).norm();
      EXPECT_LT(d, n.sphere.radius_m + p.sphere.radius_m) << i;
      EXPECT_NEAR(n.cost_m, p.cost_m + d, 1e-9) << i;
    }
    ASSERT_GE(r->corridor.size(), 2u);
    EXPECT_LE((r->corridor.front().center_m - start).norm(), r->corridor.front().radius_m + 1e-9);
    EXPECT_LE((r->corridor.back().center_m - goal).norm(), r->corridor.back().radius_m + 1e-9);
    for (std::size_t j = 0; j + 1 < r->corridor.size(); ++j) {
      EXPECT_LT((r->corridor[j].center_m - r->corridor[j + 1].center_m).norm(),
                r->corridor[j].radius_m + r->corridor[j + 1].radius_m);
    }
    EXPECT_GE(r->path_cost_m, (goal - start).norm() - 1e-9);
    // Refinement (rewiring, informed samples) never makes the path longer.
    EXPECT_LE(r->path_cost_m, r->first_path_cost_m + 1e-9);
  }
}

// The resampled corridor: fewer spheres than the tree's chain, each free by
// brute force against the cloud and inside the bounds, consecutive ones
// overlapping at least the asked depth (or half the smaller radius), the
// first holding the start and the last the goal; with candidates off the
// line as well, each of those holds, and there are never more spheres than
// on the line alone (and fewer on most maps).
TEST(SafeRegionRrtTest, ResampledCorridorIsFewerSaferOverlappingSpheres) {
  int fewer = 0, fewer_off_line = 0;
  std::size_t on_line_total = 0, off_line_total = 0;
  for (const std::uint64_t seed : {1, 2, 3, 4}) {
    const Forest forest = MakeForest(seed);
    const KdTree tree(forest.cloud);
    Rng rng(seed + 20);
    const Vec3 start = FreeNear(forest, 0.5), goal = FreeNear(forest, 19.5);
    const SafeRegionRrtOptions o = Options();
    auto r = PlanSafeRegionRrt(tree, start, goal, o, rng);
    ASSERT_TRUE(r.ok() && r->reached) << "seed " << seed;
    const std::vector<Sphere> on_line = ResampleCorridor(tree, r->corridor, start, goal, o, 0.2, 0.1);
    const std::vector<Sphere> off_line = ResampleCorridor(tree, r->corridor, start, goal, o, 0.2, 0.1, 0.0, true);
    EXPECT_LE(off_line.size(), on_line.size()) << "seed " << seed;
    fewer_off_line += off_line.size() < on_line.size();
    on_line_total += on_line.size();
    off_line_total += off_line.size();
    for (const std::vector<Sphere>* corridor : {&on_line, &off_line}) {
      const std::vector<Sphere>& c = *corridor;
      SCOPED_TRACE(corridor == &on_line ? "on the line" : "off the line too");
      ASSERT_FALSE(c.empty());
      EXPECT_LE(c.size(), r->corridor.size());
      fewer += corridor == &on_line && c.size() < r->corridor.size();
      EXPECT_LT((c.front().center_m - start).norm(), c.front().radius_m + 1e-9);
      EXPECT_LT((c.back().center_m - goal).norm(), c.back().radius_m);
      for (std::size_t j = 0; j < c.size(); ++j) {
        EXPECT_LE(c[j].radius_m, BruteNearest(forest, c[j].center_m) - o.margin_m + 1e-5) << j;
        EXPECT_GE(c[j].radius_m, o.min_radius_m) << j;
        EXPECT_TRUE(((c[j].center_m.array() - c[j].radius_m) >= o.bounds.min_m.array() - 1e-9).all() &&
                    ((c[j].center_m.array() + c[j].radius_m) <= o.bounds.max_m.array() + 1e-9).all())
            << j;
        if (j == 0) continue;
        const double depth = c[j - 1].radius_m + c[j].radius_m - (c[j].center_m - c[j - 1].center_m).norm();
        EXPECT_GT(depth, 0.0) << j;
      }
    }
  }
  EXPECT_GE(fewer, 3);
  EXPECT_GE(fewer_off_line, 3);
  std::printf("resampled spheres over 4 maps: %zu on the line, %zu with candidates off it\n", on_line_total,
              off_line_total);
}

// A wall across the whole volume, pierced by a 2 m tube of 1 m square
// section: inside it only centres within ~5 cm of the axis hold a sphere of
// the minimum radius. Steering towards an off-axis goal puts the new centres
// off the axis; retraction moves them back.
TEST(SafeRegionRrtTest, RetractionThreadsANarrowTube) {
  std::vector<Point3f> cloud;
  for (float x = -1.0f; x <= 1.0f + 1e-6f; x += 0.05f) {
    for (float t = -0.5f; t <= 0.5f + 1e-6f; t += 0.05f) {
      cloud.emplace_back(x, t, -0.5f);
      cloud.emplace_back(x, t, 0.5f);
      cloud.emplace_back(x, -0.5f, t);
      cloud.emplace_back(x, 0.5f, t);
    }
  }
  for (const float x : {-1.0f, 1.0f}) {
    for (float y = -3.0f; y <= 3.0f + 1e-6f; y += 0.1f) {
      for (float z = -3.0f; z <= 3.0f + 1e-6f; z += 0.1f) {
        if (std::abs(y) < 0.5f && std::abs(z) < 0.5f) continue;
        cloud.emplace_back(x, y, z);
      }
    }
  }
  const KdTree map(cloud);
  SafeRegionRrtOptions o;
  o.bounds = {Vec3(-4, -3, -3), Vec3(4, 3, 3)};
  o.margin_m = 0.35;
  o.max_iterations = 20000;
  const Vec3 start(-3, -1.5, 1.0), goal(3, 2.0, -1.0);
  int reached_with = 0, reached_without = 0;
  for (const std::uint64_t seed : {1, 2, 3}) {
    Rng a(seed), b(seed);
    SafeRegionRrtOptions plain = o;
    plain.retract_small_spheres = false;
    auto with = PlanSafeRegionRrt(map, start, goal, o, a);
    auto without = PlanSafeRegionRrt(map, start, goal, plain, b);
    ASSERT_TRUE(with.ok() && without.ok());
    reached_with += with->reached;
    reached_without += without->reached;
    // Every sphere, retracted or not, is free and overlaps its parent.
    for (const SafeRegionNode& n : with->tree) {
      EXPECT_LE(n.sphere.radius_m, map.NearestDistance(n.sphere.center_m) - o.margin_m + 1e-9);
      EXPECT_GE(n.sphere.radius_m, o.min_radius_m);
      if (n.parent < 0) continue;
      const Sphere& p = with->tree[static_cast<std::size_t>(n.parent)].sphere;
      EXPECT_LT((n.sphere.center_m - p.center_m).norm(), n.sphere.radius_m + p.radius_m);
    }
  }
  std::printf("tube: reached %d of 3 with retraction, %d without\n", reached_with, reached_without);
  EXPECT_EQ(reached_with, 3);
  EXPECT_GT(reached_with, reached_without);  // seeded: 3 against 1
}

TEST(SafeRegionRrtTest, LongerRefinementShortensThePath) {
  const Forest forest = MakeForest(5);
  const KdTree tree(forest.cloud);
  const Vec3 start = FreeNear(forest, 0.5), goal = FreeNear(forest, 19.5);
  double previous = std::numeric_limits<double>::infinity();
  int improved = 0;
  for (const int refine : {0, 300, 3000}) {
    SafeRegionRrtOptions o = Options();
    o.refine_iterations = refine;
    Rng rng(21);  // the same tree up to the first solution
    auto r = PlanSafeRegionRrt(tree, start, goal, o, rng);
    ASSERT_TRUE(r.ok() && r->reached);
    EXPECT_LE(r->path_cost_m, previous + 1e-9) << refine;
    improved += r->path_cost_m < previous - 1e-6 ? 1 : 0;
    previous = r->path_cost_m;
  }
  EXPECT_GE(improved, 2);  // the first run counts as an improvement on infinity
}

TEST(SafeRegionRrtTest, SeededRunsRepeatAndBadInputIsRefused) {
  const Forest forest = MakeForest(4);
  const KdTree tree(forest.cloud);
  Rng a(7), b(7);
  const Vec3 start = FreeNear(forest, 0.5), goal = FreeNear(forest, 19.5);
  auto ra = PlanSafeRegionRrt(tree, start, goal, Options(), a);
  auto rb = PlanSafeRegionRrt(tree, start, goal, Options(), b);
  ASSERT_TRUE(ra.ok() && rb.ok());
  ASSERT_EQ(ra->corridor.size(), rb->corridor.size());
  for (std::size_t j = 0; j < ra->corridor.size(); ++j) {
    EXPECT_EQ(ra->corridor[j].center_m, rb->corridor[j].center_m);
  }
  Rng c(1);
  Vec3 on_point = forest.cloud.front().cast<double>();
  for (const Point3f& q : forest.cloud) {
    if (Options().bounds.Contains(q.cast<double>())) {
      on_point = q.cast<double>();
      break;
    }
  }
  EXPECT_EQ(PlanSafeRegionRrt(tree, on_point, goal, Options(), c).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(PlanSafeRegionRrt(tree, Vec3(-1, 5, 1.5), goal, Options(), c).status().code(),
            absl::StatusCode::kOutOfRange);
  // Every sphere stays inside the sampling bounds.
  for (const SafeRegionNode& n : ra->tree) {
    EXPECT_GE((n.sphere.center_m - Options().bounds.min_m).minCoeff(), n.sphere.radius_m - 1e-12);
    EXPECT_GE((Options().bounds.max_m - n.sphere.center_m).minCoeff(), n.sphere.radius_m - 1e-12);
  }
  // A required overlap makes every edge at least that deep.
  SafeRegionRrtOptions deep = Options();
  deep.min_overlap_m = 0.1;
  Rng d(3);
  auto rd = PlanSafeRegionRrt(tree, start, goal, deep, d);
  ASSERT_TRUE(rd.ok());
  for (const SafeRegionNode& n : rd->tree) {
    if (n.parent < 0) continue;
    const SafeRegionNode& p = rd->tree[static_cast<std::size_t>(n.parent)];
    EXPECT_LE((n.sphere.center_m - p.sphere.center_m).norm(), n.sphere.radius_m + p.sphere.radius_m - 0.1 + 1e-9);
  }
  SafeRegionRrtOptions bad = Options();
  bad.min_radius_m = 0.0;
  EXPECT_EQ(PlanSafeRegionRrt(tree, start, goal, bad, c).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// Every sphere is free against `cloud` (brute force), every edge an
// overlap, every node reaches the root (no cycles), costs add up.
void ExpectValidTree(const std::vector<SafeRegionNode>& nodes, const std::vector<Point3f>& cloud, double margin_m) {
  int roots = 0;
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    const SafeRegionNode& n = nodes[i];
    double nearest = std::numeric_limits<double>::infinity();
    for (const Point3f& q : cloud) nearest = std::min(nearest, (q.cast<double>() - n.sphere.center_m).norm());
    EXPECT_LE(n.sphere.radius_m, std::max(nearest - margin_m, 0.0) + 1e-5) << i;
    if (n.parent < 0) {
      ++roots;
      EXPECT_EQ(n.cost_m, 0.0);
      continue;
    }
    const SafeRegionNode& p = nodes[static_cast<std::size_t>(n.parent)];
    const double d = (n.sphere.center_m - p.sphere.center_m).norm();
    EXPECT_LT(d, n.sphere.radius_m + p.sphere.radius_m) << i;
    EXPECT_NEAR(n.cost_m, p.cost_m + d, 1e-9) << i;
    int steps = 0;
    for (int k = static_cast<int>(i); k >= 0 && steps <= static_cast<int>(nodes.size()); k = nodes[static_cast<std::size_t>(k)].parent) ++steps;
    EXPECT_LE(steps, static_cast<int>(nodes.size())) << "cycle at " << i;
  }
  EXPECT_EQ(roots, 1);
}

using Key = std::tuple<double, double, double>;
Key KeyOf(const Vec3& c) { return {c.x(), c.y(), c.z()}; }

TEST(SafeRegionTreeTest, RefinementAcrossCallsNeverLengthensTheBestPath) {
  const Forest forest = MakeForest(4);
  const KdTree map(forest.cloud);
  const Vec3 start = FreeNear(forest, 0.5), goal = FreeNear(forest, 19.5);
  SafeRegionRrtOptions o = Options();
  o.max_iterations = 400;  // a small budget per call
  o.refine_iterations = 400;
  auto tree = SafeRegionTree::Create(map, start, goal, o);
  ASSERT_TRUE(tree.ok());
  Rng rng(4);
  double best = std::numeric_limits<double>::infinity();
  int calls_reached = 0;
  for (int call = 0; call < 12; ++call) {
    ASSERT_TRUE(tree->Grow(map, o, rng).ok());
    if (!tree->reached()) continue;
    ++calls_reached;
    EXPECT_LE(tree->best_cost_m(), best + 1e-12) << "call " << call;
    best = tree->best_cost_m();
    // Branch and bound removes nodes but never the best path.
    const int removed = tree->Prune();
    EXPECT_GE(removed, 0);
    EXPECT_NEAR(tree->best_cost_m(), best, 1e-12);
    for (const SafeRegionNode& n : tree->nodes()) {
      EXPECT_LE(n.cost_m + (goal - n.sphere.center_m).norm(), best + 1e-9);
    }
  }
  EXPECT_GE(calls_reached, 6);
  ExpectValidTree(tree->nodes(), forest.cloud, o.margin_m);
  const SafeRegionRrtResult r = tree->Result();
  ASSERT_TRUE(r.reached);
  EXPECT_LE(r.path_cost_m, r.first_path_cost_m + 1e-12);
}

TEST(SafeRegionTreeTest, AnObstacleInTheCorridorCutsExactlyTheBranchesItInvalidates) {
  const Forest forest = MakeForest(5);
  std::vector<Point3f> cloud = forest.cloud;
  const KdTree map(cloud);
  const Vec3 start = FreeNear(forest, 0.5), goal = FreeNear(forest, 19.5);
  SafeRegionRrtOptions o = Options();
  auto tree = SafeRegionTree::Create(map, start, goal, o);
  ASSERT_TRUE(tree.ok());
  Rng rng(5);
  ASSERT_TRUE(tree->Grow(map, o, rng).ok());
  ASSERT_TRUE(tree->reached());
  const SafeRegionRrtResult before = tree->Result();
  // A 0.6 m ball of points at the centre of the corridor's middle sphere.
  const Vec3 c = before.corridor[before.corridor.size() / 2].center_m;
  for (int k = 0; k < 400; ++k) {
    Vec3 u(rng.Normal(), rng.Normal(), rng.Normal());
    cloud.push_back((c + 0.3 * u.normalized() * rng.Uniform(0.0, 1.0)).cast<float>());
  }
  const KdTree changed(cloud);
  // The expected survivors, by brute force: new radius min(r, d - margin);
  // a node is invalid below min_radius or without overlap with its
  // (re-measured) parent; everything below an invalid node goes too.
  const std::vector<SafeRegionNode>& nodes = before.tree;
  std::vector<double> r_new(nodes.size());
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    double nearest = std::numeric_limits<double>::infinity();
    for (const Point3f& q : cloud) nearest = std::min(nearest, (q.cast<double>() - nodes[i].sphere.center_m).norm());
    r_new[i] = std::max(std::min(nodes[i].sphere.radius_m, std::min(nearest - o.margin_m, o.max_radius_m)), 0.0);
  }
  std::set<Key> expected;
  for (std::size_t i = 0; i < nodes.size(); ++i) {
    bool ok = true;
    for (int k = static_cast<int>(i); k >= 0 && ok; k = nodes[static_cast<std::size_t>(k)].parent) {
      const SafeRegionNode& n = nodes[static_cast<std::size_t>(k)];
      if (n.parent < 0) break;
      const SafeRegionNode& p = nodes[static_cast<std::size_t>(n.parent)];
      const double d = (n.sphere.center_m - p.sphere.center_m).norm();
      ok = r_new[static_cast<std::size_t>(k)] >= o.min_radius_m &&
           d < r_new[static_cast<std::size_t>(k)] + r_new[static_cast<std::size_t>(n.parent)];
    }
    if (ok) expected.insert(KeyOf(nodes[i].sphere.center_m));
  }
  ASSERT_LT(expected.size(), nodes.size());  // the ball did cut something
  const SafeRegionRevalidation stats = tree->Revalidate(changed, o);
  EXPECT_EQ(stats.cut, static_cast<int>(nodes.size() - expected.size()));
  EXPECT_GT(stats.shrunk, 0);
  std::set<Key> kept;
  for (const SafeRegionNode& n : tree->nodes()) kept.insert(KeyOf(n.sphere.center_m));
  EXPECT_EQ(kept, expected);
  ExpectValidTree(tree->nodes(), cloud, o.margin_m);
  // Growing again on the new map finds a valid corridor around the ball.
  for (int call = 0; call < 5 && !tree->reached(); ++call) ASSERT_TRUE(tree->Grow(changed, o, rng).ok());
  ASSERT_TRUE(tree->reached());
  ExpectValidTree(tree->nodes(), cloud, o.margin_m);
  const SafeRegionRrtResult after = tree->Result();
  EXPECT_LE((after.corridor.back().center_m - goal).norm(), after.corridor.back().radius_m);
}

TEST(SafeRegionTreeTest, RerootingMovesTheRootAndKeepsTheTreeValid) {
  const Forest forest = MakeForest(6);
  const KdTree map(forest.cloud);
  const Vec3 start = FreeNear(forest, 0.5), goal = FreeNear(forest, 19.5);
  auto tree = SafeRegionTree::Create(map, start, goal, Options());
  ASSERT_TRUE(tree.ok());
  Rng rng(6);
  ASSERT_TRUE(tree->Grow(map, Options(), rng).ok());
  ASSERT_TRUE(tree->reached());
  const SafeRegionRrtResult before = tree->Result();
  // The vehicle committed to the first part: the end of it is inside the
  // corridor's third sphere.
  const Vec3 committed_end = before.corridor[std::min<std::size_t>(2, before.corridor.size() - 1)].center_m;
  ASSERT_TRUE(tree->Reroot(committed_end).ok());
  ExpectValidTree(tree->nodes(), forest.cloud, Options().margin_m);
  const SafeRegionRrtResult after = tree->Result();
  ASSERT_TRUE(after.reached);
  EXPECT_LE((committed_end - after.corridor.front().center_m).norm(), after.corridor.front().radius_m);
  EXPECT_EQ(after.tree.size(), before.tree.size());  // nothing lost
  EXPECT_LT(after.path_cost_m, before.path_cost_m);  // part of the way is flown
  EXPECT_EQ(tree->Reroot(Vec3(-50, -50, -50)).code(), absl::StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace aloft
