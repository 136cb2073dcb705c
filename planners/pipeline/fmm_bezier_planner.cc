#include "planners/pipeline/fmm_bezier_planner.h"

#include <chrono>
#include <cmath>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/common/timing.h"
#include "planners/pipeline/corridor_trajectory.h"
#include "planners/search/line_of_sight.h"

namespace aloft {

namespace {

using Clock = std::chrono::steady_clock;


GridSearchOptions SearchOptions(const FmmBezierPlannerOptions& o) {
  GridSearchOptions s = o.search;
  s.max_speed_mps = o.limits.max_speed_mps;
  s.robot_radius_m = o.robot_radius_m;
  s.stop = o.stop;
  return s;
}

}  // namespace

FmmBezierPlannerOptions SingleShotFmmBezierOptions() {
  FmmBezierPlannerOptions o;
  o.search.tanh_shift_m = GridSearchOptions{}.tanh_shift_m;
  o.shorten_path = false;
  o.corridor = CubeCorridorOptions{};
  UseSingleShotBackEnd(&o);
  return o;
}

absl::StatusOr<FmmBezierPlan> FindCubeCorridor(const EsdfMap& esdf, const Vec3& start_m, const Vec3& goal_m,
                                               const FmmBezierPlannerOptions& o) {
  ALOFT_RETURN_IF_ERROR(ValidateLimits(o.limits));
  FmmBezierPlan plan;
  PlanResult& r = plan.result;
  auto t0 = Clock::now();
  ALOFT_ASSIGN_OR_RETURN(GridSearchResult search, FastMarch(esdf, start_m, goal_m, SearchOptions(o)));
  r.timings.push_back({"fast_marching", SecondsSince(t0)});
  if (search.status == GridSearchStatus::kUnreachable) {
    r.outcome = Outcome::kNoPath;
    r.reason = absl::StrFormat(
        "no traversable path from start to goal in the ESDF (robot radius %.2f m plus a %.2f m margin); the wave "
        "expanded %d voxels",
        o.robot_radius_m, EffectiveMargin(esdf, o.search.margin_m), search.expanded);
    return plan;
  }
  if (search.status == GridSearchStatus::kStopped) {
    r.outcome = Outcome::kBestEffortTimeout;
    r.reason = absl::StrFormat("stopped during fast marching after %d voxels", search.expanded);
    return plan;
  }
  plan.path = std::move(search.path);
  if (o.shorten_path) {
    t0 = Clock::now();
    plan.path = ShortenGridPath(esdf, plan.path, o.robot_radius_m + o.shortcut_clearance_m, o.search.margin_m,
                                o.search.max_speed_mps > 0.0 ? o.search.max_speed_mps : o.limits.max_speed_mps);
    r.timings.push_back({"shorten_path", SecondsSince(t0)});
  }
  t0 = Clock::now();
  CubeCorridorOptions co = o.corridor;
  co.robot_radius_m = o.robot_radius_m;
  co.margin_m = o.search.margin_m;
  ALOFT_ASSIGN_OR_RETURN(plan.corridor, BuildCubeCorridor(esdf, plan.path, co));
  if (o.bounds) {
    // The grid rounds the bounds up to whole voxels: what lies beyond them
    // is outside the map, so the boxes end at the bounds. Each box still
    // holds its path nodes' parts inside the bounds, so consecutive boxes
    // still overlap there.
    for (Box& b : plan.corridor.boxes) {
      b.min_m = b.min_m.cwiseMax(o.bounds->min_m);
      b.max_m = b.max_m.cwiseMin(o.bounds->max_m);
    }
  }
  r.timings.push_back({"corridor", SecondsSince(t0)});
  r.outcome = Outcome::kSuccess;
  r.reason = absl::StrFormat("%d boxes along a %d-voxel path", plan.corridor.boxes.size(), plan.path.size());
  return plan;
}

absl::StatusOr<FmmBezierPlan> PlanFmmBezier(const EsdfMap& esdf, const State& start, const State& goal,
                                            const FmmBezierPlannerOptions& o) {
  ALOFT_RETURN_IF_ERROR(CheckFinite("start", start));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal", goal));
  ALOFT_ASSIGN_OR_RETURN(FmmBezierPlan plan, FindCubeCorridor(esdf, start.position_m, goal.position_m, o));
  PlanResult& r = plan.result;
  if (r.outcome != Outcome::kSuccess) return plan;
  const CubeCorridor& c = plan.corridor;

  BezierCorridorProblem problem;
  problem.start = start;
  problem.goal = goal;
  double arrival_total_s = 0.0;
  for (std::size_t j = 0; j < c.boxes.size(); ++j) {
    problem.regions.push_back(Polytope::FromBox(c.boxes[j]));
    problem.durations_s.push_back(c.durations_s[j]);
    arrival_total_s += c.durations_s[j];
  }
  // Straight length of each segment: between consecutive box entries.
  std::vector<double> segment_m;
  Vec3 previous = start.position_m;
  for (std::size_t j = 1; j < c.first_node.size(); ++j) {
    const Vec3 entry = plan.path[static_cast<std::size_t>(c.first_node[j])].position_m;
    segment_m.push_back((entry - previous).norm());
    previous = entry;
  }
  segment_m.push_back((goal.position_m - previous).norm());
  if (o.allocation == TimeAllocation::kTrapezoidal) {
    problem.durations_s = TrapezoidalDurations(segment_m,
                                               ScaledLimits(o.limits, o.allocation_speed_fraction,
                                                            o.allocation_acceleration_fraction),
                                               start.velocity_mps.norm(), goal.velocity_mps.norm(), kMinPieceDuration_s);
  } else {
    // The arrival times (§4.2.3), scaled to the average speed over the path
    // through the box entries.
    if (o.average_speed_mps > 0.0) {
      double length_m = 0.0;
      for (const double l : segment_m) length_m += l;
      const double scale = (length_m / o.average_speed_mps) / arrival_total_s;
      for (double& d : problem.durations_s) d *= scale;
    }
    FloorSegmentTimes(segment_m, o.limits, o.max_segment_speed_fraction, 0.0, &problem.durations_s);
  }

  CorridorTrajectoryOptions to = BackEndOptions(o);
  to.clearance_m = o.clearance_m;
  to.bounds = o.bounds;
  ALOFT_ASSIGN_OR_RETURN(plan.bezier,
                         SolveAndVerifyCorridor(std::move(problem), to, absl::StrFormat("%d boxes", c.boxes.size()), &r));
  return plan;
}

}  // namespace aloft
