// A dense voxel window with occupancy and its Euclidean signed distance field
// (thesis §3.3.3, §4.4.2, §7.4.3).
//
// * Occupancy per voxel is a clamped log-odds value fed by ray-cast scans
//   (hit/miss increments, OctoMap's model) or set directly; a voxel never
//   observed is unknown. Whether unknown voxels count as obstacles is the
//   map's `unknown_as` option (§3.3.3: free for global search, occupied for
//   local safety).
// * The distance field is exact: squared distances between voxel centres in
//   integer voxel units, computed by the separable lower-envelope transform of
//   Felzenszwalb and Huttenlocher (one pass per axis, linear time). Free
//   voxels hold +distance to the nearest occupied centre, occupied voxels
//   -distance to the nearest free centre.
// * The update after occupancy changes is incremental and exact: each pass
//   stores its output, and only the lines whose input changed are recomputed
//   by the same line routine as the batch transform, so Update() gives
//   bit-for-bit the field Rebuild() would. (Breadth-first propagation of
//   nearest-obstacle references, as in FIESTA, is cheaper per changed voxel
//   but not exact on a grid: a discrete Voronoi cell need not be connected.)
// * The window is a ring buffer over global voxel indices: a voxel's storage
//   slot depends only on its global index, so sliding the window with the
//   vehicle (§7.5.4) never copies the volume; voxels that leave are forgotten
//   and those that enter start unknown.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"
#include "planners/common/types.h"
#include "planners/map/raw_points.h"

namespace aloft {

using Index3 = Eigen::Vector3i;

enum class VoxelState : std::uint8_t { kUnknown = 0, kFree = 1, kOccupied = 2 };

// How unknown voxels count when the distance field is computed.
enum class UnknownAs : std::uint8_t { kFree = 0, kOccupied = 1 };

// Log-odds occupancy model. The defaults are OctoMap's: P(hit) 0.7,
// P(miss) 0.4, clamping at 0.12 and 0.97, occupied above 0.5.
struct OccupancyModel {
  float hit_log_odds = 0.847f;
  float miss_log_odds = -0.405f;
  float min_log_odds = -1.992f;
  float max_log_odds = 3.476f;
  float occupied_above_log_odds = 0.0f;
};

struct EsdfOptions {
  double resolution_m = 0.1;
  Index3 dims{100, 100, 40};  // voxels per axis, each in [1, 4096]
  // World position of the lower corner of global voxel (0, 0, 0): the lattice
  // the window slides on.
  Vec3 anchor_m = Vec3::Zero();
  UnknownAs unknown_as = UnknownAs::kFree;
  // Distances are exact up to this value and report it beyond (0: no
  // truncation). Planners read distances only near obstacles (the collision
  // cost of eq. 3.7 vanishes beyond d0; corridor spheres are capped), and a
  // truncated field stops an update from spreading past that range.
  double max_distance_m = 0.0;
  // The same inside obstacles (0: as max_distance_m). Planners need the depth
  // of a collision only to push out of it; a shallow cap (a few voxels)
  // keeps the interior transform cheap in a local map whose unknown space
  // counts as obstacle.
  double max_inside_distance_m = 0.0;
  OccupancyModel occupancy;
};

struct DistanceSample {
  double distance_m = 0.0;        // signed; trilinear between voxel centres
  Vec3 gradient = Vec3::Zero();   // of the trilinear interpolant, per metre
  // Its Hessian, per square metre: trilinear interpolation is linear along
  // each axis, so only the mixed partials are non-zero (and those vanish
  // across a clamped axis). Exact inside a cell; the interpolant is only C0
  // across cell faces.
  Eigen::Matrix3d hessian = Eigen::Matrix3d::Zero();
};

// What one Update() recomputed.
struct EsdfUpdateStats {
  std::size_t changed_voxels = 0;  // occupancy changes consumed
  std::size_t lines_recomputed = 0;  // over the three passes
  std::size_t lines_per_pass[3] = {0, 0, 0};  // along x, y, z
  std::size_t distances_changed = 0;  // voxels whose signed distance changed
  double seconds = 0.0;
};

class EsdfMap {
 public:
  // INVALID_ARGUMENT for a non-positive or non-finite resolution, dims out of
  // range or a non-finite anchor. The window starts with its lower corner at
  // the voxel containing window_min_m, every voxel unknown.
  static absl::StatusOr<EsdfMap> Create(const EsdfOptions& options, const Vec3& window_min_m);

  // ---- geometry
  double resolution_m() const { return options_.resolution_m; }
  const Index3& dims() const { return options_.dims; }
  const EsdfOptions& options() const { return options_; }
  std::size_t voxel_count() const { return state_.size(); }
  const Index3& window_min() const { return window_min_; }  // global index
  Box WindowBounds() const;
  Index3 IndexOf(const Vec3& p) const;  // global voxel containing p
  Vec3 CenterOf(const Index3& g) const;
  bool InWindow(const Index3& g) const {
    return ((g - window_min_).array() >= 0).all() && ((g - window_min_).array() < options_.dims.array()).all();
  }

  // ---- occupancy
  VoxelState State(const Index3& g) const;  // kUnknown outside the window
  bool IsObstacle(const Index3& g) const;   // with unknown_as applied; false outside
  // Sets a voxel (ignored outside the window). Distances follow at Update().
  void SetState(const Index3& g, VoxelState state);
  // Ray-casts each point from origin_m: the voxels a ray crosses get a miss,
  // the voxel holding the point a hit (a voxel hit and crossed in one scan
  // counts as hit). Points beyond max_range_m (> 0) cast a ray of that
  // length and no hit. Non-finite points are skipped. Returns how many were.
  std::size_t InsertScan(const Vec3& origin_m, const std::vector<Point3f>& points, double max_range_m);
  // Records a hit in the voxel of each point, without rays (clouds uploaded
  // without a sensor origin). Returns how many points fell in the window.
  std::size_t InsertHits(const std::vector<Point3f>& points);
  // Moves the window's lower corner to the voxel containing new_min_m.
  void SlideTo(const Vec3& new_min_m);
  void SlideToIndex(const Index3& new_min);
  // Keeps the window around a moving vehicle: when centre_m is more than
  // hysteresis_m (per axis) from the window's centre, slides the window to be
  // centred on it. Sliding in steps rather than every frame keeps the lines
  // of the moved axes from being recomputed at every update. Returns whether
  // it slid.
  bool Recentre(const Vec3& centre_m, double hysteresis_m);

  // ---- distance field
  // Recomputes every line of every pass.
  EsdfUpdateStats Rebuild();
  // Recomputes only what the occupancy changes since the last Rebuild or
  // Update touch; the result equals Rebuild()'s exactly.
  EsdfUpdateStats Update();
  bool HasPendingChanges() const { return !changed_.empty() || slid_any_ || never_built_; }

  // Signed squared distance in voxel units at a voxel of the window:
  // +d² for a free voxel, -d² for an obstacle, |value| at most
  // squared_cap_voxels(inside) (ceil((max distance / resolution)²), or
  // kNoSite untruncated, which is also the value when the window holds no
  // obstacle, or no free voxel). Requires InWindow(g).
  std::int32_t SignedSquaredDistanceVoxels(const Index3& g) const;
  std::int32_t squared_cap_voxels(bool inside) const { return inside ? cap_inside_ : cap_; }
  // The same in metres, |value| capped at the truncation distance
  // (untruncated: at the window diagonal).
  double DistanceAt(const Index3& g) const;
  // The smallest signed squared distance s whose distance in metres is at
  // least distance_m, so that DistanceAt(g) >= distance_m exactly when
  // SignedSquaredDistanceVoxels(g) >= s (the metres grow with s): a clearance
  // test without a square root per voxel. INT32_MAX when no value reaches
  // distance_m.
  std::int32_t SquaredThreshold(double distance_m) const;
  // The largest DistanceAt over the window (a scan of the window).
  double MaxDistance() const;
  // A lower bound of the distance from p to every obstacle voxel, taken as
  // its whole cube (what is in an occupied voxel may lie anywhere in it):
  // for a window centre c and an obstacle cube around c_q, the distance is
  // at least |c - c_q| - |p - c| - h >= D(c) - |p - c| - h, with D the
  // field (exact: centre to nearest obstacle centre) and h half a voxel
  // diagonal. The largest of these over the up to 8 centres around p.
  // -infinity outside the window (nothing is known there). Unlike the
  // trilinear interpolant (slopes up to sqrt(3) near obstacles), a bound of
  // a true distance: what a clearance certificate may rest on.
  double ClearanceLowerBound(const Vec3& p) const;
  // Trilinear distance and gradient at p; nullopt outside WindowBounds().
  // Between the window face and the outermost centres the coordinate is
  // clamped to the centres (gradient 0 across that axis).
  std::optional<DistanceSample> Query(const Vec3& p) const;

  std::size_t ObstacleCount() const;
  std::size_t MemoryBytes() const;

  static constexpr std::int32_t kNoSite = 1 << 30;

 private:
  // Both transforms' values of one voxel after one pass, side by side so a
  // line touches one cache line per voxel, not two. pos: sites are the
  // obstacles; neg: sites are the free voxels (depth inside obstacles).
  struct PassValue {
    std::int32_t pos, neg;
    bool operator==(const PassValue& o) const { return pos == o.pos && neg == o.neg; }
  };

  EsdfMap() = default;
  std::size_t Slot(const Index3& g) const;  // storage index of a voxel in the window
  // A signed squared voxel distance in metres, saturated at the caps.
  double Metres(std::int32_t signed_squared) const;
  // Sets a slot's state and log-odds, tracking obstacle-status changes.
  void Assign(std::size_t slot, VoxelState state, float log_odds);
  void Integrate(std::size_t slot, float delta_log_odds);
  EsdfUpdateStats Run(bool everything);

  EsdfOptions options_;
  Index3 window_min_ = Index3::Zero();
  Index3 ring_offset_ = Index3::Zero();  // window_min_ modulo dims
  std::vector<VoxelState> state_;
  std::vector<float> log_odds_;
  std::vector<std::uint8_t> obstacle_;  // state with unknown_as applied
  std::vector<PassValue> pass1_, pass2_, pass3_;  // after the x, y and z passes
  std::vector<std::uint32_t> changed_;  // slots whose obstacle status changed
  std::vector<std::uint8_t> changed_mark_;
  bool slid_[3] = {false, false, false};  // an axis whose lines rotated
  bool slid_any_ = false;
  bool never_built_ = true;
  double diagonal_m_ = 0.0;
  std::int32_t cap_ = kNoSite;   // squared voxel distances saturate here
  std::int32_t cap_inside_ = kNoSite;
  double max_reported_m_ = 0.0;  // |DistanceAt| saturates here
  double max_inside_reported_m_ = 0.0;
  // Per-scan scratch: slots touched by the current scan and how.
  std::vector<std::uint8_t> scan_mark_;
  std::vector<std::uint32_t> scan_touched_;
};

// The per-voxel lookups are defined here, inline: planners call them
// millions of times a plan (fast marching, cube inflation).
inline std::size_t EsdfMap::Slot(const Index3& g) const {
  // g is inside the window, so each ring coordinate wraps at most once.
  const Index3& n = options_.dims;
  Index3 p = g - window_min_ + ring_offset_;
  for (int a = 0; a < 3; ++a) {
    if (p[a] >= n[a]) p[a] -= n[a];
  }
  return static_cast<std::size_t>(p.x()) +
         static_cast<std::size_t>(n.x()) * (static_cast<std::size_t>(p.y()) + static_cast<std::size_t>(n.y()) * p.z());
}

inline std::int32_t EsdfMap::SignedSquaredDistanceVoxels(const Index3& g) const {
  const std::size_t slot = Slot(g);
  return obstacle_[slot] ? -pass3_[slot].neg : pass3_[slot].pos;
}

}  // namespace aloft
