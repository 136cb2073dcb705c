#include "planners/optimize/time_heuristic.h"

#include <cmath>

namespace aloft {

double TrapezoidalTime(double distance_m, const Limits& limits) {
  const double v = limits.max_speed_mps;
  const double a = limits.max_acceleration_mps2;
  const double ramp_m = v * v / a;  // distance spent accelerating plus braking
  if (distance_m >= ramp_m) return distance_m / v + v / a;
  return 2.0 * std::sqrt(distance_m / a);  // triangular profile
}

std::vector<double> TrapezoidalSegmentTimes(const std::vector<Vec3>& points, const Limits& limits) {
  std::vector<double> times;
  for (std::size_t i = 0; i + 1 < points.size(); ++i) {
    times.push_back(TrapezoidalTime((points[i + 1] - points[i]).norm(), limits));
  }
  return times;
}

}  // namespace aloft
