#include "server/session.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "planners/common/timing.h"

namespace aloft::server {

namespace {

constexpr double kMinResolution_m = 0.01;
constexpr double kMaxResolution_m = 5.0;
constexpr double kMaxRobotRadius_m = 10.0;
constexpr std::size_t kMaxVehicleNameBytes = 128;

std::int64_t NowSteadyNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             Session::Clock::now().time_since_epoch())
      .count();
}

std::int64_t NowUnixNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace

absl::Status ValidateSessionParams(const SessionParams& p, const SessionConfig& config) {
  if (p.vehicle.size() > kMaxVehicleNameBytes) {
    return absl::InvalidArgumentError(
        absl::StrFormat("vehicle name is %d bytes; at most %d", p.vehicle.size(), kMaxVehicleNameBytes));
  }
  ALOFT_RETURN_IF_ERROR(CheckFinite("bounds.min_m", p.bounds.min_m));
  ALOFT_RETURN_IF_ERROR(CheckFinite("bounds.max_m", p.bounds.max_m));
  if (p.bounds.IsEmpty()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "bounds are empty: min_m (%g, %g, %g) must be below max_m (%g, %g, %g) on every axis",
        p.bounds.min_m.x(), p.bounds.min_m.y(), p.bounds.min_m.z(), p.bounds.max_m.x(),
        p.bounds.max_m.y(), p.bounds.max_m.z()));
  }
  if (!(std::isfinite(p.resolution_m) && p.resolution_m >= kMinResolution_m &&
        p.resolution_m <= kMaxResolution_m)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "resolution_m must be in [%g, %g], got %g", kMinResolution_m, kMaxResolution_m, p.resolution_m));
  }
  if (!(std::isfinite(p.robot_radius_m) && p.robot_radius_m >= 0 &&
        p.robot_radius_m <= kMaxRobotRadius_m)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "robot_radius_m must be in [0, %g], got %g", kMaxRobotRadius_m, p.robot_radius_m));
  }
  ALOFT_RETURN_IF_ERROR(ValidateLimits(p.limits));
  if (p.raw_point_spacing_m &&
      !(std::isfinite(*p.raw_point_spacing_m) && *p.raw_point_spacing_m >= 0 &&
        *p.raw_point_spacing_m <= p.resolution_m)) {
    return absl::InvalidArgumentError(absl::StrFormat("raw_point_spacing_m must be in [0, resolution_m = %g], got %g",
                                                      p.resolution_m, *p.raw_point_spacing_m));
  }
  for (Layer layer : p.layers) {
    if (layer == Layer::kEsdf) {
      const Index3 dims = GridDims(p);
      const double voxels = static_cast<double>(dims.x()) * dims.y() * dims.z();
      if ((dims.array() > 4096).any() || voxels > static_cast<double>(config.max_esdf_voxels)) {
        return absl::ResourceExhaustedError(absl::StrFormat(
            "an ESDF over these bounds at %g m needs %d x %d x %d = %.0f voxels; the server allows %d "
            "(sessions.max_esdf_voxels) and at most 4096 per axis: use a coarser resolution or smaller bounds",
            p.resolution_m, dims.x(), dims.y(), dims.z(), voxels, config.max_esdf_voxels));
      }
    }
  }
  return absl::OkStatus();
}

RawAdmission AdmitPoints(const SessionMaps& maps, const PointBatch& batch) {
  return batch.replace ? RawPointStore(maps.raw.spacing_m()).Admit(*batch.points) : maps.raw.Admit(*batch.points);
}

void CommitPoints(const SessionParams& params, const PointBatch& batch, RawAdmission admission, SessionMaps& maps) {
  CommitRawPoints(batch, std::move(admission), maps);
  UpdateDerivedLayers(params, batch, maps);
}

void CommitRawPoints(const PointBatch& batch, RawAdmission admission, SessionMaps& maps) {
  const auto t0 = std::chrono::steady_clock::now();
  if (batch.replace) {
    RawPointStore replacement(maps.raw.spacing_m());
    replacement.Commit(std::move(admission));
    maps.raw = std::move(replacement);
  } else {
    maps.raw.Commit(std::move(admission));
  }
  maps.last_upload_s = SecondsSince(t0);
}

void UpdateDerivedLayers(const SessionParams& params, const PointBatch& batch, SessionMaps& maps) {
  const std::vector<Point3f>& points = *batch.points;
  const bool scan = batch.sensor_origin_m.has_value();
  const Vec3 origin_m = batch.sensor_origin_m.value_or(Vec3::Zero());
  if (maps.point_map) {
    if (batch.replace) maps.point_map->Clear();
    maps.last_point_map_s =
        (scan ? maps.point_map->InsertScan(origin_m, points) : maps.point_map->InsertPermanent(points)).seconds;
  }
  const double ray_length_m = (params.bounds.max_m - params.bounds.min_m).norm();
  if (maps.occupancy) {
    const auto t1 = std::chrono::steady_clock::now();
    if (batch.replace) *maps.occupancy = *OccupancyMap::Create(maps.occupancy->resolution_m());
    if (scan) {
      maps.occupancy->InsertScan(origin_m, points, ray_length_m);
    } else {
      maps.occupancy->InsertHits(points);
    }
    maps.last_occupancy_s = SecondsSince(t1);
  }
  if (maps.esdf) {
    const auto t1 = std::chrono::steady_clock::now();
    if (batch.replace) {
      // Same options and window as at CreateSession, so this cannot fail.
      *maps.esdf = *EsdfMap::Create(maps.esdf->options(), params.bounds.min_m);
    }
    if (scan) {
      maps.esdf->InsertScan(origin_m, points, ray_length_m);
    } else {
      maps.esdf->InsertHits(points);
    }
    maps.esdf->Update();
    maps.last_esdf_s = SecondsSince(t1);
  }
}

TeachOutcome TeachPoses(const SessionParams& params, const std::vector<Vec3>& poses, bool first, SessionMaps& maps) {
  if (first) {
    ConvexClusterOptions co;
    co.robot_radius_m = params.robot_radius_m;
    maps.taught.emplace(co);
    // A new taught path: the repeat trajectory of the old one is gone.
    maps.repeat_trajectory.reset();
    maps.repeat_mission.reset();
  }
  TeachOutcome out;
  for (; out.taught < poses.size(); ++out.taught) {
    if (absl::StatusOr<TeachStep> step = maps.taught->Add(*maps.esdf, poses[out.taught]); !step.ok()) {
      out.refused = step.status();
      break;
    }
  }
  return out;
}

void ReplaceOccupancy(const SessionParams& params, OccupancyMap loaded, SessionMaps& maps) {
  maps.occupancy = std::move(loaded);
  if (maps.esdf) {
    // The ESDF follows the loaded map over the session bounds.
    const auto t1 = std::chrono::steady_clock::now();
    *maps.esdf = *EsdfMap::Create(maps.esdf->options(), params.bounds.min_m);
    maps.occupancy->ExportTo(*maps.esdf);
    maps.esdf->Update();
    maps.last_esdf_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  }
}

Index3 GridDims(const SessionParams& params) {
  const Vec3 extent = (params.bounds.max_m - params.bounds.min_m) / params.resolution_m;
  // A hair below an integer count is that count (0.3 / 0.1 = 2.9999999999999996).
  const Vec3 cells = (extent.array() - 1e-9).ceil().max(1.0).min(1e9);
  return cells.cast<int>();
}

double RawPointSpacing(const SessionParams& params) {
  // A quarter voxel: the certified clearance loses at most that to merging,
  // a small part of what the voxel layers already give up.
  return params.raw_point_spacing_m.value_or(0.25 * params.resolution_m);
}

absl::StatusOr<SessionMaps> MakeSessionMaps(const SessionParams& params) {
  SessionMaps maps;
  maps.raw = RawPointStore(RawPointSpacing(params));
  for (Layer layer : params.layers) {
    if (layer == Layer::kPointCloud && !maps.point_map) {
      PointMapOptions o;
      o.density_resolution_m = params.resolution_m;
      o.delta_m = 1.5 * params.resolution_m;
      ALOFT_ASSIGN_OR_RETURN(PointMap m, PointMap::Create(o));
      maps.point_map = std::move(m);
    }
    if (layer == Layer::kOccupancy && !maps.occupancy) {
      ALOFT_ASSIGN_OR_RETURN(OccupancyMap m, OccupancyMap::Create(params.resolution_m));
      maps.occupancy = std::move(m);
    }
    if (layer == Layer::kEsdf && !maps.esdf) {
      EsdfOptions o;
      o.resolution_m = params.resolution_m;
      o.dims = GridDims(params);
      o.anchor_m = params.bounds.min_m;
      // A session's ESDF covers the whole mapped volume for planning; space
      // nobody observed counts as free there (thesis §3.3.3, global search).
      o.unknown_as = UnknownAs::kFree;
      ALOFT_ASSIGN_OR_RETURN(EsdfMap m, EsdfMap::Create(o, params.bounds.min_m));
      maps.esdf = std::move(m);
    }
  }
  return maps;
}

Session::Session(std::string id, SessionParams params, SessionMaps maps, std::uint64_t seed, std::string tenant,
                 std::shared_ptr<TenantQueue> tenant_queue, double created_unix_s)
    : id_(std::move(id)),
      tenant_(std::move(tenant)),
      tenant_queue_(std::move(tenant_queue)),
      params_(std::move(params)),
      created_unix_s_(created_unix_s > 0 ? created_unix_s : static_cast<double>(NowUnixNs()) * 1e-9),
      last_used_ns_(NowSteadyNs()),
      last_used_unix_ns_(NowUnixNs()),
      maps_(std::move(maps)),
      rng_(seed) {
  PublishLayerMemory();
}

double Session::last_used_unix_s() const { return static_cast<double>(last_used_unix_ns_.load()) * 1e-9; }

Session::Clock::time_point Session::last_used() const {
  return Clock::time_point(std::chrono::nanoseconds(last_used_ns_.load()));
}

void Session::Touch() {
  last_used_ns_ = NowSteadyNs();
  last_used_unix_ns_ = NowUnixNs();
}

bool Session::busy() const {
  std::lock_guard<std::mutex> lock(mu_);
  return running_ || !pending_.empty();
}

absl::Status Session::Schedule(WorkerPool& pool, std::size_t max_queued,
                               std::function<void(SessionMaps&, Rng&)> task, Clock::time_point start_by,
                               const std::string& kind) {
  std::lock_guard<std::mutex> lock(mu_);
  if (closed_) {
    return absl::NotFoundError(absl::StrFormat(
        "session '%s' was deleted or expired before the request could be queued; create one with CreateSession",
        id_));
  }
  Touch();
  if (pending_.size() >= max_queued) {
    return absl::ResourceExhaustedError(absl::StrFormat(
        "session %s already has %d requests queued; wait for them to finish", id_, pending_.size()));
  }
  const Clock::time_point now = Clock::now();
  const std::chrono::nanoseconds budget =
      start_by == Clock::time_point::max() ? std::chrono::nanoseconds::max()
                                           : std::chrono::duration_cast<std::chrono::nanoseconds>(start_by - now);
  // This strand's work ahead: its queued tasks, and what its running one
  // has left by its estimate.
  double strand_ahead_s = 0.0;
  for (const Pending& p : pending_) strand_ahead_s += p.estimate_s;
  if (task_running_) {
    strand_ahead_s += std::max(0.0, running_estimate_s_ - std::chrono::duration<double>(now - running_since_).count());
  }
  // The tenant's share, reserved first (atomically: its other sessions
  // queue on other strands) and given back if the pool refuses.
  if (tenant_queue_) {
    int queued = tenant_queue_->queued.load();
    do {
      if (queued >= tenant_queue_->max) {
        return absl::ResourceExhaustedError(absl::StrFormat(
            "this tenant's sessions already have %d requests queued (tenants.max_queued_requests); wait for them to "
            "finish",
            queued));
      }
    } while (!tenant_queue_->queued.compare_exchange_weak(queued, queued + 1));
  }
  const double estimate_s = pool.JobEstimate(kind);
  std::chrono::nanoseconds wait{0};
  const WorkerPool::Admission admission = pool.TryReserve(budget, strand_ahead_s, estimate_s, &wait);
  if (admission != WorkerPool::Admission::kReserved && tenant_queue_) --tenant_queue_->queued;
  switch (admission) {
    case WorkerPool::Admission::kReserved: break;
    case WorkerPool::Admission::kFull:
      return absl::ResourceExhaustedError(
          "the server's queue is full (queue_capacity requests wait for a worker); retry with backoff");
    case WorkerPool::Admission::kTooLate:
      return absl::DeadlineExceededError(absl::StrFormat(
          "refused before it queued: the request would wait about %.0f ms for a worker (the work ahead of it), "
          "past its deadline in %.0f ms; retry later or with a longer deadline",
          std::chrono::duration<double, std::milli>(wait).count(),
          std::chrono::duration<double, std::milli>(budget).count()));
  }
  pending_.push_back({std::move(task), kind, estimate_s});
  if (running_) return absl::OkStatus();
  // No job of this session is on the pool: queue one. It holds the session
  // alive even if the session is deleted meanwhile.
  running_ = true;
  pool.Submit([self = shared_from_this(), &pool] { self->RunOne(pool); });
  return absl::OkStatus();
}

void Session::RunOne(WorkerPool& pool) {
  Pending next;
  const Clock::time_point start = Clock::now();
  {
    std::lock_guard<std::mutex> lock(mu_);
    next = std::move(pending_.front());  // running_ implies a pending task
    pending_.pop_front();
    if (tenant_queue_) --tenant_queue_->queued;
    task_running_ = true;
    running_estimate_s_ = next.estimate_s;
    running_since_ = start;
  }
  pool.Release(next.estimate_s);  // the request no longer waits
  std::function<void(SessionMaps&, Rng&)>& task = next.task;
  try {
    task(maps_, rng_);
  } catch (...) {
    // The service's tasks turn exceptions into answers themselves; one that
    // escapes is counted, and the strand goes on, so the session stays usable.
    ++failed_tasks_;
  }
  point_count_ = maps_.raw.size();
  PublishLayerMemory();
  pool.RecordJob(next.kind, std::chrono::duration<double>(Clock::now() - start).count());
  ++requests_served_;
  Touch();
  std::lock_guard<std::mutex> lock(mu_);
  task_running_ = false;
  if (pending_.empty()) {
    running_ = false;
    return;
  }
  // More work: behind the other sessions' jobs, so that workers rotate.
  pool.Submit([self = shared_from_this(), &pool] { self->RunOne(pool); });
}

void Session::PublishLayerMemory() {
  raw_bytes_ = maps_.raw.MemoryBytes();
  point_cloud_bytes_ = maps_.point_map ? maps_.point_map->MemoryBytes() : 0;
  esdf_bytes_ = maps_.esdf ? maps_.esdf->MemoryBytes() : 0;
  if (maps_.occupancy && Clock::now() - occupancy_measured_ >= std::chrono::seconds(1)) {
    occupancy_bytes_ = maps_.occupancy->MemoryBytes();
    occupancy_measured_ = Clock::now();
  }
}

LayerMemory Session::layer_memory() const {
  return {raw_bytes_.load(), point_cloud_bytes_.load(), occupancy_bytes_.load(), esdf_bytes_.load()};
}

void Session::Close() {
  std::lock_guard<std::mutex> lock(mu_);
  closed_ = true;
}

bool Session::CloseIfIdle(Clock::time_point now, Clock::duration ttl) {
  std::lock_guard<std::mutex> lock(mu_);
  if (closed_ || running_ || !pending_.empty() || now - last_used() <= ttl) return false;
  closed_ = true;
  return true;
}

SessionManager::SessionManager(SessionConfig config, std::uint64_t seed, TenantConfig tenants)
    : config_(config), tenants_(tenants), id_rng_(seed) {}

SessionManager::~SessionManager() {
  {
    std::lock_guard<std::mutex> lock(reaper_mu_);
    reaper_stop_ = true;
  }
  reaper_cv_.notify_all();
  if (reaper_.joinable()) reaper_.join();
}

absl::StatusOr<std::shared_ptr<Session>> SessionManager::Create(SessionParams params, const Caller& caller) {
  if (!caller.vehicle.empty() && params.vehicle != caller.vehicle) {
    return absl::PermissionDeniedError(absl::StrFormat(
        "this token acts for vehicle '%s' only: create its sessions with params.vehicle '%s'", caller.vehicle,
        caller.vehicle));
  }
  ALOFT_RETURN_IF_ERROR(ValidateSessionParams(params, config_));
  // Allocated before the lock: a large ESDF takes a moment to zero.
  ALOFT_ASSIGN_OR_RETURN(SessionMaps maps, MakeSessionMaps(params));
  std::lock_guard<std::mutex> lock(mu_);
  if (static_cast<int>(sessions_.size()) >= config_.max_sessions) {
    return absl::ResourceExhaustedError(absl::StrFormat(
        "the server holds its maximum of %d sessions; delete one first", config_.max_sessions));
  }
  const auto owned = std::count_if(sessions_.begin(), sessions_.end(),
                                   [&](const auto& entry) { return entry.second->tenant() == caller.tenant; });
  if (owned >= tenants_.max_sessions) {
    return absl::ResourceExhaustedError(absl::StrFormat(
        "this tenant holds its maximum of %d sessions (tenants.max_sessions); delete one first",
        tenants_.max_sessions));
  }
  std::string id;
  do {
    id = absl::StrFormat("s-%016x", static_cast<std::uint64_t>(id_rng_.engine()()));
  } while (sessions_.count(id) != 0);
  std::shared_ptr<TenantQueue>& queue = tenant_queues_[caller.tenant];
  if (!queue) queue = std::make_shared<TenantQueue>(tenants_.max_queued_requests);
  auto session =
      std::make_shared<Session>(id, std::move(params), std::move(maps), id_rng_.engine()(), caller.tenant, queue);
  sessions_.emplace(id, session);
  return session;
}

absl::Status SessionManager::NotFound(const std::string& id) const {
  return absl::NotFoundError(absl::StrFormat(
      "no session '%s' (it may have expired after %g s idle); create one with CreateSession", id,
      config_.idle_ttl_s));
}

absl::Status SessionManager::Access(const Session& session, const std::string& id, const Caller& caller) const {
  if (session.tenant() != caller.tenant) return NotFound(id);  // exactly as an unknown id
  if (!caller.vehicle.empty() && session.params().vehicle != caller.vehicle) {
    return absl::PermissionDeniedError(absl::StrFormat(
        "this token acts for vehicle '%s' only, and session '%s' is another vehicle's", caller.vehicle, id));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::shared_ptr<Session>> SessionManager::Adopt(std::string id, SessionParams params, std::string tenant,
                                                              double created_unix_s, SessionMaps maps) {
  std::lock_guard<std::mutex> lock(mu_);
  if (sessions_.count(id) != 0) return absl::AlreadyExistsError(absl::StrFormat("session '%s' exists", id));
  std::shared_ptr<TenantQueue>& queue = tenant_queues_[tenant];
  if (!queue) queue = std::make_shared<TenantQueue>(tenants_.max_queued_requests);
  const std::uint64_t raw_points = maps.raw.size();
  auto session = std::make_shared<Session>(id, std::move(params), std::move(maps), id_rng_.engine()(),
                                           std::move(tenant), queue, created_unix_s);
  session->PublishPointCount(raw_points);
  sessions_.emplace(std::move(id), session);
  return session;
}

absl::StatusOr<std::shared_ptr<Session>> SessionManager::Get(const std::string& id, const Caller& caller) const {
  std::lock_guard<std::mutex> lock(mu_);
  const auto it = sessions_.find(id);
  if (it == sessions_.end()) return NotFound(id);
  ALOFT_RETURN_IF_ERROR(Access(*it->second, id, caller));
  return it->second;
}

std::vector<std::shared_ptr<Session>> SessionManager::List() const {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<std::shared_ptr<Session>> out;
  for (const auto& [id, s] : sessions_) out.push_back(s);
  return out;
}

std::vector<std::shared_ptr<Session>> SessionManager::List(const Caller& caller) const {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<std::shared_ptr<Session>> out;
  for (const auto& [id, s] : sessions_) {
    if (Access(*s, id, caller).ok()) out.push_back(s);
  }
  return out;
}

absl::Status SessionManager::CheckPointQuota(const Session& session, std::uint64_t count_after) const {
  if (count_after > static_cast<std::uint64_t>(config_.max_points)) {
    return absl::ResourceExhaustedError(absl::StrFormat(
        "the points would bring the session to %d raw points; the quota is %d (sessions.max_points); the map is "
        "unchanged",
        count_after, config_.max_points));
  }
  std::uint64_t tenant_points = count_after;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& [id, s] : sessions_) {
      if (s.get() != &session && s->tenant() == session.tenant()) tenant_points += s->point_count();
    }
  }
  if (tenant_points > static_cast<std::uint64_t>(tenants_.max_points)) {
    return absl::ResourceExhaustedError(absl::StrFormat(
        "the points would bring this tenant's sessions to %d raw points; its quota is %d (tenants.max_points); the "
        "map is unchanged",
        tenant_points, tenants_.max_points));
  }
  return absl::OkStatus();
}

absl::Status SessionManager::Delete(const std::string& id, const Caller& caller) {
  std::lock_guard<std::mutex> lock(mu_);
  const auto it = sessions_.find(id);
  if (it == sessions_.end()) return absl::NotFoundError(absl::StrFormat("no session '%s' to delete", id));
  // Another tenant's session reads as missing, with Delete's own message.
  if (absl::Status access = Access(*it->second, id, caller); !access.ok()) {
    return access.code() == absl::StatusCode::kNotFound
               ? absl::NotFoundError(absl::StrFormat("no session '%s' to delete", id))
               : access;
  }
  it->second->Close();  // queued tasks keep their shared_ptr and finish; new ones are refused
  sessions_.erase(it);
  return absl::OkStatus();
}

std::vector<std::string> SessionManager::ExpireIdle(Session::Clock::time_point now) {
  const auto ttl = std::chrono::duration_cast<Session::Clock::duration>(
      std::chrono::duration<double>(config_.idle_ttl_s));
  std::vector<std::string> expired;
  std::lock_guard<std::mutex> lock(mu_);
  for (auto it = sessions_.begin(); it != sessions_.end();) {
    // Closed under the session's own lock: a request that found the session
    // before this either queued first (and the session is busy) or is
    // refused by Schedule (NOT_FOUND), never run on a session that is gone.
    if (it->second->CloseIfIdle(now, ttl)) {
      expired.push_back(it->first);
      it = sessions_.erase(it);
    } else {
      ++it;
    }
  }
  return expired;
}

void SessionManager::StartReaper(std::function<void(const std::string&)> on_expired) {
  // Check a few times per TTL, at most once a second.
  const auto period = std::chrono::duration<double>(std::min(1.0, config_.idle_ttl_s / 4));
  reaper_ = std::thread([this, period, on_expired = std::move(on_expired)] {
    std::unique_lock<std::mutex> lock(reaper_mu_);
    while (!reaper_cv_.wait_for(lock, period, [this] { return reaper_stop_; })) {
      lock.unlock();
      for (const auto& id : ExpireIdle(Session::Clock::now())) {
        if (on_expired) on_expired(id);
      }
      lock.lock();
    }
  });
}

}  // namespace aloft::server
