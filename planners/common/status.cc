#include "planners/common/status.h"

#include <cmath>

#include "absl/strings/str_format.h"

namespace aloft {

absl::Status CheckFinite(std::string_view what, double v) {
  if (std::isfinite(v)) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrFormat("%s must be finite, got %g", what, v));
}

absl::Status CheckFinite(std::string_view what, const Vec3& v) {
  if (v.allFinite()) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrFormat("%s must be finite, got (%g, %g, %g)", what, v.x(), v.y(), v.z()));
}

absl::Status CheckFinite(std::string_view what, const State& s) {
  ALOFT_RETURN_IF_ERROR(CheckFinite(absl::StrFormat("%s.position_m", what), s.position_m));
  ALOFT_RETURN_IF_ERROR(CheckFinite(absl::StrFormat("%s.velocity_mps", what), s.velocity_mps));
  ALOFT_RETURN_IF_ERROR(
      CheckFinite(absl::StrFormat("%s.acceleration_mps2", what), s.acceleration_mps2));
  return CheckFinite(absl::StrFormat("%s.jerk_mps3", what), s.jerk_mps3);
}

absl::Status ValidateLimits(const Limits& limits) {
  if (!(std::isfinite(limits.max_speed_mps) && limits.max_speed_mps > 0)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "limits.max_speed_mps must be finite and > 0, got %g", limits.max_speed_mps));
  }
  if (!(std::isfinite(limits.max_acceleration_mps2) && limits.max_acceleration_mps2 > 0)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("limits.max_acceleration_mps2 must be finite and > 0, got %g",
                        limits.max_acceleration_mps2));
  }
  if (!(std::isfinite(limits.max_jerk_mps3) && limits.max_jerk_mps3 >= 0)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "limits.max_jerk_mps3 must be finite and >= 0 (0 = unlimited), got %g",
        limits.max_jerk_mps3));
  }
  return absl::OkStatus();
}

}  // namespace aloft
