#include "server/convert/planning.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"
#include "server/convert/convert.h"

namespace aloft::convert {

std::optional<SpaceTimeOptions> FromProto(const v1::SpaceTimeOptions& req) {
  if (req.single_shot()) return std::nullopt;
  SpaceTimeOptions st;
  if (req.has_time_weight()) st.time_weight = req.time_weight();
  if (req.has_max_iterations()) st.max_iterations = req.max_iterations();
  if (req.has_budget_s()) st.budget_s = req.budget_s();
  return st;
}

namespace {

// A Bezier planner's piece order: 0 keeps the planner's.
int BezierOrder(int requested, int default_order) { return requested == 0 ? default_order : requested; }

// limit_subdivisions: unset means 1.
int LimitSubdivisions(bool has, int parts) { return has ? parts : 1; }

}  // namespace

FmmBezierPlannerOptions FromProto(const v1::FmmBezierOptions& req, const Limits& limits,
                                  const server::SessionParams& params) {
  FmmBezierPlannerOptions o;
  o.limits = limits;
  o.robot_radius_m = params.robot_radius_m;
  o.bezier.order = BezierOrder(req.order(), o.bezier.order);
  if (req.average_speed_mps() > 0) {
    o.allocation = TimeAllocation::kArrivalTimes;
    o.average_speed_mps = req.average_speed_mps();
  }
  o.space_time = FromProto(req.space_time());
  if (req.has_clearance_shift_m()) o.search.tanh_shift_m = req.clearance_shift_m();
  o.shorten_path = !req.keep_path();
  o.bezier.per_axis_limits = req.per_axis_limits();
  o.bezier.norm_limits = !req.per_axis_limits();
  o.search.heuristic_weight = req.heuristic_weight() == 0 ? 1.0 : req.heuristic_weight();
  if (req.has_coarsening()) o.search.coarsening = req.coarsening();
  o.bezier.limit_subdivisions = LimitSubdivisions(req.has_limit_subdivisions(), req.limit_subdivisions());
  if (req.has_max_time_stretches()) o.max_time_stretches = req.max_time_stretches();
  o.bounds = params.bounds;
  return o;
}

PointCloudRrtPlannerOptions FromProto(const v1::PointCloudRrtOptions& ro, const Limits& limits,
                                      const server::SessionParams& params, double inflation_m) {
  PointCloudRrtPlannerOptions o;
  o.limits = limits;
  o.robot_radius_m = params.robot_radius_m + inflation_m;
  o.bezier.order = BezierOrder(ro.order(), o.bezier.order);
  if (ro.average_speed_mps() > 0) {
    o.allocation = TimeAllocation::kArrivalTimes;
    o.average_speed_mps = ro.average_speed_mps();
  }
  o.space_time = FromProto(ro.space_time());
  if (ro.has_safety_margin_m()) o.safety_margin_m = ro.safety_margin_m();
  if (ro.max_iterations() > 0) o.rrt.max_iterations = ro.max_iterations();
  o.bezier.per_axis_limits = ro.per_axis_limits();
  o.bezier.norm_limits = !ro.per_axis_limits();
  o.bezier.limit_subdivisions = LimitSubdivisions(ro.has_limit_subdivisions(), ro.limit_subdivisions());
  if (ro.has_trees()) o.trees = ro.trees();
  o.rrt.bounds = params.bounds;
  return o;
}

GradientPlannerOptions FromProto(const v1::GradientOptions& go, const Limits& limits,
                                 const server::SessionParams& params) {
  GradientPlannerOptions o;
  o.limits = limits;
  o.per_axis_limits = go.per_axis_limits();
  if (go.max_iterations() > 0) o.max_iterations = go.max_iterations();
  // Unset fields keep GradientPlannerOptions' defaults; a set 0 is a 0.
  if (go.has_safety_margin_m()) o.safety_margin_m = go.safety_margin_m();
  if (go.has_smoothness_weight()) o.cost.smoothness_weight = go.smoothness_weight();
  if (go.has_collision_weight()) o.cost.collision_weight = go.collision_weight();
  if (go.has_feasibility_weight()) o.cost.feasibility_weight = go.feasibility_weight();
  switch (go.backend()) {
    case v1::LBFGS: o.backend = GradientBackend::kLbfgs; break;
    case v1::MMA: o.backend = GradientBackend::kMma; break;
    default: o.backend = GradientBackend::kNewtonTrustRegion; break;
  }
  o.search.robot_radius_m = params.robot_radius_m;
  o.bounds = params.bounds;
  return o;
}

namespace {

// grid_points: 0 means 30, at most 10 000.
int GridPointsPerPiece(const v1::OptimizeTimeRequest& req) {
  return req.grid_points() > 0 ? static_cast<int>(std::min<std::uint32_t>(req.grid_points(), 10000)) : 30;
}

}  // namespace

int TimeOptimalCellsPerPiece(const v1::OptimizeTimeRequest& req) {
  // Clamped before the cast: a tiny cell_ds (validation refuses what its
  // cells come to) must not overflow an int on the way (request_fuzz).
  if (req.cell_ds() > 0) return static_cast<int>(std::min(std::ceil(1.0 / req.cell_ds()), 1e9));
  return GridPointsPerPiece(req);
}

TimeOptimalOptions FromProto(const v1::OptimizeTimeRequest& req, const Limits& limits) {
  TimeOptimalOptions options;
  options.limits = limits;
  options.limits.max_jerk_mps3 = 0.0;
  options.limit_kind = req.limit_kind() == v1::PER_AXIS ? TimeOptimalOptions::LimitKind::kPerAxis
                                                        : TimeOptimalOptions::LimitKind::kNorm;
  options.rho = req.rho();
  options.cell_ds = req.cell_ds();
  options.cells_per_piece = GridPointsPerPiece(req);
  if (req.lambda_a_mps2() > 0) options.lambda_a_mps2 = req.lambda_a_mps2();
  options.start_velocity_mps = FromProto(req.start().velocity_mps());
  options.start_acceleration_mps2 = FromProto(req.start().acceleration_mps2());
  options.goal_velocity_mps = FromProto(req.goal().velocity_mps());
  options.goal_acceleration_mps2 = FromProto(req.goal().acceleration_mps2());
  const bool minimum_time = req.rho() == 0 && req.lambda_a_mps2() == 0;
  options.method = req.method() == v1::SOCP || (req.method() == v1::TIME_OPTIMAL_METHOD_UNSPECIFIED && !minimum_time)
                       ? TimeOptimalMethod::kSocp
                       : TimeOptimalMethod::kReachability;
  return options;
}

void ToProto(const PlanResult& result, v1::PlanTrajectoryResponse* resp) {
  ToProto(result, resp->mutable_envelope());
  if (!result.trajectory.empty()) ToProto(result.trajectory, resp->mutable_trajectory());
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

void ToProto(const std::vector<Sphere>& corridor, v1::Corridor* out) {
  for (const Sphere& sphere : corridor) {
    v1::Sphere* s = out->add_spheres();
    ToProto(sphere.center_m, s->mutable_center_m());
    s->set_radius_m(sphere.radius_m);
  }
}

void ToProto(const CubeCorridor& corridor, v1::Corridor* out) {
  for (std::size_t j = 0; j < corridor.boxes.size(); ++j) {
    ToProto(corridor.boxes[j], out->add_boxes());
    out->add_region_time_s(corridor.durations_s[j]);
  }
}

void ToProto(const Polytope& polytope, v1::Polytope* out) {
  for (Eigen::Index r = 0; r < polytope.normals.rows(); ++r) {
    ToProto(Vec3(polytope.normals.row(r).transpose()), out->add_normals());
    out->add_offsets_m(polytope.offsets_m(r));
  }
}

void ToProto(const TaughtCorridor& taught, v1::PlanResponseEnvelope* envelope, v1::Corridor* corridor) {
  envelope->set_outcome(v1::SUCCESS);
  envelope->set_reason(absl::StrFormat("%d polytopes taught by %d poses", taught.polytopes().size(), taught.poses()));
  for (const ConvexCluster& c : taught.polytopes()) ToProto(c.polytope, corridor->add_polytopes());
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

void ToProto(const TimeOptimalResult& r, v1::OptimizeTimeResponse* resp) {
  ToProto(r.trajectory, resp->mutable_trajectory());
  for (const auto& c : r.profile) {
    v1::TimeProfileCell* cell = resp->add_profile();
    cell->set_piece(static_cast<std::uint32_t>(c.piece));
    cell->set_s0(c.s0);
    cell->set_sdot0_per_s(c.sdot0);
    cell->set_sddot_per_s2(c.sddot);
    cell->set_duration_s(c.duration_s);
  }
  resp->set_total_time_s(r.total_time_s);
  resp->set_method(ToProto(r.method));
}

v1::TimeOptimalMethod ToProto(TimeOptimalMethod method) {
  return method == TimeOptimalMethod::kReachability ? v1::REACHABILITY : v1::SOCP;
}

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

}  // namespace aloft::convert
