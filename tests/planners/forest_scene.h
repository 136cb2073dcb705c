// Test scenes shared by the grid planners' tests: a seeded forest with a
// lane kept clear along its middle, and the forest's ESDF; and hand-made
// grids (every voxel known, occupied where a predicate says).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>

#include "planners/map/esdf.h"
#include "planners/map/forest.h"

namespace aloft::testing {

struct ForestScene {
  Forest forest;
  EsdfMap esdf;
};

// Pillars in [0, size_m] up to its height, surfaces sampled every 0.1 m; no
// pillar within keep_clear_m of the lane y = size_m.y / 2, z = 1.5 from
// x = 1 to x = size_m.x - 1; the ESDF covers the box at resolution_m.
inline ForestScene MakeForestScene(const Vec3& size_m, int pillars, double keep_clear_m, std::uint64_t seed,
                                   double resolution_m = 0.2) {
  ForestOptions fo;
  fo.bounds = {Vec3::Zero(), size_m};
  fo.pillar_count = pillars;
  fo.max_height_m = size_m.z();
  fo.surface_spacing_m = 0.1;
  fo.keep_clear_path_m = {Vec3(1, size_m.y() / 2, 1.5), Vec3(size_m.x() - 1, size_m.y() / 2, 1.5)};
  fo.keep_clear_m = keep_clear_m;
  Rng rng(seed);
  Forest forest = GenerateForest(fo, rng);
  EsdfOptions o;
  o.dims = (size_m / resolution_m).array().round().cast<int>();
  o.resolution_m = resolution_m;
  EsdfMap esdf = *EsdfMap::Create(o, Vec3::Zero());
  esdf.InsertHits(forest.cloud);
  esdf.Rebuild();
  return {std::move(forest), std::move(esdf)};
}

// A dims grid at resolution_m, origin at zero, every voxel known: occupied
// where occupied(voxel index) holds, free elsewhere; the ESDF rebuilt.
template <typename Occupied>
EsdfMap GridScene(const Index3& dims, double resolution_m, Occupied&& occupied) {
  EsdfOptions o;
  o.dims = dims;
  o.resolution_m = resolution_m;
  EsdfMap map = *EsdfMap::Create(o, Vec3::Zero());
  Index3 g;
  for (g.z() = 0; g.z() < dims.z(); ++g.z()) {
    for (g.y() = 0; g.y() < dims.y(); ++g.y()) {
      for (g.x() = 0; g.x() < dims.x(); ++g.x()) {
        map.SetState(g, occupied(g) ? VoxelState::kOccupied : VoxelState::kFree);
      }
    }
  }
  map.Rebuild();
  return map;
}

// A 12 x 6 x 3 m hall at 0.2 m with three pillars 0.4 m thick across its
// middle (x = 3, 6 and 9 m, y from 2 to 4 m), walls, floor and ceiling.
inline EsdfMap PillarHall() {
  return GridScene(Index3(60, 30, 15), 0.2, [](const Index3& g) {
    const bool walls = g.y() == 0 || g.y() == 29 || g.z() == 0 || g.z() == 14;
    bool pillar = false;
    for (const int x : {14, 29, 44}) pillar |= g.x() >= x && g.x() <= x + 1 && g.y() >= 10 && g.y() <= 19;
    return walls || pillar;
  });
}

// A taught path through PillarHall weaving around the pillars: below the
// first and the last (y = 1 m), above the middle one (y = 5 m).
inline Vec3 HallWeave(double x) {
  return Vec3(x, std::clamp(3.0 - 2.1 * std::cos(M_PI * (x - 3.0) / 3.0), 1.0, 5.0), 1.5);
}

}  // namespace aloft::testing
