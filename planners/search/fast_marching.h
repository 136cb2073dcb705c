// Path search on the ESDF grid (thesis §4.2): fast marching on the velocity
// field of eq. 4.2, driven by an admissible heuristic, with backtracking that
// yields a time-indexed path; and plain A* on the same grid as the baseline.
//
// A voxel is traversable when its ESDF value is at least robot_radius_m +
// margin_m. The default margin, one voxel diagonal, makes that a guarantee
// for the robot's centre anywhere in the voxel against obstacle points
// anywhere in their voxels (the ESDF holds centre-to-centre distances:
// |p - q| >= D - √3·res for p, q in voxels whose centres are D apart).
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/stop_condition.h"
#include "planners/common/types.h"
#include "planners/map/esdf.h"

namespace aloft {

struct GridSearchOptions {
  double max_speed_mps = 2.0;  // v_m of eq. 4.2
  // The shift of eq. 4.2: speed is v_m (tanh(d - shift) + 1) / 2 at
  // clearance d (ESDF minus robot radius). The thesis uses e = 2.718 m.
  double tanh_shift_m = 2.718281828459045;
  double robot_radius_m = 0.0;
  double margin_m = -1.0;  // < 0: one voxel diagonal
  // Drive the expansion by h(x) = |x - goal| / v (§4.2.2), v the fastest
  // speed in the window (at most v_m).
  bool use_heuristic = true;
  // Weight w >= 1 on the heuristic (key T + w h). 1 keeps it admissible and
  // the path's arrival time optimal; w > 1 expands far fewer voxels where
  // eq. 4.2 keeps speeds well below v (clutter), for an arrival time at most
  // w times the optimum (weighted A*'s bound).
  double heuristic_weight = 1.0;
  // Replaces eq. 4.2 (tests: a uniform field). Takes the clearance in m,
  // returns a speed in (0, max_speed_mps], non-decreasing in clearance.
  std::function<double(double clearance_m)> speed_of_clearance;
  // A first wave on blocks of coarsening^3 voxels (a block passable when
  // all its voxels are, at its slowest voxel's speed), replayed voxel by
  // voxel; when the blocks find no way (a gap narrower than a block), the
  // block size is halved, down to the full-resolution wave. 1: the
  // full-resolution wave alone. The path then is optimal on the blocks, not
  // on the voxels. Ignored with keep_arrival_field.
  int coarsening = 1;
  // Fill GridSearchResult::arrival_s and accepted_mask (a copy of the whole
  // window's field; tests and diagnostics).
  bool keep_arrival_field = false;
  // Voxels whose centre lies outside are not traversable (a receding
  // horizon's altitude band, say); unset: the whole window.
  std::optional<Box> bounds;
  StopCondition stop;
};

struct GridPathNode {
  Index3 voxel = Index3::Zero();  // global index
  Vec3 position_m = Vec3::Zero();  // voxel centre
  double arrival_s = 0.0;          // arrival time of the wave (fast marching) or cost-to-come (A*)
};

enum class GridSearchStatus { kReached, kUnreachable, kStopped };
const char* ToString(GridSearchStatus status);

struct GridSearchResult {
  GridSearchStatus status = GridSearchStatus::kUnreachable;
  // Start to goal, consecutive voxels sharing a face (fast marching) or any
  // of the 26 neighbours (A*); arrival times strictly increasing.
  std::vector<GridPathNode> path;
  std::size_t expanded = 0;  // voxels (and blocks) accepted
  std::size_t coarse_expanded = 0;  // blocks accepted by the coarse waves
  int coarsening = 1;               // block size of the wave that found the path
  double seconds = 0.0;
  // With keep_arrival_field (fast marching) or always (A*): per window
  // voxel, x fastest, the arrival time or cost, +infinity where not reached.
  std::vector<double> arrival_s;
  bool accepted(std::size_t index) const { return index < accepted_mask.size() && accepted_mask[index] != 0; }
  std::vector<std::uint8_t> accepted_mask;
};

// OUT_OF_RANGE when start or goal lies outside the ESDF window;
// FAILED_PRECONDITION, with the clearance, when either is not traversable;
// INVALID_ARGUMENT for non-finite input or a non-positive speed.
absl::StatusOr<GridSearchResult> FastMarch(const EsdfMap& esdf, const Vec3& start_m, const Vec3& goal_m,
                                           const GridSearchOptions& options);

// A* over the 26-neighbour grid, edge cost length / mean speed of its two
// voxels on the same field: the baseline fast marching is compared against.
absl::StatusOr<GridSearchResult> AStar(const EsdfMap& esdf, const Vec3& start_m, const Vec3& goal_m,
                                       const GridSearchOptions& options);

// The speed of eq. 4.2 (or the override) at a clearance; 0 below zero.
double GridSpeed(const GridSearchOptions& options, double clearance_m);

// The traversability rule shared by the searches and the corridor builders:
// a window voxel whose ESDF value is at least robot_radius_m + margin_m
// (margin_m < 0: one voxel diagonal, see above).
double EffectiveMargin(const EsdfMap& esdf, double margin_m);
bool Traversable(const EsdfMap& esdf, const Index3& voxel, double robot_radius_m, double margin_m);

}  // namespace aloft
