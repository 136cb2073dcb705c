#include "planners/corridor/cubes.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"

namespace aloft {

namespace {

// A face is ahead when the travel direction leaves through it at less than
// ~72 degrees from its normal.
constexpr double kAheadCosine = 0.3;

bool Contains(const Index3& lo, const Index3& hi, const Index3& g) {
  return (g.array() >= lo.array()).all() && (g.array() <= hi.array()).all();
}

// Traversable(esdf, g, robot radius, margin) for the voxels of boxes: the
// window test once a box, the clearance as a squared voxel distance.
struct FreeTest {
  FreeTest(const EsdfMap& map, const CubeCorridorOptions& o)
      : esdf(map), min_squared(map.SquaredThreshold(o.robot_radius_m + EffectiveMargin(map, o.margin_m))) {}
  // Whether every voxel of the box [lo, hi] is traversable.
  bool All(const Index3& lo, const Index3& hi) const {
    if (!esdf.InWindow(lo) || !esdf.InWindow(hi)) return false;  // voxels outside are not traversable
    Index3 g;
    for (g.z() = lo.z(); g.z() <= hi.z(); ++g.z()) {
      for (g.y() = lo.y(); g.y() <= hi.y(); ++g.y()) {
        for (g.x() = lo.x(); g.x() <= hi.x(); ++g.x()) {
          if (esdf.SignedSquaredDistanceVoxels(g) < min_squared) return false;
        }
      }
    }
    return true;
  }
  const EsdfMap& esdf;
  std::int32_t min_squared;
};

// Grows [lo, hi] face by face, round robin, while the next layer is free.
// With a travel direction, the faces it points through grow first (round
// robin among themselves), and then all faces: the box reaches ahead along
// the path before its sides take the room, so fewer, longer boxes line it.
void Inflate(const FreeTest& free, Index3& lo, Index3& hi, const CubeCorridorOptions& o, const Vec3& travel) {
  bool open[6] = {true, true, true, true, true, true};
  int grown[6] = {0, 0, 0, 0, 0, 0};
  bool ahead[6] = {true, true, true, true, true, true};
  const bool directed = travel.norm() > 0.0;
  if (directed) {
    const Vec3 unit = travel.normalized();
    for (int face = 0; face < 6; ++face) {
      const double along = face % 2 == 1 ? unit[face / 2] : -unit[face / 2];
      ahead[face] = along > kAheadCosine;
    }
  }
  for (int phase = directed ? 0 : 1; phase < 2; ++phase) {
    bool any = true;
    while (any) {
      any = false;
      for (int face = 0; face < 6; ++face) {
        if (!open[face] || (phase == 0 && !ahead[face])) continue;
        const int axis = face / 2;
        const bool up = face % 2 == 1;
        Index3 layer_lo = lo, layer_hi = hi;
        if (up) {
          layer_lo[axis] = layer_hi[axis] = hi[axis] + 1;
        } else {
          layer_lo[axis] = layer_hi[axis] = lo[axis] - 1;
        }
        if (grown[face] >= o.max_inflation_voxels || !free.All(layer_lo, layer_hi)) {
          open[face] = false;
          continue;
        }
        (up ? hi : lo)[axis] = layer_lo[axis];
        ++grown[face];
        any = true;
      }
    }
  }
}

}  // namespace

absl::StatusOr<CubeCorridor> BuildCubeCorridor(const EsdfMap& esdf, const std::vector<GridPathNode>& path,
                                               const CubeCorridorOptions& o) {
  if (path.empty()) return absl::InvalidArgumentError("the path is empty");
  for (std::size_t k = 0; k < path.size(); ++k) {
    if (!Traversable(esdf, path[k].voxel, o.robot_radius_m, o.margin_m)) {
      return absl::InvalidArgumentError(absl::StrFormat("path node %d is not traversable", k));
    }
    if (k > 0 && (path[k].voxel - path[k - 1].voxel).cwiseAbs().sum() != 1) {
      return absl::InvalidArgumentError(absl::StrFormat("path nodes %d and %d are not face neighbours", k - 1, k));
    }
  }
  const double margin_m = EffectiveMargin(esdf, o.margin_m);
  const double res = esdf.resolution_m();
  const FreeTest free(esdf, o);
  CubeCorridor c;
  for (std::size_t k = 0; k < path.size(); ++k) {
    const Index3& v = path[k].voxel;
    if (!c.lo.empty() && Contains(c.lo.back(), c.hi.back(), v)) continue;
    // The inscribed cube of the free sphere around the node: voxel centres
    // within (ESDF - radius - margin) of the node's centre are traversable
    // (the ESDF is 1-Lipschitz over centres).
    const double free_radius_m = esdf.DistanceAt(v) - o.robot_radius_m - margin_m;
    const int half = std::max(0, static_cast<int>(std::floor(free_radius_m / (std::sqrt(3.0) * res))));
    Index3 lo = v - Index3::Constant(half), hi = v + Index3::Constant(half);
    // Clip to the window (voxels outside are not traversable).
    lo = lo.cwiseMax(esdf.window_min());
    hi = hi.cwiseMin(esdf.window_min() + esdf.dims() - Index3::Ones());
    if (k > 0) {  // hold the previous node (in the previous box): overlap
      lo = lo.cwiseMin(path[k - 1].voxel);
      hi = hi.cwiseMax(path[k - 1].voxel);
    }
    if (!free.All(lo, hi)) {  // never expected (see above); stay safe
      lo = v.cwiseMin(path[k > 0 ? k - 1 : 0].voxel);
      hi = v.cwiseMax(path[k > 0 ? k - 1 : 0].voxel);
    }
    Vec3 travel = Vec3::Zero();
    if (o.grow_along_travel) {
      const std::size_t ahead = std::min(path.size() - 1, k + static_cast<std::size_t>(o.travel_lookahead_voxels));
      travel = path[ahead].position_m - path[k > 0 ? k - 1 : 0].position_m;
    }
    Inflate(free, lo, hi, o, travel);
    // A previous box inside the new one is redundant: the new one takes its
    // place (and its start time).
    if (!c.lo.empty() && (c.lo.back().array() >= lo.array()).all() && (c.hi.back().array() <= hi.array()).all()) {
      c.lo.back() = lo;
      c.hi.back() = hi;
      continue;
    }
    c.lo.push_back(lo);
    c.hi.push_back(hi);
    c.first_node.push_back(static_cast<int>(k));
  }
  for (std::size_t j = 0; j < c.lo.size(); ++j) {
    Box b;
    b.min_m = esdf.CenterOf(c.lo[j]) - Vec3::Constant(0.5 * res);
    b.max_m = esdf.CenterOf(c.hi[j]) + Vec3::Constant(0.5 * res);
    c.boxes.push_back(b);
    // A box is entered at the node before its first one (that node lies in
    // the overlap with the previous box); the first box at the start.
    auto entry_s = [&](std::size_t box) {
      const int first = c.first_node[box];
      return first == 0 ? 0.0 : path[static_cast<std::size_t>(first - 1)].arrival_s;
    };
    const double t1 = j + 1 < c.lo.size() ? entry_s(j + 1) : path.back().arrival_s;
    c.durations_s.push_back(t1 - entry_s(j));
  }
  return c;
}

}  // namespace aloft
