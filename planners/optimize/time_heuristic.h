// Time allocation heuristics used to seed the planners.
#pragma once

#include <vector>

#include "planners/common/types.h"

namespace aloft {

// Time to cover `distance_m` from rest to rest with a trapezoidal speed
// profile: accelerate at max_acceleration, cruise at max_speed, brake.
double TrapezoidalTime(double distance_m, const Limits& limits);

// One duration per consecutive pair of `points`.
std::vector<double> TrapezoidalSegmentTimes(const std::vector<Vec3>& points, const Limits& limits);

}  // namespace aloft
