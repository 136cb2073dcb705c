#include "server/service.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>
#include <future>
#include <limits>
#include <optional>

#include <Eigen/Geometry>
#include <spdlog/spdlog.h>

#include "absl/strings/str_cat.h"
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
#include "server/convert.h"
#include "server/json.h"

namespace aloft::server {

namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// Little-endian float32 from 4 bytes, independent of the host's byte order.
float ReadF32LE(const char* p) {
  const auto* u = reinterpret_cast<const unsigned char*>(p);
  const std::uint32_t bits = static_cast<std::uint32_t>(u[0]) | (static_cast<std::uint32_t>(u[1]) << 8) |
                             (static_cast<std::uint32_t>(u[2]) << 16) |
                             (static_cast<std::uint32_t>(u[3]) << 24);
  float f;
  std::memcpy(&f, &bits, sizeof f);
  return f;
}


absl::StatusOr<Layer> LayerFromProto(int layer) {
  switch (layer) {
    case v1::MAP_LAYER_RAW_POINTS: return Layer::kRawPoints;
    case v1::MAP_LAYER_POINT_CLOUD: return Layer::kPointCloud;
    case v1::MAP_LAYER_OCCUPANCY: return Layer::kOccupancy;
    case v1::MAP_LAYER_ESDF: return Layer::kEsdf;
    default:
      return absl::InvalidArgumentError(absl::StrFormat(
          "unknown map layer %d; use RAW_POINTS, POINT_CLOUD, OCCUPANCY or ESDF", layer));
  }
}

v1::MapLayer LayerToProto(Layer layer) {
  switch (layer) {
    case Layer::kRawPoints: return v1::MAP_LAYER_RAW_POINTS;
    case Layer::kPointCloud: return v1::MAP_LAYER_POINT_CLOUD;
    case Layer::kOccupancy: return v1::MAP_LAYER_OCCUPANCY;
    case Layer::kEsdf: return v1::MAP_LAYER_ESDF;
  }
  return v1::MAP_LAYER_UNSPECIFIED;
}

absl::StatusOr<SessionParams> ParamsFromProto(const v1::SessionParams& p) {
  SessionParams out;
  out.vehicle = p.vehicle();
  if (!p.has_bounds()) return absl::InvalidArgumentError("params.bounds is required");
  out.bounds = convert::FromProto(p.bounds());
  out.resolution_m = p.resolution_m();
  out.robot_radius_m = p.robot_radius_m();
  if (!p.has_limits()) return absl::InvalidArgumentError("params.limits is required");
  out.limits = convert::FromProto(p.limits());
  if (p.layers_size() > 0) out.layers.clear();
  for (int layer : p.layers()) {
    ALOFT_ASSIGN_OR_RETURN(Layer l, LayerFromProto(layer));
    out.layers.push_back(l);
  }
  if (p.has_raw_point_spacing_m()) out.raw_point_spacing_m = p.raw_point_spacing_m();
  return out;
}

void InfoToProto(const Session& s, double idle_ttl_s, v1::SessionInfo* out) {
  out->set_session_id(s.id());
  v1::SessionParams* p = out->mutable_params();
  p->set_vehicle(s.params().vehicle);
  convert::ToProto(s.params().bounds, p->mutable_bounds());
  p->set_resolution_m(s.params().resolution_m);
  p->set_robot_radius_m(s.params().robot_radius_m);
  convert::ToProto(s.params().limits, p->mutable_limits());
  for (Layer l : s.params().layers) p->add_layers(LayerToProto(l));
  p->set_raw_point_spacing_m(RawPointSpacing(s.params()));
  out->set_created_unix_s(s.created_unix_s());
  out->set_last_used_unix_s(s.last_used_unix_s());
  out->set_idle_ttl_s(idle_ttl_s);
  out->set_point_count(s.point_count());
  out->set_requests_served(s.requests_served());
}

// RESOURCE_EXHAUSTED when a commit would leave a session with more raw
// points than sessions.max_points.
absl::Status CheckPointQuota(std::uint64_t count_after, const SessionConfig& config) {
  if (count_after <= static_cast<std::uint64_t>(config.max_points)) return absl::OkStatus();
  return absl::ResourceExhaustedError(
      absl::StrFormat("the points would bring the session to %d raw points; the quota is %d (sessions.max_points); "
                      "the map is unchanged",
                      count_after, config.max_points));
}

absl::Status CheckInBounds(const char* what, const Vec3& p, const Box& bounds) {
  if (bounds.Contains(p)) return absl::OkStatus();
  return absl::OutOfRangeError(absl::StrFormat(
      "%s (%g, %g, %g) lies outside the session's map bounds [%g, %g] x [%g, %g] x [%g, %g]", what,
      p.x(), p.y(), p.z(), bounds.min_m.x(), bounds.max_m.x(), bounds.min_m.y(), bounds.max_m.y(),
      bounds.min_m.z(), bounds.max_m.z()));
}

// Finite and inside the session bounds, each named as the request names it.
absl::Status CheckEndpoints(const char* start_name, const Vec3& start, const char* goal_name, const Vec3& goal,
                            const Box& bounds) {
  ALOFT_RETURN_IF_ERROR(CheckFinite(start_name, start));
  ALOFT_RETURN_IF_ERROR(CheckFinite(goal_name, goal));
  ALOFT_RETURN_IF_ERROR(CheckInBounds(start_name, start, bounds));
  return CheckInBounds(goal_name, goal, bounds);
}

// The request's start and goal states: finite, and inside the session bounds.
absl::Status ReadEndpoints(const v1::PlanTrajectoryRequest& req, const Box& bounds, State* start, State* goal) {
  *start = convert::FromProto(req.start());
  *goal = convert::FromProto(req.goal());
  ALOFT_RETURN_IF_ERROR(CheckFinite("start", *start));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal", *goal));
  return CheckEndpoints("start", start->position_m, "goal", goal->position_m, bounds);
}

// The order of a Bezier planner's pieces: 0 means 6, else 3..15.
absl::StatusOr<int> BezierOrder(int requested, int default_order, const char* field) {
  const int order = requested == 0 ? default_order : requested;
  if (order < 3 || order > 15) {
    return absl::InvalidArgumentError(absl::StrFormat("%s must be in [3, 15], got %d", field, requested));
  }
  return order;
}

void AddLayerInfo(v1::MapLayer layer, std::uint64_t elements, std::uint64_t memory_bytes, double last_update_s,
                  const Box& bounds, v1::GetMapInfoResponse* resp) {
  v1::LayerInfo* info = resp->add_layers();
  info->set_layer(layer);
  info->set_element_count(elements);
  info->set_memory_bytes(memory_bytes);
  info->set_last_update_s(last_update_s);
  convert::ToProto(bounds, info->mutable_bounds());
}

// Clearance from the robot's surface to the session's map, for the
// verifier and the receding-horizon checks: the raw points when the session
// has any (RawPointStore::ClearanceLowerBound: the kept points, less what
// merging moved a point), else a lower bound from the ESDF (its obstacle
// voxels as whole cubes: EsdfMap::ClearanceLowerBound), so that an
// occupancy- or ESDF-only session is certified too. Unset (nullptr) when
// the session has neither.
std::function<double(const Vec3&)> ClearanceFunction(const SessionMaps& maps, double robot_radius_m) {
  if (!maps.raw.points().empty()) {
    return [&maps, robot_radius_m](const Vec3& p) { return maps.raw.ClearanceLowerBound(p) - robot_radius_m; };
  }
  if (maps.esdf) {
    return [&maps, robot_radius_m](const Vec3& p) { return maps.esdf->ClearanceLowerBound(p) - robot_radius_m; };
  }
  return nullptr;
}

// The request's waypoints_m, each finite and inside the session bounds.
absl::StatusOr<std::vector<Vec3>> WaypointsFrom(const v1::PlanTrajectoryRequest& req, const Box& bounds) {
  std::vector<Vec3> out;
  for (int i = 0; i < req.waypoints_m_size(); ++i) {
    const Vec3 w = convert::FromProto(req.waypoints_m(i));
    ALOFT_RETURN_IF_ERROR(CheckFinite(absl::StrFormat("waypoints_m[%d]", i), w));
    ALOFT_RETURN_IF_ERROR(CheckInBounds(absl::StrFormat("waypoints_m[%d]", i).c_str(), w, bounds));
    out.push_back(w);
  }
  return out;
}

absl::Status PlanMinSnapWaypoints(const v1::PlanTrajectoryRequest& req, const Session& session,
                                  const SessionMaps& maps, const StopCondition& stop,
                                  v1::PlanTrajectoryResponse* resp) {
  const SessionParams& params = session.params();
  MinSnapPlannerInput input;
  ALOFT_RETURN_IF_ERROR(ReadEndpoints(req, params.bounds, &input.start, &input.goal));
  ALOFT_ASSIGN_OR_RETURN(input.waypoints_m, WaypointsFrom(req, params.bounds));

  MinSnapPlannerOptions options;
  options.limits = req.has_limits() ? convert::FromProto(req.limits()) : params.limits;
  ALOFT_RETURN_IF_ERROR(ValidateLimits(options.limits));
  options.verify.bounds = params.bounds;
  options.verify.clearance_m = ClearanceFunction(maps, params.robot_radius_m);
  if (options.verify.clearance_m) {
    const double radius_m = params.robot_radius_m;
    for (const auto& [what, p] : {std::pair<const char*, Vec3>{"start", input.start.position_m},
                                  {"goal", input.goal.position_m}}) {
      const double c = options.verify.clearance_m(p);
      if (c < 0) {
        return absl::FailedPreconditionError(absl::StrFormat(
            "%s (%g, %g, %g) is in collision: nearest obstacle %.3f m away, robot radius %.3f m",
            what, p.x(), p.y(), p.z(), c + radius_m, radius_m));
      }
    }
  }

  ALOFT_ASSIGN_OR_RETURN(PlanResult result, PlanMinSnap(input, options, stop));
  convert::ToProto(result, resp->mutable_envelope());
  if (!result.trajectory.empty()) {
    convert::ToProto(result.trajectory, resp->mutable_trajectory());
    if (req.include_native()) convert::ToProto(ToBezier(result.trajectory), resp->mutable_trajectory());
  }
  return absl::OkStatus();
}

// The corridor planners' joint optimization from a request (unset fields:
// the library's defaults); nullopt for single_shot.
absl::StatusOr<std::optional<SpaceTimeOptions>> SpaceTimeFrom(const v1::SpaceTimeOptions& req, const char* planner) {
  if (req.single_shot()) return std::optional<SpaceTimeOptions>{};
  SpaceTimeOptions st;
  if (req.has_time_weight()) {
    if (!std::isfinite(req.time_weight()) || req.time_weight() < 0) {
      return absl::InvalidArgumentError(absl::StrFormat("%s.space_time.time_weight must be finite and >= 0", planner));
    }
    st.time_weight = req.time_weight();
  }
  if (req.has_max_iterations()) {
    if (req.max_iterations() < 0 || req.max_iterations() > 1000) {
      return absl::InvalidArgumentError(absl::StrFormat("%s.space_time.max_iterations must be in [0, 1000]", planner));
    }
    st.max_iterations = req.max_iterations();
  }
  if (req.has_budget_s()) {
    if (!std::isfinite(req.budget_s()) || req.budget_s() < 0) {
      return absl::InvalidArgumentError(absl::StrFormat("%s.space_time.budget_s must be finite and >= 0", planner));
    }
    st.budget_s = req.budget_s();
  }
  return std::optional<SpaceTimeOptions>(st);
}

// Options of the ch. 4 planner from a request and the session.
// {FmmBezier,PointCloudRrt}Options.limit_subdivisions: unset means 1.
absl::StatusOr<int> LimitSubdivisions(bool has, int parts, const char* planner) {
  if (!has) return 1;
  if (parts < 1 || parts > 8) {
    return absl::InvalidArgumentError(absl::StrFormat("%s.limit_subdivisions must be in [1, 8], got %d", planner, parts));
  }
  return parts;
}

absl::StatusOr<FmmBezierPlannerOptions> FmmBezierOptionsFrom(const v1::FmmBezierOptions& req, const Limits& limits,
                                                            const SessionParams& params, const SessionMaps& maps) {
  FmmBezierPlannerOptions o;
  o.limits = limits;
  ALOFT_RETURN_IF_ERROR(ValidateLimits(o.limits));
  o.robot_radius_m = params.robot_radius_m;
  ALOFT_ASSIGN_OR_RETURN(o.bezier.order, BezierOrder(req.order(), o.bezier.order, "fmm_bezier.order"));
  ALOFT_RETURN_IF_ERROR(CheckFinite("fmm_bezier.average_speed_mps", req.average_speed_mps()));
  if (req.average_speed_mps() < 0) return absl::InvalidArgumentError("fmm_bezier.average_speed_mps must be >= 0");
  if (req.average_speed_mps() > 0) {
    o.allocation = TimeAllocation::kArrivalTimes;
    o.average_speed_mps = req.average_speed_mps();
  }
  ALOFT_ASSIGN_OR_RETURN(o.space_time, SpaceTimeFrom(req.space_time(), "fmm_bezier"));
  if (req.has_clearance_shift_m()) {
    if (!std::isfinite(req.clearance_shift_m()) || req.clearance_shift_m() < 0) {
      return absl::InvalidArgumentError("fmm_bezier.clearance_shift_m must be finite and >= 0");
    }
    o.search.tanh_shift_m = req.clearance_shift_m();
  }
  o.shorten_path = !req.keep_path();
  o.bezier.per_axis_limits = req.per_axis_limits();
  o.bezier.norm_limits = !req.per_axis_limits();
  ALOFT_RETURN_IF_ERROR(CheckFinite("fmm_bezier.heuristic_weight", req.heuristic_weight()));
  if (req.heuristic_weight() != 0 && req.heuristic_weight() < 1) {
    return absl::InvalidArgumentError("fmm_bezier.heuristic_weight must be >= 1 (0: 1)");
  }
  o.search.heuristic_weight = req.heuristic_weight() == 0 ? 1.0 : req.heuristic_weight();
  if (req.has_coarsening()) {
    if (req.coarsening() < 1 || req.coarsening() > 16) {
      return absl::InvalidArgumentError("fmm_bezier.coarsening must be in [1, 16]");
    }
    o.search.coarsening = req.coarsening();
  }
  ALOFT_ASSIGN_OR_RETURN(o.bezier.limit_subdivisions,
                         LimitSubdivisions(req.has_limit_subdivisions(), req.limit_subdivisions(), "fmm_bezier"));
  if (req.has_max_time_stretches()) {
    if (req.max_time_stretches() < 0 || req.max_time_stretches() > 20) {
      return absl::InvalidArgumentError("fmm_bezier.max_time_stretches must be in [0, 20]");
    }
    o.max_time_stretches = req.max_time_stretches();
  }
  o.clearance_m = ClearanceFunction(maps, params.robot_radius_m);
  o.bounds = params.bounds;
  return o;
}

absl::Status NeedEsdf(const SessionMaps& maps, const char* what) {
  if (maps.esdf) return absl::OkStatus();
  return absl::FailedPreconditionError(
      absl::StrFormat("%s needs the session's ESDF layer; create the session with params.layers including ESDF", what));
}

absl::Status PlanFmmBezierTask(const v1::PlanTrajectoryRequest& req, const Session& session, const SessionMaps& maps,
                               const StopCondition& stop, v1::PlanTrajectoryResponse* resp) {
  ALOFT_RETURN_IF_ERROR(NeedEsdf(maps, "planner FMM_BEZIER"));
  const SessionParams& params = session.params();
  State start, goal;
  ALOFT_RETURN_IF_ERROR(ReadEndpoints(req, params.bounds, &start, &goal));
  ALOFT_ASSIGN_OR_RETURN(FmmBezierPlannerOptions options,
                         FmmBezierOptionsFrom(req.fmm_bezier(), req.has_limits() ? convert::FromProto(req.limits())
                                                                                 : params.limits,
                                              params, maps));
  options.stop = stop;
  ALOFT_ASSIGN_OR_RETURN(const FmmBezierPlan plan, PlanFmmBezier(*maps.esdf, start, goal, options));
  convert::ToProto(plan.result, resp->mutable_envelope());
  if (!plan.result.trajectory.empty()) {
    convert::ToProto(plan.result.trajectory, resp->mutable_trajectory());
    if (req.include_native()) convert::ToProto(plan.bezier, resp->mutable_trajectory());
  }
  return absl::OkStatus();
}

// The points the point-cloud planners search: the POINT_CLOUD layer's when
// it holds any, else the raw layer's, whose points stand for the points
// merged into them (RawPointStore): the planners keep their robot radius
// plus that offset from them.
struct SessionPoints {
  const KdTree* tree = nullptr;
  double inflation_m = 0.0;  // added to the robot radius
};
SessionPoints SessionPointSet(const SessionMaps& maps) {
  if (maps.point_map && maps.point_map->size() > 0) return {&maps.point_map->tree(), 0.0};
  return {&maps.raw.tree(), maps.raw.max_offset_m()};
}
// The same; FAILED_PRECONDITION when there are none.
absl::StatusOr<SessionPoints> SessionPointTree(const SessionMaps& maps, const char* what) {
  const SessionPoints points = SessionPointSet(maps);
  if (points.tree->empty()) {
    return absl::FailedPreconditionError(absl::StrFormat("%s needs points: upload a cloud first", what));
  }
  return points;
}

absl::Status FindSphereCorridorTask(const v1::FindCorridorRequest& req, const Session& session, const SessionMaps& maps,
                                    Rng& rng, const StopCondition& stop, v1::FindCorridorResponse* resp) {
  ALOFT_ASSIGN_OR_RETURN(const SessionPoints map, SessionPointTree(maps, "FindCorridor(SPHERES)"));
  const SessionParams& params = session.params();
  const Vec3 start = convert::FromProto(req.start_m()), goal = convert::FromProto(req.goal_m());
  ALOFT_RETURN_IF_ERROR(CheckEndpoints("start_m", start, "goal_m", goal, params.bounds));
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
  convert::ToProto(start, resp->add_path_m());
  for (const Sphere& sphere : tree.corridor) {
    v1::Sphere* out = resp->mutable_corridor()->add_spheres();
    convert::ToProto(sphere.center_m, out->mutable_center_m());
    out->set_radius_m(sphere.radius_m);
    convert::ToProto(sphere.center_m, resp->add_path_m());
  }
  convert::ToProto(goal, resp->add_path_m());
  return absl::OkStatus();
}

absl::StatusOr<PointCloudRrtPlannerOptions> PointCloudRrtOptionsFrom(const v1::PointCloudRrtOptions& ro,
                                                                     const Limits& limits, const SessionParams& params,
                                                                     const SessionPoints& map);
void ToProto(const PointCloudRrtPlan& plan, v1::PointCloudRrtReport* report);

absl::Status PlanPointCloudRrtTask(const v1::PlanTrajectoryRequest& req, const Session& session, SessionMaps& maps,
                                  Rng& rng, const StopCondition& stop, v1::PlanTrajectoryResponse* resp) {
  const SessionParams& params = session.params();
  ALOFT_ASSIGN_OR_RETURN(const SessionPoints map, SessionPointTree(maps, "planner POINT_CLOUD_RRT"));
  State start, goal;
  ALOFT_RETURN_IF_ERROR(ReadEndpoints(req, params.bounds, &start, &goal));
  const v1::PointCloudRrtOptions& ro = req.point_cloud_rrt();
  ALOFT_ASSIGN_OR_RETURN(PointCloudRrtPlannerOptions o,
                         PointCloudRrtOptionsFrom(ro, req.has_limits() ? convert::FromProto(req.limits()) : params.limits,
                                                  params, map));
  o.stop = stop;
  if (ro.new_tree()) maps.rrt_tree.reset();
  ALOFT_ASSIGN_OR_RETURN(const PointCloudRrtPlan plan,
                         PlanPointCloudRrt(*map.tree, start, goal, o, rng, &maps.rrt_tree));
  ToProto(plan, resp->mutable_point_cloud_rrt());
  convert::ToProto(plan.result, resp->mutable_envelope());
  if (!plan.result.trajectory.empty()) {
    convert::ToProto(plan.result.trajectory, resp->mutable_trajectory());
    if (req.include_native()) convert::ToProto(plan.bezier, resp->mutable_trajectory());
  }
  return absl::OkStatus();
}

// The ch. 5 planner's options from a request's and the session's, for
// planning on `map`.
absl::StatusOr<PointCloudRrtPlannerOptions> PointCloudRrtOptionsFrom(const v1::PointCloudRrtOptions& ro,
                                                                     const Limits& limits, const SessionParams& params,
                                                                     const SessionPoints& map) {
  PointCloudRrtPlannerOptions o;
  o.limits = limits;
  ALOFT_RETURN_IF_ERROR(ValidateLimits(o.limits));
  o.robot_radius_m = params.robot_radius_m + map.inflation_m;
  ALOFT_ASSIGN_OR_RETURN(o.bezier.order, BezierOrder(ro.order(), o.bezier.order, "point_cloud_rrt.order"));
  ALOFT_RETURN_IF_ERROR(CheckFinite("point_cloud_rrt.average_speed_mps", ro.average_speed_mps()));
  ALOFT_RETURN_IF_ERROR(CheckFinite("point_cloud_rrt.safety_margin_m", ro.safety_margin_m()));
  if (ro.average_speed_mps() < 0 || ro.safety_margin_m() < 0 || ro.max_iterations() < 0 ||
      ro.max_iterations() > 1'000'000) {
    return absl::InvalidArgumentError(
        "point_cloud_rrt: average_speed_mps and safety_margin_m must be >= 0, max_iterations in [0, 1000000]");
  }
  if (ro.average_speed_mps() > 0) {
    o.allocation = TimeAllocation::kArrivalTimes;
    o.average_speed_mps = ro.average_speed_mps();
  }
  ALOFT_ASSIGN_OR_RETURN(o.space_time, SpaceTimeFrom(ro.space_time(), "point_cloud_rrt"));
  if (ro.has_safety_margin_m()) o.safety_margin_m = ro.safety_margin_m();
  if (ro.max_iterations() > 0) o.rrt.max_iterations = ro.max_iterations();
  o.bezier.per_axis_limits = ro.per_axis_limits();
  o.bezier.norm_limits = !ro.per_axis_limits();
  ALOFT_ASSIGN_OR_RETURN(o.bezier.limit_subdivisions,
                         LimitSubdivisions(ro.has_limit_subdivisions(), ro.limit_subdivisions(), "point_cloud_rrt"));
  if (ro.has_trees()) {
    if (ro.trees() < 1 || ro.trees() > 32) {
      return absl::InvalidArgumentError(absl::StrFormat("point_cloud_rrt.trees must be in [1, 32], got %d", ro.trees()));
    }
    o.trees = ro.trees();
  }
  o.rrt.bounds = params.bounds;
  return o;
}

void ToProto(const PointCloudRrtPlan& plan, v1::PointCloudRrtReport* report) {
  report->set_refined(plan.refined);
  report->set_tree_spheres(static_cast<std::uint32_t>(plan.tree.tree.size()));
  report->set_iterations(static_cast<std::uint32_t>(plan.tree.iterations));
  report->set_cut_spheres(static_cast<std::uint32_t>(plan.revalidation.cut));
  report->set_shrunk_spheres(static_cast<std::uint32_t>(plan.revalidation.shrunk));
  report->set_pruned_spheres(static_cast<std::uint32_t>(plan.pruned));
  report->set_path_cost_m(plan.tree.reached ? plan.tree.path_cost_m : 0.0);
  report->set_first_path_cost_m(plan.tree.first_path_cost_m);
}

// A receding-horizon local planner on the session's kept safe-region tree
// (ch. 5 through Navigate): each plan refines the tree toward the target
// from the vehicle's state. The session's maps and generator outlive the
// mission that holds this.
LocalPlanner RrtLocalPlanner(SessionMaps& maps, Rng& rng, const SessionParams& params) {
  return [&maps, &rng, &params](const State& current, const Vec3& target_m, const std::optional<Box>& bounds,
                                const StopCondition& stop) -> absl::StatusOr<PlanResult> {
    ALOFT_ASSIGN_OR_RETURN(const SessionPoints map, SessionPointTree(maps, "planner POINT_CLOUD_RRT"));
    ALOFT_ASSIGN_OR_RETURN(PointCloudRrtPlannerOptions o, PointCloudRrtOptionsFrom({}, params.limits, params, map));
    if (bounds) o.rrt.bounds = *bounds;
    o.stop = stop;
    State goal;
    goal.position_m = target_m;
    ALOFT_ASSIGN_OR_RETURN(PointCloudRrtPlan plan,
                           PlanPointCloudRrt(*map.tree, current, goal, o, rng, &maps.rrt_tree));
    return std::move(plan.result);
  };
}

// The gradient planner's distances: the session's points (the POINT_CLOUD
// layer when it holds any, else the raw points), else the ESDF.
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

RecedingHorizonOptions MissionOptions(const SessionParams& params, const Limits& limits);

// GRADIENT (ch. 3): distances from the session's points when it has any
// (the kd-tree the thesis queries), else from the ESDF; the initial path
// from waypoints_m, else A* on the ESDF.
absl::Status PlanGradientTask(const v1::PlanTrajectoryRequest& req, const Session& session, SessionMaps& maps,
                              const StopCondition& stop, v1::PlanTrajectoryResponse* resp) {
  const SessionParams& params = session.params();
  GradientPlanInput input;
  ALOFT_RETURN_IF_ERROR(ReadEndpoints(req, params.bounds, &input.start, &input.goal));
  ALOFT_ASSIGN_OR_RETURN(input.path_m, WaypointsFrom(req, params.bounds));

  const v1::GradientOptions& go = req.gradient();
  GradientPlannerOptions o;
  o.limits = req.has_limits() ? convert::FromProto(req.limits()) : params.limits;
  ALOFT_RETURN_IF_ERROR(ValidateLimits(o.limits));
  o.per_axis_limits = go.per_axis_limits();
  for (const auto& [name, value] : {std::pair<const char*, double>{"gradient.safety_margin_m", go.safety_margin_m()},
                                    {"gradient.smoothness_weight", go.smoothness_weight()},
                                    {"gradient.collision_weight", go.collision_weight()},
                                    {"gradient.feasibility_weight", go.feasibility_weight()}}) {
    ALOFT_RETURN_IF_ERROR(CheckFinite(name, value));
    if (value < 0) return absl::InvalidArgumentError(absl::StrFormat("%s must be >= 0, got %g", name, value));
  }
  if (go.max_iterations() < 0 || go.max_iterations() > 10000) {
    return absl::InvalidArgumentError("gradient.max_iterations must be in [0, 10000]");
  }
  if (go.max_iterations() > 0) o.max_iterations = go.max_iterations();
  // Unset fields keep GradientPlannerOptions' defaults; a set 0 is a 0.
  if (go.has_safety_margin_m()) o.safety_margin_m = go.safety_margin_m();
  if (go.has_smoothness_weight()) o.cost.smoothness_weight = go.smoothness_weight();
  if (go.has_collision_weight()) o.cost.collision_weight = go.collision_weight();
  if (go.has_feasibility_weight()) o.cost.feasibility_weight = go.feasibility_weight();
  switch (go.backend()) {
    case v1::GRADIENT_BACKEND_UNSPECIFIED:
    case v1::NEWTON_TRUST_REGION: o.backend = GradientBackend::kNewtonTrustRegion; break;
    case v1::LBFGS: o.backend = GradientBackend::kLbfgs; break;
    case v1::MMA: o.backend = GradientBackend::kMma; break;
    default:
      return absl::InvalidArgumentError(absl::StrFormat("unknown gradient.backend %d", go.backend()));
  }
  o.search.robot_radius_m = params.robot_radius_m;
  o.clearance_m = ClearanceFunction(maps, params.robot_radius_m);
  o.bounds = params.bounds;
  o.stop = stop;

  ALOFT_ASSIGN_OR_RETURN(const std::unique_ptr<ObstacleDistance> distance,
                         SessionDistance(maps, params.robot_radius_m, "planner GRADIENT"));
  ALOFT_ASSIGN_OR_RETURN(const GradientPlan plan,
                         PlanGradient(input, maps.esdf ? &*maps.esdf : nullptr, *distance, o));
  convert::ToProto(plan.result, resp->mutable_envelope());
  if (!plan.result.trajectory.empty()) {
    convert::ToProto(plan.result.trajectory, resp->mutable_trajectory());
    if (req.include_native()) convert::ToProto(ToBezier(plan.result.trajectory), resp->mutable_trajectory());
  }
  if (plan.result.outcome == Outcome::kSuccess) {
    // The plan's path and goal become the session's mission, which Replan
    // continues from the vehicle's state.
    RecedingHorizonOptions mission = MissionOptions(params, o.limits);
    mission.local = o;
    mission.local.clearance_m = nullptr;
    mission.local.stop = StopCondition();
    maps.mission = *RecedingHorizonPlanner::Create(plan.initial_path_m, mission);
  }
  return absl::OkStatus();
}

// Receding-horizon options for a session: its limits and robot radius,
// the thesis' horizons (5 m planning, 2 m execution).
RecedingHorizonOptions MissionOptions(const SessionParams& params, const Limits& limits) {
  RecedingHorizonOptions o;
  o.local.limits = limits;
  o.local.search.robot_radius_m = params.robot_radius_m;
  o.local.bounds = params.bounds;
  return o;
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
  const State current = convert::FromProto(req.current());
  ALOFT_RETURN_IF_ERROR(CheckFinite("current", current));
  ALOFT_RETURN_IF_ERROR(CheckInBounds("current", current.position_m, params.bounds));
  ALOFT_ASSIGN_OR_RETURN(const SessionPoints map, SessionPointTree(maps, "Replan(POINT_CLOUD_RRT)"));
  ALOFT_ASSIGN_OR_RETURN(PointCloudRrtPlannerOptions o, PointCloudRrtOptionsFrom({}, params.limits, params, map));
  o.stop = stop;
  State goal;
  goal.position_m = maps.rrt_tree->goal_m();
  ALOFT_ASSIGN_OR_RETURN(const PointCloudRrtPlan plan,
                         PlanPointCloudRrt(*map.tree, current, goal, o, rng, &maps.rrt_tree));
  convert::ToProto(plan.result, resp->mutable_envelope());
  if (!plan.result.trajectory.empty()) convert::ToProto(plan.result.trajectory, resp->mutable_trajectory());
  convert::ToProto(goal.position_m, resp->mutable_local_target_m());
  ToProto(plan, resp->mutable_point_cloud_rrt());
  return absl::OkStatus();
}

absl::Status ReplanRepeatTask(const v1::ReplanRequest& req, const Session& session, const SessionMaps& maps,
                              const StopCondition& stop, v1::ReplanResponse* resp);

absl::Status ReplanTask(const v1::ReplanRequest& req, const Session& session, SessionMaps& maps, Rng& rng,
                        const StopCondition& stop, v1::ReplanResponse* resp) {
  const SessionParams& params = session.params();
  switch (req.planner()) {
    case v1::PLANNER_KIND_UNSPECIFIED:
    case v1::GRADIENT: break;
    case v1::POINT_CLOUD_RRT: return ReplanRrtTask(req, session, maps, rng, stop, resp);
    case v1::TEACH_REPEAT: return ReplanRepeatTask(req, session, maps, stop, resp);
    default:
      return absl::InvalidArgumentError(absl::StrFormat(
          "Replan supports GRADIENT, POINT_CLOUD_RRT and TEACH_REPEAT, got planner %d", req.planner()));
  }
  if (!maps.mission) {
    return absl::FailedPreconditionError(
        "Replan continues a mission: plan one first with PlanTrajectory(GRADIENT) or Navigate");
  }
  ALOFT_RETURN_IF_ERROR(NeedEsdf(maps, "Replan"));
  const State current = convert::FromProto(req.current());
  ALOFT_RETURN_IF_ERROR(CheckFinite("current", current));
  ALOFT_RETURN_IF_ERROR(CheckInBounds("current", current.position_m, params.bounds));
  ALOFT_RETURN_IF_ERROR(CheckFinite("horizon_s", req.horizon_s()));
  if (req.horizon_s() < 0) return absl::InvalidArgumentError("horizon_s must be >= 0");
  ALOFT_ASSIGN_OR_RETURN(const std::unique_ptr<ObstacleDistance> distance,
                         SessionDistance(maps, params.robot_radius_m, "Replan"));
  const double horizon_m = req.horizon_s() * params.limits.max_speed_mps;
  ALOFT_ASSIGN_OR_RETURN(HorizonStep step,
                         maps.mission->Replan(0.0, current, *maps.esdf, *distance,
                                              ClearanceFunction(maps, params.robot_radius_m), stop, horizon_m));
  if (!step.plan) return absl::FailedPreconditionError("Replan: " + step.reason);
  convert::ToProto(*step.plan, resp->mutable_envelope());
  if (!step.plan->trajectory.empty()) convert::ToProto(step.plan->trajectory, resp->mutable_trajectory());
  convert::ToProto(step.local_target_m, resp->mutable_local_target_m());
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
  const Vec3 start = convert::FromProto(req.start_m()), goal = convert::FromProto(req.goal_m());
  ALOFT_RETURN_IF_ERROR(CheckEndpoints("start_m", start, "goal_m", goal, params.bounds));
  SessionCorridorSearch found;
  ALOFT_ASSIGN_OR_RETURN(found.options, FmmBezierOptionsFrom(v1::FmmBezierOptions{}, params.limits, params, maps));
  found.options.stop = stop;
  ALOFT_ASSIGN_OR_RETURN(found.plan, FindCubeCorridor(*maps.esdf, start, goal, found.options));
  return found;
}

absl::Status FindCubeCorridorTask(const v1::FindCorridorRequest& req, const Session& session, const SessionMaps& maps,
                                  const StopCondition& stop, v1::FindCorridorResponse* resp) {
  ALOFT_ASSIGN_OR_RETURN(const SessionCorridorSearch found,
                         SearchCubeCorridor(req, session, maps, stop, "FindCorridor(CUBES)"));
  const FmmBezierPlan& plan = found.plan;
  convert::ToProto(plan.result, resp->mutable_envelope());
  for (std::size_t j = 0; j < plan.corridor.boxes.size(); ++j) {
    convert::ToProto(plan.corridor.boxes[j], resp->mutable_corridor()->add_boxes());
    resp->mutable_corridor()->add_region_time_s(plan.corridor.durations_s[j]);
  }
  for (const GridPathNode& node : plan.path) convert::ToProto(node.position_m, resp->add_path_m());
  return absl::OkStatus();
}

void ToProto(const Polytope& polytope, v1::Polytope* out) {
  for (Eigen::Index r = 0; r < polytope.normals.rows(); ++r) {
    convert::ToProto(Vec3(polytope.normals.row(r).transpose()), out->add_normals());
    out->add_offsets_m(polytope.offsets_m(r));
  }
}

// The session's taught corridor as a response's corridor, with a reason
// that counts it.
void TaughtCorridorToProto(const TaughtCorridor& taught, v1::PlanResponseEnvelope* envelope, v1::Corridor* corridor) {
  envelope->set_outcome(v1::SUCCESS);
  envelope->set_reason(absl::StrFormat("%d polytopes taught by %d poses", taught.polytopes().size(), taught.poses()));
  for (const ConvexCluster& c : taught.polytopes()) ToProto(c.polytope, corridor->add_polytopes());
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
    TaughtCorridorToProto(*maps.taught, resp->mutable_envelope(), resp->mutable_corridor());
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
  plan.result.timings.push_back(
      {"convex_clusters", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()});
  plan.result.reason = absl::StrFormat("%d polytopes along a %d-node path", corridor.polytopes().size(), plan.path.size());
  convert::ToProto(plan.result, resp->mutable_envelope());
  for (const ConvexCluster& c : corridor.polytopes()) ToProto(c.polytope, resp->mutable_corridor()->add_polytopes());
  return absl::OkStatus();
}

// PlanRepeat: the global repeat trajectory (thesis §7.4) through the
// session's taught corridor, from the request's start to the last taught
// pose, at rest there; the session's limits, verified against the
// polytopes, the limits, the bounds and the map.
absl::Status PlanRepeatTask(const v1::PlanRepeatRequest& req, const Session& session, SessionMaps& maps,
                            const StopCondition& stop, v1::PlanRepeatResponse* resp) {
  if (!maps.taught || maps.taught->polytopes().empty() || !maps.taught->last_pose_m()) {
    return absl::FailedPreconditionError("the session has no taught corridor: Teach one first");
  }
  const SessionParams& params = session.params();
  const State start = convert::FromProto(req.start());
  ALOFT_RETURN_IF_ERROR(CheckFinite("start", start));
  ALOFT_RETURN_IF_ERROR(CheckInBounds("start", start.position_m, params.bounds));
  State goal;
  goal.position_m = *maps.taught->last_pose_m();
  std::vector<Polytope> corridor;
  for (const ConvexCluster& c : maps.taught->polytopes()) corridor.push_back(c.polytope);
  RepeatPlannerOptions o;
  o.limits = params.limits;
  o.clearance_m = ClearanceFunction(maps, params.robot_radius_m);
  o.bounds = params.bounds;
  o.stop = stop;
  ALOFT_ASSIGN_OR_RETURN(const RepeatPlan plan, PlanRepeatTrajectory(corridor, start, goal, o));
  convert::ToProto(plan.result, resp->mutable_envelope());
  if (!plan.result.trajectory.empty()) convert::ToProto(plan.result.trajectory, resp->mutable_trajectory());
  if (plan.result.outcome == Outcome::kSuccess) {
    // Replan and Navigate with TEACH_REPEAT fly this one from now on.
    maps.repeat_trajectory = plan.result.trajectory;
    maps.repeat_mission.reset();
  }
  return absl::OkStatus();
}

// The local replanner of a repeat flight for this session: its limits,
// radius and bounds. The ESDF's trilinear distance lies above the certified
// clearance by up to a voxel diagonal less half a voxel; the elastic band's
// d0 leaves room for that at the session's resolution.
RepeatReplanOptions RepeatOptionsFor(const SessionParams& params, double resolution_m, const StopCondition& stop) {
  RepeatReplanOptions o;
  o.limits = params.limits;
  o.robot_radius_m = params.robot_radius_m;
  o.bounds = params.bounds;
  o.expected_clearance_m = 0.25 + 1.5 * resolution_m;
  o.stop = stop;
  return o;
}

void ToProto(const RepeatReplan& r, v1::RepeatReplanReport* out) {
  out->set_replanned(r.replanned);
  out->set_rejoin_time_s(r.rejoin_time_s);
  out->set_window_s(r.window_s);
  out->set_window_clearance_m(r.window_clearance_m);
  if (r.bspline) {
    out->set_refinements(static_cast<std::uint32_t>(r.bspline->refinements));
    out->set_retimes(static_cast<std::uint32_t>(r.bspline->retimes));
    out->set_solver_iterations(static_cast<std::uint32_t>(r.bspline->solver_iterations));
  }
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
  const State current = convert::FromProto(req.current());
  ALOFT_RETURN_IF_ERROR(CheckFinite("current", current));
  ALOFT_RETURN_IF_ERROR(CheckInBounds("current", current.position_m, params.bounds));
  ALOFT_RETURN_IF_ERROR(CheckFinite("repeat_time_s", req.repeat_time_s()));
  const double total_s = maps.repeat_trajectory->Duration();
  if (req.repeat_time_s() < 0 || req.repeat_time_s() >= total_s) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "repeat_time_s must be in [0, %.3f) s, the repeat trajectory's duration; got %g", total_s,
        req.repeat_time_s()));
  }
  const RepeatReplanOptions o = RepeatOptionsFor(params, maps.esdf->resolution_m(), stop);
  ALOFT_ASSIGN_OR_RETURN(const RepeatReplan r,
                         ReplanRepeatWindow(*maps.repeat_trajectory, req.repeat_time_s(), current, *maps.esdf,
                                            ClearanceFunction(maps, params.robot_radius_m), o));
  convert::ToProto(r.result, resp->mutable_envelope());
  if (!r.result.trajectory.empty()) convert::ToProto(r.result.trajectory, resp->mutable_trajectory());
  convert::ToProto(maps.repeat_trajectory->Evaluate(r.rejoin_time_s), resp->mutable_local_target_m());
  ToProto(r, resp->mutable_repeat());
  return absl::OkStatus();
}

// Largest re-timed trajectory OptimizeTime produces (pieces x cells).
constexpr std::uint64_t kMaxTimeOptimalCells = 20000;

absl::Status OptimizeTimeTask(const v1::OptimizeTimeRequest& req, const Session& session,
                              const SessionMaps& maps, const StopCondition& stop,
                              v1::OptimizeTimeResponse* resp) {
  ALOFT_ASSIGN_OR_RETURN(const PiecewisePolynomial curve, convert::FromProto(req.trajectory()));
  TimeOptimalOptions options;
  options.limits = req.has_limits() ? convert::FromProto(req.limits()) : session.params().limits;
  // The program bounds speed and acceleration; the jerk limit, which it
  // cannot hold (the acceleration steps between cells), is checked below.
  const Limits requested_limits = options.limits;
  options.limits.max_jerk_mps3 = 0.0;
  switch (req.limit_kind()) {
    case v1::TIME_LIMIT_KIND_UNSPECIFIED:
    case v1::NORM: options.limit_kind = TimeOptimalOptions::LimitKind::kNorm; break;
    case v1::PER_AXIS: options.limit_kind = TimeOptimalOptions::LimitKind::kPerAxis; break;
    default:
      return absl::InvalidArgumentError(absl::StrFormat("unknown limit_kind %d; use NORM or PER_AXIS", req.limit_kind()));
  }
  ALOFT_RETURN_IF_ERROR(CheckFinite("rho", req.rho()));
  ALOFT_RETURN_IF_ERROR(CheckFinite("cell_ds", req.cell_ds()));
  ALOFT_RETURN_IF_ERROR(CheckFinite("lambda_a_mps2", req.lambda_a_mps2()));
  if (req.cell_ds() < 0 || req.cell_ds() > 1) return absl::InvalidArgumentError("cell_ds must be in (0, 1], or 0 for grid_points");
  if (req.lambda_a_mps2() < 0) return absl::InvalidArgumentError("lambda_a_mps2 must be >= 0 (0: no bound)");
  options.rho = req.rho();
  options.cell_ds = req.cell_ds();
  options.cells_per_piece = req.grid_points() > 0 ? static_cast<int>(std::min<std::uint32_t>(req.grid_points(), 10000)) : 30;
  if (req.lambda_a_mps2() > 0) options.lambda_a_mps2 = req.lambda_a_mps2();
  const int cells = options.cell_ds > 0 ? static_cast<int>(std::ceil(1.0 / options.cell_ds)) : options.cells_per_piece;
  if (static_cast<std::uint64_t>(cells) * curve.size() > kMaxTimeOptimalCells) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%d pieces x %d cells exceeds the limit of %d cells; use fewer grid points", curve.size(), cells,
        kMaxTimeOptimalCells));
  }
  options.start_velocity_mps = convert::FromProto(req.start().velocity_mps());
  options.start_acceleration_mps2 = convert::FromProto(req.start().acceleration_mps2());
  options.goal_velocity_mps = convert::FromProto(req.goal().velocity_mps());
  options.goal_acceleration_mps2 = convert::FromProto(req.goal().acceleration_mps2());
  options.solver.stop = stop;

  const auto t0 = std::chrono::steady_clock::now();
  ALOFT_ASSIGN_OR_RETURN(const TimeOptimalResult r, aloft::OptimizeTime(curve, options));
  PlanResult result;
  result.timings.push_back({"time_optimal_socp", SecondsSince(t0)});
  result.solver.push_back({"aloft conic IPM", solver::ToString(r.solver.status), r.solver.iterations,
                           r.solver.primal_objective, r.solver.solve_seconds});
  if (!r.solved) {
    result.outcome = r.solver.status == solver::ConicStatus::kPrimalInfeasible ? Outcome::kInfeasible
                     : r.solver.status == solver::ConicStatus::kStopped      ? Outcome::kBestEffortTimeout
                                                                             : Outcome::kInfeasible;
    result.reason = absl::StrFormat("time-optimal SOCP not solved: %s", r.solver.BriefReport());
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
                      ? absl::StrFormat("re-timed to %.3f s (%s)", r.total_time_s, solver::ToString(r.solver.status))
                      : result.verification.violations.front();
  result.trajectory = r.trajectory;
  convert::ToProto(result, resp->mutable_envelope());
  convert::ToProto(r.trajectory, resp->mutable_trajectory());
  for (const auto& c : r.profile) {
    v1::TimeProfileCell* cell = resp->add_profile();
    cell->set_piece(static_cast<std::uint32_t>(c.piece));
    cell->set_s0(c.s0);
    cell->set_sdot0_per_s(c.sdot0);
    cell->set_sddot_per_s2(c.sddot);
    cell->set_duration_s(c.duration_s);
  }
  resp->set_total_time_s(r.total_time_s);
  return absl::OkStatus();
}

// Runs a task's body, turning an exception into its answer: a task must end
// in a status, whatever it meets. std::bad_alloc (a request larger than
// the memory left) is RESOURCE_EXHAUSTED; anything else INTERNAL with its
// reason. The session's strand goes on either way.
template <typename Body>
absl::Status Guarded(Body&& body) {
  try {
    return body();
  } catch (const std::bad_alloc&) {
    return absl::ResourceExhaustedError(
        "the server ran out of memory for this request; retry with a smaller one (fewer points, cells or "
        "iterations)");
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat("the request failed inside the server: ", e.what()));
  } catch (...) {
    return absl::InternalError("the request failed inside the server (an unknown exception)");
  }
}

// The response as raw bytes for gRPC; INTERNAL when it does not serialize.
absl::Status SerializeMessage(const google::protobuf::Message& message, grpc::ByteBuffer* out) {
  bool own_buffer = false;
  out->Clear();  // the writer asserts an empty buffer (Navigate reuses one)
  const grpc::Status s = grpc::SerializationTraits<google::protobuf::Message>::Serialize(message, out, &own_buffer);
  if (s.ok()) return absl::OkStatus();
  return absl::InternalError(absl::StrFormat("cannot serialize %s: %s", message.GetDescriptor()->full_name(),
                                             s.error_message()));
}

// A response's planning envelope, nullptr when it has none.
v1::PlanResponseEnvelope* EnvelopeOf(google::protobuf::Message* response) {
  const google::protobuf::FieldDescriptor* field = response->GetDescriptor()->FindFieldByName("envelope");
  if (field == nullptr || field->message_type() != v1::PlanResponseEnvelope::descriptor()) return nullptr;
  const google::protobuf::Reflection* reflection = response->GetReflection();
  if (!reflection->HasField(*response, field)) return nullptr;
  return static_cast<v1::PlanResponseEnvelope*>(reflection->MutableMessage(response, field));
}

// The planner a request names (its PlannerKind `planner` field; unset
// reads "default"), "" for requests without one.
std::string PlannerLabel(const google::protobuf::Message& request) {
  const google::protobuf::FieldDescriptor* field = request.GetDescriptor()->FindFieldByName("planner");
  if (field == nullptr || field->enum_type() != v1::PlannerKind_descriptor()) return "";
  const int value = request.GetReflection()->GetEnumValue(request, field);
  return value == v1::PLANNER_KIND_UNSPECIFIED ? "default" : v1::PlannerKind_Name(value);
}

// One unary call: the request parsed from its bytes, the typed response,
// and the log line written at OnDone with what the client saw.
template <typename Request, typename Response>
class UnaryCall final : public grpc::ServerUnaryReactor {
 public:
  UnaryCall(PlannerService& service, grpc::CallbackServerContext* ctx, grpc::ByteBuffer* raw_response,
            const char* rpc)
      : service_(service), ctx_(ctx), raw_response_(raw_response), log_(service.BeginCall(ctx, rpc, "-")) {}

  // False, with the call answered INVALID_ARGUMENT, when the body does not
  // decode as a Request.
  bool Parse(const grpc::ByteBuffer* raw_request) {
    if (absl::Status s = ParseMessage(*raw_request, &request_); !s.ok()) {
      Reply(s);
      return false;
    }
    return true;
  }

  const Request& request() const { return request_; }
  Response* response() { return &response_; }
  grpc::CallbackServerContext* context() const { return ctx_; }
  PlannerService::CallLog& log() { return log_; }

  // Answers the call, from any thread; only the first answer counts.
  void Reply(absl::Status status, std::string detail = "") {
    if (replied_.exchange(true)) return;
    if (status.ok()) {
      service_.AnswerEnvelope(log_, request_, &response_);
      status = SerializeMessage(response_, raw_response_);
    }
    answered_ = status;
    detail_ = std::move(detail);
    Finish(ToGrpc(status));
  }

  void OnDone() override {
    service_.EndCall(ctx_, log_, answered_, detail_);
    delete this;
  }

 private:
  PlannerService& service_;
  grpc::CallbackServerContext* ctx_;
  grpc::ByteBuffer* raw_response_;
  PlannerService::CallLog log_;
  Request request_;
  Response response_;
  absl::Status answered_;
  std::string detail_;
  std::atomic<bool> replied_{false};
};

// Starts a unary call: nullptr-free, the reactor answers INVALID_ARGUMENT
// itself when the body does not decode; otherwise `handle(call)` runs on
// the reactor thread and must answer the call (now or from a worker).
template <typename Request, typename Response, typename Handle>
grpc::ServerUnaryReactor* Unary(PlannerService& service, grpc::CallbackServerContext* ctx,
                                const grpc::ByteBuffer* raw_request, grpc::ByteBuffer* raw_response, const char* rpc,
                                Handle handle) {
  auto* call = new UnaryCall<Request, Response>(service, ctx, raw_response, rpc);
  if (call->Parse(raw_request)) {
    // What throws on the reactor thread is answered too (Reply ignores a
    // second answer, should the handler have given one).
    const absl::Status handled = Guarded([&] {
      handle(*call);
      return absl::OkStatus();
    });
    if (!handled.ok()) call->Reply(handled);
  }
  return call;
}

// The kind of a request's job, for the pool's run-time estimates: the RPC,
// and the planner when the request names one ("PlanTrajectory/FMM_BEZIER").
std::string JobKind(const char* rpc, const google::protobuf::Message& request) {
  const std::string planner = PlannerLabel(request);
  return planner.empty() ? std::string(rpc) : absl::StrCat(rpc, "/", planner);
}

// A call's deadline on the steady clock; an unset one (gRPC's far future)
// is none.
std::chrono::steady_clock::time_point SteadyDeadline(std::chrono::system_clock::time_point deadline) {
  const auto now = std::chrono::system_clock::now();
  if (deadline >= now + std::chrono::hours(24 * 365)) return std::chrono::steady_clock::time_point::max();
  return std::chrono::steady_clock::now() + std::chrono::duration_cast<std::chrono::steady_clock::duration>(deadline - now);
}

// Runs `work(session, maps, rng, stop, request, response)` on the
// session's strand and answers the call with its status. A request whose
// deadline passes or whose client cancels while it waits is answered
// without running.
template <typename Request, typename Response, typename Work>
void RunOnSession(PlannerService& service, UnaryCall<Request, Response>& call, const std::string& session_id,
                  Work work) {
  call.log().session_id = session_id;
  if (service.draining()) return call.Reply(absl::UnavailableError("aloftd is shutting down"));
  auto session = service.sessions().Get(session_id);
  if (!session.ok()) return call.Reply(session.status());
  grpc::CallbackServerContext* ctx = call.context();
  const StopCondition stop = StopFromContext(ctx);
  const auto deadline = ctx->deadline();
  const absl::Status queued = (*session)->Schedule(
      service.pool(), static_cast<std::size_t>(service.sessions().config().max_queued_requests),
      [&call, ctx, stop, deadline, s = *session, work = std::move(work)](SessionMaps& maps, Rng& rng) mutable {
        // The deadline first: gRPC cancels a call whose deadline passed, so
        // a cancelled call past its deadline is a deadline, not a cancel.
        if (std::chrono::system_clock::now() >= deadline) {
          call.Reply(absl::DeadlineExceededError("the deadline passed while the request waited in its session's queue"));
        } else if (ctx->IsCancelled()) {
          call.Reply(absl::CancelledError("the client cancelled the call before it ran"));
        } else {
          call.Reply(Guarded([&] { return work(*s, maps, rng, stop, call.request(), call.response()); }));
        }
      },
      SteadyDeadline(deadline), JobKind(call.log().rpc, call.request()));
  if (!queued.ok()) call.Reply(queued);
}

// A unary RPC whose whole work runs on the session its request names.
template <typename Request, typename Response, typename Work>
grpc::ServerUnaryReactor* UnaryOnSession(PlannerService& service, grpc::CallbackServerContext* ctx,
                                         const grpc::ByteBuffer* raw_request, grpc::ByteBuffer* raw_response,
                                         const char* rpc, Work work) {
  return Unary<Request, Response>(service, ctx, raw_request, raw_response, rpc,
                                  [&service, work = std::move(work)](auto& call) mutable {
                                    RunOnSession(service, call, call.request().session_id(), std::move(work));
                                  });
}

}  // namespace

grpc::Status ToGrpc(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  // absl and gRPC share their code numbering.
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

absl::Status ParseMessage(const grpc::ByteBuffer& bytes, google::protobuf::Message* out) {
  grpc::ByteBuffer copy(bytes);  // Deserialize consumes its buffer; the copy shares the slices
  const std::size_t size = copy.Length();
  const grpc::Status s = grpc::SerializationTraits<google::protobuf::Message>::Deserialize(&copy, out);
  if (s.ok()) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrFormat(
      "the message (%d bytes) does not decode as %s: it is not the protobuf encoding of that type", size,
      out->GetDescriptor()->full_name()));
}

std::chrono::nanoseconds AnswerReserve(std::chrono::nanoseconds budget) {
  using namespace std::chrono_literals;
  const auto tenth = std::chrono::duration_cast<std::chrono::nanoseconds>(budget / 10);
  return std::min<std::chrono::nanoseconds>(budget / 2, std::clamp<std::chrono::nanoseconds>(tenth, 20ms, 500ms));
}

StopCondition StopFromContext(grpc::CallbackServerContext* ctx) {
  StopCondition stop = StopCondition::Cancelled([ctx] { return ctx->IsCancelled(); });
  const Clock::time_point deadline = SteadyDeadline(ctx->deadline());
  if (deadline != Clock::time_point::max()) {
    const auto budget = std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - Clock::now());
    stop = stop | StopCondition::Deadline(deadline - AnswerReserve(budget));
  }
  return stop;
}

PlannerService::PlannerService(const Config& config, SessionManager& sessions, WorkerPool& pool, Metrics& metrics,
                               std::shared_ptr<spdlog::logger> log, std::shared_ptr<spdlog::logger> call_log)
    : config_(config),
      sessions_(sessions),
      pool_(pool),
      metrics_(metrics),
      log_(std::move(log)),
      call_log_(std::move(call_log)) {}

void PlannerService::AnswerEnvelope(CallLog& call, const google::protobuf::Message& request,
                                    google::protobuf::Message* response) {
  v1::PlanResponseEnvelope* envelope = EnvelopeOf(response);
  if (envelope == nullptr) return;
  envelope->set_request_id(call.request_id);
  call.outcome = v1::Outcome_Name(envelope->outcome());
  metrics_.PlanAnswered(call.rpc, PlannerLabel(request), *envelope);
}

PlannerService::CallLog PlannerService::BeginCall(grpc::CallbackServerContext* ctx, const char* rpc,
                                                  std::string session_id) {
  CallLog call{"", rpc, std::move(session_id), Clock::now(), ""};
  const auto& md = ctx->client_metadata();
  if (const auto it = md.find("x-request-id"); it != md.end() && it->second.size() <= 64) {
    call.request_id.assign(it->second.data(), it->second.size());
  } else {
    call.request_id = absl::StrFormat("r%06d", next_request_.fetch_add(1));
  }
  ctx->AddInitialMetadata("x-request-id", call.request_id);
  log_->debug("[{}] {} session={} started", call.request_id, call.rpc, call.session_id);
  metrics_.CallStarted(rpc);
  return call;
}

absl::Status PlannerService::ClientView(grpc::CallbackServerContext* ctx, const absl::Status& answered) {
  if (!ctx->IsCancelled()) return answered;
  // The answer did not reach the client: say what the client got instead.
  const std::string what = answered.ok() ? std::string("OK") : absl::StatusCodeToString(answered.code());
  const std::string how = absl::StrFormat("(the server answered %s%s%s)", what, answered.ok() ? "" : ": ",
                                          answered.message());
  if (std::chrono::system_clock::now() >= ctx->deadline()) {
    return absl::DeadlineExceededError("the call's deadline passed before the answer reached the client " + how);
  }
  return absl::CancelledError("the client cancelled the call or its connection closed " + how);
}

void PlannerService::LogCall(const CallLog& call, const absl::Status& seen, const std::string& detail) {
  const double ms = MsSince(call.start);
  metrics_.CallHandled(call.rpc, seen.code(), ms * 1e-3);
  if (call_log_) {
    call_log_->info(
        "{{\"ts\": {:.6f}, \"request_id\": {}, \"session\": {}, \"method\": {}, \"code\": {}, \"duration_ms\": {:.3f}, "
        "\"outcome\": {}, \"message\": {}}}",
        static_cast<double>(std::chrono::duration_cast<std::chrono::microseconds>(
                                std::chrono::system_clock::now().time_since_epoch())
                                .count()) *
            1e-6,
        JsonString(call.request_id), JsonString(call.session_id), JsonString(call.rpc),
        JsonString(seen.ok() ? "OK" : absl::StatusCodeToString(seen.code())), ms, JsonString(call.outcome),
        JsonString(seen.ok() ? detail : std::string(seen.message())));
  }
  if (seen.ok()) {
    log_->info("[{}] {} session={} OK {:.2f} ms{}{}", call.request_id, call.rpc, call.session_id, ms,
               detail.empty() ? "" : " ", detail);
  } else {
    log_->warn("[{}] {} session={} {} {:.2f} ms: {}{}{}", call.request_id, call.rpc, call.session_id,
               absl::StatusCodeToString(seen.code()), ms, std::string(seen.message()), detail.empty() ? "" : "; ",
               detail);
  }
}

void PlannerService::EndCall(grpc::CallbackServerContext* ctx, const CallLog& call, const absl::Status& answered,
                             const std::string& detail) {
  LogCall(call, ClientView(ctx, answered), detail);
}

// ---------------------------------------------------------------- sessions

grpc::ServerUnaryReactor* PlannerService::CreateSession(grpc::CallbackServerContext* ctx,
                                                        const grpc::ByteBuffer* raw_req, grpc::ByteBuffer* raw_resp) {
  return Unary<v1::CreateSessionRequest, v1::CreateSessionResponse>(
      *this, ctx, raw_req, raw_resp, "CreateSession", [this](auto& call) {
        if (draining_) return call.Reply(absl::UnavailableError("aloftd is shutting down"));
        if (!call.request().has_params()) {
          return call.Reply(absl::InvalidArgumentError("CreateSessionRequest.params is required"));
        }
        auto params = ParamsFromProto(call.request().params());
        if (!params.ok()) return call.Reply(params.status());
        auto session = sessions_.Create(*std::move(params));
        if (!session.ok()) return call.Reply(session.status());
        call.log().session_id = (*session)->id();
        InfoToProto(**session, sessions_.config().idle_ttl_s, call.response()->mutable_session());
        call.Reply(absl::OkStatus());
      });
}

grpc::ServerUnaryReactor* PlannerService::GetSession(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                     grpc::ByteBuffer* raw_resp) {
  return Unary<v1::GetSessionRequest, v1::GetSessionResponse>(
      *this, ctx, raw_req, raw_resp, "GetSession", [this](auto& call) {
        call.log().session_id = call.request().session_id();
        auto session = sessions_.Get(call.request().session_id());
        if (!session.ok()) return call.Reply(session.status());
        InfoToProto(**session, sessions_.config().idle_ttl_s, call.response()->mutable_session());
        call.Reply(absl::OkStatus());
      });
}

grpc::ServerUnaryReactor* PlannerService::ListSessions(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                       grpc::ByteBuffer* raw_resp) {
  return Unary<v1::ListSessionsRequest, v1::ListSessionsResponse>(
      *this, ctx, raw_req, raw_resp, "ListSessions", [this](auto& call) {
        for (const auto& s : sessions_.List()) {
          InfoToProto(*s, sessions_.config().idle_ttl_s, call.response()->add_sessions());
        }
        call.Reply(absl::OkStatus());
      });
}

grpc::ServerUnaryReactor* PlannerService::DeleteSession(grpc::CallbackServerContext* ctx,
                                                        const grpc::ByteBuffer* raw_req, grpc::ByteBuffer* raw_resp) {
  return Unary<v1::DeleteSessionRequest, v1::DeleteSessionResponse>(
      *this, ctx, raw_req, raw_resp, "DeleteSession", [this](auto& call) {
        call.log().session_id = call.request().session_id();
        call.Reply(sessions_.Delete(call.request().session_id()));
      });
}

// ---------------------------------------------------------------- maps

namespace {

// UploadPointCloud: decodes chunks as they arrive (cheap), keeps the points
// aside, and commits them on the session's strand only once the whole stream
// arrived intact, so a refused upload leaves the map as it was.
// The batch an upload's or a scan's decoded points make, as its header
// says (a scan when it has a sensor origin; replacing or not).
PointBatch BatchOf(const v1::PointCloudChunk::Header& header, const std::vector<Point3f>& points) {
  PointBatch batch;
  batch.points = &points;
  if (header.has_sensor_origin_m()) batch.sensor_origin_m = convert::FromProto(header.sensor_origin_m());
  batch.replace = header.replace();
  return batch;
}

// The transform of an upload's points to the world frame: none for "world"
// (or empty), the sensor pose for "sensor". INVALID_ARGUMENT otherwise.
absl::StatusOr<std::optional<Eigen::Isometry3d>> SensorToWorld(const v1::PointCloudChunk::Header& h) {
  if (h.frame_id().empty() || h.frame_id() == "world") {
    if (h.has_sensor_orientation()) {
      return absl::InvalidArgumentError("sensor_orientation is set but frame_id is not 'sensor'");
    }
    return std::optional<Eigen::Isometry3d>();
  }
  if (h.frame_id() != "sensor") {
    return absl::InvalidArgumentError(
        absl::StrFormat("frame_id '%s' is not supported; use 'world' or 'sensor'", h.frame_id()));
  }
  if (!h.has_sensor_origin_m() || !h.has_sensor_orientation()) {
    return absl::InvalidArgumentError("frame_id 'sensor' needs sensor_origin_m and sensor_orientation");
  }
  const v1::Quaternion& q = h.sensor_orientation();
  const Eigen::Quaterniond rotation(q.w(), q.x(), q.y(), q.z());
  const double norm = rotation.norm();
  if (!std::isfinite(norm) || std::abs(norm - 1.0) > 1e-3) {
    return absl::InvalidArgumentError(
        absl::StrFormat("sensor_orientation must be a unit quaternion (norm within 1e-3 of 1), got norm %g", norm));
  }
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.linear() = rotation.normalized().toRotationMatrix();
  t.translation() = convert::FromProto(h.sensor_origin_m());
  return std::optional<Eigen::Isometry3d>(t);
}

struct PointCounts {
  std::uint64_t received = 0;
  std::uint64_t non_finite = 0;
  std::uint64_t out_of_bounds = 0;
};

// Appends the finite, in-bounds points of a chunk's xyz_f32 bytes (a
// multiple of 12) to `out`, in the world frame.
void DecodePoints(const std::string& bytes, const std::optional<Eigen::Isometry3d>& to_world, const Box& bounds,
                  std::vector<Point3f>* out, PointCounts* counts) {
  for (std::size_t i = 0; i + 12 <= bytes.size(); i += 12) {
    Point3f p(ReadF32LE(&bytes[i]), ReadF32LE(&bytes[i + 4]), ReadF32LE(&bytes[i + 8]));
    if (to_world) p = (*to_world * p.cast<double>()).cast<float>();
    ++counts->received;
    if (!p.allFinite()) {
      ++counts->non_finite;
    } else if (!bounds.Contains(p.cast<double>())) {
      ++counts->out_of_bounds;
    } else {
      out->push_back(p);
    }
  }
}

// UploadPointCloud commits a stream only when it ended with the client's
// half-close and the server's answer reached the client:
// - A stream ends, for the reader, in OnReadDone(false) whether the client
//   half-closed it or it broke (a cancel, a closed connection); gRPC does not
//   tell the two apart there. Sending the initial metadata does: on a stream
//   the transport has closed it fails, and a broken stream is closed before
//   its read fails.
// - A client may still cancel after its half-close. So the answer is sent
//   first, from the session's strand, and the points are committed on the
//   same strand task only once OnDone reports that the answer went out
//   (not cancelled); the session's next request runs after that. The count
//   the answer reports is published before it is sent, and taken back if the
//   answer did not go out.
class UploadReactor final : public grpc::ServerReadReactor<grpc::ByteBuffer> {
 public:
  UploadReactor(PlannerService* service, grpc::CallbackServerContext* ctx, grpc::ByteBuffer* raw_response)
      : service_(service), ctx_(ctx), raw_response_(raw_response),
        call_(service->BeginCall(ctx, "UploadPointCloud", "-")) {
    if (service_->draining()) {
      Done(absl::UnavailableError("aloftd is shutting down"));
      return;
    }
    StartRead(&raw_chunk_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {
      EndOfStream();
      return;
    }
    if (absl::Status s = Consume(); !s.ok()) {
      Done(s);
      return;
    }
    StartRead(&raw_chunk_);
  }

  void OnSendInitialMetadataDone(bool ok) override {
    if (!ok) {
      Done(absl::CancelledError(
          "the upload stream broke (cancelled or disconnected) before the client half-closed it; the map is unchanged"));
      return;
    }
    Commit();
  }

  void OnDone() override {
    if (awaiting_delivery_) {
      // The strand task waits for this, then commits or not, logs and
      // deletes the reactor; the context is gone once OnDone returns.
      delivered_.set_value(PlannerService::ClientView(ctx_, answered_));
      return;
    }
    service_->EndCall(ctx_, call_, answered_, detail_);
    delete this;
  }

 private:
  // While the stream arrives: one upload holds at most a session's quota
  // (the exact check, after merging, is Prepare's).
  absl::Status CheckUploadSize() const {
    const auto quota = static_cast<std::uint64_t>(service_->sessions().config().max_points);
    if (points_.size() <= quota) return absl::OkStatus();
    return absl::ResourceExhaustedError(absl::StrFormat(
        "the upload holds more than %d points, the quota per session (sessions.max_points); the map is unchanged",
        quota));
  }

  absl::Status Consume() {
    ++chunks_;
    if (absl::Status s = ParseMessage(raw_chunk_, &chunk_); !s.ok()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("chunk %d: %s; the map is unchanged", chunks_, s.message()));
    }
    if (!session_) {
      if (!chunk_.has_header()) {
        return absl::InvalidArgumentError(
            "the first PointCloudChunk must carry a header with the session_id");
      }
      header_ = chunk_.header();
      call_.session_id = header_.session_id();
      ALOFT_ASSIGN_OR_RETURN(session_, service_->sessions().Get(header_.session_id()));
      if (header_.has_sensor_origin_m()) {
        ALOFT_RETURN_IF_ERROR(CheckFinite("header.sensor_origin_m", convert::FromProto(header_.sensor_origin_m())));
      }
      ALOFT_ASSIGN_OR_RETURN(to_world_, SensorToWorld(header_));
      session_->Touch();
    } else if (chunk_.has_header()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("chunk %d carries a header; only the first chunk may", chunks_));
    }
    const std::string& bytes = chunk_.xyz_f32();
    if (bytes.size() % 12 != 0) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "chunk %d holds %d bytes, not a multiple of 12 (x, y, z as float32 per point): the "
          "upload is truncated or corrupt; the map is unchanged",
          chunks_, bytes.size()));
    }
    DecodePoints(bytes, to_world_, session_->params().bounds, &points_, &counts_);
    return CheckUploadSize();
  }

  void EndOfStream() {
    if (!session_) {
      Done(absl::InvalidArgumentError("empty upload: the stream carried no header chunk"));
      return;
    }
    if (counts_.received == 0) {
      Done(absl::InvalidArgumentError("empty upload: the stream carried no points"));
      return;
    }
    if (header_.expected_points() != 0 && header_.expected_points() != counts_.received) {
      Done(absl::InvalidArgumentError(absl::StrFormat(
          "truncated upload: the header promised %d points but the stream carried %d; the map "
          "is unchanged",
          header_.expected_points(), counts_.received)));
      return;
    }
    StartSendInitialMetadata();  // OnSendInitialMetadataDone tells a half-close from a break
  }

  void Commit() {
    const auto t0 = std::chrono::steady_clock::now();
    const absl::Status queued = session_->Schedule(
        service_->pool(), static_cast<std::size_t>(service_->sessions().config().max_queued_requests),
        [this, t0](SessionMaps& maps, Rng&) {
          const absl::Status ready = Guarded([&] { return Prepare(maps, t0); });
          if (!ready.ok()) {
            Done(ready);
            return;
          }
          const std::uint64_t count_before = maps.raw.size();
          const std::uint64_t count_after = resp_.session_point_count();
          session_->PublishPointCount(count_after);
          std::future<absl::Status> delivered = delivered_.get_future();
          awaiting_delivery_ = true;
          Done(absl::OkStatus());
          const absl::Status seen = delivered.get();  // OnDone: the answer went out, or not
          std::string detail = absl::StrFormat("seq=%d points=%d accepted=%d", header_.sequence(), counts_.received,
                                               points_.size());
          if (seen.ok()) {
            bool raw_committed = false;
            const absl::Status applied = Guarded([&] {
              CommitRawPoints(Batch(), std::move(admission_), maps);  // all or nothing
              raw_committed = true;
              UpdateDerivedLayers(session_->params(), Batch(), maps);
              return absl::OkStatus();
            });
            if (!raw_committed) session_->PublishPointCount(count_before);
            detail += absl::StrFormat(" merged=%d", resp_.points_merged());
            detail += applied.ok()      ? " committed"
                      : raw_committed ? absl::StrCat(" committed to the raw points; a derived layer failed to update: ",
                                                     applied.message())
                                      : absl::StrCat(" not committed after the answer: the raw layer could not grow (",
                                                     applied.message(), "); the map is unchanged");
          } else {
            session_->PublishPointCount(count_before);
            detail += "; not committed: the map is unchanged";
          }
          service_->LogCall(call_, seen, detail);
          delete this;
        },
        Session::Clock::time_point::max(), "UploadPointCloud");
    if (!queued.ok()) Done(queued);
  }

  // On the strand, before the answer: every check, the answer itself, and
  // the raw layer's room for the points, so that what can be refused is
  // refused before anything is promised.
  absl::Status Prepare(SessionMaps& maps, std::chrono::steady_clock::time_point t0) {
    if (ctx_->IsCancelled()) return absl::CancelledError("the client cancelled the upload; the map is unchanged");
    admission_ = AdmitPoints(maps, Batch());
    const std::uint64_t count_before = maps.raw.size();
    const std::uint64_t count_after = (header_.replace() ? 0 : count_before) + admission_.fresh.size();
    ALOFT_RETURN_IF_ERROR(CheckPointQuota(count_after, service_->sessions().config()));
    resp_.set_points_received(counts_.received);
    resp_.set_points_accepted(points_.size());
    resp_.set_points_dropped_non_finite(counts_.non_finite);
    resp_.set_points_dropped_out_of_bounds(counts_.out_of_bounds);
    resp_.set_points_merged(admission_.dropped);
    resp_.set_session_point_count(count_after);
    resp_.set_ingest_s(SecondsSince(t0));
    maps.raw.Reserve(admission_.fresh.size());
    return SerializeMessage(resp_, raw_response_);
  }

  PointBatch Batch() const { return BatchOf(header_, points_); }

  void Done(const absl::Status& status, std::string detail = "") {
    answered_ = status;
    detail_ = std::move(detail);
    Finish(ToGrpc(status));
  }

  PlannerService* service_;
  grpc::CallbackServerContext* ctx_;
  grpc::ByteBuffer* raw_response_;
  PlannerService::CallLog call_;
  grpc::ByteBuffer raw_chunk_;
  v1::PointCloudChunk chunk_;
  v1::UploadPointCloudResponse resp_;
  v1::PointCloudChunk::Header header_;
  std::optional<Eigen::Isometry3d> to_world_;  // sensor frame -> world, when the points are in it
  std::shared_ptr<Session> session_;
  std::vector<Point3f> points_;
  RawAdmission admission_;  // what points_ add to the raw layer, set by Prepare
  int chunks_ = 0;
  PointCounts counts_;
  absl::Status answered_;
  std::string detail_;
  // Set, before the answer, by the strand task that waits for its delivery.
  std::atomic<bool> awaiting_delivery_{false};
  std::promise<absl::Status> delivered_;
};

v1::HorizonDecision ToProto(HorizonDecision d) {
  switch (d) {
    case HorizonDecision::kFirstPlan: return v1::FIRST_PLAN;
    case HorizonDecision::kKeep: return v1::KEEP;
    case HorizonDecision::kExecutionHorizon: return v1::EXECUTION_HORIZON;
    case HorizonDecision::kCollision: return v1::COLLISION;
    case HorizonDecision::kGoalReached: return v1::GOAL_REACHED;
    case HorizonDecision::kRequested: return v1::REQUESTED;
    case HorizonDecision::kClearanceLow: return v1::CLEARANCE_LOW;
  }
  return v1::HORIZON_DECISION_UNSPECIFIED;
}

// A repeat flight's decisions in the receding horizon's words.
v1::HorizonDecision ToProto(RepeatDecision d) {
  switch (d) {
    case RepeatDecision::kStart: return v1::FIRST_PLAN;
    case RepeatDecision::kKeep: return v1::KEEP;
    case RepeatDecision::kCollision: return v1::COLLISION;
    case RepeatDecision::kGoalReached: return v1::GOAL_REACHED;
    case RepeatDecision::kOffTrack: return v1::OFF_TRACK;
  }
  return v1::HORIZON_DECISION_UNSPECIFIED;
}

// Navigate: one request at a time, in order. Each message's scan is decoded
// off the strand, then committed to the maps and answered on the session's
// strand; the next read starts only after the answer is written, so at most
// one task or one write is outstanding and the reactor outlives both.
class NavigateReactor final : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  NavigateReactor(PlannerService* service, grpc::CallbackServerContext* ctx)
      : service_(service), ctx_(ctx), call_(service->BeginCall(ctx, "Navigate", "-")),
        t0_(std::chrono::steady_clock::now()) {
    if (service_->draining()) {
      Done(absl::UnavailableError("aloftd is shutting down"));
      return;
    }
    StartRead(&raw_req_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {  // the client closed its side, or the stream broke (OnDone logs which)
      Done(absl::OkStatus());
      return;
    }
    if (absl::Status s = ParseMessage(raw_req_, &req_); !s.ok()) {
      Done(absl::InvalidArgumentError(absl::StrFormat("message %d: %s; its scan is not committed", steps_ + 1,
                                                      s.message())));
      return;
    }
    if (absl::Status s = Receive(); !s.ok()) {
      Done(s);
      return;
    }
    const absl::Status queued = session_->Schedule(
        service_->pool(), static_cast<std::size_t>(service_->sessions().config().max_queued_requests),
        [this](SessionMaps& maps, Rng& rng) {
          // A message still queued when the stream broke is dropped with
          // its scan: only messages of a live stream change the maps.
          if (ctx_->IsCancelled()) {
            Done(absl::CancelledError("the stream broke; its unanswered scans are not committed"));
            return;
          }
          if (absl::Status s = Guarded([&] { return Step(maps, rng); }); !s.ok()) {
            Done(s);
            return;
          }
          service_->AnswerEnvelope(call_, req_, &resp_);
          if (absl::Status s = SerializeMessage(resp_, &raw_resp_); !s.ok()) {
            Done(s);
            return;
          }
          StartWrite(&raw_resp_);
        },
        Session::Clock::time_point::max(), JobKind("Navigate", req_));
    if (!queued.ok()) Done(queued);
  }

  void OnWriteDone(bool ok) override {
    if (!ok) {
      Done(absl::CancelledError("the stream broke while answering"));
      return;
    }
    ++steps_;
    req_.Clear();
    resp_.Clear();
    StartRead(&raw_req_);
  }

  void OnDone() override {
    service_->EndCall(ctx_, call_, answered_, absl::StrFormat("steps=%d", steps_));
    delete this;
  }

 private:
  // Off the strand: the session (first message) and the scan's points.
  absl::Status Receive() {
    if (!session_) {
      if (req_.session_id().empty()) return absl::InvalidArgumentError("the first NavigateRequest must name the session");
      ALOFT_ASSIGN_OR_RETURN(session_, service_->sessions().Get(req_.session_id()));
      call_.session_id = req_.session_id();
    } else if (!req_.session_id().empty() && req_.session_id() != session_->id()) {
      return absl::InvalidArgumentError("a Navigate stream serves one session");
    }
    session_->Touch();
    points_.clear();
    counts_ = {};
    if (req_.has_scan()) {
      const v1::PointCloudChunk::Header& h = req_.scan().header();
      if (h.has_sensor_origin_m()) ALOFT_RETURN_IF_ERROR(CheckFinite("scan.header.sensor_origin_m", convert::FromProto(h.sensor_origin_m())));
      ALOFT_ASSIGN_OR_RETURN(const std::optional<Eigen::Isometry3d> to_world, SensorToWorld(h));
      if (req_.scan().xyz_f32().size() % 12 != 0) {
        return absl::InvalidArgumentError("scan.xyz_f32 is not a multiple of 12 bytes (x, y, z as float32)");
      }
      DecodePoints(req_.scan().xyz_f32(), to_world, session_->params().bounds, &points_, &counts_);
    }
    return absl::OkStatus();
  }

  // On the strand: commit the scan, update the mission, fill the answer.
  absl::Status Step(SessionMaps& maps, Rng& rng) {
    const SessionParams& params = session_->params();
    const v1::PlannerKind planner = req_.planner() == v1::PLANNER_KIND_UNSPECIFIED ? v1::GRADIENT : req_.planner();
    if (planner != v1::GRADIENT && planner != v1::POINT_CLOUD_RRT && planner != v1::TEACH_REPEAT) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "Navigate supports GRADIENT, POINT_CLOUD_RRT and TEACH_REPEAT, got planner %d", req_.planner()));
    }
    ALOFT_RETURN_IF_ERROR(NeedEsdf(maps, "Navigate"));
    const State odometry = convert::FromProto(req_.odometry());
    ALOFT_RETURN_IF_ERROR(CheckFinite("odometry", odometry));
    ALOFT_RETURN_IF_ERROR(CheckInBounds("odometry", odometry.position_m, params.bounds));
    ALOFT_RETURN_IF_ERROR(CheckFinite("stamp_s", req_.stamp_s()));
    if (!points_.empty()) {
      const PointBatch batch = BatchOf(req_.scan().header(), points_);
      RawAdmission admission = AdmitPoints(maps, batch);
      const std::uint64_t count_after = (batch.replace ? 0 : maps.raw.size()) + admission.fresh.size();
      ALOFT_RETURN_IF_ERROR(CheckPointQuota(count_after, service_->sessions().config()));
      resp_.set_scan_points_merged(admission.dropped);
      CommitPoints(params, batch, std::move(admission), maps);
      session_->PublishPointCount(maps.raw.size());
    }
    const double t_s = req_.stamp_s() > 0 ? req_.stamp_s() : SecondsSince(t0_);
    if (planner == v1::TEACH_REPEAT) return RepeatStep(maps, odometry, t_s);
    if (req_.has_goal_m()) {
      const Vec3 goal = convert::FromProto(req_.goal_m());
      ALOFT_RETURN_IF_ERROR(CheckFinite("goal_m", goal));
      ALOFT_RETURN_IF_ERROR(CheckInBounds("goal_m", goal, params.bounds));
      const bool rrt = planner == v1::POINT_CLOUD_RRT;
      if (!maps.mission || (maps.mission->global_path_m().back() - goal).norm() > 1e-9 || maps.mission_rrt != rrt) {
        // A new mission. Nothing beyond the sensor is known yet, and the
        // global path treats unknown space as free (§3.3.3): the straight
        // line; the local planner finds the way around what is seen. The
        // ch. 5 tree plans to the goal itself (its tree is the global
        // search), so its local target is the goal.
        RecedingHorizonOptions mission_options = MissionOptions(params, params.limits);
        if (rrt) {
          mission_options.planning_horizon_m = std::numeric_limits<double>::max() / 4;
          // The tree searches the whole volume to the goal; a band 2 m
          // high caps its spheres at 1 m and makes its way around long
          // (a scratch flight_bench seed 100: 89 m flown instead of 49 m).
          mission_options.altitude_band_m = 0.0;
          mission_options.global_check_ahead_m = 0.0;  // its local target is the goal itself
        }
        ALOFT_ASSIGN_OR_RETURN(RecedingHorizonPlanner mission,
                               RecedingHorizonPlanner::Create({odometry.position_m, goal}, mission_options));
        if (rrt) {
          mission.set_local_planner(RrtLocalPlanner(maps, rng, params));
          maps.rrt_tree.reset();
        }
        maps.mission = std::move(mission);
        maps.mission_rrt = rrt;
      }
    }
    if (!maps.mission) return absl::InvalidArgumentError("the first NavigateRequest must carry goal_m");
    ALOFT_ASSIGN_OR_RETURN(const std::unique_ptr<ObstacleDistance> distance,
                           SessionDistance(maps, params.robot_radius_m, "Navigate"));
    ALOFT_ASSIGN_OR_RETURN(HorizonStep step,
                           maps.mission->Update(t_s, odometry, *maps.esdf, *distance,
                                                ClearanceFunction(maps, params.robot_radius_m), StopFromContext(ctx_)));
    resp_.set_decision(ToProto(step.decision));
    resp_.set_reason(step.reason);
    resp_.set_scan_points_accepted(points_.size());
    resp_.set_trajectory_start_s(maps.mission->trajectory_start_s());
    if (step.plan) {
      convert::ToProto(*step.plan, resp_.mutable_envelope());
      if (step.plan->outcome == Outcome::kSuccess) {
        convert::ToProto(step.plan->trajectory, resp_.mutable_trajectory());
      }
      convert::ToProto(step.local_target_m, resp_.mutable_local_target_m());
    }
    return absl::OkStatus();
  }

  // TEACH_REPEAT: the session's repeat trajectory flown; a stream's first
  // such message starts the flight (the vehicle at its start).
  absl::Status RepeatStep(SessionMaps& maps, const State& odometry, double t_s) {
    const SessionParams& params = session_->params();
    if (!maps.repeat_trajectory) {
      return absl::FailedPreconditionError(
          "Navigate(TEACH_REPEAT) flies the session's repeat trajectory: Teach a path and PlanRepeat it first");
    }
    if (!repeat_flight_ || !maps.repeat_mission) {
      ALOFT_ASSIGN_OR_RETURN(maps.repeat_mission,
                             RepeatMission::Create(*maps.repeat_trajectory,
                                                   RepeatOptionsFor(params, maps.esdf->resolution_m(), {})));
      repeat_flight_ = true;
    }
    RepeatMission& mission = *maps.repeat_mission;
    ALOFT_ASSIGN_OR_RETURN(const aloft::RepeatStep step,
                           mission.Update(t_s, odometry, *maps.esdf, ClearanceFunction(maps, params.robot_radius_m),
                                          StopFromContext(ctx_)));
    resp_.set_decision(ToProto(step.decision));
    resp_.set_reason(step.reason);
    resp_.set_scan_points_accepted(points_.size());
    resp_.set_trajectory_start_s(mission.trajectory_start_s());
    if (step.whole) {
      // The rest of the flight, to the taught path's end, verified as a
      // whole on the map now (local plans spliced in).
      convert::ToProto(*step.whole, resp_.mutable_envelope());
      if (step.whole->outcome == Outcome::kSuccess) convert::ToProto(mission.trajectory(), resp_.mutable_trajectory());
      convert::ToProto(mission.goal_m(), resp_.mutable_local_target_m());
    } else if (step.replan) {
      convert::ToProto(step.replan->result, resp_.mutable_envelope());  // the plan that failed
    }
    if (step.replan) ToProto(*step.replan, resp_.mutable_repeat());
    return absl::OkStatus();
  }

  void Done(const absl::Status& status) {
    answered_ = status;
    Finish(ToGrpc(status));
  }

  bool repeat_flight_ = false;  // this stream started a TEACH_REPEAT flight
  PlannerService* service_;
  grpc::CallbackServerContext* ctx_;
  PlannerService::CallLog call_;
  std::chrono::steady_clock::time_point t0_;
  std::shared_ptr<Session> session_;
  grpc::ByteBuffer raw_req_, raw_resp_;
  v1::NavigateRequest req_;
  v1::NavigateResponse resp_;
  absl::Status answered_;
  std::vector<Point3f> points_;
  PointCounts counts_;
  int steps_ = 0;
};

}  // namespace

grpc::ServerReadReactor<grpc::ByteBuffer>* PlannerService::UploadPointCloud(grpc::CallbackServerContext* ctx,
                                                                            grpc::ByteBuffer* raw_resp) {
  return new UploadReactor(this, ctx, raw_resp);
}

grpc::ServerUnaryReactor* PlannerService::LoadOccupancy(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                        grpc::ByteBuffer* raw_resp) {
  return UnaryOnSession<v1::LoadOccupancyRequest, v1::LoadOccupancyResponse>(
      *this, ctx, raw_req, raw_resp, "LoadOccupancy",
      [](Session& session, SessionMaps& maps, Rng&, const StopCondition&,
         const v1::LoadOccupancyRequest& req, v1::LoadOccupancyResponse* resp) -> absl::Status {
        if (!maps.occupancy) {
          return absl::FailedPreconditionError(
              "session has no OCCUPANCY layer; create it with params.layers including OCCUPANCY");
        }
        const auto t0 = std::chrono::steady_clock::now();
        // Parsed in full before anything is replaced: a refused file leaves
        // the session's maps as they were.
        absl::StatusOr<OccupancyMap> loaded = OccupancyMap::FromBinary(req.octomap_bt());
        if (!loaded.ok()) {
          return absl::InvalidArgumentError(
              absl::StrCat(std::string(loaded.status().message()), "; the map is unchanged"));
        }
        maps.occupancy = *std::move(loaded);
        maps.last_occupancy_s = SecondsSince(t0);
        if (maps.esdf) {
          // The ESDF follows the loaded map over the session bounds.
          const auto t1 = std::chrono::steady_clock::now();
          *maps.esdf = *EsdfMap::Create(maps.esdf->options(), session.params().bounds.min_m);
          maps.occupancy->ExportTo(*maps.esdf);
          maps.esdf->Update();
          maps.last_esdf_s = SecondsSince(t1);
        }
        resp->set_occupied_leaf_count(maps.occupancy->OccupiedLeafCount());
        return absl::OkStatus();
      });
}

grpc::ServerUnaryReactor* PlannerService::QueryDistance(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                        grpc::ByteBuffer* raw_resp) {
  return UnaryOnSession<v1::QueryDistanceRequest, v1::QueryDistanceResponse>(
      *this, ctx, raw_req, raw_resp, "QueryDistance",
      [](Session& session, SessionMaps& maps, Rng&, const StopCondition&,
         const v1::QueryDistanceRequest& req, v1::QueryDistanceResponse* resp) -> absl::Status {
        if (!maps.esdf) {
          return absl::FailedPreconditionError(
              "session has no ESDF layer; create it with params.layers including ESDF");
        }
        constexpr int kMaxPoints = 1'000'000;
        if (req.points_m_size() > kMaxPoints) {
          return absl::InvalidArgumentError(absl::StrFormat(
              "%d points in one QueryDistance; at most %d", req.points_m_size(), kMaxPoints));
        }
        const double radius_m = session.params().robot_radius_m;
        for (int i = 0; i < req.points_m_size(); ++i) {
          const Vec3 p = convert::FromProto(req.points_m(i));
          const std::string name = absl::StrFormat("points_m[%d]", i);
          ALOFT_RETURN_IF_ERROR(CheckFinite(name, p));
          // The session's bounds, not the grid's box: the grid
          // rounds the bounds up to whole voxels.
          ALOFT_RETURN_IF_ERROR(CheckInBounds(name.c_str(), p, session.params().bounds));
          const std::optional<DistanceSample> d = maps.esdf->Query(p);
          if (!d) return absl::InternalError(name + " is inside the bounds but outside the ESDF grid");
          // Robot-radius inflation is an offset on the one field.
          resp->add_distance_m(d->distance_m - radius_m);
          convert::ToProto(d->gradient, resp->add_gradient());
        }
        return absl::OkStatus();
      });
}

grpc::ServerUnaryReactor* PlannerService::GetMapInfo(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                     grpc::ByteBuffer* raw_resp) {
  return UnaryOnSession<v1::GetMapInfoRequest, v1::GetMapInfoResponse>(
      *this, ctx, raw_req, raw_resp, "GetMapInfo",
      [](Session& session, SessionMaps& maps, Rng&, const StopCondition&, const v1::GetMapInfoRequest&,
         v1::GetMapInfoResponse* resp) {
        AddLayerInfo(v1::MAP_LAYER_RAW_POINTS, maps.raw.size(), maps.raw.MemoryBytes(),
                     maps.last_upload_s, maps.raw.ContentBounds(), resp);
        resp->mutable_layers(0)->set_merge_offset_m(maps.raw.max_offset_m());
        if (maps.point_map) {
          AddLayerInfo(v1::MAP_LAYER_POINT_CLOUD, maps.point_map->size(),
                       maps.point_map->MemoryBytes(), maps.last_point_map_s,
                       maps.point_map->ContentBounds(), resp);
        }
        if (maps.occupancy) {
          AddLayerInfo(v1::MAP_LAYER_OCCUPANCY, maps.occupancy->LeafCount(),
                       maps.occupancy->MemoryBytes(), maps.last_occupancy_s,
                       maps.occupancy->ContentBounds(), resp);
        }
        if (maps.esdf) {
          // The grid covers the session bounds (rounded up to
          // whole voxels); its content is reported within them.
          AddLayerInfo(v1::MAP_LAYER_ESDF, maps.esdf->ObstacleCount(), maps.esdf->MemoryBytes(),
                       maps.last_esdf_s, session.params().bounds, resp);
        }
        return absl::OkStatus();
      });
}

// ---------------------------------------------------------------- planning

grpc::ServerUnaryReactor* PlannerService::FindCorridor(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                       grpc::ByteBuffer* raw_resp) {
  return Unary<v1::FindCorridorRequest, v1::FindCorridorResponse>(
      *this, ctx, raw_req, raw_resp, "FindCorridor", [this](auto& call) {
        const v1::FindCorridorRequest& r = call.request();
        call.log().session_id = r.session_id();
        switch (r.method()) {
          case v1::CUBES:
            return RunOnSession(*this, call, r.session_id(),
                                [](Session& session, SessionMaps& maps, Rng&, const StopCondition& stop,
                                   const v1::FindCorridorRequest& req, v1::FindCorridorResponse* out) {
                                  return FindCubeCorridorTask(req, session, maps, stop, out);
                                });
          case v1::SPHERES:
            return RunOnSession(*this, call, r.session_id(),
                                [](Session& session, SessionMaps& maps, Rng& rng, const StopCondition& stop,
                                   const v1::FindCorridorRequest& req, v1::FindCorridorResponse* out) {
                                  return FindSphereCorridorTask(req, session, maps, rng, stop, out);
                                });
          case v1::POLYTOPES:
            return RunOnSession(*this, call, r.session_id(),
                                [](Session& session, SessionMaps& maps, Rng&, const StopCondition& stop,
                                   const v1::FindCorridorRequest& req, v1::FindCorridorResponse* out) {
                                  return FindPolytopeCorridorTask(req, session, maps, stop, out);
                                });
          default:
            return call.Reply(absl::InvalidArgumentError(
                absl::StrFormat("unknown corridor method %d; available: CUBES, SPHERES, POLYTOPES", r.method())));
        }
      });
}

grpc::ServerUnaryReactor* PlannerService::PlanTrajectory(grpc::CallbackServerContext* ctx,
                                                         const grpc::ByteBuffer* raw_req, grpc::ByteBuffer* raw_resp) {
  using Request = v1::PlanTrajectoryRequest;
  using Response = v1::PlanTrajectoryResponse;
  return Unary<Request, Response>(*this, ctx, raw_req, raw_resp, "PlanTrajectory", [this](auto& call) {
    const Request& r = call.request();
    call.log().session_id = r.session_id();
    switch (r.planner()) {
      case v1::MIN_SNAP_WAYPOINTS:
        return RunOnSession(*this, call, r.session_id(),
                            [](Session& session, SessionMaps& maps, Rng&, const StopCondition& stop,
                               const Request& q, Response* out) { return PlanMinSnapWaypoints(q, session, maps, stop, out); });
      case v1::FMM_BEZIER:
        return RunOnSession(*this, call, r.session_id(),
                            [](Session& session, SessionMaps& maps, Rng&, const StopCondition& stop,
                               const Request& q, Response* out) { return PlanFmmBezierTask(q, session, maps, stop, out); });
      case v1::GRADIENT:
        return RunOnSession(*this, call, r.session_id(),
                            [](Session& session, SessionMaps& maps, Rng&, const StopCondition& stop,
                               const Request& q, Response* out) { return PlanGradientTask(q, session, maps, stop, out); });
      case v1::POINT_CLOUD_RRT:
        return RunOnSession(*this, call, r.session_id(),
                            [](Session& session, SessionMaps& maps, Rng& rng, const StopCondition& stop,
                               const Request& q, Response* out) {
                              return PlanPointCloudRrtTask(q, session, maps, rng, stop, out);
                            });
      case v1::TEACH_REPEAT:
        return call.Reply(absl::InvalidArgumentError(
            "TEACH_REPEAT is planned by PlanRepeat (after Teach) and flown by Replan and Navigate"));
      default:
        return call.Reply(absl::InvalidArgumentError(absl::StrFormat(
            "unknown planner %d; available: MIN_SNAP_WAYPOINTS, GRADIENT, FMM_BEZIER, POINT_CLOUD_RRT", r.planner())));
    }
  });
}

grpc::ServerUnaryReactor* PlannerService::OptimizeTime(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                       grpc::ByteBuffer* raw_resp) {
  return UnaryOnSession<v1::OptimizeTimeRequest, v1::OptimizeTimeResponse>(
      *this, ctx, raw_req, raw_resp, "OptimizeTime",
      [](Session& session, SessionMaps& maps, Rng&, const StopCondition& stop,
         const v1::OptimizeTimeRequest& q, v1::OptimizeTimeResponse* out) {
        return OptimizeTimeTask(q, session, maps, stop, out);
      });
}

// Teach: a client stream of TeachChunk (the taught path, thesis §7.3.4).
// The first chunk names the session and starts a new corridor there; each
// chunk's poses are taught on the session's strand before the next chunk
// is read, so the session's corridor holds every pose taught so far and a
// stream that breaks keeps them. A bad pose (non-finite, outside the
// bounds, not traversable) ends the stream with its error, the poses
// before it kept. The half-close is answered with the corridor. At most
// one read, one task or the finish is outstanding at a time, so the
// reactor outlives each of them.
class TeachReactor final : public grpc::ServerReadReactor<grpc::ByteBuffer> {
 public:
  TeachReactor(PlannerService* service, grpc::CallbackServerContext* ctx, grpc::ByteBuffer* raw_response)
      : service_(service), ctx_(ctx), raw_response_(raw_response), call_(service->BeginCall(ctx, "Teach", "-")) {
    if (service_->draining()) {
      Done(absl::UnavailableError("aloftd is shutting down"));
      return;
    }
    StartRead(&raw_chunk_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {  // the half-close, or a broken stream (whose answer goes nowhere)
      if (!session_) {
        Done(absl::InvalidArgumentError("empty Teach stream: no chunk named a session"));
        return;
      }
      Schedule([this](SessionMaps& maps) {
        v1::TeachResponse resp;
        if (maps.taught) TaughtCorridorToProto(*maps.taught, resp.mutable_envelope(), resp.mutable_corridor());
        resp.mutable_envelope()->set_request_id(call_.request_id);
        return SerializeMessage(resp, raw_response_);
      }, /*then_read=*/false);
      return;
    }
    ++chunks_;
    v1::TeachChunk chunk;
    if (absl::Status s = ParseMessage(raw_chunk_, &chunk); !s.ok()) {
      Done(absl::InvalidArgumentError(absl::StrFormat("chunk %d: %s; the poses before it are kept", chunks_, s.message())));
      return;
    }
    if (!session_) {
      if (chunk.session_id().empty()) {
        Done(absl::InvalidArgumentError("the first TeachChunk must carry the session_id"));
        return;
      }
      call_.session_id = chunk.session_id();
      absl::StatusOr<std::shared_ptr<Session>> found = service_->sessions().Get(chunk.session_id());
      if (!found.ok()) {
        Done(found.status());
        return;
      }
      session_ = *std::move(found);
      session_->Touch();
    } else if (!chunk.session_id().empty() && chunk.session_id() != call_.session_id) {
      Done(absl::InvalidArgumentError(absl::StrFormat("chunk %d names another session", chunks_)));
      return;
    }
    std::vector<Vec3> poses;
    for (const v1::Pose& pose : chunk.poses()) poses.push_back(convert::FromProto(pose.position_m()));
    const bool first = chunks_ == 1;
    Schedule([this, poses = std::move(poses), first](SessionMaps& maps) { return Teach(maps, poses, first); },
             /*then_read=*/true);
  }

  void OnDone() override {
    service_->EndCall(ctx_, call_, answered_, absl::StrFormat("chunks=%d poses=%d", chunks_, taught_));
    delete this;
  }

 private:
  absl::Status Teach(SessionMaps& maps, const std::vector<Vec3>& poses, bool first) {
    ALOFT_RETURN_IF_ERROR(NeedEsdf(maps, "Teach"));
    const SessionParams& params = session_->params();
    if (first) {
      ConvexClusterOptions co;
      co.robot_radius_m = params.robot_radius_m;
      maps.taught.emplace(co);
      // A new taught path: the repeat trajectory of the old one is gone.
      maps.repeat_trajectory.reset();
      maps.repeat_mission.reset();
    }
    for (std::size_t i = 0; i < poses.size(); ++i) {
      const auto refused = [&](const absl::Status& why) {
        return absl::Status(why.code(), absl::StrFormat("chunk %d pose %d: %s; the %d poses before it are kept",
                                                        chunks_, i, why.message(), taught_));
      };
      if (absl::Status s = CheckFinite("position_m", poses[i]); !s.ok()) return refused(s);
      if (absl::Status s = CheckInBounds("position_m", poses[i], params.bounds); !s.ok()) return refused(s);
      if (absl::StatusOr<TeachStep> step = maps.taught->Add(*maps.esdf, poses[i]); !step.ok()) {
        return refused(step.status());
      }
      ++taught_;
    }
    return absl::OkStatus();
  }

  // Runs `task` on the session's strand; then the next read, or the finish.
  void Schedule(std::function<absl::Status(SessionMaps&)> task, bool then_read) {
    const absl::Status queued = session_->Schedule(
        service_->pool(), static_cast<std::size_t>(service_->sessions().config().max_queued_requests),
        [this, task = std::move(task), then_read](SessionMaps& maps, Rng&) {
          const absl::Status done = Guarded([&] { return task(maps); });
          if (!done.ok() || !then_read) {
            Done(done);
            return;
          }
          StartRead(&raw_chunk_);
        },
        Session::Clock::time_point::max(), "Teach");
    if (!queued.ok()) Done(queued);
  }

  void Done(const absl::Status& status) {
    answered_ = status;
    Finish(ToGrpc(status));
  }

  PlannerService* service_;
  grpc::CallbackServerContext* ctx_;
  grpc::ByteBuffer* raw_response_;
  PlannerService::CallLog call_;
  grpc::ByteBuffer raw_chunk_;
  std::shared_ptr<Session> session_;
  int chunks_ = 0;
  int taught_ = 0;
  absl::Status answered_;
};

grpc::ServerReadReactor<grpc::ByteBuffer>* PlannerService::Teach(grpc::CallbackServerContext* ctx,
                                                                  grpc::ByteBuffer* raw_response) {
  return new TeachReactor(this, ctx, raw_response);
}

grpc::ServerUnaryReactor* PlannerService::PlanRepeat(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                     grpc::ByteBuffer* raw_resp) {
  return UnaryOnSession<v1::PlanRepeatRequest, v1::PlanRepeatResponse>(
      *this, ctx, raw_req, raw_resp, "PlanRepeat",
      [](Session& session, SessionMaps& maps, Rng&, const StopCondition& stop, const v1::PlanRepeatRequest& q,
         v1::PlanRepeatResponse* out) { return PlanRepeatTask(q, session, maps, stop, out); });
}

grpc::ServerUnaryReactor* PlannerService::Replan(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* raw_req,
                                                 grpc::ByteBuffer* raw_resp) {
  return UnaryOnSession<v1::ReplanRequest, v1::ReplanResponse>(
      *this, ctx, raw_req, raw_resp, "Replan",
      [](Session& session, SessionMaps& maps, Rng& rng, const StopCondition& stop, const v1::ReplanRequest& q,
         v1::ReplanResponse* out) { return ReplanTask(q, session, maps, rng, stop, out); });
}

grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* PlannerService::Navigate(
    grpc::CallbackServerContext* ctx) {
  return new NavigateReactor(this, ctx);
}

}  // namespace aloft::server
