#include "planners/optimize/time_heuristic.h"

#include <algorithm>
#include <cmath>

namespace aloft {

double TrapezoidalTime(double distance_m, const Limits& limits) {
  return TrapezoidalTimeAt(distance_m, distance_m, limits);
}

double TrapezoidalTimeAt(double s_m, double total_m, const Limits& limits, double start_speed_mps,
                         double goal_speed_mps) {
  if (!(total_m > 0.0)) return 0.0;
  const double v = limits.max_speed_mps;
  double v0 = std::clamp(start_speed_mps, 0.0, v), v1 = std::clamp(goal_speed_mps, 0.0, v);
  double a = limits.max_acceleration_mps2;
  // Peak speed: where the rise from v0 and the fall to v1 meet, capped.
  const double peak = std::min(v, std::sqrt((2.0 * a * total_m + v0 * v0 + v1 * v1) / 2.0));
  v0 = std::min(v0, peak);
  v1 = std::min(v1, peak);
  a = std::max(a, (2.0 * peak * peak - v0 * v0 - v1 * v1) / (2.0 * total_m));
  const double s1 = (peak * peak - v0 * v0) / (2.0 * a);             // end of the ramp up
  const double s2 = total_m - (peak * peak - v1 * v1) / (2.0 * a);   // start of the ramp down
  const double t1 = (peak - v0) / a;
  const double t2 = t1 + (s2 - s1) / peak;
  s_m = std::clamp(s_m, 0.0, total_m);
  if (s_m <= s1) return (std::sqrt(v0 * v0 + 2.0 * a * s_m) - v0) / a;
  if (s_m <= s2) return t1 + (s_m - s1) / peak;
  return t2 + (peak - std::sqrt(std::max(0.0, v1 * v1 + 2.0 * a * (total_m - s_m)))) / a;
}

std::vector<double> TrapezoidalDurations(const std::vector<double>& lengths_m, const Limits& limits,
                                         double start_speed_mps, double goal_speed_mps, double min_duration_s) {
  double total_m = 0.0;
  for (const double l : lengths_m) total_m += std::max(0.0, l);
  std::vector<double> out(lengths_m.size(), min_duration_s);
  if (!(limits.max_speed_mps > 0.0) || !(limits.max_acceleration_mps2 > 0.0)) return out;
  double s = 0.0;
  for (std::size_t j = 0; j < lengths_m.size(); ++j) {
    const double next = s + std::max(0.0, lengths_m[j]);
    out[j] = std::max(min_duration_s, TrapezoidalTimeAt(next, total_m, limits, start_speed_mps, goal_speed_mps) -
                                          TrapezoidalTimeAt(s, total_m, limits, start_speed_mps, goal_speed_mps));
    s = next;
  }
  return out;
}

std::vector<double> TrapezoidalSegmentTimes(const std::vector<Vec3>& points, const Limits& limits) {
  std::vector<double> lengths;
  for (std::size_t i = 0; i + 1 < points.size(); ++i) lengths.push_back((points[i + 1] - points[i]).norm());
  return TrapezoidalDurations(lengths, limits, 0.0, 0.0, 0.0);
}

}  // namespace aloft
