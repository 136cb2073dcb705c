#include "planners/corridor/convex_cluster.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "planners/common/rng.h"
#include "planners/corridor/cluster_rounds.h"
#include "planners/search/fast_marching.h"
#include "tests/planners/cuda_device.h"
#include "tests/planners/forest_scene.h"

namespace aloft {
namespace {

using Key = std::tuple<int, int, int>;
Key KeyOf(const Index3& g) { return {g.x(), g.y(), g.z()}; }

// The voxels whose interior the segment between the centres of a and b
// crosses, by sampling it `per_voxel` times per voxel of its length (points
// within 1e-9 of a voxel face are not counted: those are the edges and
// corners a segment only touches).
std::set<Key> SampledVoxels(const Index3& a, const Index3& b, int per_voxel = 2000) {
  std::set<Key> out;
  const Vec3 pa = a.cast<double>() + Vec3::Constant(0.5), pb = b.cast<double>() + Vec3::Constant(0.5);
  const int n = std::max(1, static_cast<int>(std::ceil(per_voxel * (pb - pa).lpNorm<1>())));
  for (int i = 0; i <= n; ++i) {
    const Vec3 p = pa + (pb - pa) * (static_cast<double>(i) / n);
    const Vec3 f = p - p.array().floor().matrix();
    if ((f.array() < 1e-9).any() || (f.array() > 1 - 1e-9).any()) continue;
    out.insert({static_cast<int>(std::floor(p.x())), static_cast<int>(std::floor(p.y())), static_cast<int>(std::floor(p.z()))});
  }
  return out;
}

TEST(ConvexClusterTest, TraversalVisitsExactlyTheVoxelsTheSegmentCrosses) {
  Rng rng(3);
  for (int trial = 0; trial < 300; ++trial) {
    const Index3 a(static_cast<int>(rng.Uniform(-6, 6)), static_cast<int>(rng.Uniform(-6, 6)),
                   static_cast<int>(rng.Uniform(-6, 6)));
    // Every fourth pair on a diagonal, where the segment meets edges and corners.
    Index3 b(static_cast<int>(rng.Uniform(-6, 6)), static_cast<int>(rng.Uniform(-6, 6)),
             static_cast<int>(rng.Uniform(-6, 6)));
    if (trial % 4 == 0) b = a + Index3(3, -3, 3) * (trial % 8 == 0 ? 1 : 2);
    std::vector<Index3> visited;
    ASSERT_TRUE(TraverseVoxels(a, b, [&](const Index3& g) {
      visited.push_back(g);
      return true;
    }));
    ASSERT_EQ(visited.front(), a);
    ASSERT_EQ(visited.back(), b);
    std::set<Key> got;
    for (std::size_t i = 0; i < visited.size(); ++i) {
      got.insert(KeyOf(visited[i]));
      if (i > 0) {
        EXPECT_LE((visited[i] - visited[i - 1]).cwiseAbs().maxCoeff(), 1);
      }
    }
    EXPECT_EQ(got.size(), visited.size()) << "a voxel visited twice";
    EXPECT_EQ(got, SampledVoxels(a, b)) << "trial " << trial;
  }
  // The visitor stops it.
  int seen = 0;
  EXPECT_FALSE(TraverseVoxels(Index3(0, 0, 0), Index3(9, 0, 0), [&](const Index3&) { return ++seen < 3; }));
  EXPECT_EQ(seen, 3);
}

// Long segments, up to the traversal's range (2^20 voxels an axis, where
// its scaled crossing times near 2^61): the voxels come in the order of the
// exact crossing times (2k + 1) / (2 |d_i|), merged by cross-multiplication
// (the way the traversal compared them before it scaled them to one
// denominator), ties (edges, corners) crossed together.
TEST(ConvexClusterTest, LongTraversalsCrossFacesInTheExactOrder) {
  Rng rng(11);
  const int range = (1 << 20) - 1;
  const std::vector<Index3> extents = {
      Index3(range, range - 3, range - 1), Index3(range, range, range), Index3(range, 0, 3),
      Index3(static_cast<int>(rng.UniformInt(1, range)), -static_cast<int>(rng.UniformInt(1, range)),
             static_cast<int>(rng.UniformInt(1, range))),
      Index3(-static_cast<int>(rng.UniformInt(1, range)), static_cast<int>(rng.UniformInt(1, 1000)),
             static_cast<int>(rng.UniformInt(1, range)))};
  for (const Index3& d : extents) {
    const Index3 a(-7, 5, 3), b = a + d;
    struct Crossing {
      int axis;
      std::int64_t k;  // the k-th face on this axis
    };
    std::vector<Crossing> crossings;
    for (int i = 0; i < 3; ++i) {
      for (std::int64_t k = 0; k < std::abs(d[i]); ++k) crossings.push_back({i, k});
    }
    // (2k + 1) / (2 L_i) < (2m + 1) / (2 L_j), exactly.
    const auto earlier = [&](const Crossing& p, const Crossing& q) {
      return (2 * p.k + 1) * std::abs(d[q.axis]) < (2 * q.k + 1) * std::abs(d[p.axis]);  // under 2^41
    };
    std::sort(crossings.begin(), crossings.end(), earlier);
    std::vector<Index3> expected = {a};
    Index3 g = a;
    for (std::size_t c = 0; c < crossings.size(); ++c) {
      g[crossings[c].axis] += d[crossings[c].axis] > 0 ? 1 : -1;
      const bool tie_next = c + 1 < crossings.size() && !earlier(crossings[c], crossings[c + 1]);
      if (!tie_next) expected.push_back(g);
    }
    std::size_t n = 0;
    bool same = true;
    ASSERT_TRUE(TraverseVoxels(a, b, [&](const Index3& v) {
      same = same && n < expected.size() && v == expected[n];
      ++n;
      return same;
    })) << "d = " << d.transpose() << ": differs at voxel " << n - 1;
    EXPECT_EQ(n, expected.size()) << "d = " << d.transpose();
  }
}

// A 6 x 6 x 3 m room at 0.2 m with pillars and a beam: the seed's cluster
// under every combination of the three techniques.
EsdfMap Room() {
  return testing::GridScene(Index3(30, 30, 15), 0.2, [](const Index3& g) {
    const bool pillar_a = g.x() >= 8 && g.x() <= 10 && g.y() >= 6 && g.y() <= 9;
    const bool pillar_b = g.x() >= 19 && g.x() <= 20 && g.y() >= 17 && g.y() <= 22;
    const bool beam = g.z() >= 10 && g.z() <= 11 && g.y() >= 12 && g.y() <= 13;
    const bool walls = g.x() == 0 || g.y() == 0 || g.x() == 29 || g.y() == 29 || g.z() == 0 || g.z() == 14;
    return pillar_a || pillar_b || beam || walls;
  });
}

ConvexClusterOptions Plain() {
  ConvexClusterOptions o;
  o.robot_radius_m = 0.2;
  o.cube_initialization = false;
  o.early_termination = false;
  o.outer_selection = false;
  return o;
}

std::set<Key> Voxels(const ConvexCluster& c) {
  std::set<Key> out;
  for (const Index3& g : c.voxels) out.insert(KeyOf(g));
  return out;
}

// Convex and free: every cluster voxel is traversable, and the segment
// between any two of them crosses traversable voxels only (brute force,
// by sampling, over every pair of a subsample). The polytope holds every
// voxel's centre.
void ExpectConvexAndFree(const EsdfMap& esdf, const ConvexCluster& c, const ConvexClusterOptions& o) {
  for (const Index3& g : c.voxels) ASSERT_TRUE(Traversable(esdf, g, o.robot_radius_m, o.margin_m));
  const std::size_t stride = std::max<std::size_t>(1, c.voxels.size() / 80);
  for (std::size_t i = 0; i < c.voxels.size(); i += stride) {
    for (std::size_t j = i + stride; j < c.voxels.size(); j += stride) {
      for (const Key& k : SampledVoxels(c.voxels[i], c.voxels[j], 20)) {
        const Index3 g(std::get<0>(k), std::get<1>(k), std::get<2>(k));
        ASSERT_TRUE(Traversable(esdf, g, o.robot_radius_m, o.margin_m))
            << "segment " << i << "-" << j << " crosses a blocked voxel";
      }
    }
  }
  for (const Index3& g : c.voxels) {
    const Vec3 p = esdf.CenterOf(g);
    ASSERT_LE((c.polytope.normals * p - c.polytope.offsets_m).maxCoeff(), 1e-9);
  }
  for (Eigen::Index r = 0; r < c.polytope.normals.rows(); ++r) EXPECT_NEAR(c.polytope.normals.row(r).norm(), 1.0, 1e-9);
}

TEST(ConvexClusterTest, ClustersAreConvexFreeAndTheTechniquesAgreeWithThePlainAlgorithm) {
  const EsdfMap esdf = Room();
  for (const Vec3& seed : {Vec3(3.0, 3.0, 1.5), Vec3(1.5, 4.5, 1.0), Vec3(4.9, 1.1, 0.7)}) {
    ConvexClusterOptions plain = Plain();
    plain.max_half_extent_m = 1.6;
    auto reference = InflateConvexCluster(esdf, seed, plain);
    ASSERT_TRUE(reference.ok()) << reference.status();
    ASSERT_GT(reference->voxels.size(), 50u);
    ExpectConvexAndFree(esdf, *reference, plain);
    // Early termination and outer-voxel selection, each and both, from the
    // seed alone: the same cluster, with fewer ray voxels.
    for (const auto& [early, outer] : {std::pair{true, false}, {false, true}, {true, true}}) {
      ConvexClusterOptions o = plain;
      o.early_termination = early;
      o.outer_selection = outer;
      auto fast = InflateConvexCluster(esdf, seed, o);
      ASSERT_TRUE(fast.ok()) << fast.status();
      EXPECT_EQ(Voxels(*fast), Voxels(*reference)) << "early " << early << " outer " << outer;
      EXPECT_LT(fast->stats.ray_voxels, reference->stats.ray_voxels);
    }
    // From the cube: convex and free, and the three techniques together
    // give what the plain algorithm gives from the same cube.
    ConvexClusterOptions cube_plain = plain;
    cube_plain.cube_initialization = true;
    ConvexClusterOptions all_three = cube_plain;
    all_three.early_termination = all_three.outer_selection = true;
    auto from_cube = InflateConvexCluster(esdf, seed, cube_plain);
    auto all = InflateConvexCluster(esdf, seed, all_three);
    ASSERT_TRUE(from_cube.ok() && all.ok());
    ExpectConvexAndFree(esdf, *all, cube_plain);
    EXPECT_EQ(Voxels(*all), Voxels(*from_cube));
    EXPECT_GT(all->stats.initial_voxels, 1);
    std::printf("seed (%.1f, %.1f, %.1f): plain %zu voxels, %lld ray voxels; all three %zu voxels, %lld ray voxels\n",
                seed.x(), seed.y(), seed.z(), reference->voxels.size(),
                static_cast<long long>(reference->stats.ray_voxels), all->voxels.size(),
                static_cast<long long>(all->stats.ray_voxels));
  }
}

// The parallel rounds of Alg. 7-9 reproduce the serial clusters on random
// forests: exactly without the techniques (and from the cube), and the
// same convex, free clusters with them.
TEST(ConvexClusterTest, TheParallelVersionEqualsTheSerialOne) {
  for (const std::uint64_t seed : {1, 2}) {
    const testing::ForestScene scene = testing::MakeForestScene(Vec3(8, 8, 3), 25, 0.8, seed);
    for (const bool cube : {false, true}) {
      ConvexClusterOptions serial = Plain();
      serial.max_half_extent_m = 1.4;
      serial.cube_initialization = cube;
      ConvexClusterOptions parallel = serial;
      parallel.threads = 3;
      const Vec3 seed_m(1.5, 4.0, 1.5);  // on the kept-clear lane
      auto a = InflateConvexCluster(scene.esdf, seed_m, serial);
      auto b = InflateConvexCluster(scene.esdf, seed_m, parallel);
      ASSERT_TRUE(a.ok() && b.ok()) << a.status() << " " << b.status();
      EXPECT_EQ(a->voxels, b->voxels) << "seed " << seed << " cube " << cube;
      EXPECT_EQ(a->polytope.normals.rows(), b->polytope.normals.rows());
    }
    ConvexClusterOptions fast;
    fast.robot_radius_m = 0.2;
    fast.threads = 3;
    auto c = InflateConvexCluster(scene.esdf, Vec3(1.5, 4.0, 1.5), fast);
    ASSERT_TRUE(c.ok()) << c.status();
    ExpectConvexAndFree(scene.esdf, *c, fast);
  }
}

// Alg. 9's bookkeeping: a conflict bit per earlier candidate, rows of
// 32-bit words; a candidate is blocked by a joined one it conflicts with,
// across word boundaries, and by no other.
TEST(ConvexClusterTest, RoundVerdictsKeepConflictsPerEarlierCandidate) {
  cluster::RoundVerdicts v;
  v.Reset(70);
  ASSERT_EQ(v.words_per_row, 3u);
  v.SetConflict(69, 33);
  v.SetConflict(69, 0);
  v.SetConflict(40, 31);
  std::vector<std::uint32_t> joined(3, 0);
  const auto join = [&](std::size_t j) { joined[j / 32] |= std::uint32_t{1} << (j % 32); };
  join(32);
  join(1);
  EXPECT_FALSE(v.BlockedBy(69, joined));
  EXPECT_FALSE(v.BlockedBy(40, joined));
  join(33);
  EXPECT_TRUE(v.BlockedBy(69, joined));
  EXPECT_FALSE(v.BlockedBy(40, joined)) << "row 69's bits are not row 40's";
  join(31);
  EXPECT_TRUE(v.BlockedBy(40, joined));
  v.Reset(5);
  EXPECT_EQ(v.words_per_row, 1u);
  EXPECT_FALSE(v.BlockedBy(4, std::vector<std::uint32_t>(1, ~std::uint32_t{0}))) << "Reset clears the rows";
}

// Alg. 8 as the CUDA kernels compute it, block after block on the CPU:
// kThreadsPerBlock threads per candidate, one after another, phase 1
// (CastToTargets) for every candidate before phase 2 (CastToEarlier). A
// RoundDevice, so that InflateConvexCluster's device path (its targets,
// labels and triples, Alg. 9 on a device's verdicts) runs without a GPU.
class EmulatedBlocks final : public cluster::RoundDevice {
 public:
  // fail_after_rounds >= 0: the rounds after that many fail, as a device
  // error would.
  explicit EmulatedBlocks(int fail_after_rounds = -1) : fail_after_rounds_(fail_after_rounds) {}
  std::string name() const override { return "emulated CUDA blocks"; }
  absl::StatusOr<std::unique_ptr<cluster::RoundChecker>> Open(const cluster::RegionView& region) const override {
    return std::make_unique<Checker>(region, fail_after_rounds_);
  }

 private:
  class Checker final : public cluster::RoundChecker {
   public:
    Checker(const cluster::RegionView& region, int fail_after_rounds)
        : region_(region), fail_after_rounds_(fail_after_rounds) {}
    absl::Status Check(const std::uint8_t* labels, const int* candidates, std::size_t m, const int* targets,
                       std::size_t n, bool early, cluster::RoundVerdicts* out) override {
      if (fail_after_rounds_ >= 0 && rounds_++ >= fail_after_rounds_) return absl::InternalError("emulated device error");
      out->Reset(m);
      cluster::RegionView view = region_;
      view.label = labels;
      const int threads = cluster::kThreadsPerBlock;
      for (std::size_t block = 0; block < m; ++block) {
        int stop = 0;
        for (int t = 0; t < threads; ++t) {
          cluster::CastToTargets(view, candidates + 3 * block, targets, static_cast<int>(n), early, t, threads, &stop,
                                 &out->count);
        }
        out->passed[block] = stop == 0 ? 1 : 0;
      }
      for (std::size_t block = 0; block < m; ++block) {
        if (!out->passed[block]) continue;
        const auto conflict = [&](int j) { out->SetConflict(block, static_cast<std::size_t>(j)); };
        for (int t = 0; t < threads; ++t) {
          cluster::CastToEarlier(view, candidates, out->passed.data(), static_cast<int>(block), t, threads, conflict,
                                 &out->count);
        }
      }
      return absl::OkStatus();
    }

   private:
    cluster::RegionView region_;  // the inflation's own traversability, valid while it runs
    int fail_after_rounds_;
    int rounds_ = 0;
  };
  int fail_after_rounds_;
};

// The emulated kernels' verdicts are the plain loops': passed exactly when
// every ray to the targets is free, and a conflict bit exactly for each
// blocked ray to an earlier candidate that passed too. On random regions dense enough that
// some rays are blocked and some not, with more targets and candidates than
// a block has threads, with and without early termination at (randomly
// labelled) inner voxels.
TEST(ConvexClusterTest, TheKernelsSharesOfAlg8GiveThePlainVerdicts) {
  Rng rng(7);
  const int size[3] = {24, 20, 16};
  const std::size_t cells = static_cast<std::size_t>(size[0]) * size[1] * size[2];
  const EmulatedBlocks device;
  int passed_total = 0, conflicts_total = 0;
  for (int trial = 0; trial < 12; ++trial) {
    std::vector<std::uint8_t> free(cells), label(cells);
    const double blocked_fraction = 0.002 * (1 + trial);
    for (std::size_t s = 0; s < cells; ++s) {
      free[s] = rng.Uniform(0.0, 1.0) < blocked_fraction ? 0 : 1;
      label[s] = free[s] != 0 && rng.Uniform(0.0, 1.0) < 0.3 ? cluster::kInner : cluster::kOut;
    }
    const cluster::RegionView view{{-5, 3, 0}, {size[0], size[1], size[2]}, free.data(), label.data()};
    const auto random_free = [&](std::vector<int>* out, int count) {
      while (static_cast<int>(out->size()) < 3 * count) {
        const int g[3] = {view.lo[0] + static_cast<int>(rng.UniformInt(0, size[0] - 1)),
                          view.lo[1] + static_cast<int>(rng.UniformInt(0, size[1] - 1)),
                          view.lo[2] + static_cast<int>(rng.UniformInt(0, size[2] - 1))};
        if (view.Free(g)) out->insert(out->end(), g, g + 3);
      }
    };
    std::vector<int> candidates, targets;
    const int m = 150, n = 300;
    random_free(&candidates, m);
    random_free(&targets, n);
    const bool early = trial % 2 == 1;
    auto checker = device.Open(view);
    ASSERT_TRUE(checker.ok()) << checker.status();
    cluster::RoundVerdicts v;
    ASSERT_TRUE((*checker)->Check(label.data(), candidates.data(), m, targets.data(), n, early, &v).ok());
    cluster::RayCount count;
    for (int i = 0; i < m; ++i) {
      bool plain_passed = true;
      for (int t = 0; t < n && plain_passed; ++t) {
        plain_passed = cluster::RayFree(view, &candidates[3 * i], &targets[3 * t], early, &count);
      }
      ASSERT_EQ(v.passed[static_cast<std::size_t>(i)] != 0, plain_passed) << "trial " << trial << " candidate " << i;
      if (!plain_passed) continue;
      ++passed_total;
      for (int j = 0; j < m; ++j) {
        const bool plain = j < i && v.passed[static_cast<std::size_t>(j)] != 0 &&
                           !cluster::RayFree(view, &candidates[3 * i], &candidates[3 * j], false, &count);
        ASSERT_EQ(v.Conflict(static_cast<std::size_t>(i), static_cast<std::size_t>(j)), plain)
            << "trial " << trial << " candidates " << i << ", " << j;
        conflicts_total += plain ? 1 : 0;
      }
    }
  }
  // Both verdicts occur: the comparison is not vacuous.
  EXPECT_GT(passed_total, 100);
  EXPECT_LT(passed_total, 12 * 150 - 100);
  EXPECT_GT(conflicts_total, 100);
  std::printf("%d candidates passed, %d conflicts among them\n", passed_total, conflicts_total);
}

// Inflation on `device` gives the CPU rounds' clusters on random forests:
// exactly those of the threads, which resolve the same verdicts by the same
// Alg. 9, with and without the techniques, and the serial Alg. 5's without
// them; convex and free. The plain algorithm at 0.2 m only, where its CPU
// reference takes seconds rather than minutes; at 0.1 m rounds run to over
// a thousand candidates (many conflict words per row, more targets than a
// block has threads).
void ExpectTheCpuClusters(const std::shared_ptr<const cluster::RoundDevice>& device,
                          const std::vector<double>& resolutions_m) {
  for (const double resolution_m : resolutions_m) {
    for (const std::uint64_t seed : {1, 2, 3}) {
      const testing::ForestScene scene = testing::MakeForestScene(Vec3(8, 8, 3), 60, 0.6, seed, resolution_m);
      for (int variant = resolution_m < 0.15 ? 1 : 0; variant < 3; ++variant) {
        ConvexClusterOptions cpu = variant == 2 ? ConvexClusterOptions{} : Plain();
        cpu.robot_radius_m = 0.2;
        cpu.max_half_extent_m = resolution_m < 0.15 ? 1.0 : 1.4;
        cpu.cube_initialization = variant >= 1;
        cpu.threads = 3;
        ConvexClusterOptions on_device = cpu;
        on_device.device = device;
        ConvexClusterOptions serial = cpu;
        serial.threads = 1;
        const Vec3 seed_m(1.5, 4.0, 1.5);
        const auto a = InflateConvexCluster(scene.esdf, seed_m, cpu);
        const auto b = InflateConvexCluster(scene.esdf, seed_m, on_device);
        ASSERT_TRUE(a.ok() && b.ok()) << a.status() << " " << b.status();
        const std::string where = device->name() + ", resolution " + std::to_string(resolution_m) + " seed " +
                                  std::to_string(seed) + " variant " + std::to_string(variant);
        EXPECT_EQ(a->voxels, b->voxels) << where;
        EXPECT_EQ(a->stats.rounds, b->stats.rounds) << where;
        EXPECT_EQ(a->stats.candidates, b->stats.candidates) << where;
        EXPECT_EQ(a->polytope.normals.rows(), b->polytope.normals.rows()) << where;
        if (variant < 2) {
          const auto c = InflateConvexCluster(scene.esdf, seed_m, serial);
          ASSERT_TRUE(c.ok()) << c.status();
          EXPECT_EQ(c->voxels, b->voxels) << where;
        }
        ExpectConvexAndFree(scene.esdf, *b, on_device);
        std::printf("%s: %zu voxels, %d rounds, %lld rays on the device, %lld on the CPU threads\n", where.c_str(),
                    b->voxels.size(), b->stats.rounds, static_cast<long long>(b->stats.rays),
                    static_cast<long long>(a->stats.rays));
      }
    }
  }
}

// InflateConvexCluster's device path on the emulated kernel; and a device
// error ends the inflation with the device's status.
TEST(ConvexClusterTest, TheDevicePathGivesTheCpuClusters) {
  ExpectTheCpuClusters(std::make_shared<const EmulatedBlocks>(), {0.2});
  const testing::ForestScene scene = testing::MakeForestScene(Vec3(8, 8, 3), 60, 0.6, 1);
  ConvexClusterOptions o = Plain();
  o.robot_radius_m = 0.2;
  o.device = std::make_shared<const EmulatedBlocks>(/*fail_after_rounds=*/2);
  const auto failed = InflateConvexCluster(scene.esdf, Vec3(1.5, 4.0, 1.5), o);
  EXPECT_EQ(failed.status().code(), absl::StatusCode::kInternal);
  EXPECT_THAT(std::string(failed.status().message()), ::testing::HasSubstr("emulated device error"));
}

// The same on the CUDA GPU (cluster_cuda.cu), at both resolutions. Where no
// CUDA device answers, or aloft was built without CUDA, the device is
// refused as UNAVAILABLE with the reason and the comparison is skipped,
// unless ALOFT_REQUIRE_CUDA is set (as scripts/gpu_check.sh sets it on a
// GPU machine).
TEST(ConvexClusterTest, TheGpuVersionEqualsTheCpuOnes) {
  const auto device = testing::CudaDeviceOrWhyNot();
  if (!device.ok()) {
    if (std::getenv("ALOFT_REQUIRE_CUDA") != nullptr) FAIL() << "ALOFT_REQUIRE_CUDA is set: " << device.status();
    EXPECT_EQ(device.status().code(), absl::StatusCode::kUnavailable);
    EXPECT_THAT(std::string(device.status().message()), ::testing::HasSubstr("CUDA"));
    GTEST_SKIP() << device.status();
  }
  ExpectTheCpuClusters(*device, {0.2, 0.1});
}

TEST(ConvexClusterTest, BadSeedsAndOptionsAreRefused) {
  const EsdfMap esdf = Room();
  ConvexClusterOptions o;
  o.robot_radius_m = 0.2;
  EXPECT_EQ(InflateConvexCluster(esdf, Vec3(std::nan(""), 1, 1), o).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(InflateConvexCluster(esdf, Vec3(9, 9, 1), o).status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(InflateConvexCluster(esdf, Vec3(1.9, 1.5, 1.5), o).status().code(), absl::StatusCode::kFailedPrecondition)
      << "inside pillar a";
  o.max_half_extent_m = 0.0;
  EXPECT_EQ(InflateConvexCluster(esdf, Vec3(3, 3, 1.5), o).status().code(), absl::StatusCode::kInvalidArgument);
  o.max_half_extent_m = 1e6;  // 5e6 voxels: over the traversal's range
  EXPECT_EQ(InflateConvexCluster(esdf, Vec3(3, 3, 1.5), o).status().code(), absl::StatusCode::kInvalidArgument);
  o.max_half_extent_m = 3.0;
  o.threads = 0;
  EXPECT_EQ(InflateConvexCluster(esdf, Vec3(3, 3, 1.5), o).status().code(), absl::StatusCode::kInvalidArgument);
  o.threads = 1;
  o.hull_half_width_voxels = 0.0;
  EXPECT_EQ(InflateConvexCluster(esdf, Vec3(3, 3, 1.5), o).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace aloft
