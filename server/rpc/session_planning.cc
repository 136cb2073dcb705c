#include "server/rpc/session_planning.h"

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/pipeline/point_cloud_rrt_planner.h"
#include "server/convert/convert.h"
#include "server/convert/planning.h"
#include "server/service.h"
#include "server/validate.h"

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

std::vector<Vec3> WaypointsOf(const v1::PlanTrajectoryRequest& req) {
  std::vector<Vec3> out;
  for (const v1::Vec3& w : req.waypoints_m()) out.push_back(convert::FromProto(w));
  return out;
}

absl::Status SetMission(const SessionParams& params, MissionSource source, const v1::PlanTrajectoryRequest& spec,
                        std::int64_t seq, SessionMaps& maps) {
  // A stored description is outside bytes like any request.
  ALOFT_RETURN_IF_ERROR(Validate(spec, params));
  const bool rrt = spec.planner() == v1::POINT_CLOUD_RRT;
  if ((source == MissionSource::kPlanTrajectory && spec.planner() != v1::GRADIENT) ||
      (source == MissionSource::kNavigate && spec.planner() != v1::GRADIENT && !rrt)) {
    return absl::InvalidArgumentError(absl::StrFormat("a mission does not fly planner %d", spec.planner()));
  }
  const Limits limits = convert::LimitsOf(spec, params);
  RecedingHorizonOptions o = MissionOptions(params, limits);
  if (source == MissionSource::kPlanTrajectory) {
    // The plan's own options; its clearance and stop are set per step.
    o.local = convert::FromProto(spec.gradient(), limits, params);
  } else if (rrt) {
    // The ch. 5 tree plans to the goal itself (its tree is the global
    // search), so its local target is the goal.
    o.planning_horizon_m = std::numeric_limits<double>::max() / 4;
    // The tree searches the whole volume to the goal; a band 2 m high
    // caps its spheres at 1 m and makes its way around long (a scratch
    // flight_bench seed 100: 89 m flown instead of 49 m).
    o.altitude_band_m = 0.0;
    o.global_check_ahead_m = 0.0;  // its local target is the goal itself
  }
  ALOFT_ASSIGN_OR_RETURN(RecedingHorizonPlanner mission, RecedingHorizonPlanner::Create(WaypointsOf(spec), o));
  maps.mission = std::move(mission);  // its RRT planner is bound before its first step (BindMission)
  maps.mission_rrt = rrt;
  maps.mission_seq = seq;
  if (rrt) maps.rrt_tree.reset();
  return absl::OkStatus();
}

absl::Status StartMission(PlannerService& service, const Session& session, MissionSource source,
                          v1::PlanTrajectoryRequest spec, SessionMaps& maps) {
  spec.clear_session_id();
  spec.clear_include_native();
  const std::int64_t replaced = maps.mission_seq;
  // Built once unstored, so that a description that cannot make a mission
  // is never stored.
  ALOFT_RETURN_IF_ERROR(SetMission(session.params(), source, spec, 0, maps));
  ALOFT_ASSIGN_OR_RETURN(const std::int64_t seq,
                         service.Record(session, RecordKind::kMission, EncodeMission(source, spec)));
  maps.mission_seq = seq;
  // Only compaction: a record left behind replays before this one, which
  // replaces it.
  if (absl::Status s = service.Unrecord(session, replaced); !s.ok()) {
    service.log().warn("session {}: the replaced mission's record stays in the store: {}", session.id(),
                       std::string(s.message()));
  }
  return absl::OkStatus();
}

void BindMission(SessionMaps& maps, Rng& rng, const SessionParams& params) {
  if (maps.mission && maps.mission_rrt && !maps.mission->has_local_planner()) {
    maps.mission->set_local_planner(RrtLocalPlanner(maps, rng, params));
  }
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
