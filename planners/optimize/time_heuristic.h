// Time allocation heuristics used to seed the planners.
#pragma once

#include <vector>

#include "planners/common/types.h"

namespace aloft {

// Time to cover `distance_m` from rest to rest with a trapezoidal speed
// profile: accelerate at max_acceleration, cruise at max_speed, brake.
double TrapezoidalTime(double distance_m, const Limits& limits);

// Time at which a rest-to-rest trapezoidal profile over `total_m` reaches
// arc length `s_m` (0 <= s_m <= total_m).
double TrapezoidalTimeAt(double s_m, double total_m, const Limits& limits);

// One duration per consecutive pair of `points`: the times one trapezoidal
// profile over the whole polyline spends on each segment. Unlike
// rest-to-rest times per segment, the vehicle does not stop at waypoints,
// which keeps minimum-snap solutions from ringing (overshooting back and
// forth) when the segment times are uneven.
std::vector<double> TrapezoidalSegmentTimes(const std::vector<Vec3>& points, const Limits& limits);

}  // namespace aloft
