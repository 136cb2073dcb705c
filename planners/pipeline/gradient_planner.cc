#include "planners/pipeline/gradient_planner.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/common/timing.h"
#include "planners/optimize/time_heuristic.h"
#include "planners/pipeline/corridor_trajectory.h"
#include "planners/trajectory/verify.h"

namespace aloft {

namespace {

using Clock = std::chrono::steady_clock;

bool AtRest(const State& s) {
  return s.velocity_mps.isZero(0.0) && s.acceleration_mps2.isZero(0.0) && s.jerk_mps3.isZero(0.0);
}

// Splits every leg longer than max_length_m into equal parts.
std::vector<Vec3> SplitLongLegs(const std::vector<Vec3>& points, double max_length_m) {
  std::vector<Vec3> out{points.front()};
  for (std::size_t i = 1; i < points.size(); ++i) {
    const double length = (points[i] - points[i - 1]).norm();
    const int parts = max_length_m > 0.0 ? std::max(1, static_cast<int>(std::ceil(length / max_length_m))) : 1;
    for (int k = 1; k <= parts; ++k) out.push_back(points[i - 1] + (points[i] - points[i - 1]) * k / parts);
  }
  return out;
}

// Joints at rest at every interior point, the boundary states as given, and
// conservative rest-to-rest times (§3.2.4).
void RestToRestStart(const std::vector<Vec3>& points, const State& start, const State& goal, const Limits& limits,
                     JointDerivatives* joints, std::vector<double>* durations_s) {
  *joints = RestToRestJoints(points);
  const Eigen::Index last = joints->rows() - kMinSnapJointDerivatives;
  const State* ends[2] = {&start, &goal};
  const Eigen::Index rows[2] = {0, last};
  for (int e = 0; e < 2; ++e) {
    joints->row(rows[e] + 1) = ends[e]->velocity_mps.transpose();
    joints->row(rows[e] + 2) = ends[e]->acceleration_mps2.transpose();
    joints->row(rows[e] + 3) = ends[e]->jerk_mps3.transpose();
  }
  durations_s->clear();
  for (std::size_t i = 1; i < points.size(); ++i) {
    durations_s->push_back(RestToRestDuration((points[i] - points[i - 1]).norm(), limits));
  }
}

// Stage 2's start for an end in motion: the durations of one trapezoidal
// profile over the polyline (TrapezoidalDurations, at the given fractions
// of the limits) times `stretch`, and interior joints moving along it,
// each at the mean speed of its two legs in the direction from the
// previous point to the next, with zero acceleration and jerk; the
// boundary states as given.
void TrapezoidalStart(const std::vector<Vec3>& points, const State& start, const State& goal,
                      const GradientPlannerOptions& o, double stretch, JointDerivatives* joints,
                      std::vector<double>* durations_s) {
  // Its joints and boundary states; the durations are replaced below.
  RestToRestStart(points, start, goal, o.limits, joints, durations_s);
  std::vector<double> lengths_m;
  for (std::size_t i = 1; i < points.size(); ++i) lengths_m.push_back((points[i] - points[i - 1]).norm());
  *durations_s = TrapezoidalDurations(lengths_m,
                                      ScaledLimits(o.limits, o.moving_speed_fraction, o.moving_acceleration_fraction),
                                      start.velocity_mps.norm(), goal.velocity_mps.norm(), kMinPieceDuration_s);
  for (double& t : *durations_s) t *= stretch;
  for (std::size_t j = 1; j + 1 < points.size(); ++j) {
    const Vec3 chord = points[j + 1] - points[j - 1];
    const double speed_mps = (lengths_m[j - 1] + lengths_m[j]) / ((*durations_s)[j - 1] + (*durations_s)[j]);
    if (chord.norm() > 1e-9) {
      joints->row(static_cast<Eigen::Index>(kMinSnapJointDerivatives * j) + 1) =
          (speed_mps / chord.norm()) * chord.transpose();
    }
  }
}

SolverReport Report(const char* stage, const GradientOptimization& o, GradientBackend backend) {
  return {absl::StrFormat("gradient %s (%s)", stage, ToString(backend)), o.status, o.iterations, o.final.total,
          o.seconds};
}

}  // namespace

absl::StatusOr<ShortestGridPath> SearchShortestGridPath(const EsdfMap& esdf, const Vec3& start_m, const Vec3& goal_m,
                                                       GridSearchOptions search) {
  // A shortest traversable path by default (the thesis' front end): the
  // optimization, not the search, buys the clearance. With one speed the
  // wave's heuristic is tight; eq. 4.2's field would make it loose and slow.
  if (!search.speed_of_clearance) {
    const double v = search.max_speed_mps;
    search.speed_of_clearance = [v](double) { return v; };
  }
  absl::StatusOr<GridSearchResult> searched = FastMarch(esdf, start_m, goal_m, search);
  if (searched.status().code() == absl::StatusCode::kFailedPrecondition && EffectiveMargin(esdf, search.margin_m) > 0) {
    // A start (or goal) within the margin is searched from with the robot
    // radius alone; the optimization then pushes the curve out.
    search.margin_m = 0.0;
    searched = FastMarch(esdf, start_m, goal_m, search);
  }
  if (!searched.ok()) return searched.status();
  ShortestGridPath out;
  out.search = *std::move(searched);
  out.margin_m = search.margin_m;
  if (out.search.status == GridSearchStatus::kReached) {
    out.corners = ShortcutGridPath(esdf, out.search.path, search.robot_radius_m, search.margin_m);
    // The grid path runs between voxel centres; a curve along it runs
    // between the true endpoints.
    out.corners.front() = start_m;
    out.corners.back() = goal_m;
  }
  return out;
}

std::vector<Vec3> ShortcutGridPath(const EsdfMap& esdf, const std::vector<GridPathNode>& path,
                                   double robot_radius_m, double margin_m) {
  std::vector<Vec3> out;
  if (path.empty()) return out;
  const double step_m = 0.5 * esdf.resolution_m();
  auto clear = [&](const Vec3& a, const Vec3& b) {
    const int n = std::max(1, static_cast<int>(std::ceil((b - a).norm() / step_m)));
    for (int k = 0; k <= n; ++k) {
      const Index3 g = esdf.IndexOf(a + (b - a) * k / n);
      if (!esdf.InWindow(g) || !Traversable(esdf, g, robot_radius_m, margin_m)) return false;
    }
    return true;
  };
  std::size_t i = 0;
  out.push_back(path.front().position_m);
  while (i + 1 < path.size()) {
    // The farthest node in sight; the next one always is (neighbours).
    std::size_t j = path.size() - 1;
    while (j > i + 1 && !clear(path[i].position_m, path[j].position_m)) --j;
    out.push_back(path[j].position_m);
    i = j;
  }
  return out;
}

absl::StatusOr<GradientPlan> PlanGradient(const GradientPlanInput& input, const EsdfMap* esdf,
                                          ObstacleDistance& map_distance, const GradientPlannerOptions& o) {
  // The map bounds are walls for the centre: the costs keep the curve in
  // the map, and the verifier checks that they did.
  std::optional<BoundedDistance> bounded;
  if (o.bounds) bounded.emplace(map_distance, *o.bounds);
  ObstacleDistance& distance = bounded ? static_cast<ObstacleDistance&>(*bounded) : map_distance;
  ALOFT_RETURN_IF_ERROR(ValidateLimits(o.limits));
  ALOFT_RETURN_IF_ERROR(CheckFinite("start", input.start));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal", input.goal));
  for (const Vec3& p : input.path_m) ALOFT_RETURN_IF_ERROR(CheckFinite("path point", p));
  if (o.first_stage_iterations < 0 || o.max_iterations < 0) {
    return absl::InvalidArgumentError("gradient: iteration counts must be >= 0");
  }
  for (const double f : {o.moving_speed_fraction, o.moving_acceleration_fraction}) {
    if (!(f > 0.0 && f <= 1.0)) {
      return absl::InvalidArgumentError(absl::StrFormat("gradient: a moving-start limit fraction must be in (0, 1], got %g", f));
    }
  }
  if (!(o.moving_stretch_factor > 1.0 && std::isfinite(o.moving_stretch_factor)) || o.moving_stretches < 0 ||
      o.moving_stretches > 10) {
    return absl::InvalidArgumentError("gradient: moving_stretch_factor must be > 1 and moving_stretches in [0, 10]");
  }
  for (const auto& [what, p] : {std::pair{"start", input.start.position_m}, {"goal", input.goal.position_m}}) {
    const double clearance = distance.Probe(p).clearance_m;
    if (clearance < 0.0) {
      return absl::FailedPreconditionError(
          absl::StrFormat("gradient: the %s (%.2f, %.2f, %.2f) is inside an obstacle (clearance %.3f m)", what,
                          p.x(), p.y(), p.z(), clearance));
    }
  }

  GradientPlan plan;
  PlanResult& r = plan.result;
  auto t0 = Clock::now();
  std::vector<Vec3> corners;
  if (!input.path_m.empty()) {
    corners.push_back(input.start.position_m);
    corners.insert(corners.end(), input.path_m.begin(), input.path_m.end());
    corners.push_back(input.goal.position_m);
  } else {
    if (esdf == nullptr) {
      return absl::FailedPreconditionError(
          "gradient: no initial path given and no ESDF to search one in (give waypoints_m or keep the ESDF layer)");
    }
    GridSearchOptions so = o.search;
    so.max_speed_mps = o.limits.max_speed_mps;
    so.bounds = o.bounds;  // the walls of the collision cost: a path past them could not be followed
    so.stop = o.stop;
    ALOFT_ASSIGN_OR_RETURN(ShortestGridPath searched,
                           SearchShortestGridPath(*esdf, input.start.position_m, input.goal.position_m, so));
    r.timings.push_back({"fast_marching", SecondsSince(t0)});
    const GridSearchResult& search = searched.search;
    if (search.status != GridSearchStatus::kReached) {
      r.outcome = search.status == GridSearchStatus::kStopped ? Outcome::kBestEffortTimeout : Outcome::kNoPath;
      r.reason = absl::StrFormat(
          "the front end's wave %s after expanding %d voxels (robot radius %.2f m plus a %.2f m margin)",
          ToString(search.status), search.expanded, so.robot_radius_m, EffectiveMargin(*esdf, searched.margin_m));
      return plan;
    }
    corners = std::move(searched.corners);
  }
  plan.initial_path_m = corners;
  std::vector<Vec3> points = SplitLongLegs(corners, o.max_segment_length_m);
  // Drop repeated points: a zero-length leg has no time to allocate.
  points.erase(std::unique(points.begin(), points.end(),
                           [](const Vec3& a, const Vec3& b) { return (a - b).norm() < 1e-6; }),
               points.end());
  if (points.size() < 2) return absl::InvalidArgumentError("gradient: start and goal coincide");

  GradientCostOptions cost = o.cost;
  cost.limits = o.limits;
  cost.per_axis_limits = o.per_axis_limits;
  GradientOptimizerOptions opt;
  opt.backend = o.backend;
  opt.stop = o.stop;

  // Stage 1 (§3.2.4): the collision cost, on the polyline's joint positions.
  t0 = Clock::now();
  JointDerivatives joints;
  std::vector<double> durations;
  RestToRestStart(points, input.start, input.goal, o.limits, &joints, &durations);
  ALOFT_ASSIGN_OR_RETURN(cost.smoothness_reference, MinimumSmoothness(joints, durations, cost.smoothness_order));
  opt.cost = cost;
  opt.cost.smoothness_weight = o.cost.smoothness_weight * o.first_stage_smoothness_share;
  opt.cost.feasibility_weight = 0.0;
  opt.max_iterations = o.first_stage_iterations;
  ALOFT_ASSIGN_OR_RETURN(plan.first_stage,
                         OptimizeGradientTrajectory(joints, durations, kFreePositions, opt, &distance));
  r.solver.push_back(Report("stage 1", plan.first_stage, o.backend));
  r.timings.push_back({"gradient_stage_1", SecondsSince(t0)});

  for (std::size_t j = 0; j < points.size(); ++j) {
    points[j] = plan.first_stage.joints.row(static_cast<Eigen::Index>(kMinSnapJointDerivatives * j)).transpose();
  }
  const bool both_at_rest = AtRest(input.start) && AtRest(input.goal);
  const int attempts = both_at_rest ? 1 : 1 + o.moving_stretches;
  VerifyOptions vo;
  vo.limits = o.limits;
  vo.per_axis_limits = o.per_axis_limits;
  vo.continuity_order = 3;
  vo.clearance_m = o.clearance_m;
  vo.min_clearance_m = o.safety_margin_m;
  vo.bounds = o.bounds;
  int stretches = 0;
  for (double stretch = 1.0;; stretch *= o.moving_stretch_factor) {
    // Stage 2: re-allocated times, pieces at rest (or moving along one
    // profile), the full cost.
    t0 = Clock::now();
    if (both_at_rest) {
      RestToRestStart(points, input.start, input.goal, o.limits, &joints, &durations);
    } else {
      TrapezoidalStart(points, input.start, input.goal, o, stretch, &joints, &durations);
    }
    ALOFT_ASSIGN_OR_RETURN(cost.smoothness_reference, MinimumSmoothness(joints, durations, cost.smoothness_order));
    opt.cost = cost;
    opt.max_iterations = o.max_iterations;
    plan.second_stage_start = joints;
    plan.second_stage_durations_s = durations;
    ALOFT_ASSIGN_OR_RETURN(plan.second_stage,
                           OptimizeGradientTrajectory(joints, durations, kFreeAllDerivatives, opt, &distance));
    r.solver.push_back(Report("stage 2", plan.second_stage, o.backend));
    r.timings.push_back({"gradient_stage_2", SecondsSince(t0)});
    if (both_at_rest) break;
    r.trajectory = TrajectoryFromJointDerivatives(plan.second_stage.joints, durations);
    t0 = Clock::now();
    r.verification = Verify(r.trajectory, vo);
    r.timings.push_back({"verify", SecondsSince(t0)});
    if (r.verification.passed || stretches + 1 >= attempts || o.stop.ShouldStop()) break;
    ++stretches;
  }

  // Uniform re-timing to the limits (exact when both ends are at rest:
  // derivative k of every joint scales by 1 / ratio^k).
  t0 = Clock::now();
  JointDerivatives final_joints = plan.second_stage.joints;
  std::vector<double> final_durations = durations;
  if (o.fit_time_to_limits && both_at_rest) {
    VerifyOptions measure;
    measure.check_limits = false;
    measure.continuity_order = 0;
    const VerificationReport m = Verify(plan.second_stage.trajectory, measure);
    const double v = o.per_axis_limits ? m.max_abs_velocity_mps.maxCoeff() : m.max_speed_mps;
    const double a = o.per_axis_limits ? m.max_abs_acceleration_mps2.maxCoeff() : m.max_acceleration_mps2;
    double ratio = std::max(v / o.limits.max_speed_mps, std::sqrt(a / o.limits.max_acceleration_mps2));
    if (o.limits.max_jerk_mps3 > 0.0) ratio = std::max(ratio, std::cbrt(m.max_jerk_mps3 / o.limits.max_jerk_mps3));
    ratio *= 1.001;  // keep clear of the verifier's tolerance
    if (ratio > 0.0 && std::isfinite(ratio)) {
      for (double& t : final_durations) t *= ratio;
      for (Eigen::Index row = 0; row < final_joints.rows(); ++row) {
        final_joints.row(row) /= std::pow(ratio, static_cast<double>(row % kMinSnapJointDerivatives));
      }
    }
  }
  if (both_at_rest) {
    r.trajectory = TrajectoryFromJointDerivatives(final_joints, final_durations);
    r.timings.push_back({"retime", SecondsSince(t0)});
    t0 = Clock::now();
    r.verification = Verify(r.trajectory, vo);
    r.timings.push_back({"verify", SecondsSince(t0)});
  }
  const bool stopped = o.stop.ShouldStop();
  if (r.verification.passed && stopped) {
    // The best curve when the deadline came: verified, but not the
    // optimum the iterations were heading to.
    r.outcome = Outcome::kBestEffortTimeout;
    r.reason = absl::StrFormat(
        "stopped by the deadline after %d + %d iterations; the curve so far passed verification",
        plan.first_stage.iterations, plan.second_stage.iterations);
  } else if (r.verification.passed) {
    r.outcome = Outcome::kSuccess;
    r.reason = absl::StrFormat(
        "%d pieces from a %d-corner path; collision cost %.3g -> %.3g (stage 1), total %.3g -> %.3g (stage 2)%s",
        final_durations.size(), corners.size(), plan.first_stage.initial.collision, plan.first_stage.final.collision,
        plan.second_stage.initial.total, plan.second_stage.final.total,
        stretches > 0 ? absl::StrFormat(" after %d time stretches of x%g", stretches, o.moving_stretch_factor) : "");
  } else {
    r.outcome = stopped ? Outcome::kBestEffortTimeout : Outcome::kVerificationFailed;
    r.reason = absl::StrFormat("the optimized curve fails verification%s: %s",
                               stopped ? " (stopped early)" : "", r.verification.violations.front());
  }
  return plan;
}

}  // namespace aloft
