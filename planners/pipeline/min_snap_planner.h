// MIN_SNAP_WAYPOINTS: minimum-snap polynomial through given waypoints
// (thesis eq. 3.3-3.5), segment times from a trapezoidal speed profile,
// stretched uniformly until the verifier certifies the limits.
//
// It does not avoid obstacles by itself: when a clearance function is given,
// clearance is verified and a trajectory that comes too close is returned
// with outcome VERIFICATION_FAILED and the place where it happens.
#pragma once

#include <functional>
#include <vector>

#include "absl/status/statusor.h"
#include "planners/common/stop_condition.h"
#include "planners/common/types.h"
#include "planners/pipeline/planner.h"

namespace aloft {

struct MinSnapPlannerOptions {
  Limits limits;
  // Times are stretched at most this many times before giving up.
  int max_stretch_iterations = 16;
  // Each stretch overshoots the factor the limits need by this much, so the
  // loop ends in few iterations when boundary states make scaling inexact.
  double stretch_margin = 1.02;
  // Redistribute the heuristic segment times to lower the snap energy
  // before stretching (see RefineSegmentTimes).
  bool refine_times = true;
  // Verification (clearance function, tolerance); limits are taken from above.
  VerifyOptions verify;
};

struct MinSnapPlannerInput {
  State start;
  State goal;
  std::vector<Vec3> waypoints_m;
};

// INVALID_ARGUMENT for non-finite input, invalid limits or consecutive
// points closer than 1 mm.
absl::StatusOr<PlanResult> PlanMinSnap(const MinSnapPlannerInput& input,
                                       const MinSnapPlannerOptions& options,
                                       const StopCondition& stop);

}  // namespace aloft
