#include "planners/common/stop_condition.h"

#include <atomic>
#include <chrono>

#include <gtest/gtest.h>

namespace aloft {
namespace {

using std::chrono::milliseconds;

TEST(StopConditionTest, DefaultNeverStops) {
  const StopCondition never;
  EXPECT_FALSE(never.ShouldStop(1'000'000));
  EXPECT_FALSE(never.deadline().has_value());
}

TEST(StopConditionTest, IterationCap) {
  const auto cap = StopCondition::IterationCap(3);
  EXPECT_EQ(cap.Check(2), StopCondition::Reason::kNone);
  EXPECT_EQ(cap.Check(3), StopCondition::Reason::kIterationCap);
}

TEST(StopConditionTest, DeadlineInThePastStops) {
  const auto past = StopCondition::Deadline(StopCondition::Clock::now() - milliseconds(1));
  EXPECT_EQ(past.Check(), StopCondition::Reason::kDeadline);
  EXPECT_LT(past.SecondsLeft(), 0.0);
  const auto future = StopCondition::Timeout(std::chrono::hours(1));
  EXPECT_FALSE(future.ShouldStop());
  EXPECT_GT(future.SecondsLeft(), 3000.0);
}

TEST(StopConditionTest, CancelFlagIsSeenThroughComposition) {
  std::atomic<bool> cancelled{false};
  const auto stop = StopCondition::Timeout(std::chrono::hours(1)) |
                    StopCondition::Cancelled([&] { return cancelled.load(); }) |
                    StopCondition::IterationCap(100);
  EXPECT_FALSE(stop.ShouldStop(5));
  cancelled = true;
  EXPECT_EQ(stop.Check(5), StopCondition::Reason::kCancelled);
}

TEST(StopConditionTest, CompositionKeepsTheEarlierDeadlineAndSmallerCap) {
  const auto now = StopCondition::Clock::now();
  const auto a = StopCondition::Deadline(now + milliseconds(50)) | StopCondition::IterationCap(9);
  const auto b = StopCondition::Deadline(now + milliseconds(10)) | StopCondition::IterationCap(4);
  const auto both = a | b;
  EXPECT_EQ(*both.deadline(), now + milliseconds(10));
  EXPECT_EQ(both.Check(4), StopCondition::Reason::kIterationCap);
  EXPECT_EQ((b | a).Check(4), StopCondition::Reason::kIterationCap);
}

}  // namespace
}  // namespace aloft
