// The assertions every corridor planner's successful plan must pass: the
// verifier's report shows no violation, the corridor and the clearance were
// checked, and the trajectory stays inside the corridor and clear.
#pragma once

#include <gtest/gtest.h>

#include "planners/pipeline/planner.h"

namespace aloft::testing {

inline void ExpectVerifiedCorridorPlan(const PlanResult& r) {
  EXPECT_TRUE(r.verification.passed);
  EXPECT_TRUE(r.verification.violations.empty());
  EXPECT_TRUE(r.verification.corridor_checked);
  EXPECT_LE(r.verification.max_corridor_violation_m, 1e-6);
  EXPECT_TRUE(r.verification.clearance_checked);
  EXPECT_GE(r.verification.min_clearance_m, 0.0);
}

}  // namespace aloft::testing
