// Sessions: one per vehicle or simulator. A session owns its maps and planner
// state and runs its requests one at a time, in arrival order (a strand over
// the shared worker pool); different sessions run in parallel. The strand
// runs one request per pool job and then queues itself again behind the
// other sessions' jobs, so workers rotate fairly among sessions with work:
// a session flooding requests delays another session's request by at most
// one of its own.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "planners/common/rng.h"
#include "planners/common/types.h"
#include "planners/map/esdf.h"
#include "planners/map/kd_tree.h"
#include "planners/map/occupancy.h"
#include "planners/map/point_map.h"
#include "planners/map/raw_points.h"
#include "planners/corridor/taught_corridor.h"
#include "planners/pipeline/receding_horizon.h"
#include "planners/pipeline/repeat_replanner.h"
#include "planners/search/safe_region_rrt.h"
#include "server/auth.h"
#include "server/config.h"
#include "server/worker_pool.h"

namespace aloft::server {

enum class Layer { kRawPoints, kPointCloud, kOccupancy, kEsdf };

struct SessionParams {
  std::string vehicle;
  Box bounds;
  double resolution_m = 0.1;
  double robot_radius_m = 0.3;
  Limits limits;
  std::vector<Layer> layers = {Layer::kRawPoints};
  // The raw layer's density limit (RawPointStore); unset: resolution_m / 4.
  std::optional<double> raw_point_spacing_m;
};

// The raw layer's density limit in force for these params.
double RawPointSpacing(const SessionParams& params);

// INVALID_ARGUMENT naming the first bad field; RESOURCE_EXHAUSTED when the
// grid layers would exceed the configured voxel limit.
absl::Status ValidateSessionParams(const SessionParams& params, const SessionConfig& config);

// State only the session's strand touches (no lock needed inside a task).
// The optional layers exist when the session's params ask for them.
struct SessionMaps {
  RawPointStore raw;  // with its kd-tree, grown by each committed upload
  double last_upload_s = 0.0;
  std::optional<PointMap> point_map;  // POINT_CLOUD
  double last_point_map_s = 0.0;
  std::optional<OccupancyMap> occupancy;  // OCCUPANCY (OctoMap)
  double last_occupancy_s = 0.0;
  std::optional<EsdfMap> esdf;        // ESDF, over the session bounds
  double last_esdf_s = 0.0;
  // The receding-horizon mission (thesis §3.3.3): set by
  // PlanTrajectory(GRADIENT) and Navigate, used by Replan and Navigate.
  std::optional<RecedingHorizonPlanner> mission;
  bool mission_rrt = false;  // the mission plans with the ch. 5 tree
  std::int64_t mission_seq = 0;  // the mission's stored record (0: none)
  // The safe-region tree of POINT_CLOUD_RRT, refined across calls (§5.3.2).
  std::optional<SafeRegionTree> rrt_tree;
  // The corridor of the last Teach stream (thesis §7.3.4), kept as it
  // grows: a dropped stream keeps what it taught. PlanRepeat flies it.
  std::optional<TaughtCorridor> taught;
  // The last verified PlanRepeat trajectory, flown by Replan and Navigate
  // with TEACH_REPEAT; a new Teach stream drops it (and the flight).
  std::optional<PiecewisePolynomial> repeat_trajectory;
  // A Navigate(TEACH_REPEAT) flight of it, with local plans spliced in.
  std::optional<RepeatMission> repeat_mission;
};

// One batch of accepted points (finite, inside the bounds, world frame):
// an upload or a Navigate scan. With a sensor origin it is a scan: the point
// map weighs it by eq. 5.1 and the occupancy layers ray-cast it; without one
// the points are a prior map (permanent points, hits only). `replace` drops
// every layer's content first.
struct PointBatch {
  const std::vector<Point3f>* points = nullptr;
  std::optional<Vec3> sensor_origin_m;
  bool replace = false;
};
// What the raw layer would add for the batch (changes nothing), so that a
// caller can check the point quota and answer before it commits.
RawAdmission AdmitPoints(const SessionMaps& maps, const PointBatch& batch);
// Commits the batch to every layer: CommitRawPoints, then
// UpdateDerivedLayers. `admission` is AdmitPoints' for it on these maps.
void CommitPoints(const SessionParams& params, const PointBatch& batch, RawAdmission admission, SessionMaps& maps);
// The raw layer's part: all or nothing (an exception leaves it as it was,
// a replacing batch included).
void CommitRawPoints(const PointBatch& batch, RawAdmission admission, SessionMaps& maps);
// The point map, occupancy and ESDF layers' part.
void UpdateDerivedLayers(const SessionParams& params, const PointBatch& batch, SessionMaps& maps);

// Teaches `poses` to the session's corridor (thesis Alg. 10; the ESDF must
// exist); `first` starts a new corridor and drops the old one's repeat
// trajectory and flight. Stops at the first pose the corridor refuses.
struct TeachOutcome {
  std::size_t taught = 0;  // poses taught, from the first
  absl::Status refused;    // why poses[taught] was refused, when it was
};
TeachOutcome TeachPoses(const SessionParams& params, const std::vector<Vec3>& poses, bool first, SessionMaps& maps);

// Replaces the occupancy layer with `loaded` (a parsed OctoMap), and the
// ESDF, when the session keeps one, with the loaded map's export over the
// session bounds. The session must keep an occupancy layer. (The caller
// times it: last_occupancy_s is the load's, parse included.)
void ReplaceOccupancy(const SessionParams& params, OccupancyMap loaded, SessionMaps& maps);

// Voxels per axis of the session's grid layers: ceil(extent / resolution).
Index3 GridDims(const SessionParams& params);
// The empty layers the params ask for. Requires valid params.
absl::StatusOr<SessionMaps> MakeSessionMaps(const SessionParams& params);

// Memory of a session's map layers (bytes), as published after its last task.
struct LayerMemory {
  std::uint64_t raw_points = 0, point_cloud = 0, occupancy = 0, esdf = 0;
};

// The requests one tenant's sessions hold queued (not yet running), shared
// by its sessions: at most `max`.
struct TenantQueue {
  explicit TenantQueue(int max_queued) : max(max_queued) {}
  const int max;
  std::atomic<int> queued{0};
};

class Session : public std::enable_shared_from_this<Session> {
 public:
  using Clock = std::chrono::steady_clock;

  // `tenant`: the tenant that created it, the only one that may reach it;
  // `tenant_queue`, when set, its queued requests over all its sessions.
  // `created_unix_s` 0: now (a restored session keeps its own).
  Session(std::string id, SessionParams params, SessionMaps maps, std::uint64_t seed, std::string tenant = "",
          std::shared_ptr<TenantQueue> tenant_queue = nullptr, double created_unix_s = 0.0);

  const std::string& id() const { return id_; }
  const std::string& tenant() const { return tenant_; }
  const SessionParams& params() const { return params_; }
  double created_unix_s() const { return created_unix_s_; }
  double last_used_unix_s() const;
  Clock::time_point last_used() const;
  void Touch();

  std::uint64_t point_count() const { return point_count_.load(); }
  // Publishes the raw point count from inside a task, before the task
  // answers its call (the strand also publishes it after every task, but a
  // client that reads GetSession right after its upload's answer must see
  // the new count).
  void PublishPointCount(std::uint64_t n) { point_count_ = n; }
  std::uint64_t requests_served() const { return requests_served_.load(); }
  // The layers' memory after the last task (the occupancy layer's at most
  // once a second: OctoMap counts its leaves to tell).
  LayerMemory layer_memory() const;
  bool busy() const;
  // Tasks that ended in an exception (the service's tasks answer their call
  // first; the strand catches what escapes, and stays usable).
  std::uint64_t failed_tasks() const { return failed_tasks_.load(); }

  // Queues `task` behind this session's earlier tasks. RESOURCE_EXHAUSTED when
  // the session's queue (max_queued behind the running one) or the
  // server's (queue_capacity waiting requests) is full; DEADLINE_EXCEEDED,
  // before it queues, when it would not start before `start_by` (the
  // pool's estimate of the work ahead: this session's queued tasks and the
  // rest of its running one, and the requests waiting server-wide, each at
  // the average run time of its `kind`); NOT_FOUND once the session was
  // closed (deleted or expired), so that no request runs on a session
  // nobody can reach. The task gets exclusive access to the session's maps
  // and RNG; its run time feeds its kind's average.
  absl::Status Schedule(WorkerPool& pool, std::size_t max_queued, std::function<void(SessionMaps&, Rng&)> task,
                        Clock::time_point start_by = Clock::time_point::max(), const std::string& kind = "");

  // Refuses new tasks from now on; queued ones still run (DeleteSession).
  void Close();
  // Closes the session if it has been idle longer than `ttl` at `now` and
  // has no queued or running task, atomically with Schedule. True if closed.
  bool CloseIfIdle(Clock::time_point now, Clock::duration ttl);

 private:
  // Runs the next task, then queues the strand again if more wait.
  void RunOne(WorkerPool& pool);
  // From the strand (or the constructor): the layers' memory for metrics.
  void PublishLayerMemory();

  const std::string id_;
  const std::string tenant_;
  const std::shared_ptr<TenantQueue> tenant_queue_;
  const SessionParams params_;
  const double created_unix_s_;
  std::atomic<std::int64_t> last_used_ns_;  // steady clock
  std::atomic<std::int64_t> last_used_unix_ns_;
  std::atomic<std::uint64_t> point_count_{0};
  std::atomic<std::uint64_t> requests_served_{0};
  std::atomic<std::uint64_t> failed_tasks_{0};
  std::atomic<std::uint64_t> raw_bytes_{0}, point_cloud_bytes_{0}, occupancy_bytes_{0}, esdf_bytes_{0};
  Clock::time_point occupancy_measured_{};  // touched only by the task that holds the strand

  mutable std::mutex mu_;
  struct Pending {
    std::function<void(SessionMaps&, Rng&)> task;
    std::string kind;
    double estimate_s;  // the pool's estimate of its kind when it queued
  };
  std::deque<Pending> pending_;
  bool running_ = false;  // a job of this strand is queued in or running on the pool
  // The task running now, if any: its estimate and start.
  bool task_running_ = false;
  double running_estimate_s_ = 0.0;
  Clock::time_point running_since_{};
  bool closed_ = false;

  // Touched only by the task that holds the strand.
  SessionMaps maps_;
  Rng rng_;
};

// Sessions by id, each owned by the tenant that created it. A caller
// reaches only its own tenant's sessions: another tenant's session id is
// answered exactly as an unknown one (NOT_FOUND, the same message, the same
// lookup), so ids tell nothing across tenants. A caller whose token acts
// for one vehicle creates and reaches that vehicle's sessions only
// (PERMISSION_DENIED for the tenant's others).
class SessionManager {
 public:
  SessionManager(SessionConfig config, std::uint64_t seed, TenantConfig tenants = {});
  ~SessionManager();  // stops the reaper

  absl::StatusOr<std::shared_ptr<Session>> Create(SessionParams params, const Caller& caller = {});
  // NOT_FOUND naming the id when there is no such session for the caller.
  absl::StatusOr<std::shared_ptr<Session>> Get(const std::string& id, const Caller& caller = {}) const;
  // Every session (the server's own view: metrics, expiry).
  std::vector<std::shared_ptr<Session>> List() const;
  // The sessions the caller may reach.
  std::vector<std::shared_ptr<Session>> List(const Caller& caller) const;
  absl::Status Delete(const std::string& id, const Caller& caller = {});
  // A session restored from a store: its id, tenant and creation time
  // kept, its maps already rebuilt. Beyond the quotas (it was admitted
  // once); ALREADY_EXISTS for an id in use.
  absl::StatusOr<std::shared_ptr<Session>> Adopt(std::string id, SessionParams params, std::string tenant,
                                                 double created_unix_s, SessionMaps maps);
  // RESOURCE_EXHAUSTED when `session` holding `count_after` raw points
  // would exceed the quota of a session (sessions.max_points) or of its
  // tenant (tenants.max_points, over the counts its sessions published).
  absl::Status CheckPointQuota(const Session& session, std::uint64_t count_after) const;
  // Deletes sessions idle longer than the TTL and not busy; returns their ids.
  std::vector<std::string> ExpireIdle(Session::Clock::time_point now);
  // Runs ExpireIdle periodically until destruction; `on_expired` is called
  // for each expired id (logging).
  void StartReaper(std::function<void(const std::string&)> on_expired);

  const SessionConfig& config() const { return config_; }

 private:
  // OK when the caller may reach `session`, else what Get answers.
  absl::Status Access(const Session& session, const std::string& id, const Caller& caller) const;
  absl::Status NotFound(const std::string& id) const;

  const SessionConfig config_;
  const TenantConfig tenants_;
  std::map<std::string, std::shared_ptr<TenantQueue>> tenant_queues_;  // guarded by mu_
  mutable std::mutex mu_;
  std::map<std::string, std::shared_ptr<Session>> sessions_;
  Rng id_rng_;  // guarded by mu_

  std::mutex reaper_mu_;
  std::condition_variable reaper_cv_;
  bool reaper_stop_ = false;
  std::thread reaper_;
};

}  // namespace aloft::server
