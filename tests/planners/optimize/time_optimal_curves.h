// The curves the time-optimal benchmark and tests re-time: 10-piece
// rest-to-rest minimum-snap curves through 11 seeded random points in the
// forest-btraj volume (50 x 50 x 5 m, consecutive points 4-8 m apart), with
// the MIN_SNAP_WAYPOINTS planner's feasible heuristic timing (2 m/s,
// 2 m/s^2).
#pragma once

#include <cmath>
#include <cstdint>

#include "planners/common/rng.h"
#include "planners/pipeline/min_snap_planner.h"

namespace aloft::testing_curves {

inline PiecewisePolynomial TimeOptimalBenchCurve(std::uint64_t seed) {
  Rng rng(seed);
  MinSnapPlannerInput in;
  Vec3 p(rng.Uniform(10, 40), rng.Uniform(10, 40), rng.Uniform(1, 4));
  in.start.position_m = p;
  for (int i = 0; i < 10; ++i) {
    Vec3 next;
    do {
      const double heading = rng.Uniform(0, 2 * M_PI), dist = rng.Uniform(4, 8);
      next = p + Vec3(dist * std::cos(heading), dist * std::sin(heading), rng.Uniform(-1, 1));
    } while (next.x() < 1 || next.x() > 49 || next.y() < 1 || next.y() > 49 || next.z() < 0.5 || next.z() > 4.5);
    (i < 9 ? in.waypoints_m.emplace_back(next) : in.goal.position_m) = next;
    p = next;
  }
  MinSnapPlannerOptions o;
  o.limits = {2, 2, 0};
  return PlanMinSnap(in, o, StopCondition())->trajectory;
}

}  // namespace aloft::testing_curves
