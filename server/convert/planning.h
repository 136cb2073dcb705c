// Planning requests to planner options, and the planners' results and
// reports to responses. Every request arrives validated (server/validate.h),
// so these only translate: an unset field keeps the planner's default.
#pragma once

#include <optional>
#include <vector>

#include "aloft/v1/planner.pb.h"
#include "planners/corridor/taught_corridor.h"
#include "planners/optimize/space_time.h"
#include "planners/optimize/time_optimal.h"
#include "planners/pipeline/fmm_bezier_planner.h"
#include "planners/pipeline/gradient_planner.h"
#include "planners/pipeline/point_cloud_rrt_planner.h"
#include "planners/pipeline/receding_horizon.h"
#include "planners/pipeline/repeat_replanner.h"
#include "planners/search/safe_region_rrt.h"
#include "server/session.h"

namespace aloft::convert {

// The request's limits when it carries them, else the session's.
template <typename Request>
Limits LimitsOf(const Request& req, const server::SessionParams& params);

// The corridor planners' joint optimization; nullopt for single_shot.
std::optional<SpaceTimeOptions> FromProto(const v1::SpaceTimeOptions& st);

// ch. 4 (FMM_BEZIER) for a session; the caller sets clearance_m and stop.
FmmBezierPlannerOptions FromProto(const v1::FmmBezierOptions& req, const Limits& limits,
                                  const server::SessionParams& params);
// ch. 5 (POINT_CLOUD_RRT) for a session whose point set keeps its points
// `inflation_m` further than the robot radius; the caller sets stop.
PointCloudRrtPlannerOptions FromProto(const v1::PointCloudRrtOptions& req, const Limits& limits,
                                      const server::SessionParams& params, double inflation_m);
// ch. 3 (GRADIENT); the caller sets clearance_m and stop.
GradientPlannerOptions FromProto(const v1::GradientOptions& req, const Limits& limits,
                                 const server::SessionParams& params);

// Grid cells per piece an OptimizeTime request asks for (cell_ds wins).
int TimeOptimalCellsPerPiece(const v1::OptimizeTimeRequest& req);
// ch. 6 for the request; the caller sets solver.stop. Its limits hold no
// jerk bound: the program cannot hold one (the acceleration steps between
// cells), the verifier checks it.
TimeOptimalOptions FromProto(const v1::OptimizeTimeRequest& req, const Limits& limits);

// A planner's result as a PlanTrajectory answer: the envelope, and the
// trajectory when there is one.
void ToProto(const PlanResult& result, v1::PlanTrajectoryResponse* resp);

void ToProto(const PointCloudRrtPlan& plan, v1::PointCloudRrtReport* report);
void ToProto(const std::vector<Sphere>& corridor, v1::Corridor* out);
void ToProto(const CubeCorridor& corridor, v1::Corridor* out);
void ToProto(const Polytope& polytope, v1::Polytope* out);
// The session's taught corridor as an answer, with a reason that counts it.
void ToProto(const TaughtCorridor& taught, v1::PlanResponseEnvelope* envelope, v1::Corridor* corridor);
void ToProto(const RepeatReplan& replan, v1::RepeatReplanReport* out);
void ToProto(const TimeOptimalResult& result, v1::OptimizeTimeResponse* resp);
v1::TimeOptimalMethod ToProto(TimeOptimalMethod method);
v1::HorizonDecision ToProto(HorizonDecision d);
// A repeat flight's decisions in the receding horizon's words.
v1::HorizonDecision ToProto(RepeatDecision d);

template <typename Request>
Limits LimitsOf(const Request& req, const server::SessionParams& params) {
  return req.has_limits() ? FromProto(req.limits()) : params.limits;
}

}  // namespace aloft::convert
