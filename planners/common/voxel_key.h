// A 64-bit hash key of the voxel holding a point, for voxel-hashed maps and
// caches: 21 bits per axis, offset so that indices within +-2^20 voxels of
// the origin are distinct (coarser keys clamp at the edges).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "planners/common/types.h"

namespace aloft {

inline std::uint64_t VoxelKey(const Vec3& p_m, double resolution_m) {
  constexpr std::int64_t kOffset = std::int64_t{1} << 20;
  constexpr std::int64_t kMax = (std::int64_t{1} << 21) - 1;
  auto axis = [&](double v) {
    const auto i = static_cast<std::int64_t>(std::floor(v / resolution_m)) + kOffset;
    return static_cast<std::uint64_t>(std::clamp<std::int64_t>(i, 0, kMax));
  };
  return axis(p_m.x()) | (axis(p_m.y()) << 21) | (axis(p_m.z()) << 42);
}

}  // namespace aloft
