#include "planners/common/stop_condition.h"

#include <algorithm>
#include <limits>

namespace aloft {

StopCondition StopCondition::Deadline(Clock::time_point deadline) {
  StopCondition s;
  s.deadline_ = deadline;
  return s;
}

StopCondition StopCondition::Timeout(std::chrono::nanoseconds budget) {
  return Deadline(Clock::now() + budget);
}

StopCondition StopCondition::Cancelled(std::function<bool()> is_cancelled) {
  StopCondition s;
  if (is_cancelled) s.cancelled_.push_back(std::move(is_cancelled));
  return s;
}

StopCondition StopCondition::IterationCap(std::uint64_t max_iterations) {
  StopCondition s;
  s.max_iterations_ = max_iterations;
  return s;
}

StopCondition StopCondition::operator|(const StopCondition& other) const {
  StopCondition s = *this;
  if (other.deadline_) {
    s.deadline_ = s.deadline_ ? std::min(*s.deadline_, *other.deadline_) : *other.deadline_;
  }
  if (other.max_iterations_) {
    s.max_iterations_ =
        s.max_iterations_ ? std::min(*s.max_iterations_, *other.max_iterations_)
                          : *other.max_iterations_;
  }
  s.cancelled_.insert(s.cancelled_.end(), other.cancelled_.begin(), other.cancelled_.end());
  return s;
}

StopCondition::Reason StopCondition::Check(std::uint64_t iteration) const {
  if (max_iterations_ && iteration >= *max_iterations_) return Reason::kIterationCap;
  for (const auto& cancelled : cancelled_) {
    if (cancelled()) return Reason::kCancelled;
  }
  if (deadline_ && Clock::now() >= *deadline_) return Reason::kDeadline;
  return Reason::kNone;
}

double StopCondition::SecondsLeft() const {
  if (!deadline_) return std::numeric_limits<double>::infinity();
  return std::chrono::duration<double>(*deadline_ - Clock::now()).count();
}

const char* ToString(StopCondition::Reason reason) {
  switch (reason) {
    case StopCondition::Reason::kNone: return "none";
    case StopCondition::Reason::kDeadline: return "deadline";
    case StopCondition::Reason::kCancelled: return "cancelled";
    case StopCondition::Reason::kIterationCap: return "iteration cap";
  }
  return "unknown";
}

}  // namespace aloft
