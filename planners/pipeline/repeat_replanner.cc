#include "planners/pipeline/repeat_replanner.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/common/timing.h"
#include "planners/optimize/obstacle_distance.h"
#include "planners/trajectory/verify.h"

namespace aloft {

namespace {

absl::Status ValidateOptions(const RepeatReplanOptions& o) {
  ALOFT_RETURN_IF_ERROR(ValidateLimits(o.limits));
  for (const auto& [name, value] :
       {std::pair<const char*, double>{"robot_radius_m", o.robot_radius_m}, {"window_s", o.window_s},
        {"window_growth_s", o.window_growth_s}, {"max_window_s", o.max_window_s},
        {"rejoin_clearance_m", o.rejoin_clearance_m}, {"rejoin_after_s", o.rejoin_after_s},
        {"check_step_s", o.check_step_s}, {"span_s", o.span_s}, {"window_retry_s", o.window_retry_s},
        {"on_track_tolerance_m", o.on_track_tolerance_m}, {"on_track_speed_mps", o.on_track_speed_mps},
        {"start_tolerance_m", o.start_tolerance_m}, {"goal_tolerance_m", o.goal_tolerance_m},
        {"resync_tolerance_m", o.resync_tolerance_m}, {"resync_search_s", o.resync_search_s},
        {"collision_clearance_m", o.collision_clearance_m}, {"expected_clearance_m", o.expected_clearance_m},
        {"sampled_clearance_m", o.sampled_clearance_m}}) {
    ALOFT_RETURN_IF_ERROR(CheckFinite(name, value));
  }
  if (o.max_plans_per_update < 1) return absl::InvalidArgumentError("max_plans_per_update must be >= 1");
  if (o.max_window_retries < 0 || !(o.window_retry_s > 0)) {
    return absl::InvalidArgumentError("max_window_retries must be >= 0 and window_retry_s > 0");
  }
  if (o.robot_radius_m < 0 || !(o.window_s > 0) || o.rejoin_after_s < 0 || !(o.check_step_s > 0) ||
      !(o.window_growth_s > 0) || o.max_window_s < o.window_s || !(o.span_s > 0) || o.on_track_tolerance_m < 0 ||
      o.on_track_speed_mps < 0 || o.start_tolerance_m < 0 || o.goal_tolerance_m < 0 || o.resync_tolerance_m < 0 ||
      o.resync_search_s < 0 || o.expected_clearance_m < o.sampled_clearance_m) {
    return absl::InvalidArgumentError(
        "repeat replan options: need radius >= 0, window, growth and span > 0, max window >= window, tolerances "
        ">= 0, expected >= sampled clearance");
  }
  return absl::OkStatus();
}

// The verifier on a trajectory the vehicle is to fly: continuity to
// acceleration (the B-spline's, and a splice's), the limits as norms, the
// clearance on the map now, the bounds.
VerificationReport VerifyLocal(const PiecewisePolynomial& trajectory,
                               const std::function<double(const Vec3&)>& clearance_m, const RepeatReplanOptions& o) {
  VerifyOptions v;
  v.limits = o.limits;
  v.continuity_order = 2;
  v.clearance_m = clearance_m;
  v.bounds = o.bounds;
  v.stop = o.stop;
  return Verify(trajectory, v);
}

void Judge(const char* what, PlanResult* r) {
  if (r->verification.passed) {
    r->outcome = Outcome::kSuccess;
    r->reason = absl::StrFormat("verified: %s, %.2f s, %.2f m, clearance %.2f m", what, r->verification.duration_s,
                                r->verification.length_m, r->verification.min_clearance_m);
  } else {
    r->outcome = r->verification.complete ? Outcome::kVerificationFailed : Outcome::kBestEffortTimeout;
    r->reason = absl::StrFormat("%s: %s", what,
                                r->verification.violations.empty() ? std::string("verification failed")
                                                                   : r->verification.violations.front());
  }
}

// The verifier on clearance alone, against collision_clearance_m: what
// decides whether a stretch of trajectory is blocked.
VerifyOptions ClearanceOnly(const std::function<double(const Vec3&)>& clearance_m, const RepeatReplanOptions& o) {
  VerifyOptions v;
  v.check_limits = false;
  v.continuity_order = 0;
  v.clearance_m = clearance_m;
  v.min_clearance_m = o.collision_clearance_m;
  return v;
}

// How far a trajectory within the speed limit moves in half a check step:
// the Lipschitz margin of a sampled clearance.
double SampleMargin(const RepeatReplanOptions& o) {
  return 0.5 * o.check_step_s * o.limits.max_speed_mps * (1.0 + 1e-6);
}

// The first time in [from_s, until_s] at which `t` comes within
// collision_clearance_m of an obstacle: sampled every check_step_s, with
// half a step's flight at the speed limit as margin, so that no sample
// below the threshold means none of the curve is (the clearance is
// 1-Lipschitz, the curve within the limit). A sample within the margin
// but not below the threshold is settled by the verifier's certificate on
// the steps either side: a trajectory that passes an obstacle as close as
// it was verified to is not blocked.
std::optional<double> FirstBlocked(const PiecewisePolynomial& t, double from_s,
                                   const std::function<double(const Vec3&)>& clearance_m,
                                   const RepeatReplanOptions& o,
                                   double until_s = std::numeric_limits<double>::infinity()) {
  const double margin_m = SampleMargin(o);
  const double total = std::min(t.Duration(), until_s);
  const VerifyOptions v = ClearanceOnly(clearance_m, o);
  for (double s = from_s;; s = std::min(total, s + o.check_step_s)) {
    const double c = clearance_m(t.Evaluate(s));
    if (c < o.collision_clearance_m) return s;
    if (c < o.collision_clearance_m + margin_m) {
      const PiecewisePolynomial around = t.Segment(s - o.check_step_s, s + o.check_step_s);
      if (!around.empty() && Verify(around, v).min_clearance_m < o.collision_clearance_m) return s;
    }
    if (s >= total) return std::nullopt;
  }
}

}  // namespace

RepeatWindow CheckRepeatWindow(const PiecewisePolynomial& reference, double time_s,
                               const std::function<double(const Vec3&)>& clearance_m, const RepeatReplanOptions& o) {
  RepeatWindow w;
  const double total = reference.Duration();
  w.t0_s = std::clamp(time_s, 0.0, total);
  const double last = std::min(total, w.t0_s + o.max_window_s);
  w.t1_s = std::min(last, w.t0_s + o.window_s);
  const VerifyOptions v = ClearanceOnly(clearance_m, o);
  const auto certified = [&](double t1_s) {
    const PiecewisePolynomial window = reference.Segment(w.t0_s, t1_s);
    return window.empty() ? clearance_m(reference.Evaluate(w.t0_s)) : Verify(window, v).min_clearance_m;
  };
  w.clearance_m = certified(w.t1_s);
  // Blocked as FirstBlocked judges (sampled, with its margin), or as the
  // certificate says: the mission and the window agree on what blocks.
  const std::optional<double> first = FirstBlocked(reference, w.t0_s, clearance_m, o, w.t1_s);
  w.blocked = first.has_value() || w.clearance_m < o.collision_clearance_m;
  if (!w.blocked) return w;
  // The plan rejoins at the window's end: past the whole blocked stretch
  // (to where the samples are clear by rejoin_clearance_m again), with
  // rejoin_after_s to come back, and not inside an obstacle.
  const double margin_m = SampleMargin(o);
  w.last_blocked_s = first.value_or(w.t0_s);
  for (double t = w.last_blocked_s; t <= last; t += o.check_step_s) {
    const double c = clearance_m(reference.Evaluate(t));
    if (c < o.collision_clearance_m + margin_m) w.last_blocked_s = t;
    if (c >= o.rejoin_clearance_m && t > w.t1_s) break;
  }
  w.t1_s = std::min(last, std::max(w.t1_s, w.last_blocked_s + o.rejoin_after_s));
  while (w.t1_s < last && clearance_m(reference.Evaluate(w.t1_s)) < o.rejoin_clearance_m) {
    w.t1_s = std::min(last, w.t1_s + o.window_growth_s);
  }
  w.clearance_m = std::min(w.clearance_m, certified(w.t1_s));
  return w;
}

absl::StatusOr<RepeatReplan> PlanLocalRepeat(const PiecewisePolynomial& reference, const RepeatWindow& window,
                                             const State& current, const EsdfMap& esdf,
                                             const std::function<double(const Vec3&)>& clearance_m,
                                             const RepeatReplanOptions& o) {
  RepeatReplan out;
  out.replanned = true;
  out.window_clearance_m = window.clearance_m;
  const auto t0 = std::chrono::steady_clock::now();
  // The elastic band's distances: the ESDF's trilinear field beyond the
  // robot radius, the bounds as walls (the map knows nothing beyond them).
  EsdfDistance esdf_distance(esdf, o.robot_radius_m);
  std::optional<BoundedDistance> bounded;
  if (o.bounds) bounded.emplace(esdf_distance, *o.bounds);
  ObstacleDistance& field = bounded ? static_cast<ObstacleDistance&>(*bounded) : esdf_distance;
  const DistanceField distance = [&field](const Vec3& p, Vec3* gradient) {
    const ObstacleProbe probe = field.Probe(p);
    if (gradient != nullptr) *gradient = probe.gradient;
    return probe.clearance_m;
  };
  BsplineReplanOptions bo = o.bspline;
  bo.limits = o.limits;
  bo.expected_clearance_m = o.expected_clearance_m;
  bo.min_clearance_m = o.sampled_clearance_m;
  bo.check_clearance_m = clearance_m;
  bo.solver.stop = bo.solver.stop | o.stop;
  // A detour the window's time cannot fly clear and within the limits,
  // even with its spans grown, may fit a longer window: more room to go
  // round and come back. Up to max_window_retries more, window_retry_s
  // longer each, within max_window_s and the reference.
  const double last_s = std::min(reference.Duration(), window.t0_s + o.max_window_s);
  std::optional<BsplineReplanResult> best;
  double best_t1_s = window.t1_s;
  for (int attempt = 0; attempt <= o.max_window_retries; ++attempt) {
    const double t1_s = std::min(last_s, window.t1_s + attempt * o.window_retry_s);
    if (attempt > 0 && t1_s <= best_t1_s + 1e-9) break;
    ALOFT_ASSIGN_OR_RETURN(const UniformBspline initial,
                           FitUniformBspline(reference, window.t0_s, t1_s, o.span_s, current));
    ALOFT_ASSIGN_OR_RETURN(BsplineReplanResult spline, ReplanBspline(initial, distance, bo));
    if (best) spline.solver_iterations += best->solver_iterations;
    const bool done = spline.collision_free && spline.feasible;
    best = std::move(spline);
    best_t1_s = t1_s;
    if (done || bo.solver.stop.ShouldStop()) break;
  }
  BsplineReplanResult spline = *std::move(best);
  out.rejoin_time_s = best_t1_s;
  out.window_s = best_t1_s - window.t0_s;
  PlanResult& r = out.result;
  r.timings.push_back({"bspline_replan", SecondsSince(t0)});
  r.solver.push_back({"ceres levenberg-marquardt", solver::ToString(spline.summary.status),
                      spline.summary.iterations, spline.summary.final_cost, spline.summary.seconds});
  r.trajectory = spline.spline.ToPolynomial();
  const auto t1 = std::chrono::steady_clock::now();
  r.verification = VerifyLocal(r.trajectory, clearance_m, o);
  r.timings.push_back({"verify", SecondsSince(t1)});
  const std::string what =
      absl::StrFormat("local B-spline of %d spans over a %.2f s window (clearance %.2f m on the map now), %d "
                      "refinements",
                      spline.spline.spans(), out.window_s, window.clearance_m, spline.refinements);
  Judge(what.c_str(), &r);
  out.bspline = std::move(spline);
  return out;
}

absl::StatusOr<RepeatReplan> ReplanRepeatWindow(const PiecewisePolynomial& reference, double time_s,
                                                const State& current, const EsdfMap& esdf,
                                                const std::function<double(const Vec3&)>& clearance_m,
                                                const RepeatReplanOptions& o) {
  ALOFT_RETURN_IF_ERROR(reference.Validate());
  ALOFT_RETURN_IF_ERROR(ValidateOptions(o));
  ALOFT_RETURN_IF_ERROR(CheckFinite("time_s", time_s));
  ALOFT_RETURN_IF_ERROR(CheckFinite("current", current));
  const double total = reference.Duration();
  if (time_s < 0.0 || time_s > total) {
    return absl::InvalidArgumentError(
        absl::StrFormat("time_s %g is outside the trajectory's [0, %g] s", time_s, total));
  }
  if (total - time_s < 1e-6) {
    return absl::InvalidArgumentError(
        absl::StrFormat("time_s %g is the trajectory's end: nothing is left to fly", time_s));
  }
  const auto t0 = std::chrono::steady_clock::now();
  const RepeatWindow window = CheckRepeatWindow(reference, time_s, clearance_m, o);
  const double check_s = SecondsSince(t0);
  const bool on_track =
      (current.position_m - reference.Evaluate(time_s)).norm() <= o.on_track_tolerance_m &&
      (current.velocity_mps - reference.Evaluate(time_s, 1)).norm() <= o.on_track_speed_mps;
  if (window.blocked || !on_track) {
    ALOFT_ASSIGN_OR_RETURN(RepeatReplan out, PlanLocalRepeat(reference, window, current, esdf, clearance_m, o));
    out.result.timings.insert(out.result.timings.begin(), {"window_check", check_s});
    return out;
  }
  RepeatReplan out;
  out.rejoin_time_s = window.t1_s;
  out.window_s = window.t1_s - window.t0_s;
  out.window_clearance_m = window.clearance_m;
  out.result.timings.push_back({"window_check", check_s});
  out.result.trajectory = reference.Segment(window.t0_s, window.t1_s);
  const auto t1 = std::chrono::steady_clock::now();
  out.result.verification = VerifyLocal(out.result.trajectory, clearance_m, o);
  out.result.timings.push_back({"verify", SecondsSince(t1)});
  Judge("the window is clear: the trajectory itself", &out.result);
  return out;
}

const char* ToString(RepeatDecision decision) {
  switch (decision) {
    case RepeatDecision::kStart: return "START";
    case RepeatDecision::kKeep: return "KEEP";
    case RepeatDecision::kCollision: return "COLLISION";
    case RepeatDecision::kGoalReached: return "GOAL_REACHED";
    case RepeatDecision::kOffTrack: return "OFF_TRACK";
  }
  return "UNKNOWN";
}

absl::StatusOr<RepeatMission> RepeatMission::Create(PiecewisePolynomial global, const RepeatReplanOptions& options) {
  ALOFT_RETURN_IF_ERROR(global.Validate());
  ALOFT_RETURN_IF_ERROR(ValidateOptions(options));
  RepeatMission m;
  m.goal_m_ = global.Evaluate(global.Duration());
  m.trajectory_ = std::move(global);
  m.options_ = options;
  return m;
}

absl::StatusOr<RepeatStep> RepeatMission::Update(double t_s, const State& current, const EsdfMap& esdf,
                                                 const std::function<double(const Vec3&)>& clearance_m,
                                                 const StopCondition& stop) {
  ALOFT_RETURN_IF_ERROR(CheckFinite("t_s", t_s));
  ALOFT_RETURN_IF_ERROR(CheckFinite("current", current));
  RepeatStep step;
  if (!started_) {
    const double off_m = (current.position_m - trajectory_.Evaluate(0.0)).norm();
    if (off_m > options_.start_tolerance_m) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "the vehicle is %.2f m from the repeat trajectory's start (at most %.2f m): plan the repeat from where it "
          "is",
          off_m, options_.start_tolerance_m));
    }
    started_ = true;
    start_s_ = t_s;
    step.decision = RepeatDecision::kStart;
    step.reason = absl::StrFormat("repeat flight started: %.2f s to the goal", trajectory_.Duration());
  }
  if ((current.position_m - goal_m_).norm() <= options_.goal_tolerance_m &&
      current.velocity_mps.norm() <= options_.on_track_speed_mps) {
    step.decision = RepeatDecision::kGoalReached;
    step.reason = "at the taught path's end";
    return step;
  }
  double tau_s = std::max(0.0, t_s - start_s_);
  const double total = trajectory_.Duration();
  // A vehicle held back (braking into HOLD after a failed plan, a gust) is
  // not where the clock puts it on the trajectory: its time there is that
  // of the nearest point behind, and it is planned back onto it from where
  // it is.
  bool off_track = false;
  if (step.decision != RepeatDecision::kStart) {
    const double now_s = std::min(tau_s, total);
    const double off_m = (current.position_m - trajectory_.Evaluate(now_s)).norm();
    if (off_m > options_.resync_tolerance_m) {
      double best_s = now_s, best_m = off_m;
      for (double s = std::max(0.0, now_s - options_.resync_search_s); s <= now_s; s += options_.check_step_s) {
        const double d = (current.position_m - trajectory_.Evaluate(s)).norm();
        if (d < best_m) {
          best_m = d;
          best_s = s;
        }
      }
      off_track = true;
      step.decision = RepeatDecision::kOffTrack;
      step.reason = absl::StrFormat("%.2f m off the trajectory, %.2f m from its point %.2f s back", off_m, best_m,
                                    now_s - best_s);
      tau_s = best_s;
    }
  }
  if (total - tau_s < 1e-6) {
    step.reason = absl::StrFormat("the trajectory has ended %.2f s ago, %.2f m from the goal", tau_s - total,
                                  (current.position_m - goal_m_).norm());
    return step;
  }
  RepeatReplanOptions o = options_;
  o.stop = o.stop | stop;
  const std::optional<double> blocked_at_s =
      off_track ? std::optional<double>(tau_s) : FirstBlocked(trajectory_, tau_s, clearance_m, o);
  if (!blocked_at_s && step.decision != RepeatDecision::kStart) {
    step.reason = "the rest of the trajectory is clear on the map now";
    return step;
  }
  // What is left to fly, from the vehicle's time on it.
  PiecewisePolynomial rest = trajectory_.Segment(tau_s, total);
  std::optional<double> blocked_s;
  if (blocked_at_s) blocked_s = *blocked_at_s - tau_s;
  // Every stretch the map now blocks, in order, gets a local plan: from
  // window_s before it (from the vehicle, when that is now) to where it
  // rejoins, spliced in; so what the vehicle is given to fly is clear of
  // everything known, and verified as a whole.
  int plans = 0;
  double cursor_s = 0.0;
  while (blocked_s) {
    const double from_s = std::max(cursor_s, *blocked_s - o.window_s);
    const State from = from_s == 0.0 ? current : rest.StateAt(from_s);
    const RepeatWindow window = CheckRepeatWindow(rest, from_s, clearance_m, o);
    ALOFT_ASSIGN_OR_RETURN(RepeatReplan plan, PlanLocalRepeat(rest, window, from, esdf, clearance_m, o));
    if (off_track && plans == 0) {
      step.reason += ": " + plan.result.reason;
    } else {
      step.decision = RepeatDecision::kCollision;
      step.reason = absl::StrFormat("%.2f s ahead the trajectory comes within %.2f m of an obstacle: %s", *blocked_s,
                                    window.clearance_m, plan.result.reason);
    }
    const bool planned = plan.result.outcome == Outcome::kSuccess;
    if (planned) {
      std::vector<PolynomialPiece> pieces = rest.Segment(0.0, from_s).pieces();
      const PiecewisePolynomial after = rest.Segment(plan.rejoin_time_s, rest.Duration());
      pieces.insert(pieces.end(), plan.result.trajectory.pieces().begin(), plan.result.trajectory.pieces().end());
      pieces.insert(pieces.end(), after.pieces().begin(), after.pieces().end());
      rest = PiecewisePolynomial(std::move(pieces));
      cursor_s = from_s + plan.result.trajectory.Duration();
      ++plans;
    }
    step.replan = std::move(plan);
    if (!planned) return step;  // the trajectory stays as it was
    if (plans >= o.max_plans_per_update) {
      blocked_s.reset();
    } else {
      blocked_s = FirstBlocked(rest, cursor_s, clearance_m, o);
    }
  }
  // The whole rest, verified on the map now: what the answer vouches for.
  PlanResult whole;
  const auto t0 = std::chrono::steady_clock::now();
  whole.verification = VerifyLocal(rest, clearance_m, o);
  whole.timings.push_back({"verify", SecondsSince(t0)});
  whole.trajectory = rest;
  Judge(plans == 0 ? "the repeat trajectory on the map now"
                   : absl::StrFormat("the rest with %d local plans spliced in", plans).c_str(),
        &whole);
  if (step.replan) {
    whole.timings.insert(whole.timings.begin(), step.replan->result.timings.begin(), step.replan->result.timings.end());
    whole.solver = step.replan->result.solver;
  }
  if (whole.outcome == Outcome::kSuccess) {
    trajectory_ = std::move(rest);
    start_s_ = t_s;
    plans_ += plans;
  }
  step.whole = std::move(whole);
  return step;
}

}  // namespace aloft
