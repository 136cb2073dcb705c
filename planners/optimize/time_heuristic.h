// Time allocation heuristics used to seed the planners.
#pragma once

#include <vector>

#include "planners/common/types.h"

namespace aloft {

// Time to cover `distance_m` from rest to rest with a trapezoidal speed
// profile: accelerate at max_acceleration, cruise at max_speed, brake.
double TrapezoidalTime(double distance_m, const Limits& limits);

// Time at which a trapezoidal profile over `total_m` reaches arc length
// `s_m` (clamped to [0, total_m]): from start_speed_mps up at
// max_acceleration to at most max_speed, and down to goal_speed_mps at the
// end (rest to rest by default). End speeds above max_speed are taken as
// max_speed; an end speed too high to shed over the length gets a harder
// ramp.
double TrapezoidalTimeAt(double s_m, double total_m, const Limits& limits, double start_speed_mps = 0.0,
                         double goal_speed_mps = 0.0);

// Durations for a path of legs with the given lengths: each leg's share of
// one trapezoidal profile (TrapezoidalTimeAt) over their total, at least
// min_duration_s each.
std::vector<double> TrapezoidalDurations(const std::vector<double>& lengths_m, const Limits& limits,
                                         double start_speed_mps, double goal_speed_mps, double min_duration_s);

// One duration per consecutive pair of `points`: the times one trapezoidal
// profile over the whole polyline spends on each segment. Unlike
// rest-to-rest times per segment, the vehicle does not stop at waypoints,
// which keeps minimum-snap solutions from ringing (overshooting back and
// forth) when the segment times are uneven.
std::vector<double> TrapezoidalSegmentTimes(const std::vector<Vec3>& points, const Limits& limits);

}  // namespace aloft
