// The planning RPCs: FindCorridor, PlanTrajectory, OptimizeTime,
// PlanRepeat and Replan. Each task runs on its session's strand with a
// request already validated (server/validate.h); it checks what depends on
// the session's maps, converts the request (server/convert/planning.h),
// plans, and converts the result back.
#include <chrono>
#include <limits>
#include <optional>
#include <vector>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/common/timing.h"
#include "planners/corridor/taught_corridor.h"
#include "planners/optimize/time_optimal.h"
#include "planners/pipeline/fmm_bezier_planner.h"
#include "planners/pipeline/gradient_planner.h"
#include "planners/pipeline/min_snap_planner.h"
#include "planners/pipeline/point_cloud_rrt_planner.h"
#include "planners/pipeline/repeat_planner.h"
#include "server/convert/convert.h"
#include "server/convert/planning.h"
#include "server/rpc/call.h"
#include "server/rpc/session_planning.h"
#include "server/service.h"
#include "server/store/records.h"

namespace aloft::server {

using rpc::BindMission;
using rpc::ClearanceFunction;
using rpc::NeedEsdf;
using rpc::RepeatOptionsFor;
using rpc::SessionDistance;
using rpc::SessionPoints;
using rpc::SessionPointTree;
using rpc::StartMission;
using rpc::UnaryOnSession;
using rpc::WaypointsOf;

namespace {

// FAILED_PRECONDITION when the start or goal lies within the robot radius
// of the map (a negative clearance).
absl::Status CheckEndpointsClear(const std::function<double(const Vec3&)>& clearance_m, const State& start,
                                 const State& goal, double radius_m) {
  if (!clearance_m) return absl::OkStatus();
  for (const auto& [what, p] :
       {std::pair<const char*, Vec3>{"start", start.position_m}, {"goal", goal.position_m}}) {
    const double c = clearance_m(p);
    if (c < 0) {
      return absl::FailedPreconditionError(
          absl::StrFormat("%s (%g, %g, %g) is in collision: nearest obstacle %.3f m away, robot radius %.3f m", what,
                          p.x(), p.y(), p.z(), c + radius_m, radius_m));
    }
  }
  return absl::OkStatus();
}

// The planner's result as the answer, with the trajectory's Bezier control
// points (`native()`, computed only then) when the request asks for them.
template <typename Native>
void AnswerPlan(const v1::PlanTrajectoryRequest& req, const PlanResult& result, Native native,
                v1::PlanTrajectoryResponse* resp) {
  convert::ToProto(result, resp);
  if (req.include_native() && !result.trajectory.empty()) convert::ToProto(native(), resp->mutable_trajectory());
}

absl::Status PlanMinSnapTask(const v1::PlanTrajectoryRequest& req, const Session& session, const SessionMaps& maps,
                             const StopCondition& stop, v1::PlanTrajectoryResponse* resp) {
  const SessionParams& params = session.params();
  MinSnapPlannerInput input;
  input.start = convert::FromProto(req.start());
  input.goal = convert::FromProto(req.goal());
  input.waypoints_m = WaypointsOf(req);
  MinSnapPlannerOptions options;
  options.limits = convert::LimitsOf(req, params);
  options.verify.bounds = params.bounds;
  options.verify.clearance_m = ClearanceFunction(maps, params.robot_radius_m);
  ALOFT_RETURN_IF_ERROR(CheckEndpointsClear(options.verify.clearance_m, input.start, input.goal, params.robot_radius_m));
  ALOFT_ASSIGN_OR_RETURN(PlanResult result, PlanMinSnap(input, options, stop));
  AnswerPlan(req, result, [&] { return ToBezier(result.trajectory); }, resp);
  return absl::OkStatus();
}

absl::Status PlanFmmBezierTask(const v1::PlanTrajectoryRequest& req, const Session& session, const SessionMaps& maps,
                               const StopCondition& stop, v1::PlanTrajectoryResponse* resp) {
  ALOFT_RETURN_IF_ERROR(NeedEsdf(maps, "planner FMM_BEZIER"));
  const SessionParams& params = session.params();
  FmmBezierPlannerOptions options = convert::FromProto(req.fmm_bezier(), convert::LimitsOf(req, params), params);
  options.clearance_m = ClearanceFunction(maps, params.robot_radius_m);
  options.stop = stop;
  ALOFT_ASSIGN_OR_RETURN(const FmmBezierPlan plan, PlanFmmBezier(*maps.esdf, convert::FromProto(req.start()),
                                                                 convert::FromProto(req.goal()), options));
  AnswerPlan(req, plan.result, [&]() -> const std::vector<BezierPiece>& { return plan.bezier; }, resp);
  return absl::OkStatus();
}

absl::Status PlanPointCloudRrtTask(const v1::PlanTrajectoryRequest& req, const Session& session, SessionMaps& maps,
                                   Rng& rng, const StopCondition& stop, v1::PlanTrajectoryResponse* resp) {
  const SessionParams& params = session.params();
  ALOFT_ASSIGN_OR_RETURN(const SessionPoints map, SessionPointTree(maps, "planner POINT_CLOUD_RRT"));
  const v1::PointCloudRrtOptions& ro = req.point_cloud_rrt();
  PointCloudRrtPlannerOptions o = convert::FromProto(ro, convert::LimitsOf(req, params), params, map.inflation_m);
  o.stop = stop;
  if (ro.new_tree()) maps.rrt_tree.reset();
  ALOFT_ASSIGN_OR_RETURN(const PointCloudRrtPlan plan,
                         PlanPointCloudRrt(*map.tree, convert::FromProto(req.start()), convert::FromProto(req.goal()),
                                           o, rng, &maps.rrt_tree));
  convert::ToProto(plan, resp->mutable_point_cloud_rrt());
  AnswerPlan(req, plan.result, [&]() -> const std::vector<BezierPiece>& { return plan.bezier; }, resp);
  return absl::OkStatus();
}

// GRADIENT (ch. 3): distances from the session's points when it has any
// (the kd-tree the thesis queries), else from the ESDF; the initial path
// from waypoints_m, else A* on the ESDF.
absl::Status PlanGradientTask(PlannerService& service, const v1::PlanTrajectoryRequest& req, const Session& session,
                              SessionMaps& maps, const StopCondition& stop, v1::PlanTrajectoryResponse* resp) {
  const SessionParams& params = session.params();
  GradientPlanInput input;
  input.start = convert::FromProto(req.start());
  input.goal = convert::FromProto(req.goal());
  input.path_m = WaypointsOf(req);
  GradientPlannerOptions o = convert::FromProto(req.gradient(), convert::LimitsOf(req, params), params);
  o.clearance_m = ClearanceFunction(maps, params.robot_radius_m);
  o.stop = stop;
  ALOFT_ASSIGN_OR_RETURN(const std::unique_ptr<ObstacleDistance> distance,
                         SessionDistance(maps, params.robot_radius_m, "planner GRADIENT"));
  ALOFT_ASSIGN_OR_RETURN(const GradientPlan plan,
                         PlanGradient(input, maps.esdf ? &*maps.esdf : nullptr, *distance, o));
  AnswerPlan(req, plan.result, [&] { return ToBezier(plan.result.trajectory); }, resp);
  if (plan.result.outcome == Outcome::kSuccess) {
    // The plan's path and goal become the session's mission, which Replan
    // continues from the vehicle's state (after a restart too).
    v1::PlanTrajectoryRequest spec = req;
    spec.clear_waypoints_m();
    for (const Vec3& p : plan.initial_path_m) convert::ToProto(p, spec.add_waypoints_m());
    ALOFT_RETURN_IF_ERROR(StartMission(service, session, MissionSource::kPlanTrajectory, std::move(spec), maps));
  }
  return absl::OkStatus();
}

absl::Status PlanTrajectoryTask(PlannerService& service, const v1::PlanTrajectoryRequest& req, const Session& session,
                                SessionMaps& maps, Rng& rng, const StopCondition& stop,
                                v1::PlanTrajectoryResponse* resp) {
  switch (req.planner()) {
    case v1::MIN_SNAP_WAYPOINTS: return PlanMinSnapTask(req, session, maps, stop, resp);
    case v1::FMM_BEZIER: return PlanFmmBezierTask(req, session, maps, stop, resp);
    case v1::GRADIENT: return PlanGradientTask(service, req, session, maps, stop, resp);
    case v1::POINT_CLOUD_RRT: return PlanPointCloudRrtTask(req, session, maps, rng, stop, resp);
    default: return absl::InternalError("PlanTrajectory: a planner validation let through");
  }
}

absl::Status FindSphereCorridorTask(const v1::FindCorridorRequest& req, const Session& session, const SessionMaps& maps,
                                    Rng& rng, const StopCondition& stop, v1::FindCorridorResponse* resp) {
  ALOFT_ASSIGN_OR_RETURN(const SessionPoints map, SessionPointTree(maps, "FindCorridor(SPHERES)"));
  const SessionParams& params = session.params();
  const Vec3 start = convert::FromProto(req.start_m()), goal = convert::FromProto(req.goal_m());
  SafeRegionRrtOptions o;
  o.bounds = params.bounds;
  o.margin_m = params.robot_radius_m + map.inflation_m + PointCloudRrtPlannerOptions{}.safety_margin_m;
  o.stop = stop;
  const auto t0 = std::chrono::steady_clock::now();
  ALOFT_ASSIGN_OR_RETURN(const SafeRegionRrtResult tree, PlanSafeRegionRrt(*map.tree, start, goal, o, rng));
  PlanResult r;
  r.timings.push_back({"safe_region_rrt", SecondsSince(t0)});
  if (tree.reached) {
    r.outcome = Outcome::kSuccess;
    r.reason = absl::StrFormat("%d spheres, %.2f m through their centres", tree.corridor.size(), tree.path_cost_m);
  } else {
    r.outcome = stop.ShouldStop() ? Outcome::kBestEffortTimeout : Outcome::kNoPath;
    r.reason = absl::StrFormat("no sphere corridor to the goal after %d iterations", tree.iterations);
  }
  convert::ToProto(r, resp->mutable_envelope());
  if (!tree.reached) return absl::OkStatus();
  convert::ToProto(tree.corridor, resp->mutable_corridor());
  convert::ToProto(start, resp->add_path_m());
  for (const Sphere& sphere : tree.corridor) convert::ToProto(sphere.center_m, resp->add_path_m());
  convert::ToProto(goal, resp->add_path_m());
  return absl::OkStatus();
}

// The fast-marching path and cube corridor of FindCorridor's request with
// FMM_BEZIER's defaults (the corridor methods on the ESDF start there).
struct SessionCorridorSearch {
  FmmBezierPlannerOptions options;
  FmmBezierPlan plan;
};
absl::StatusOr<SessionCorridorSearch> SearchCubeCorridor(const v1::FindCorridorRequest& req, const Session& session,
                                                         const SessionMaps& maps, const StopCondition& stop,
                                                         const char* what) {
  ALOFT_RETURN_IF_ERROR(NeedEsdf(maps, what));
  const SessionParams& params = session.params();
  SessionCorridorSearch found;
  found.options = convert::FromProto(v1::FmmBezierOptions{}, params.limits, params);
  found.options.clearance_m = ClearanceFunction(maps, params.robot_radius_m);
  found.options.stop = stop;
  ALOFT_ASSIGN_OR_RETURN(found.plan, FindCubeCorridor(*maps.esdf, convert::FromProto(req.start_m()),
                                                      convert::FromProto(req.goal_m()), found.options));
  return found;
}

absl::Status FindCubeCorridorTask(const v1::FindCorridorRequest& req, const Session& session, const SessionMaps& maps,
                                  const StopCondition& stop, v1::FindCorridorResponse* resp) {
  ALOFT_ASSIGN_OR_RETURN(const SessionCorridorSearch found,
                         SearchCubeCorridor(req, session, maps, stop, "FindCorridor(CUBES)"));
  const FmmBezierPlan& plan = found.plan;
  convert::ToProto(plan.result, resp->mutable_envelope());
  convert::ToProto(plan.corridor, resp->mutable_corridor());
  for (const GridPathNode& node : plan.path) convert::ToProto(node.position_m, resp->add_path_m());
  return absl::OkStatus();
}

// Poses every this far along a path taught to the polytope corridor.
constexpr double kTaughtPoseSpacing_m = 0.05;

// FindCorridor(POLYTOPES): the fast-marching path of CUBES (shortened in
// line of sight) taught pose by pose to the corridor of thesis Alg. 10,
// one convex cluster per stretch the path leaves the last one by; without
// start and goal, the session's taught corridor.
absl::Status FindPolytopeCorridorTask(const v1::FindCorridorRequest& req, const Session& session,
                                      const SessionMaps& maps, const StopCondition& stop,
                                      v1::FindCorridorResponse* resp) {
  if (!req.has_start_m() && !req.has_goal_m()) {  // the taught corridor
    if (!maps.taught || maps.taught->polytopes().empty()) {
      return absl::FailedPreconditionError(
          "FindCorridor(POLYTOPES) without start_m and goal_m returns the taught corridor, and the session has "
          "none: Teach one first");
    }
    convert::ToProto(*maps.taught, resp->mutable_envelope(), resp->mutable_corridor());
    return absl::OkStatus();
  }
  ALOFT_ASSIGN_OR_RETURN(SessionCorridorSearch found,
                         SearchCubeCorridor(req, session, maps, stop, "FindCorridor(POLYTOPES)"));
  FmmBezierPlan& plan = found.plan;
  const SessionParams& params = session.params();
  for (const GridPathNode& node : plan.path) convert::ToProto(node.position_m, resp->add_path_m());
  if (plan.path.empty()) {  // no way: the search's outcome and reason
    convert::ToProto(plan.result, resp->mutable_envelope());
    return absl::OkStatus();
  }
  ConvexClusterOptions co;
  co.robot_radius_m = params.robot_radius_m;
  co.margin_m = found.options.search.margin_m;  // the search's traversability rule
  TaughtCorridor corridor(co);
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<Vec3> nodes;
  for (const GridPathNode& node : plan.path) nodes.push_back(node.position_m);
  for (const Vec3& pose : SamplePolyline(nodes, kTaughtPoseSpacing_m)) {
    if (stop.ShouldStop()) {
      return absl::DeadlineExceededError(absl::StrFormat(
          "stopped by %s after %d polytopes", aloft::ToString(stop.Check()), corridor.polytopes().size()));
    }
    ALOFT_RETURN_IF_ERROR(corridor.Add(*maps.esdf, pose).status());
  }
  plan.result.timings.push_back({"convex_clusters", SecondsSince(t0)});
  plan.result.reason = absl::StrFormat("%d polytopes along a %d-node path", corridor.polytopes().size(), plan.path.size());
  convert::ToProto(plan.result, resp->mutable_envelope());
  for (const ConvexCluster& c : corridor.polytopes()) {
    convert::ToProto(c.polytope, resp->mutable_corridor()->add_polytopes());
  }
  return absl::OkStatus();
}

absl::Status FindCorridorTask(const v1::FindCorridorRequest& req, const Session& session, const SessionMaps& maps,
                              Rng& rng, const StopCondition& stop, v1::FindCorridorResponse* resp) {
  switch (req.method()) {
    case v1::CUBES: return FindCubeCorridorTask(req, session, maps, stop, resp);
    case v1::SPHERES: return FindSphereCorridorTask(req, session, maps, rng, stop, resp);
    case v1::POLYTOPES: return FindPolytopeCorridorTask(req, session, maps, stop, resp);
    default: return absl::InternalError("FindCorridor: a method validation let through");
  }
}

// PlanRepeat: the global repeat trajectory (thesis §7.4) through the
// session's taught corridor, from the request's start to the last taught
// pose, at rest there; the session's limits, verified against the
// polytopes, the limits, the bounds and the map.
absl::Status PlanRepeatTask(PlannerService& service, const v1::PlanRepeatRequest& req, const Session& session,
                            SessionMaps& maps, const StopCondition& stop, v1::PlanRepeatResponse* resp) {
  if (!maps.taught || maps.taught->polytopes().empty() || !maps.taught->last_pose_m()) {
    return absl::FailedPreconditionError("the session has no taught corridor: Teach one first");
  }
  const SessionParams& params = session.params();
  State goal;
  goal.position_m = *maps.taught->last_pose_m();
  std::vector<Polytope> corridor;
  for (const ConvexCluster& c : maps.taught->polytopes()) corridor.push_back(c.polytope);
  RepeatPlannerOptions o;
  o.limits = params.limits;
  o.clearance_m = ClearanceFunction(maps, params.robot_radius_m);
  o.bounds = params.bounds;
  o.stop = stop;
  ALOFT_ASSIGN_OR_RETURN(const RepeatPlan plan,
                         PlanRepeatTrajectory(corridor, convert::FromProto(req.start()), goal, o));
  convert::ToProto(plan.result, resp->mutable_envelope());
  if (!plan.result.trajectory.empty()) convert::ToProto(plan.result.trajectory, resp->mutable_trajectory());
  if (plan.result.outcome == Outcome::kSuccess) {
    // Replan and Navigate with TEACH_REPEAT fly this one from now on
    // (stored first, so that a restart flies it too).
    ALOFT_RETURN_IF_ERROR(
        service.Record(session, RecordKind::kRepeat, EncodeTrajectory(plan.result.trajectory)).status());
    maps.repeat_trajectory = plan.result.trajectory;
    maps.repeat_mission.reset();
  }
  return absl::OkStatus();
}

// Replan(POINT_CLOUD_RRT): the session's kept tree, re-rooted at the
// vehicle and refined toward its goal (§5.3.2).
absl::Status ReplanRrtTask(const v1::ReplanRequest& req, const Session& session, SessionMaps& maps, Rng& rng,
                           const StopCondition& stop, v1::ReplanResponse* resp) {
  const SessionParams& params = session.params();
  if (!maps.rrt_tree) {
    return absl::FailedPreconditionError(
        "Replan(POINT_CLOUD_RRT) refines the session's tree: plan with PlanTrajectory(POINT_CLOUD_RRT) first");
  }
  ALOFT_ASSIGN_OR_RETURN(const SessionPoints map, SessionPointTree(maps, "Replan(POINT_CLOUD_RRT)"));
  PointCloudRrtPlannerOptions o = convert::FromProto(v1::PointCloudRrtOptions{}, params.limits, params, map.inflation_m);
  o.stop = stop;
  State goal;
  goal.position_m = maps.rrt_tree->goal_m();
  ALOFT_ASSIGN_OR_RETURN(const PointCloudRrtPlan plan,
                         PlanPointCloudRrt(*map.tree, convert::FromProto(req.current()), goal, o, rng, &maps.rrt_tree));
  convert::ToProto(plan.result, resp->mutable_envelope());
  if (!plan.result.trajectory.empty()) convert::ToProto(plan.result.trajectory, resp->mutable_trajectory());
  convert::ToProto(goal.position_m, resp->mutable_local_target_m());
  convert::ToProto(plan, resp->mutable_point_cloud_rrt());
  return absl::OkStatus();
}

// Replan(TEACH_REPEAT): the repeat trajectory's window from the vehicle's
// state at repeat_time_s, re-planned locally when blocked (§7.4.3).
absl::Status ReplanRepeatTask(const v1::ReplanRequest& req, const Session& session, const SessionMaps& maps,
                              const StopCondition& stop, v1::ReplanResponse* resp) {
  if (!maps.repeat_trajectory) {
    return absl::FailedPreconditionError(
        "Replan(TEACH_REPEAT) follows the session's repeat trajectory: Teach a path and PlanRepeat it first");
  }
  ALOFT_RETURN_IF_ERROR(NeedEsdf(maps, "Replan(TEACH_REPEAT)"));
  const SessionParams& params = session.params();
  const double total_s = maps.repeat_trajectory->Duration();
  if (req.repeat_time_s() < 0 || req.repeat_time_s() >= total_s) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "repeat_time_s must be in [0, %.3f) s, the repeat trajectory's duration; got %g", total_s,
        req.repeat_time_s()));
  }
  const RepeatReplanOptions o = RepeatOptionsFor(params, maps.esdf->resolution_m(), stop);
  ALOFT_ASSIGN_OR_RETURN(const RepeatReplan r,
                         ReplanRepeatWindow(*maps.repeat_trajectory, req.repeat_time_s(),
                                            convert::FromProto(req.current()), *maps.esdf,
                                            ClearanceFunction(maps, params.robot_radius_m), o));
  convert::ToProto(r.result, resp->mutable_envelope());
  if (!r.result.trajectory.empty()) convert::ToProto(r.result.trajectory, resp->mutable_trajectory());
  convert::ToProto(maps.repeat_trajectory->Evaluate(r.rejoin_time_s), resp->mutable_local_target_m());
  convert::ToProto(r, resp->mutable_repeat());
  return absl::OkStatus();
}

absl::Status ReplanTask(const v1::ReplanRequest& req, const Session& session, SessionMaps& maps, Rng& rng,
                        const StopCondition& stop, v1::ReplanResponse* resp) {
  if (req.planner() == v1::POINT_CLOUD_RRT) return ReplanRrtTask(req, session, maps, rng, stop, resp);
  if (req.planner() == v1::TEACH_REPEAT) return ReplanRepeatTask(req, session, maps, stop, resp);
  const SessionParams& params = session.params();
  if (!maps.mission) {
    return absl::FailedPreconditionError(
        "Replan continues a mission: plan one first with PlanTrajectory(GRADIENT) or Navigate");
  }
  ALOFT_RETURN_IF_ERROR(NeedEsdf(maps, "Replan"));
  BindMission(maps, rng, params);
  ALOFT_ASSIGN_OR_RETURN(const std::unique_ptr<ObstacleDistance> distance,
                         SessionDistance(maps, params.robot_radius_m, "Replan"));
  const double horizon_m = req.horizon_s() * params.limits.max_speed_mps;
  ALOFT_ASSIGN_OR_RETURN(HorizonStep step,
                         maps.mission->Replan(0.0, convert::FromProto(req.current()), *maps.esdf, *distance,
                                              ClearanceFunction(maps, params.robot_radius_m), stop, horizon_m));
  if (!step.plan) return absl::FailedPreconditionError("Replan: " + step.reason);
  convert::ToProto(*step.plan, resp->mutable_envelope());
  if (!step.plan->trajectory.empty()) convert::ToProto(step.plan->trajectory, resp->mutable_trajectory());
  convert::ToProto(step.local_target_m, resp->mutable_local_target_m());
  return absl::OkStatus();
}

absl::Status OptimizeTimeTask(const v1::OptimizeTimeRequest& req, const Session& session, const SessionMaps& maps,
                              Rng&, const StopCondition& stop, v1::OptimizeTimeResponse* resp) {
  ALOFT_ASSIGN_OR_RETURN(const PiecewisePolynomial curve, convert::FromProto(req.trajectory()));
  const Limits requested_limits = convert::LimitsOf(req, session.params());
  TimeOptimalOptions options = convert::FromProto(req, requested_limits);
  options.solver.stop = stop;

  const auto t0 = std::chrono::steady_clock::now();
  ALOFT_ASSIGN_OR_RETURN(const TimeOptimalResult r, aloft::OptimizeTime(curve, options));
  const bool reach = r.method == TimeOptimalMethod::kReachability;
  PlanResult result;
  result.timings.push_back({reach ? "time_optimal_reachability" : "time_optimal_socp", SecondsSince(t0)});
  result.solver.push_back({reach ? "aloft reachability" : "aloft conic IPM", solver::ToString(r.solver.status),
                           r.solver.iterations, r.solver.primal_objective, r.solver.solve_seconds});
  const std::string method =
      r.fallback.empty() ? ToString(r.method) : absl::StrFormat("REACHABILITY in place of SOCP: %s", r.fallback);
  if (!r.solved) {
    resp->set_method(convert::ToProto(r.method));
    result.outcome = r.solver.status == solver::ConicStatus::kStopped ? Outcome::kBestEffortTimeout
                                                                      : Outcome::kInfeasible;
    result.reason = reach ? absl::StrFormat("time-optimal re-timing (%s) found no profile: %s", method,
                                            r.solver.message)
                          : absl::StrFormat("time-optimal SOCP not solved: %s", r.solver.BriefReport());
    convert::ToProto(result, resp->mutable_envelope());
    return absl::OkStatus();
  }
  // Independent check of the re-timed trajectory: limits (as norms or per
  // axis), continuity, and clearance against the session's points.
  VerifyOptions verify;
  verify.per_axis_limits = options.limit_kind == TimeOptimalOptions::LimitKind::kPerAxis;
  // Every limit asked for, jerk included, at the planners' tolerance: the
  // program's limits are tightened by ten times its solver's tolerance, so
  // its answer meets them to 1e-6 as well. Jerk is bounded inside each
  // cell; between cells the acceleration steps (continuity to order 1).
  verify.limits = requested_limits;
  verify.clearance_m = ClearanceFunction(maps, session.params().robot_radius_m);
  verify.min_clearance_m = -std::numeric_limits<double>::infinity();  // geometry is the client's
  // Containment in the map bounds is reported, not enforced, for the same
  // reason.
  verify.bounds = session.params().bounds;
  verify.allowed_bounds_violation_m = std::numeric_limits<double>::infinity();
  // Velocity continuity is exact; acceleration may step between cells
  // (bounded by lambda_a when set), so continuity is required to order 1.
  verify.continuity_order = 1;
  // A fine grid's thousands of pieces take a while to verify: the check
  // stops with the planners' stop too, so the answer still comes before
  // the deadline, as BEST_EFFORT_TIMEOUT and never claimed verified.
  verify.stop = stop;
  const auto t1 = std::chrono::steady_clock::now();
  result.verification = Verify(r.trajectory, verify);
  result.timings.push_back({"verify", SecondsSince(t1)});
  result.outcome = result.verification.passed     ? Outcome::kSuccess
                   : !result.verification.complete ? Outcome::kBestEffortTimeout
                                                   : Outcome::kVerificationFailed;
  result.reason = result.verification.passed
                      ? absl::StrFormat("re-timed to %.3f s (%s, %s)", r.total_time_s, method, solver::ToString(r.solver.status))
                      : result.verification.violations.front();
  result.trajectory = r.trajectory;
  convert::ToProto(result, resp->mutable_envelope());
  convert::ToProto(r, resp);
  return absl::OkStatus();
}

}  // namespace

grpc::ServerUnaryReactor* PlannerService::FindCorridor(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                       grpc::ByteBuffer* raw_resp) {
  return UnaryOnSession<v1::FindCorridorRequest, v1::FindCorridorResponse>(*this, ctx, raw_req, raw_resp,
                                                                           "FindCorridor", FindCorridorTask);
}

grpc::ServerUnaryReactor* PlannerService::PlanTrajectory(grpc::CallbackServerContext* ctx,
                                                         const grpc::ByteBuffer* raw_req, grpc::ByteBuffer* raw_resp) {
  return UnaryOnSession<v1::PlanTrajectoryRequest, v1::PlanTrajectoryResponse>(
      *this, ctx, raw_req, raw_resp, "PlanTrajectory",
      [this](const v1::PlanTrajectoryRequest& q, Session& session, SessionMaps& maps, Rng& rng,
             const StopCondition& stop, v1::PlanTrajectoryResponse* out) {
        return PlanTrajectoryTask(*this, q, session, maps, rng, stop, out);
      });
}

grpc::ServerUnaryReactor* PlannerService::OptimizeTime(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                       grpc::ByteBuffer* raw_resp) {
  return UnaryOnSession<v1::OptimizeTimeRequest, v1::OptimizeTimeResponse>(*this, ctx, raw_req, raw_resp,
                                                                           "OptimizeTime", OptimizeTimeTask);
}

grpc::ServerUnaryReactor* PlannerService::PlanRepeat(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                     grpc::ByteBuffer* raw_resp) {
  return UnaryOnSession<v1::PlanRepeatRequest, v1::PlanRepeatResponse>(
      *this, ctx, raw_req, raw_resp, "PlanRepeat",
      [this](const v1::PlanRepeatRequest& q, Session& session, SessionMaps& maps, Rng&, const StopCondition& stop,
             v1::PlanRepeatResponse* out) { return PlanRepeatTask(*this, q, session, maps, stop, out); });
}

grpc::ServerUnaryReactor* PlannerService::Replan(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                 grpc::ByteBuffer* raw_resp) {
  return UnaryOnSession<v1::ReplanRequest, v1::ReplanResponse>(*this, ctx, raw_req, raw_resp, "Replan", ReplanTask);
}

}  // namespace aloft::server
