#include "planners/optimize/time_heuristic.h"

#include <algorithm>
#include <cmath>

namespace aloft {

double TrapezoidalTime(double distance_m, const Limits& limits) {
  return TrapezoidalTimeAt(distance_m, distance_m, limits);
}

double TrapezoidalTimeAt(double s_m, double total_m, const Limits& limits) {
  const double a = limits.max_acceleration_mps2;
  // Peak speed: the limit, or what a triangular profile reaches half way.
  const double v = std::min(limits.max_speed_mps, std::sqrt(a * total_m));
  const double ramp_m = 0.5 * v * v / a;  // distance to reach v from rest
  const double ramp_s = v / a;
  const double total_s = 2 * ramp_s + (total_m - 2 * ramp_m) / v;
  s_m = std::clamp(s_m, 0.0, total_m);
  if (s_m <= ramp_m) return std::sqrt(2 * s_m / a);
  if (s_m >= total_m - ramp_m) return total_s - std::sqrt(2 * std::max(0.0, total_m - s_m) / a);
  return ramp_s + (s_m - ramp_m) / v;
}

std::vector<double> TrapezoidalSegmentTimes(const std::vector<Vec3>& points, const Limits& limits) {
  std::vector<double> arc = {0.0};
  for (std::size_t i = 0; i + 1 < points.size(); ++i) {
    arc.push_back(arc.back() + (points[i + 1] - points[i]).norm());
  }
  std::vector<double> times;
  for (std::size_t i = 0; i + 1 < arc.size(); ++i) {
    times.push_back(TrapezoidalTimeAt(arc[i + 1], arc.back(), limits) -
                    TrapezoidalTimeAt(arc[i], arc.back(), limits));
  }
  return times;
}

}  // namespace aloft
