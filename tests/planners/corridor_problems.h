// Corridor programs the optimizer tests share.
#pragma once

#include <vector>

#include "planners/optimize/bezier_corridor.h"

namespace aloft::testing {

// A zig-zag of overlapping boxes, 2.5 m legs, every segment the same time.
inline BezierCorridorProblem ZigZag(int segments, double seconds_per_segment) {
  BezierCorridorProblem p;
  std::vector<Vec3> way;
  for (int i = 0; i <= segments; ++i) way.emplace_back(2.5 * i, (i % 2) ? 1.2 : -1.2, 1.0 + 0.3 * (i % 3));
  for (int i = 0; i < segments; ++i) {
    Box b{way[i].cwiseMin(way[i + 1]) - Vec3::Constant(0.4), way[i].cwiseMax(way[i + 1]) + Vec3::Constant(0.4)};
    p.regions.push_back(Polytope::FromBox(b));
    p.durations_s.push_back(seconds_per_segment);
  }
  p.start.position_m = way.front();
  p.goal.position_m = way.back();
  return p;
}

}  // namespace aloft::testing
