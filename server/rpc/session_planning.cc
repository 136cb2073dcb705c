#include "server/rpc/session_planning.h"

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/pipeline/point_cloud_rrt_planner.h"
#include "server/convert/planning.h"

namespace aloft::server::rpc {

std::function<double(const Vec3&)> ClearanceFunction(const SessionMaps& maps, double robot_radius_m) {
  if (!maps.raw.points().empty()) {
    return [&maps, robot_radius_m](const Vec3& p) { return maps.raw.ClearanceLowerBound(p) - robot_radius_m; };
  }
  if (maps.esdf) {
    return [&maps, robot_radius_m](const Vec3& p) { return maps.esdf->ClearanceLowerBound(p) - robot_radius_m; };
  }
  return nullptr;
}

absl::Status NeedEsdf(const SessionMaps& maps, const char* what) {
  if (maps.esdf) return absl::OkStatus();
  return absl::FailedPreconditionError(
      absl::StrFormat("%s needs the session's ESDF layer; create the session with params.layers including ESDF", what));
}

SessionPoints SessionPointSet(const SessionMaps& maps) {
  if (maps.point_map && maps.point_map->size() > 0) return {&maps.point_map->tree(), 0.0};
  return {&maps.raw.tree(), maps.raw.max_offset_m()};
}

absl::StatusOr<SessionPoints> SessionPointTree(const SessionMaps& maps, const char* what) {
  const SessionPoints points = SessionPointSet(maps);
  if (points.tree->empty()) {
    return absl::FailedPreconditionError(absl::StrFormat("%s needs points: upload a cloud first", what));
  }
  return points;
}

absl::StatusOr<std::unique_ptr<ObstacleDistance>> SessionDistance(const SessionMaps& maps, double robot_radius_m,
                                                                  const char* what) {
  const SessionPoints points = SessionPointSet(maps);
  if (!points.tree->empty()) {
    PointCloudDistanceOptions po;
    po.robot_radius_m = robot_radius_m + points.inflation_m;
    return std::make_unique<PointCloudDistance>(*points.tree, po);
  }
  if (maps.esdf) return std::make_unique<EsdfDistance>(*maps.esdf, robot_radius_m);
  return absl::FailedPreconditionError(
      absl::StrFormat("%s needs a map: upload points or keep the ESDF layer", what));
}

RecedingHorizonOptions MissionOptions(const SessionParams& params, const Limits& limits) {
  RecedingHorizonOptions o;
  o.local.limits = limits;
  o.local.search.robot_radius_m = params.robot_radius_m;
  o.local.bounds = params.bounds;
  return o;
}

LocalPlanner RrtLocalPlanner(SessionMaps& maps, Rng& rng, const SessionParams& params) {
  return [&maps, &rng, &params](const State& current, const Vec3& target_m, const std::optional<Box>& bounds,
                                const StopCondition& stop) -> absl::StatusOr<PlanResult> {
    ALOFT_ASSIGN_OR_RETURN(const SessionPoints map, SessionPointTree(maps, "planner POINT_CLOUD_RRT"));
    PointCloudRrtPlannerOptions o = convert::FromProto(v1::PointCloudRrtOptions{}, params.limits, params, map.inflation_m);
    if (bounds) o.rrt.bounds = *bounds;
    o.stop = stop;
    State goal;
    goal.position_m = target_m;
    ALOFT_ASSIGN_OR_RETURN(PointCloudRrtPlan plan, PlanPointCloudRrt(*map.tree, current, goal, o, rng, &maps.rrt_tree));
    return std::move(plan.result);
  };
}

RepeatReplanOptions RepeatOptionsFor(const SessionParams& params, double resolution_m, const StopCondition& stop) {
  RepeatReplanOptions o;
  o.limits = params.limits;
  o.robot_radius_m = params.robot_radius_m;
  o.bounds = params.bounds;
  o.expected_clearance_m = 0.25 + 1.5 * resolution_m;
  o.stop = stop;
  return o;
}

}  // namespace aloft::server::rpc
