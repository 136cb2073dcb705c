#include "planners/pipeline/point_cloud_rrt_planner.h"

#include <algorithm>
#include <chrono>
#include <limits>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/pipeline/corridor_trajectory.h"

namespace aloft {

PointCloudRrtPlannerOptions SingleShotPointCloudRrtOptions() {
  PointCloudRrtPlannerOptions o;
  o.trees = 1;
  o.shortcut_radius_m = 0.0;
  o.resample_off_line = false;
  UseSingleShotBackEnd(&o);
  return o;
}

namespace {

// `trees` independent trees grown one after another (at least the first,
// the others while the stop condition lets them), the one with the
// shortest path through the centres kept (PointCloudRrtPlannerOptions::trees).
absl::StatusOr<SafeRegionTree> GrowShortestTree(const KdTree& map, const Vec3& start_m, const Vec3& goal_m,
                                                const SafeRegionRrtOptions& ro, int trees, Rng& rng) {
  std::optional<SafeRegionTree> best;
  for (int t = 0; t < trees && (t == 0 || !ro.stop.ShouldStop()); ++t) {
    ALOFT_ASSIGN_OR_RETURN(SafeRegionTree tree, SafeRegionTree::Create(map, start_m, goal_m, ro));
    ALOFT_RETURN_IF_ERROR(tree.Grow(map, ro, rng));
    if (!best || (tree.reached() && (!best->reached() || tree.best_cost_m() < best->best_cost_m()))) {
      best = std::move(tree);
    }
  }
  return *std::move(best);
}

}  // namespace

absl::StatusOr<PointCloudRrtPlan> PlanPointCloudRrt(const KdTree& map, const State& start, const State& goal,
                                                    const PointCloudRrtPlannerOptions& o, Rng& rng,
                                                    std::optional<SafeRegionTree>* kept) {
  ALOFT_RETURN_IF_ERROR(CheckFinite("start", start));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal", goal));
  ALOFT_RETURN_IF_ERROR(ValidateLimits(o.limits));
  if (o.trees < 1) return absl::InvalidArgumentError(absl::StrFormat("trees must be >= 1, got %d", o.trees));
  PointCloudRrtPlan plan;
  PlanResult& r = plan.result;
  SafeRegionRrtOptions ro = o.rrt;
  ro.margin_m = o.robot_radius_m + o.safety_margin_m;
  ro.stop = o.rrt.stop | o.stop;  // the front end's own budget, within the call's
  const auto t0 = std::chrono::steady_clock::now();
  if (kept == nullptr) {
    ALOFT_ASSIGN_OR_RETURN(const SafeRegionTree tree, GrowShortestTree(map, start.position_m, goal.position_m, ro,
                                                                       o.trees, rng));
    plan.tree = tree.Result();
  } else {
    if (*kept && ((*kept)->goal_m() - goal.position_m).norm() <= 1e-9 && (*kept)->Holds(start.position_m)) {
      plan.revalidation = (*kept)->Revalidate(map, ro);
      // Re-validation may have shrunk the start's sphere away.
      plan.refined = (*kept)->Reroot(start.position_m).ok();
    }
    if (plan.refined) {
      ALOFT_RETURN_IF_ERROR((*kept)->Grow(map, ro, rng));
    } else {
      kept->reset();
      ALOFT_ASSIGN_OR_RETURN(SafeRegionTree planted,
                             GrowShortestTree(map, start.position_m, goal.position_m, ro, o.trees, rng));
      *kept = std::move(planted);
    }
    plan.pruned = (*kept)->Prune();
    plan.tree = (*kept)->Result();
  }
  r.timings.push_back({"safe_region_rrt",
                       std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()});
  if (!plan.tree.reached) {
    r.outcome = ro.stop.ShouldStop() ? Outcome::kBestEffortTimeout : Outcome::kNoPath;
    // The best partial progress: how close the tree's spheres came.
    double closest_m = std::numeric_limits<double>::infinity();
    for (const SafeRegionNode& n : plan.tree.tree) {
      closest_m = std::min(closest_m, (goal.position_m - n.sphere.center_m).norm() - n.sphere.radius_m);
    }
    r.reason = absl::StrFormat(
        "no sphere corridor to the goal after %d iterations (%d spheres); the closest sphere ends %.2f m from it",
        plan.tree.iterations, plan.tree.tree.size(), closest_m);
    return plan;
  }
  // Fewer, larger spheres along the chain's centre line (fewer segments
  // for the curve; every sphere still safe by the kd-tree).
  const std::vector<Sphere> spheres =
      o.resample_step_m > 0.0
          ? ResampleCorridor(map, plan.tree.corridor, start.position_m, goal.position_m, ro, o.min_overlap_m,
                             o.resample_step_m, o.shortcut_radius_m, o.resample_off_line)
          : plan.tree.corridor;
  // Waypoints: the start, the middle of each overlap (on the centre line,
  // at the plane where the two sphere surfaces meet), the goal.
  std::vector<Vec3> way = {start.position_m};
  for (std::size_t j = 0; j + 1 < spheres.size(); ++j) {
    const Vec3 a = spheres[j].center_m, b = spheres[j + 1].center_m;
    const double d = (b - a).norm();
    const double x = (d * d + spheres[j].radius_m * spheres[j].radius_m -
                      spheres[j + 1].radius_m * spheres[j + 1].radius_m) / (2.0 * d);
    way.push_back(a + (b - a) * (x / d));
  }
  way.push_back(goal.position_m);
  BezierCorridorProblem problem;
  problem.start = start;
  problem.goal = goal;
  std::vector<double> lengths;
  for (std::size_t j = 0; j < spheres.size(); ++j) {
    problem.regions.push_back(spheres[j]);
    lengths.push_back((way[j + 1] - way[j]).norm());
    // Average-speed allocation (§5.5.2), with a floor for very short legs.
    problem.durations_s.push_back(std::max(lengths.back() / o.average_speed_mps, 0.1));
  }
  if (o.allocation == TimeAllocation::kTrapezoidal) {
    problem.durations_s = TrapezoidalDurations(lengths,
                                               ScaledLimits(o.limits, o.allocation_speed_fraction,
                                                            o.allocation_acceleration_fraction),
                                               start.velocity_mps.norm(), goal.velocity_mps.norm(), kMinPieceDuration_s);
  } else {
    // Sphere chains zig-zag: each leg also gets its rest-to-rest time.
    FloorSegmentTimes(lengths, o.limits, o.max_segment_speed_fraction, o.segment_acceleration_fraction,
                      &problem.durations_s);
  }
  if (o.min_order > 0) {
    // §5.4.3: long legs get the freedom of high orders, short ones few
    // variables.
    const int lowest = std::min(o.min_order, o.bezier.order);
    for (std::size_t j = 0; j < lengths.size(); ++j) {
      const int extra = static_cast<int>(std::floor(lengths[j] / o.order_step_m));
      int order = std::min(lowest + extra, o.bezier.order);
      // The end segments carry the boundary accelerations: order 5 at least.
      if (j == 0 || j + 1 == lengths.size()) order = std::max(order, std::min(5, o.bezier.order));
      problem.orders.push_back(order);
    }
  }
  CorridorTrajectoryOptions to = BackEndOptions(o);
  const double radius_m = o.robot_radius_m;
  to.clearance_m = [&map, radius_m](const Vec3& p) { return map.NearestDistance(p) - radius_m; };
  // The spheres end at the bounds' faces (SafeRegionRadius), so the curve
  // keeps to them by the convex hull property; the verifier checks it.
  to.bounds = o.rrt.bounds;
  plan.corridor = spheres;
  ALOFT_ASSIGN_OR_RETURN(plan.bezier, SolveAndVerifyCorridor(std::move(problem), to,
                                                             absl::StrFormat("%d spheres", spheres.size()), &r));
  return plan;
}

}  // namespace aloft
