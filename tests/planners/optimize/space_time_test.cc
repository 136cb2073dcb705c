#include "planners/optimize/space_time.h"

#include <chrono>
#include <cmath>
#include <numeric>
#include <vector>

#include <gtest/gtest.h>

#include "planners/trajectory/verify.h"
#include "tests/planners/corridor_problems.h"

namespace aloft {
namespace {

using testing::ZigZag;

// Overlapping spheres along a bent line.
BezierCorridorProblem SphereChain(double seconds_per_segment) {
  BezierCorridorProblem p;
  const std::vector<Vec3> centres = {{0, 0, 1}, {1.5, 0.6, 1}, {3.0, 0.0, 1.3}, {4.5, -0.6, 1.0}};
  for (const Vec3& c : centres) {
    p.regions.push_back(Sphere{c, 1.0});
    p.durations_s.push_back(seconds_per_segment);
  }
  p.start.position_m = {-0.3, 0, 1};
  p.goal.position_m = {4.8, -0.6, 1.0};
  return p;
}

BezierCorridorOptions Options(bool norm_limits) {
  BezierCorridorOptions o;
  o.limits.max_speed_mps = 2.0;
  o.limits.max_acceleration_mps2 = 2.0;
  o.norm_limits = norm_limits;
  o.per_axis_limits = !norm_limits;
  o.continuity_order = 3;
  o.order = 7;
  return o;
}

double Energy(const BezierCorridorProblem& p, const BezierCorridorOptions& o) {
  auto r = SolveBezierCorridor(p, o);
  EXPECT_TRUE(r.ok());
  EXPECT_EQ(r->status, BezierCorridorStatus::kSolved) << r->reason;
  return r->objective;
}

// The envelope-theorem sensitivity against central differences of re-solved
// programs, with the limits slack and with them active (short durations).
void ExpectGradientMatchesDifferences(const BezierCorridorProblem& p, BezierCorridorOptions o) {
  o.solver.eps_abs = o.solver.eps_rel = 1e-11;
  o.lazy_limits = false;  // every solve with the same rows, so the differences see one smooth E*
  o.duration_gradient = true;
  auto r = SolveBezierCorridor(p, o);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->status, BezierCorridorStatus::kSolved) << r->reason;
  ASSERT_EQ(r->objective_gradient.size(), p.durations_s.size());
  o.duration_gradient = false;
  for (std::size_t s = 0; s < p.durations_s.size(); ++s) {
    const double h = 1e-4 * p.durations_s[s];
    BezierCorridorProblem up = p, down = p;
    up.durations_s[s] += h;
    down.durations_s[s] -= h;
    const double fd = (Energy(up, o) - Energy(down, o)) / (2 * h);
    EXPECT_NEAR(r->objective_gradient[s], fd, 2e-3 * std::abs(fd) + 1e-6 * r->objective) << "segment " << s;
  }
}

TEST(SpaceTimeTest, DurationGradientMatchesFiniteDifferencesInBoxes) {
  ExpectGradientMatchesDifferences(ZigZag(5, 2.0), Options(false));
  ExpectGradientMatchesDifferences(ZigZag(5, 2.0), Options(true));
}

TEST(SpaceTimeTest, DurationGradientMatchesFiniteDifferencesWithActiveLimits) {
  // The shortest uniform legs the program takes, plus 2 %: the speed and
  // acceleration rows bind.
  BezierCorridorProblem p = ZigZag(5, 1.0);
  BezierCorridorOptions o = Options(true);
  int stretches = 0;
  ASSERT_TRUE(SolveWithStretches(&p, o, 60, 1.02, &stretches).ok());
  for (double& d : p.durations_s) d *= 1.02;
  o.duration_gradient = true;
  auto r = SolveBezierCorridor(p, o);
  ASSERT_TRUE(r.ok());
  ASSERT_EQ(r->status, BezierCorridorStatus::kSolved) << r->reason;
  VerifyOptions v;
  v.limits = o.limits;
  v.per_axis_limits = false;
  const VerificationReport rep = Verify(ToPolynomial(r->pieces), v);
  ASSERT_GT(rep.max_speed_mps, 0.95 * o.limits.max_speed_mps) << "the limits should bind here";
  ExpectGradientMatchesDifferences(p, o);
}

TEST(SpaceTimeTest, DurationGradientMatchesFiniteDifferencesInSpheres) {
  ExpectGradientMatchesDifferences(SphereChain(1.5), Options(true));
}

VerificationReport VerifyResult(const BezierCorridorProblem& p, const SpaceTimeResult& r,
                                const BezierCorridorOptions& o) {
  VerifyOptions v;
  v.limits = o.limits;
  v.per_axis_limits = !o.norm_limits;
  v.continuity_order = o.continuity_order;
  v.corridor = p.regions;
  return Verify(ToPolynomial(r.curve.pieces), v);
}

TEST(SpaceTimeTest, ObjectiveNeverRisesAndTheAnswerVerifies) {
  for (const bool spheres : {false, true}) {
    const BezierCorridorProblem p = spheres ? SphereChain(3.0) : ZigZag(6, 4.0);
    const BezierCorridorOptions o = Options(true);
    SpaceTimeOptions st;
    st.time_weight = 5.0;
    st.budget_s = 0.0;  // deterministic: no wall clock
    auto r = OptimizeSpaceTime(p, o, st);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->curve.status, BezierCorridorStatus::kSolved);
    ASSERT_GE(r->objectives.size(), 3u) << "it should take several steps from 4 s a leg";
    for (std::size_t i = 1; i < r->objectives.size(); ++i) EXPECT_LE(r->objectives[i], r->objectives[i - 1]) << i;
    const double total = std::accumulate(r->durations_s.begin(), r->durations_s.end(), 0.0);
    EXPECT_NEAR(r->objectives.back(), r->energy + st.time_weight * total, 1e-9 * r->objectives.back());
    EXPECT_LT(total, std::accumulate(p.durations_s.begin(), p.durations_s.end(), 0.0));
    const VerificationReport rep = VerifyResult(p, *r, o);
    EXPECT_TRUE(rep.passed) << (rep.violations.empty() ? "" : rep.violations[0]);
    EXPECT_NEAR(rep.duration_s, total, 1e-9);
    EXPECT_LE(rep.max_speed_mps, o.limits.max_speed_mps * (1 + 1e-6));
    EXPECT_LE(rep.max_acceleration_mps2, o.limits.max_acceleration_mps2 * (1 + 1e-6));
    for (int d = 0; d <= 3; ++d) EXPECT_LE(rep.continuity_error[static_cast<std::size_t>(d)], 1e-5) << d;
  }
}

TEST(SpaceTimeTest, MoreIterationsNeverEndWorse) {
  const BezierCorridorProblem p = ZigZag(6, 4.0);
  const BezierCorridorOptions o = Options(true);
  double previous = std::numeric_limits<double>::infinity();
  for (const int cap : {1, 3, 10, 40}) {
    SpaceTimeOptions st;
    st.time_weight = 5.0;
    st.max_iterations = cap;
    st.relative_tolerance = 0.0;
    st.budget_s = 0.0;
    auto r = OptimizeSpaceTime(p, o, st);
    ASSERT_TRUE(r.ok());
    EXPECT_LE(r->objectives.back(), previous) << cap;
    previous = r->objectives.back();
  }
}

// A straight corridor flown rest to rest with time weighted heavily: the
// answer approaches the bang-bang time L / v + v / a. The gap is what
// smoothness (C^3 joints, a jerk-continuous curve) and the hodograph's
// conservative limits cost; limits on the halves of each hodograph
// (limit_subdivisions = 2) give back most of the latter.
TEST(SpaceTimeTest, StraightCorridorApproachesTheBangBangTime) {
  BezierCorridorProblem corridor;
  const double length_m = 20.0;
  const int boxes = 8;
  for (int i = 0; i < boxes; ++i) {
    const double x0 = length_m * i / boxes - 0.3, x1 = length_m * (i + 1) / boxes + 0.3;
    corridor.regions.push_back(Polytope::FromBox(Box{{x0, -0.5, 0.5}, {x1, 0.5, 1.5}}));
  }
  corridor.start.position_m = {0, 0, 1};
  corridor.goal.position_m = {length_m, 0, 1};
  const double bang_bang_s = length_m / 2.0 + 2.0 / 2.0;
  for (const auto& [parts, gap] : {std::pair<int, double>{1, 0.15}, {2, 0.05}}) {
    BezierCorridorProblem p = corridor;
    BezierCorridorOptions o = Options(true);
    o.limit_subdivisions = parts;
    std::vector<double> legs(boxes, length_m / boxes);
    // The trapezoid at the limits, stretched until the program is feasible.
    p.durations_s = TrapezoidalDurations(legs, o.limits, 0, 0, 0.05);
    int stretches = 0;
    auto first = SolveWithStretches(&p, o, 10, 1.1, &stretches);
    ASSERT_TRUE(first.ok());
    ASSERT_EQ(first->status, BezierCorridorStatus::kSolved);
    SpaceTimeOptions st;
    st.time_weight = 1e4;
    st.max_iterations = 200;
    st.relative_tolerance = 1e-6;
    st.budget_s = 0.0;
    auto r = OptimizeSpaceTime(p, o, st);
    ASSERT_TRUE(r.ok());
    ASSERT_EQ(r->curve.status, BezierCorridorStatus::kSolved);
    const double total = std::accumulate(r->durations_s.begin(), r->durations_s.end(), 0.0);
    EXPECT_GE(total, bang_bang_s * (1 - 1e-6));
    EXPECT_LE(total, (1 + gap) * bang_bang_s) << parts << " parts: within " << 100 * gap << " % of bang-bang";
    std::printf("straight 20 m, limits on %d part(s) of each hodograph: %d stretches from the trapezoid, "
                "%.3f s against bang-bang %.3f s (+%.1f %%), %d solves, %s\n",
                parts, stretches, total, bang_bang_s, 100 * (total / bang_bang_s - 1), r->solves,
                ToString(r->termination));
    EXPECT_TRUE(VerifyResult(p, *r, o).passed) << parts << " parts";
  }
}

TEST(SpaceTimeTest, AFiredStopReturnsTheFirstSolve) {
  const BezierCorridorProblem p = ZigZag(4, 4.0);
  const BezierCorridorOptions o = Options(true);
  SpaceTimeOptions st;
  bool cancelled = false;
  st.stop = StopCondition::Cancelled([&cancelled] { return cancelled; });
  auto first = SolveBezierCorridor(p, [&] {
    BezierCorridorOptions g = o;
    g.duration_gradient = true;
    return g;
  }());
  ASSERT_TRUE(first.ok());
  cancelled = true;
  auto r = OptimizeSpaceTime(p, o, st, &*first);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->termination, SpaceTimeTermination::kStopped);
  EXPECT_EQ(r->solves, 0);
  EXPECT_EQ(r->durations_s, p.durations_s);
  EXPECT_EQ(r->curve.status, BezierCorridorStatus::kSolved);
}

TEST(SpaceTimeTest, TheWallBudgetIsHonoured) {
  const BezierCorridorProblem p = ZigZag(12, 4.0);
  const BezierCorridorOptions o = Options(true);
  SpaceTimeOptions st;
  st.max_iterations = 1000;
  st.relative_tolerance = 0.0;
  st.budget_s = 0.01;
  const auto t0 = std::chrono::steady_clock::now();
  auto r = OptimizeSpaceTime(p, o, st);
  const double took_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->termination, SpaceTimeTermination::kStopped);
  EXPECT_EQ(r->curve.status, BezierCorridorStatus::kSolved);
  // One program past the budget at most (a solve stops at its next check).
  EXPECT_LT(took_s, 0.01 + 0.05);
  EXPECT_TRUE(VerifyResult(p, *r, o).passed);
}

TEST(SpaceTimeTest, RejectsBadOptions) {
  const BezierCorridorProblem p = ZigZag(2, 2.0);
  SpaceTimeOptions st;
  st.time_weight = -1.0;
  EXPECT_EQ(OptimizeSpaceTime(p, Options(true), st).status().code(), absl::StatusCode::kInvalidArgument);
  st.time_weight = std::nan("");
  EXPECT_EQ(OptimizeSpaceTime(p, Options(true), st).status().code(), absl::StatusCode::kInvalidArgument);
  st.time_weight = 1.0;
  st.initial_log_step = 0.0;
  EXPECT_EQ(OptimizeSpaceTime(p, Options(true), st).status().code(), absl::StatusCode::kInvalidArgument);
  st = SpaceTimeOptions{};
  st.trial_max_solver_iterations = 0;
  EXPECT_EQ(OptimizeSpaceTime(p, Options(true), st).status().code(), absl::StatusCode::kInvalidArgument);
}

Limits TwoByTwo() {
  Limits l;
  l.max_speed_mps = 2.0;
  l.max_acceleration_mps2 = 2.0;
  return l;
}

TEST(SpaceTimeTest, TrapezoidalDurationsMatchTheClosedForm) {
  // Rest to rest over 20 m at 2 m/s, 2 m/s^2: 1 s up, 8 s cruise, 1 s down.
  std::vector<double> d = TrapezoidalDurations({5, 5, 5, 5}, TwoByTwo(), 0, 0, 0.01);
  EXPECT_NEAR(std::accumulate(d.begin(), d.end(), 0.0), 11.0, 1e-12);
  EXPECT_NEAR(d[1], 2.5, 1e-12);  // cruising
  EXPECT_NEAR(d[0], 1.0 + 4.0 / 2.0, 1e-12);  // 1 m ramping up, 4 m cruising
  // Too short to cruise: a triangle, 2 sqrt(L / a).
  d = TrapezoidalDurations({0.5, 0.5}, TwoByTwo(), 0, 0, 0.01);
  EXPECT_NEAR(d[0] + d[1], 2.0 * std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(d[0], d[1], 1e-12);
  // Arriving at full speed: 2 m cruising (1 s), then 1 m braking (1 s).
  d = TrapezoidalDurations({3.0}, TwoByTwo(), 2.0, 0.0, 0.01);
  EXPECT_NEAR(d[0], 2.0, 1e-12);
  // Floors.
  d = TrapezoidalDurations({0.0, 1e-9}, TwoByTwo(), 0, 0, 0.05);
  EXPECT_EQ(d[0], 0.05);
}

}  // namespace
}  // namespace aloft
