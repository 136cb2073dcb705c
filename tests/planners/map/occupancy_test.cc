#include "planners/map/occupancy.h"

#include <cmath>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "planners/common/rng.h"

namespace aloft {
namespace {

// A wall x = 4.05 m, y in [1, 3], z in [0.5, 1.5], every 0.05 m.
std::vector<Point3f> Wall() {
  std::vector<Point3f> wall;
  for (int i = 0; i <= 40; ++i) {
    for (int j = 0; j <= 20; ++j) {
      wall.emplace_back(4.05f, 1.0f + 0.05f * static_cast<float>(i) + 0.01f, 0.5f + 0.05f * static_cast<float>(j) + 0.01f);
    }
  }
  return wall;
}

const Vec3 kOrigin(0.55, 2.05, 1.05);

TEST(OccupancyTest, ScanInsertionRayCastsAndUnknownPolicyIsPerQuery) {
  OccupancyMap map = *OccupancyMap::Create(0.1);
  EXPECT_EQ(map.InsertScan(kOrigin, Wall(), 20.0), 0u);
  EXPECT_EQ(map.State(Vec3(4.05, 2.0, 1.0)), VoxelState::kOccupied);
  EXPECT_EQ(map.State(Vec3(2.0, 2.05, 1.05)), VoxelState::kFree);   // on the rays
  EXPECT_EQ(map.State(Vec3(6.0, 2.0, 1.0)), VoxelState::kUnknown);  // behind the wall
  // The unknown policy decides per query.
  EXPECT_FALSE(map.IsOccupied(Vec3(6.0, 2.0, 1.0), UnknownAs::kFree));
  EXPECT_TRUE(map.IsOccupied(Vec3(6.0, 2.0, 1.0), UnknownAs::kOccupied));
  EXPECT_FALSE(map.IsOccupied(Vec3(2.0, 2.05, 1.05), UnknownAs::kOccupied));
  EXPECT_TRUE(map.IsOccupied(Vec3(4.05, 2.0, 1.0), UnknownAs::kFree));
  EXPECT_GT(map.OccupiedLeafCount(), 100u);
  const Box b = map.ContentBounds();
  EXPECT_LE(b.min_m.x(), 0.55);
  EXPECT_GE(b.max_m.x(), 4.05);
  // Beyond max range: no hit.
  OccupancyMap near = *OccupancyMap::Create(0.1);
  near.InsertScan(kOrigin, Wall(), 2.0);
  EXPECT_NE(near.State(Vec3(4.05, 2.0, 1.0)), VoxelState::kOccupied);
  EXPECT_EQ(near.State(Vec3(2.0, 2.05, 1.05)), VoxelState::kFree);
  // Non-finite points are skipped and counted.
  EXPECT_EQ(near.InsertScan(kOrigin, {Point3f(std::nanf(""), 0, 0)}, 2.0), 1u);
}

TEST(OccupancyTest, LogOddsClampAtTheModelBounds) {
  // With OctoMap's defaults a cell saturates at 3.476 after repeated hits;
  // then ceil(3.476 / 0.405) = 9 misses are needed to make it free. Without
  // clamping 20 hits would take 42.
  OccupancyMap map = *OccupancyMap::Create(0.1);
  const Point3f target(3.05f, 2.05f, 1.05f);
  for (int i = 0; i < 20; ++i) map.InsertScan(kOrigin, {target}, 20.0);
  ASSERT_EQ(map.State(target.cast<double>()), VoxelState::kOccupied);
  const Point3f beyond(5.55f, 2.05f, 1.05f);  // a ray through the target's cell
  for (int k = 1; k <= 9; ++k) {
    map.InsertScan(kOrigin, {beyond}, 20.0);
    EXPECT_EQ(map.State(target.cast<double>()), k < 9 ? VoxelState::kOccupied : VoxelState::kFree) << k;
  }
}

TEST(OccupancyTest, BinaryRoundTripPreservesEveryState) {
  OccupancyMap map = *OccupancyMap::Create(0.1);
  map.InsertScan(kOrigin, Wall(), 20.0);
  const std::string bt = map.ToBinary();
  auto loaded = OccupancyMap::FromBinary(bt);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_DOUBLE_EQ(loaded->resolution_m(), 0.1);
  EXPECT_EQ(loaded->OccupiedLeafCount(), map.OccupiedLeafCount());
  Rng rng(2);
  for (int i = 0; i < 2000; ++i) {
    const Vec3 p = rng.UniformInBox({Vec3(0, 0, 0), Vec3(6, 4, 2)});
    ASSERT_EQ(loaded->State(p), map.State(p)) << p.transpose();
  }
}

TEST(OccupancyTest, CorruptBinaryIsRefused) {
  EXPECT_EQ(OccupancyMap::FromBinary("").status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(OccupancyMap::FromBinary("hello, not a tree").status().code(), absl::StatusCode::kInvalidArgument);
  OccupancyMap map = *OccupancyMap::Create(0.1);
  map.InsertScan(kOrigin, Wall(), 20.0);
  const std::string bt = map.ToBinary();
  // Truncated data.
  EXPECT_EQ(OccupancyMap::FromBinary(bt.substr(0, bt.size() / 2)).status().code(), absl::StatusCode::kInvalidArgument);
  // A valid header line with a broken id.
  std::string bad_id = bt;
  const std::size_t id_at = bad_id.find("id ");
  ASSERT_NE(id_at, std::string::npos);
  bad_id.replace(id_at + 3, 6, "NoTree");
  EXPECT_EQ(OccupancyMap::FromBinary(bad_id).status().code(), absl::StatusCode::kInvalidArgument);
  // Random damage to the data never crashes: each attempt is read as a tree
  // or refused as corrupt.
  Rng rng(5);
  const std::size_t data_at = bt.find("data\n") + 5;
  int refused = 0;
  for (int i = 0; i < 300; ++i) {
    std::string damaged = bt;
    for (int k = 0; k < 3; ++k) {
      const auto at = static_cast<std::size_t>(rng.UniformInt(static_cast<std::int64_t>(data_at),
                                                               static_cast<std::int64_t>(bt.size()) - 1));
      damaged[at] = static_cast<char>(rng.UniformInt(0, 255));
    }
    const absl::Status st = OccupancyMap::FromBinary(damaged).status();
    ASSERT_TRUE(st.ok() || st.code() == absl::StatusCode::kInvalidArgument) << st;
    refused += st.ok() ? 0 : 1;
  }
  EXPECT_GT(refused, 100);
}

TEST(OccupancyTest, ExportToDenseGridMatchesTheOctree) {
  OccupancyMap map = *OccupancyMap::Create(0.1);
  map.InsertScan(kOrigin, Wall(), 20.0);
  EsdfOptions o;
  o.resolution_m = 0.1;
  o.dims = Index3(60, 40, 20);
  o.unknown_as = UnknownAs::kOccupied;
  EsdfMap grid = *EsdfMap::Create(o, Vec3::Zero());
  map.ExportTo(grid);
  std::size_t occupied = 0;
  for (int x = 0; x < 60; ++x) {
    for (int y = 0; y < 40; ++y) {
      for (int z = 0; z < 20; ++z) {
        const Index3 g(x, y, z);
        ASSERT_EQ(grid.State(g), map.State(grid.CenterOf(g)));
        occupied += grid.State(g) == VoxelState::kOccupied ? 1 : 0;
      }
    }
  }
  EXPECT_EQ(occupied, map.OccupiedLeafCount());  // the whole wall lies inside the box
  grid.Update();
  // Between the sensor and the wall the field is positive; at the wall it is not.
  EXPECT_GT(grid.Query(Vec3(2.0, 2.05, 1.05))->distance_m, 0.0);
  EXPECT_LT(grid.DistanceAt(grid.IndexOf(Vec3(4.05, 2.0, 1.0))), 0.0);
}

TEST(OccupancyTest, RejectsBadResolution) {
  EXPECT_EQ(OccupancyMap::Create(0.0).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(OccupancyMap::Create(std::nan("")).status().code(), absl::StatusCode::kInvalidArgument);
  OccupancyModel bad;
  bad.miss_log_odds = 0.1f;
  EXPECT_EQ(OccupancyMap::Create(0.1, bad).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace aloft
