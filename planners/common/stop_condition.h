// Composable stop condition for every anytime loop: a deadline, cancellation
// predicates and an iteration cap, any of which stops the loop. The server
// builds one from the gRPC call's deadline and cancellation so that both
// reach the innermost loop.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

namespace aloft {

class StopCondition {
 public:
  using Clock = std::chrono::steady_clock;

  enum class Reason { kNone, kDeadline, kCancelled, kIterationCap };

  // Never stops.
  StopCondition() = default;

  static StopCondition Deadline(Clock::time_point deadline);
  static StopCondition Timeout(std::chrono::nanoseconds budget);
  // Stops once `is_cancelled()` returns true. The predicate must be thread-safe.
  static StopCondition Cancelled(std::function<bool()> is_cancelled);
  // Stops when the loop's iteration counter reaches `max_iterations`.
  static StopCondition IterationCap(std::uint64_t max_iterations);

  // Stops when either condition would stop.
  StopCondition operator|(const StopCondition& other) const;

  // Why the loop at `iteration` should stop, or kNone to go on.
  Reason Check(std::uint64_t iteration = 0) const;
  bool ShouldStop(std::uint64_t iteration = 0) const { return Check(iteration) != Reason::kNone; }

  std::optional<Clock::time_point> deadline() const { return deadline_; }
  // Seconds left before the deadline (infinity when there is none).
  double SecondsLeft() const;

 private:
  std::optional<Clock::time_point> deadline_;
  std::optional<std::uint64_t> max_iterations_;
  std::vector<std::function<bool()>> cancelled_;
};

const char* ToString(StopCondition::Reason reason);

}  // namespace aloft
