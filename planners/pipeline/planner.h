// What every named planner of aloft returns. Expected outcomes are values;
// bad input is an absl::Status from the planner's Plan().
#pragma once

#include <string>
#include <vector>

#include "planners/trajectory/polynomial.h"
#include "planners/trajectory/verify.h"

namespace aloft {

enum class Outcome {
  kSuccess,             // trajectory passed verification
  kNoPath,              // no collision-free path in the map
  kInfeasible,          // the limits cannot be met
  kBestEffortTimeout,   // stop condition fired; best result so far
  kVerificationFailed,  // a trajectory exists but violates a checked property
};

const char* ToString(Outcome outcome);

struct StageTiming {
  std::string stage;
  double seconds = 0.0;
};

struct SolverReport {
  std::string solver;
  std::string status;
  int iterations = 0;
  double objective = 0.0;
  double seconds = 0.0;
};

struct PlanResult {
  Outcome outcome = Outcome::kInfeasible;
  std::string reason;
  PiecewisePolynomial trajectory;  // empty when no trajectory was produced
  std::vector<StageTiming> timings;
  std::vector<SolverReport> solver;
  VerificationReport verification;
};

inline const char* ToString(Outcome outcome) {
  switch (outcome) {
    case Outcome::kSuccess: return "SUCCESS";
    case Outcome::kNoPath: return "NO_PATH";
    case Outcome::kInfeasible: return "INFEASIBLE";
    case Outcome::kBestEffortTimeout: return "BEST_EFFORT_TIMEOUT";
    case Outcome::kVerificationFailed: return "VERIFICATION_FAILED";
  }
  return "UNKNOWN";
}

}  // namespace aloft
