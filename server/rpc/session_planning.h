// What the planners take from a session's maps, shared by the planning RPCs
// and the Navigate stream: its clearance for the verifier, its point set,
// its obstacle distances, and its missions' options.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "planners/optimize/obstacle_distance.h"
#include "planners/pipeline/receding_horizon.h"
#include "planners/pipeline/repeat_replanner.h"
#include "server/config.h"
#include "server/session.h"
#include "server/store/records.h"

namespace aloft::server {
class PlannerService;
}

namespace aloft::server::rpc {

// Clearance from the robot's surface to the session's map, for the
// verifier and the receding-horizon checks: the raw points when the session
// has any (RawPointStore::ClearanceLowerBound: the kept points, less what
// merging moved a point), else a lower bound from the ESDF (its obstacle
// voxels as whole cubes: EsdfMap::ClearanceLowerBound), so that an
// occupancy- or ESDF-only session is certified too. Unset (nullptr) when
// the session has neither. The maps outlive the function.
std::function<double(const Vec3&)> ClearanceFunction(const SessionMaps& maps, double robot_radius_m);

// FAILED_PRECONDITION, naming `what`, when the session keeps no ESDF.
absl::Status NeedEsdf(const SessionMaps& maps, const char* what);

// The points the point-cloud planners search: the POINT_CLOUD layer's when
// it holds any, else the raw layer's, whose points stand for the points
// merged into them (RawPointStore): the planners keep their robot radius
// plus that offset from them.
struct SessionPoints {
  const KdTree* tree = nullptr;
  double inflation_m = 0.0;  // added to the robot radius
};
SessionPoints SessionPointSet(const SessionMaps& maps);
// The same; FAILED_PRECONDITION when there are none.
absl::StatusOr<SessionPoints> SessionPointTree(const SessionMaps& maps, const char* what);

// The gradient planner's distances: the session's points (the POINT_CLOUD
// layer when it holds any, else the raw points), else the ESDF.
absl::StatusOr<std::unique_ptr<ObstacleDistance>> SessionDistance(const SessionMaps& maps, double robot_radius_m,
                                                                  const char* what);

// Receding-horizon options for a session: its limits and robot radius,
// the thesis' horizons (5 m planning, 2 m execution).
RecedingHorizonOptions MissionOptions(const SessionParams& params, const Limits& limits);

// A receding-horizon local planner on the session's kept safe-region tree
// (ch. 5 through Navigate): each plan refines the tree toward the target
// from the vehicle's state. The session's maps and generator outlive the
// mission that holds this.
LocalPlanner RrtLocalPlanner(SessionMaps& maps, Rng& rng, const SessionParams& params);

// A request's positions (waypoints_m), in order.
std::vector<Vec3> WaypointsOf(const v1::PlanTrajectoryRequest& req);

// The session's receding-horizon mission from its description (records.h:
// how it began, its global path in waypoints_m), replacing the one it had;
// `seq` is its stored record (0: none). The restore path and the RPCs build
// it here, so that a restored mission is the one that was flown.
absl::Status SetMission(const SessionParams& params, MissionSource source, const v1::PlanTrajectoryRequest& spec,
                        std::int64_t seq, SessionMaps& maps);
// The same for a new mission of a live session, stored first (a restart
// continues it); the record of the mission it replaces is dropped.
absl::Status StartMission(PlannerService& service, const Session& session, MissionSource source,
                          v1::PlanTrajectoryRequest spec, SessionMaps& maps);
// Gives a POINT_CLOUD_RRT mission its local planner on the session's tree
// when it has none (a restored mission): before every step of it.
void BindMission(SessionMaps& maps, Rng& rng, const SessionParams& params);

// The local replanner of a repeat flight for this session: its limits,
// radius and bounds. The ESDF's trilinear distance lies above the certified
// clearance by up to a voxel diagonal less half a voxel; the elastic band's
// d0 leaves room for that at the session's resolution.
RepeatReplanOptions RepeatOptionsFor(const SessionParams& params, double resolution_m, const StopCondition& stop);

}  // namespace aloft::server::rpc
