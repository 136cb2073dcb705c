// absl::Status helpers. Library code reports misuse and bad input as
// absl::Status (codes equal gRPC's, so the server maps them 1:1); expected
// planning outcomes (no path, infeasible) are values, not errors.
#pragma once

#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "planners/common/types.h"

#define ALOFT_RETURN_IF_ERROR(expr)               \
  do {                                            \
    const ::absl::Status aloft_status_ = (expr);  \
    if (!aloft_status_.ok()) return aloft_status_; \
  } while (false)

#define ALOFT_CONCAT_INNER_(a, b) a##b
#define ALOFT_CONCAT_(a, b) ALOFT_CONCAT_INNER_(a, b)
#define ALOFT_ASSIGN_OR_RETURN(lhs, expr) \
  ALOFT_ASSIGN_OR_RETURN_IMPL_(ALOFT_CONCAT_(aloft_statusor_, __LINE__), lhs, expr)
#define ALOFT_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                                 \
  if (!tmp.ok()) return tmp.status();                \
  lhs = std::move(tmp).value()

namespace aloft {

// INVALID_ARGUMENT naming `what` unless every component of v is finite.
absl::Status CheckFinite(std::string_view what, const Vec3& v);
absl::Status CheckFinite(std::string_view what, double v);
absl::Status CheckFinite(std::string_view what, const State& s);

// INVALID_ARGUMENT unless speed and acceleration limits are finite and
// positive and the jerk limit is finite and non-negative.
absl::Status ValidateLimits(const Limits& limits);

}  // namespace aloft
