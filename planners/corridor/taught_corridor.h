// A flight corridor of convex polytopes grown along a taught path, with its
// loops removed (thesis §7.3.4, Alg. 10): the first pose inflates a convex
// cluster; a later pose that leaves the last polytope pops it when the pose
// is back inside the one before (the path looped), and otherwise inflates
// a new cluster at the pose. The corridor keeps the taught path's way
// around the obstacles and has no loops, one polytope per piece of the
// repeat trajectory (§7.4).
#pragma once

#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/corridor/convex_cluster.h"
#include "planners/map/esdf.h"

namespace aloft {

// p inside { n . x <= k } to within tolerance_m.
bool PolytopeHolds(const Polytope& polytope, const Vec3& p_m, double tolerance_m = 1e-9);

// Poses along the polyline through `points` (its corners included) at most
// spacing_m apart (> 0), for teaching a planned path as if flown.
std::vector<Vec3> SamplePolyline(const std::vector<Vec3>& points, double spacing_m);

enum class TeachStep {
  kInside,   // the pose is in the last polytope: nothing changes
  kPushed,   // it left into new space: a new polytope at it
  kPopped,   // it came back into the one before the last: the last removed
};
const char* ToString(TeachStep step);

class TaughtCorridor {
 public:
  explicit TaughtCorridor(ConvexClusterOptions options) : options_(options) {}

  // One pose of the taught path, in order. INVALID_ARGUMENT for a non-finite
  // pose; FAILED_PRECONDITION for a pose outside the map's window or not
  // traversable (inside or near an obstacle): then the corridor is as
  // before, so a rejected pose loses nothing already taught.
  absl::StatusOr<TeachStep> Add(const EsdfMap& esdf, const Vec3& pose_m);

  const std::vector<ConvexCluster>& polytopes() const { return polytopes_; }
  int poses() const { return poses_; }
  // The last pose taken (the repeat trajectory's goal); none before the first.
  const std::optional<Vec3>& last_pose_m() const { return last_pose_m_; }

 private:
  ConvexClusterOptions options_;
  std::vector<ConvexCluster> polytopes_;
  int poses_ = 0;
  std::optional<Vec3> last_pose_m_;
};

}  // namespace aloft
