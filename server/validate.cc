#include "server/validate.h"

#include <cmath>
#include <string>
#include <utility>

#include <Eigen/Geometry>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "server/convert/convert.h"
#include "server/convert/planning.h"

namespace aloft::server {

namespace {

absl::Status CheckInBounds(std::string_view what, const Vec3& p, const Box& bounds) {
  if (bounds.Contains(p)) return absl::OkStatus();
  return absl::OutOfRangeError(absl::StrFormat(
      "%s (%g, %g, %g) lies outside the session's map bounds [%g, %g] x [%g, %g] x [%g, %g]", what, p.x(), p.y(),
      p.z(), bounds.min_m.x(), bounds.max_m.x(), bounds.min_m.y(), bounds.max_m.y(), bounds.min_m.z(),
      bounds.max_m.z()));
}

// A position: finite, and inside the session bounds.
absl::Status CheckPosition(std::string_view what, const Vec3& p, const Box& bounds) {
  ALOFT_RETURN_IF_ERROR(CheckFinite(what, p));
  return CheckInBounds(what, p, bounds);
}

// A vehicle state: every derivative finite, the position inside the bounds.
absl::Status CheckState(std::string_view what, const v1::State& state, const Box& bounds) {
  const State s = convert::FromProto(state);
  ALOFT_RETURN_IF_ERROR(CheckFinite(what, s));
  return CheckInBounds(what, s.position_m, bounds);
}

// Finite and inside the session bounds, each named as the request names it.
absl::Status CheckEndpoints(std::string_view start_name, const Vec3& start, std::string_view goal_name,
                            const Vec3& goal, const Box& bounds) {
  ALOFT_RETURN_IF_ERROR(CheckFinite(start_name, start));
  ALOFT_RETURN_IF_ERROR(CheckFinite(goal_name, goal));
  ALOFT_RETURN_IF_ERROR(CheckInBounds(start_name, start, bounds));
  return CheckInBounds(goal_name, goal, bounds);
}

// A Bezier planner's piece order: 0 (the planner's default) or 3..15.
absl::Status CheckBezierOrder(int requested, std::string_view field) {
  if (requested == 0 || (requested >= 3 && requested <= 15)) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrFormat("%s must be in [3, 15], got %d", field, requested));
}

absl::Status CheckLimitSubdivisions(bool has, int parts, std::string_view planner) {
  if (!has || (parts >= 1 && parts <= 8)) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrFormat("%s.limit_subdivisions must be in [1, 8], got %d", planner, parts));
}

absl::Status Validate(const v1::SpaceTimeOptions& req, std::string_view planner) {
  if (req.single_shot()) return absl::OkStatus();
  if (req.has_time_weight() && (!std::isfinite(req.time_weight()) || req.time_weight() < 0)) {
    return absl::InvalidArgumentError(absl::StrFormat("%s.space_time.time_weight must be finite and >= 0", planner));
  }
  if (req.has_max_iterations() && (req.max_iterations() < 0 || req.max_iterations() > 1000)) {
    return absl::InvalidArgumentError(absl::StrFormat("%s.space_time.max_iterations must be in [0, 1000]", planner));
  }
  if (req.has_budget_s() && (!std::isfinite(req.budget_s()) || req.budget_s() < 0)) {
    return absl::InvalidArgumentError(absl::StrFormat("%s.space_time.budget_s must be finite and >= 0", planner));
  }
  return absl::OkStatus();
}

absl::Status Validate(const v1::FmmBezierOptions& req) {
  ALOFT_RETURN_IF_ERROR(CheckBezierOrder(req.order(), "fmm_bezier.order"));
  ALOFT_RETURN_IF_ERROR(CheckFinite("fmm_bezier.average_speed_mps", req.average_speed_mps()));
  if (req.average_speed_mps() < 0) return absl::InvalidArgumentError("fmm_bezier.average_speed_mps must be >= 0");
  ALOFT_RETURN_IF_ERROR(Validate(req.space_time(), "fmm_bezier"));
  if (req.has_clearance_shift_m() && (!std::isfinite(req.clearance_shift_m()) || req.clearance_shift_m() < 0)) {
    return absl::InvalidArgumentError("fmm_bezier.clearance_shift_m must be finite and >= 0");
  }
  ALOFT_RETURN_IF_ERROR(CheckFinite("fmm_bezier.heuristic_weight", req.heuristic_weight()));
  if (req.heuristic_weight() != 0 && req.heuristic_weight() < 1) {
    return absl::InvalidArgumentError("fmm_bezier.heuristic_weight must be >= 1 (0: 1)");
  }
  if (req.has_coarsening() && (req.coarsening() < 1 || req.coarsening() > 16)) {
    return absl::InvalidArgumentError("fmm_bezier.coarsening must be in [1, 16]");
  }
  ALOFT_RETURN_IF_ERROR(CheckLimitSubdivisions(req.has_limit_subdivisions(), req.limit_subdivisions(), "fmm_bezier"));
  if (req.has_max_time_stretches() && (req.max_time_stretches() < 0 || req.max_time_stretches() > 20)) {
    return absl::InvalidArgumentError("fmm_bezier.max_time_stretches must be in [0, 20]");
  }
  return absl::OkStatus();
}

absl::Status Validate(const v1::PointCloudRrtOptions& ro) {
  ALOFT_RETURN_IF_ERROR(CheckBezierOrder(ro.order(), "point_cloud_rrt.order"));
  ALOFT_RETURN_IF_ERROR(CheckFinite("point_cloud_rrt.average_speed_mps", ro.average_speed_mps()));
  ALOFT_RETURN_IF_ERROR(CheckFinite("point_cloud_rrt.safety_margin_m", ro.safety_margin_m()));
  if (ro.average_speed_mps() < 0 || ro.safety_margin_m() < 0 || ro.max_iterations() < 0 ||
      ro.max_iterations() > 1'000'000) {
    return absl::InvalidArgumentError(
        "point_cloud_rrt: average_speed_mps and safety_margin_m must be >= 0, max_iterations in [0, 1000000]");
  }
  ALOFT_RETURN_IF_ERROR(Validate(ro.space_time(), "point_cloud_rrt"));
  ALOFT_RETURN_IF_ERROR(
      CheckLimitSubdivisions(ro.has_limit_subdivisions(), ro.limit_subdivisions(), "point_cloud_rrt"));
  if (ro.has_trees() && (ro.trees() < 1 || ro.trees() > 32)) {
    return absl::InvalidArgumentError(absl::StrFormat("point_cloud_rrt.trees must be in [1, 32], got %d", ro.trees()));
  }
  return absl::OkStatus();
}

absl::Status Validate(const v1::GradientOptions& go) {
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
  switch (go.backend()) {
    case v1::GRADIENT_BACKEND_UNSPECIFIED:
    case v1::NEWTON_TRUST_REGION:
    case v1::LBFGS:
    case v1::MMA: return absl::OkStatus();
    default: return absl::InvalidArgumentError(absl::StrFormat("unknown gradient.backend %d", go.backend()));
  }
}

// The request's waypoints_m, each finite and inside the session bounds.
absl::Status CheckWaypoints(const v1::PlanTrajectoryRequest& req, const Box& bounds) {
  for (int i = 0; i < req.waypoints_m_size(); ++i) {
    ALOFT_RETURN_IF_ERROR(CheckPosition(absl::StrFormat("waypoints_m[%d]", i), convert::FromProto(req.waypoints_m(i)), bounds));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status Validate(const v1::CreateSessionRequest& req) {
  if (!req.has_params()) return absl::InvalidArgumentError("CreateSessionRequest.params is required");
  const v1::SessionParams& p = req.params();
  if (!p.has_bounds()) return absl::InvalidArgumentError("params.bounds is required");
  if (!p.has_limits()) return absl::InvalidArgumentError("params.limits is required");
  for (int layer : p.layers()) {
    switch (layer) {
      case v1::MAP_LAYER_RAW_POINTS:
      case v1::MAP_LAYER_POINT_CLOUD:
      case v1::MAP_LAYER_OCCUPANCY:
      case v1::MAP_LAYER_ESDF: break;
      default:
        return absl::InvalidArgumentError(absl::StrFormat(
            "unknown map layer %d; use RAW_POINTS, POINT_CLOUD, OCCUPANCY or ESDF", layer));
    }
  }
  return absl::OkStatus();
}

absl::Status Validate(const v1::PointCloudChunk::Header& h, std::string_view field) {
  if (h.has_sensor_origin_m()) {
    ALOFT_RETURN_IF_ERROR(
        CheckFinite(absl::StrFormat("%s.sensor_origin_m", field), convert::FromProto(h.sensor_origin_m())));
  }
  if (h.frame_id().empty() || h.frame_id() == "world") {
    if (h.has_sensor_orientation()) {
      return absl::InvalidArgumentError("sensor_orientation is set but frame_id is not 'sensor'");
    }
    return absl::OkStatus();
  }
  if (h.frame_id() != "sensor") {
    return absl::InvalidArgumentError(
        absl::StrFormat("frame_id '%s' is not supported; use 'world' or 'sensor'", h.frame_id()));
  }
  if (!h.has_sensor_origin_m() || !h.has_sensor_orientation()) {
    return absl::InvalidArgumentError("frame_id 'sensor' needs sensor_origin_m and sensor_orientation");
  }
  const v1::Quaternion& q = h.sensor_orientation();
  const double norm = Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()).norm();
  if (!std::isfinite(norm) || std::abs(norm - 1.0) > 1e-3) {
    return absl::InvalidArgumentError(
        absl::StrFormat("sensor_orientation must be a unit quaternion (norm within 1e-3 of 1), got norm %g", norm));
  }
  return absl::OkStatus();
}

absl::Status Validate(const v1::PointCloudChunk& chunk, int n) {
  if (chunk.has_header()) ALOFT_RETURN_IF_ERROR(Validate(chunk.header(), "header"));
  if (chunk.xyz_f32().size() % 12 != 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "chunk %d holds %d bytes, not a multiple of 12 (x, y, z as float32 per point): the "
        "upload is truncated or corrupt; the map is unchanged",
        n, chunk.xyz_f32().size()));
  }
  return absl::OkStatus();
}

// Nothing to check before the file parses, which is the conversion's.
absl::Status Validate(const v1::LoadOccupancyRequest&, const SessionParams&) { return absl::OkStatus(); }

absl::Status Validate(const v1::QueryDistanceRequest& req, const SessionParams& params) {
  if (req.points_m_size() > kMaxQueryPoints) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%d points in one QueryDistance; at most %d", req.points_m_size(), kMaxQueryPoints));
  }
  // The session's bounds, not the grid's box: the grid rounds the bounds
  // up to whole voxels.
  for (int i = 0; i < req.points_m_size(); ++i) {
    ALOFT_RETURN_IF_ERROR(
        CheckPosition(absl::StrFormat("points_m[%d]", i), convert::FromProto(req.points_m(i)), params.bounds));
  }
  return absl::OkStatus();
}

absl::Status Validate(const v1::GetMapInfoRequest&, const SessionParams&) { return absl::OkStatus(); }

absl::Status Validate(const v1::FindCorridorRequest& req, const SessionParams& params) {
  switch (req.method()) {
    case v1::CUBES:
    case v1::SPHERES: break;
    case v1::POLYTOPES:
      // Without start and goal: the session's taught corridor.
      if (!req.has_start_m() && !req.has_goal_m()) return absl::OkStatus();
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrFormat("unknown corridor method %d; available: CUBES, SPHERES, POLYTOPES", req.method()));
  }
  return CheckEndpoints("start_m", convert::FromProto(req.start_m()), "goal_m", convert::FromProto(req.goal_m()),
                        params.bounds);
}

absl::Status Validate(const v1::PlanTrajectoryRequest& req, const SessionParams& params) {
  switch (req.planner()) {
    case v1::MIN_SNAP_WAYPOINTS:
    case v1::FMM_BEZIER:
    case v1::GRADIENT:
    case v1::POINT_CLOUD_RRT: break;
    case v1::TEACH_REPEAT:
      return absl::InvalidArgumentError(
          "TEACH_REPEAT is planned by PlanRepeat (after Teach) and flown by Replan and Navigate");
    default:
      return absl::InvalidArgumentError(absl::StrFormat(
          "unknown planner %d; available: MIN_SNAP_WAYPOINTS, GRADIENT, FMM_BEZIER, POINT_CLOUD_RRT", req.planner()));
  }
  const State start = convert::FromProto(req.start()), goal = convert::FromProto(req.goal());
  ALOFT_RETURN_IF_ERROR(CheckFinite("start", start));
  ALOFT_RETURN_IF_ERROR(CheckFinite("goal", goal));
  ALOFT_RETURN_IF_ERROR(CheckEndpoints("start", start.position_m, "goal", goal.position_m, params.bounds));
  if (req.planner() == v1::MIN_SNAP_WAYPOINTS || req.planner() == v1::GRADIENT) {
    ALOFT_RETURN_IF_ERROR(CheckWaypoints(req, params.bounds));  // the planners that read them
  }
  if (req.has_limits()) ALOFT_RETURN_IF_ERROR(ValidateLimits(convert::FromProto(req.limits())));
  switch (req.planner()) {
    case v1::FMM_BEZIER: return Validate(req.fmm_bezier());
    case v1::POINT_CLOUD_RRT: return Validate(req.point_cloud_rrt());
    case v1::GRADIENT: return Validate(req.gradient());
    default: return absl::OkStatus();
  }
}

absl::Status Validate(const v1::OptimizeTimeRequest& req, const SessionParams&) {
  switch (req.limit_kind()) {
    case v1::TIME_LIMIT_KIND_UNSPECIFIED:
    case v1::NORM:
    case v1::PER_AXIS: break;
    default:
      return absl::InvalidArgumentError(absl::StrFormat("unknown limit_kind %d; use NORM or PER_AXIS", req.limit_kind()));
  }
  switch (req.method()) {
    case v1::TIME_OPTIMAL_METHOD_UNSPECIFIED:
    case v1::SOCP: break;
    case v1::REACHABILITY:
      if (req.rho() != 0 || req.lambda_a_mps2() != 0) {
        return absl::InvalidArgumentError(
            "method REACHABILITY re-times for minimum time only: rho and lambda_a_mps2 must be 0 (use SOCP)");
      }
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrFormat("unknown method %d; use REACHABILITY or SOCP", req.method()));
  }
  ALOFT_RETURN_IF_ERROR(CheckFinite("rho", req.rho()));
  ALOFT_RETURN_IF_ERROR(CheckFinite("cell_ds", req.cell_ds()));
  ALOFT_RETURN_IF_ERROR(CheckFinite("lambda_a_mps2", req.lambda_a_mps2()));
  if (req.cell_ds() < 0 || req.cell_ds() > 1) {
    return absl::InvalidArgumentError("cell_ds must be in (0, 1], or 0 for grid_points");
  }
  if (req.lambda_a_mps2() < 0) return absl::InvalidArgumentError("lambda_a_mps2 must be >= 0 (0: no bound)");
  const int cells = convert::TimeOptimalCellsPerPiece(req);
  const int pieces = req.trajectory().pieces_size();
  if (static_cast<std::uint64_t>(cells) * static_cast<std::uint64_t>(pieces) > kMaxTimeOptimalCells) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%d pieces x %d cells exceeds the limit of %d cells; use fewer grid points", pieces, cells,
        kMaxTimeOptimalCells));
  }
  return absl::OkStatus();
}

absl::Status Validate(const v1::PlanRepeatRequest& req, const SessionParams& params) {
  return CheckState("start", req.start(), params.bounds);
}

absl::Status Validate(const v1::ReplanRequest& req, const SessionParams& params) {
  switch (req.planner()) {
    case v1::PLANNER_KIND_UNSPECIFIED:
    case v1::GRADIENT:
    case v1::POINT_CLOUD_RRT:
    case v1::TEACH_REPEAT: break;
    default:
      return absl::InvalidArgumentError(absl::StrFormat(
          "Replan supports GRADIENT, POINT_CLOUD_RRT and TEACH_REPEAT, got planner %d", req.planner()));
  }
  ALOFT_RETURN_IF_ERROR(CheckState("current", req.current(), params.bounds));
  if (req.planner() == v1::TEACH_REPEAT) return CheckFinite("repeat_time_s", req.repeat_time_s());
  if (req.planner() == v1::POINT_CLOUD_RRT) return absl::OkStatus();
  ALOFT_RETURN_IF_ERROR(CheckFinite("horizon_s", req.horizon_s()));
  if (req.horizon_s() < 0) return absl::InvalidArgumentError("horizon_s must be >= 0");
  return absl::OkStatus();
}

absl::Status Validate(const v1::NavigateRequest& req, const SessionParams& params) {
  const v1::PlannerKind planner = req.planner() == v1::PLANNER_KIND_UNSPECIFIED ? v1::GRADIENT : req.planner();
  if (planner != v1::GRADIENT && planner != v1::POINT_CLOUD_RRT && planner != v1::TEACH_REPEAT) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "Navigate supports GRADIENT, POINT_CLOUD_RRT and TEACH_REPEAT, got planner %d", req.planner()));
  }
  ALOFT_RETURN_IF_ERROR(CheckState("odometry", req.odometry(), params.bounds));
  ALOFT_RETURN_IF_ERROR(CheckFinite("stamp_s", req.stamp_s()));
  if (planner != v1::TEACH_REPEAT && req.has_goal_m()) {  // a repeat flight's goal is the taught path's end
    ALOFT_RETURN_IF_ERROR(CheckPosition("goal_m", convert::FromProto(req.goal_m()), params.bounds));
  }
  if (req.has_scan()) {
    ALOFT_RETURN_IF_ERROR(Validate(req.scan().header(), "scan.header"));
    if (req.scan().xyz_f32().size() % 12 != 0) {
      return absl::InvalidArgumentError("scan.xyz_f32 is not a multiple of 12 bytes (x, y, z as float32)");
    }
  }
  return absl::OkStatus();
}

absl::Status Validate(const v1::TeachChunk& chunk, const SessionParams& params, int* first_bad) {
  for (int i = 0; i < chunk.poses_size(); ++i) {
    if (absl::Status s = CheckPosition("position_m", convert::FromProto(chunk.poses(i).position_m()), params.bounds);
        !s.ok()) {
      *first_bad = i;
      return s;
    }
  }
  *first_bad = chunk.poses_size();
  return absl::OkStatus();
}

}  // namespace aloft::server
