#include "clients/bridge/bridge.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_format.h"
#include "clients/cpp/client.h"
#include "server/convert/convert.h"

namespace aloft::bridge {

namespace {

bool HasLayer(const v1::SessionParams& p, v1::MapLayer layer) {
  return std::find(p.layers().begin(), p.layers().end(), layer) != p.layers().end();
}

std::chrono::duration<double> Seconds(double s) { return std::chrono::duration<double>(s); }

}  // namespace

v1::SessionParams NavigateSession(const std::string& vehicle, const Box& bounds, double resolution_m,
                                  double robot_radius_m, double max_speed_mps, double max_acceleration_mps2,
                                  v1::PlannerKind planner) {
  v1::SessionParams p;
  p.set_vehicle(vehicle);
  convert::ToProto(bounds.min_m, p.mutable_bounds()->mutable_min_m());
  convert::ToProto(bounds.max_m, p.mutable_bounds()->mutable_max_m());
  p.set_resolution_m(resolution_m);
  p.set_robot_radius_m(robot_radius_m);
  p.mutable_limits()->set_max_speed_mps(max_speed_mps);
  p.mutable_limits()->set_max_acceleration_mps2(max_acceleration_mps2);
  if (planner == v1::POINT_CLOUD_RRT) p.add_layers(v1::MAP_LAYER_RAW_POINTS);
  p.add_layers(v1::MAP_LAYER_ESDF);
  return p;
}

absl::Status Validate(const BridgeOptions& o) {
  if (o.server_address.empty()) return absl::InvalidArgumentError("bridge: server_address is empty");
  if (o.planner != v1::GRADIENT && o.planner != v1::POINT_CLOUD_RRT && o.planner != v1::TEACH_REPEAT) {
    return absl::InvalidArgumentError(
        "bridge: planner must be GRADIENT, POINT_CLOUD_RRT or TEACH_REPEAT (Navigate's planners)");
  }
  if (o.planner == v1::TEACH_REPEAT && o.existing_session_id.empty()) {
    return absl::InvalidArgumentError(
        "bridge: a TEACH_REPEAT flight flies a taught session's repeat trajectory: set existing_session_id");
  }
  if (!o.goal_m.allFinite()) return absl::InvalidArgumentError("bridge: goal_m is not finite");
  if (!(o.session.resolution_m() > 0)) return absl::InvalidArgumentError("bridge: session.resolution_m must be > 0");
  if (absl::Status s = Validate(o.filter); !s.ok()) return s;
  if (absl::Status s = Validate(o.trajectory); !s.ok()) return s;
  const double positive[] = {o.call_timeout_s, o.answer_timeout_s, o.reconnect_initial_s, o.reconnect_max_s,
                             o.odometry_period_s};
  for (double v : positive) {
    if (!(v > 0) || !std::isfinite(v)) {
      return absl::InvalidArgumentError(
          "bridge: call_timeout_s, answer_timeout_s, reconnect_initial_s, reconnect_max_s and odometry_period_s "
          "must be positive");
    }
  }
  if (o.reconnect_max_s < o.reconnect_initial_s) {
    return absl::InvalidArgumentError("bridge: reconnect_max_s < reconnect_initial_s");
  }
  if (o.max_in_flight < 1 || o.resend_scans < 0 || o.depth_stride < 1 || o.max_pending_points == 0) {
    return absl::InvalidArgumentError(
        "bridge: max_in_flight >= 1, resend_scans >= 0, depth_stride >= 1, max_pending_points >= 1");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<Bridge>> Bridge::Start(BridgeOptions options, std::shared_ptr<spdlog::logger> log) {
  if (absl::Status s = Validate(options); !s.ok()) return s;
  std::unique_ptr<Bridge> bridge(new Bridge(std::move(options), std::move(log)));
  bridge->link_ = std::thread([b = bridge.get()] { b->Run(); });
  return bridge;
}

Bridge::Bridge(BridgeOptions options, std::shared_ptr<spdlog::logger> log)
    : options_(std::move(options)),
      log_(std::move(log)),
      session_params_(options_.session),
      trajectory_(options_.trajectory),
      rng_(options_.seed) {
  if (options_.inflate_radius_for_filter && HasLayer(session_params_, v1::MAP_LAYER_RAW_POINTS)) {
    const double margin = std::sqrt(3.0) * options_.filter.leaf_m;
    session_params_.set_robot_radius_m(session_params_.robot_radius_m() + margin);
    log_->info("bridge: robot radius {:.3f} m + {:.3f} m for the voxel filter (raw points are kept)",
               options_.session.robot_radius_m(), margin);
  }
}

Bridge::~Bridge() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  cv_.notify_all();
  if (link_.joinable()) link_.join();
}

void Bridge::Advance(double stamp_s) {
  clock_s_ = std::max(clock_s_, stamp_s);
  if (!stats_.connected && clock_s_ >= retry_at_s_) cv_.notify_all();  // a retry is due
}

void Bridge::OnOdometry(const State& measured, double yaw_rad, double stamp_s) {
  std::lock_guard<std::mutex> lock(mutex_);
  Advance(stamp_s);
  measured_ = measured;
  measured_yaw_rad_ = yaw_rad;
  have_odometry_ = true;
}

absl::Status Bridge::OnScan(const std::vector<Point3f>& cloud_sensor, const Eigen::Isometry3d& world_from_sensor,
                            double stamp_s) {
  absl::StatusOr<FilteredScan> filtered = FilterScan(cloud_sensor, world_from_sensor, options_.filter);
  if (!filtered.ok()) return filtered.status();
  std::lock_guard<std::mutex> lock(mutex_);
  Advance(stamp_s);
  ++stats_.scans;
  stats_.points_in += filtered->input_points;
  stats_.points_sent += filtered->points_world.size();
  Scan scan{std::move(filtered->points_world), filtered->sensor_origin_m, stamp_s,
            Eigen::Quaterniond(world_from_sensor.rotation())};
  const bool new_view = recent_.empty() ||
                        (recent_.back().origin_m - scan.origin_m).norm() > options_.resend_min_move_m ||
                        recent_.back().orientation.angularDistance(scan.orientation) > options_.resend_min_turn_rad;
  if (new_view && options_.resend_scans > 0) {
    recent_.push_back(scan);
    while (recent_.size() > static_cast<std::size_t>(options_.resend_scans)) recent_.pop_front();
  }
  QueueScanLocked(std::move(scan));
  cv_.notify_all();
  return absl::OkStatus();
}

absl::Status Bridge::OnDepth(const DepthImage& image, const PinholeIntrinsics& intrinsics,
                             const Eigen::Isometry3d& world_from_optical, double stamp_s) {
  absl::StatusOr<std::vector<Point3f>> points = DepthToPoints(image, intrinsics, options_.depth_stride);
  if (!points.ok()) return points.status();
  return OnScan(*points, world_from_optical, stamp_s);
}

void Bridge::QueueScanLocked(Scan scan) {
  if (!pending_) {
    pending_ = std::move(scan);
  } else {
    // One request carries what arrived while it waited; the newest origin
    // stands for all of it.
    pending_->points_world.insert(pending_->points_world.end(), scan.points_world.begin(), scan.points_world.end());
    pending_->origin_m = scan.origin_m;
    pending_->stamp_s = scan.stamp_s;
  }
  if (pending_->points_world.size() > options_.max_pending_points) {
    const std::size_t drop = pending_->points_world.size() - options_.max_pending_points;
    pending_->points_world.erase(pending_->points_world.begin(),
                                 pending_->points_world.begin() + static_cast<std::ptrdiff_t>(drop));
    stats_.points_dropped += drop;
  }
}

Setpoint Bridge::Tick(double now_s) {
  std::lock_guard<std::mutex> lock(mutex_);
  Advance(now_s);
  if (!pending_ && in_flight_.empty() && clock_s_ - last_request_clock_s_ >= options_.odometry_period_s) {
    pending_ = Scan{};  // odometry only
    cv_.notify_all();
  }
  return trajectory_.Sample(now_s, measured_.position_m, measured_yaw_rad_);
}

bool Bridge::Flush(std::chrono::duration<double> timeout) {
  std::unique_lock<std::mutex> lock(mutex_);
  return cv_.wait_for(lock, timeout, [&] {
    // Before the first connection a frame waits for it; once the link has
    // been up, a link that is down does not hold the vehicle back.
    // While down, a frame waits only for a reconnection attempt that is due.
    const bool down = !stats_.connected && ever_connected_ && clock_s_ < retry_at_s_;
    // Nothing goes up before the first odometry.
    return stopping_ || down || (stats_.connected && (!pending_ || !have_odometry_) && in_flight_.empty());
  });
}

BridgeStats Bridge::Stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

FlightState Bridge::flight_state() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return trajectory_.state();
}

void Bridge::Run() {
  client::ClientOptions client_options;
  client_options.timeout = Seconds(options_.call_timeout_s);
  client_options.token = options_.token;
  client_options.tls = {options_.ca_file, options_.cert_file, options_.key_file, ""};
  absl::StatusOr<client::Client> connected = client::Client::ConnectSecure(options_.server_address, client_options);
  if (!connected.ok()) {
    log_->error("bridge: cannot connect to {}: {}", options_.server_address, std::string(connected.status().message()));
    return;
  }
  client::Client& client = *connected;
  double backoff_s = options_.reconnect_initial_s;
  int failures = 0;
  while (true) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (stopping_) return;
    }
    absl::Status status = EnsureSession(client);
    if (status.ok()) status = RunStream(client);
    std::unique_lock<std::mutex> lock(mutex_);
    if (stopping_) return;
    const bool was_connected = stats_.connected;
    LinkDownLocked();
    if (status.code() == absl::StatusCode::kNotFound) {
      if (options_.existing_session_id.empty()) {
        log_->warn("bridge: the server does not know session {} ({}); re-creating it", stats_.session_id,
                   std::string(status.message()));
      } else if (!recreate_) {
        log_->error("bridge: the server does not know session {} ({}); it is not re-created (what was taught "
                    "there is gone): holding; teach the path again",
                    stats_.session_id, std::string(status.message()));
      }
      recreate_ = true;
    } else if (was_connected || failures % 20 == 0) {
      // The first failure of an outage, then one line in twenty.
      log_->warn("bridge: link down ({} attempts so far): {} {}", failures + 1, absl::StatusCodeToString(status.code()),
                 std::string(status.message()));
    }
    failures = was_connected ? 1 : failures + 1;
    if (was_connected) backoff_s = options_.reconnect_initial_s;
    // Exponential backoff with jitter in [0.5, 1) of the step.
    // The wait is on the vehicle's clock, so that a lockstep flight retries
    // at the same sim time whatever the wall clock does; a vehicle clock
    // that stops (no odometry) falls back on the wall clock, much later.
    const double wait_s = backoff_s * rng_.Uniform(0.5, 1.0);
    backoff_s = std::min(options_.reconnect_max_s, 2.0 * backoff_s);
    retry_at_s_ = clock_s_ + wait_s;
    cv_.notify_all();
    cv_.wait_for(lock, Seconds(20.0 * options_.reconnect_max_s),
                 [&] { return stopping_ || clock_s_ >= retry_at_s_; });
    ++stats_.reconnects;
  }
}

absl::Status Bridge::EnsureSession(client::Client& client) {
  bool need;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    need = stats_.session_id.empty() || recreate_;
  }
  if (!need) return absl::OkStatus();
  if (!options_.existing_session_id.empty()) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (recreate_) {
      return absl::FailedPreconditionError(absl::StrFormat(
          "session %s is gone from the server and with it what was taught; teach the path again",
          options_.existing_session_id));
    }
    stats_.session_id = options_.existing_session_id;
    // A session taught elsewhere routes by this vehicle's name, as the one
    // who created it did (the C++ client's default).
    client.SetRoute(options_.existing_session_id, session_params_.vehicle());
    return absl::OkStatus();
  }
  absl::StatusOr<v1::SessionInfo> info = client.CreateSession(session_params_);
  if (!info.ok()) return info.status();
  std::deque<Scan> resend;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.session_id = info->session_id();
    ++stats_.sessions_created;
    if (recreate_) resend = recent_;
    recreate_ = false;
  }
  log_->info("bridge: session {} created; re-uploading {} recent scans", info->session_id(), resend.size());
  for (const Scan& scan : resend) {
    client::UploadOptions upload;
    upload.sensor_origin_m = scan.origin_m;
    absl::StatusOr<v1::UploadPointCloudResponse> up = client.UploadPoints(info->session_id(), scan.points_world, upload);
    if (!up.ok()) {
      std::lock_guard<std::mutex> lock(mutex_);
      recreate_ = up.status().code() == absl::StatusCode::kNotFound;
      return up.status();
    }
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.scans_resent;
  }
  return absl::OkStatus();
}

v1::NavigateRequest Bridge::NextRequestLocked(bool first) {
  v1::NavigateRequest req;
  if (first) req.set_session_id(stats_.session_id);
  convert::ToProto(options_.goal_m, req.mutable_goal_m());
  req.set_planner(options_.planner);
  const auto [stamp, state] = trajectory_.PlanningState(clock_s_, measured_);
  // Stamp 0 would mean "the server's clock": vehicle time starts above it.
  req.set_stamp_s(std::max(stamp, 1e-6));
  convert::ToProto(state, req.mutable_odometry());
  InFlight f;
  f.sent = std::chrono::steady_clock::now();
  f.scan = std::move(*pending_);
  pending_.reset();
  f.has_scan = !f.scan.points_world.empty();
  if (f.has_scan) {
    v1::PointCloudChunk* chunk = req.mutable_scan();
    convert::ToProto(f.scan.origin_m, chunk->mutable_header()->mutable_sensor_origin_m());
    chunk->set_xyz_f32(client::PackXyzF32(f.scan.points_world.data(), f.scan.points_world.size()));
  }
  in_flight_.push_back(std::move(f));
  last_request_clock_s_ = clock_s_;
  ++stats_.requests;
  return req;
}

void Bridge::DeliverLocked(const v1::NavigateResponse& resp) {
  const InFlight sent = std::move(in_flight_.front());
  in_flight_.pop_front();
  ++stats_.answers;
  if (resp.has_envelope()) {
    ++stats_.plans;
    stats_.plan_latency_s.push_back(
        std::chrono::duration<double>(std::chrono::steady_clock::now() - sent.sent).count());
  }
  const bool success = resp.has_envelope() && resp.envelope().outcome() == v1::SUCCESS;
  if (resp.has_trajectory()) {
    absl::StatusOr<PiecewisePolynomial> traj = client::ToTrajectory(resp.trajectory());
    const bool passed = success && resp.envelope().verification().passed();
    absl::Status offered = traj.ok() ? trajectory_.Offer(*std::move(traj), resp.trajectory_start_s(), passed, clock_s_)
                                     : traj.status();
    if (offered.ok()) {
      ++stats_.trajectories_flown;
      log_->debug("bridge: flying a {:.2f} s trajectory ({}) to ({:.2f}, {:.2f}, {:.2f}) from t = {:.2f} s",
                  resp.envelope().verification().duration_s(), v1::HorizonDecision_Name(resp.decision()),
                  resp.local_target_m().x(), resp.local_target_m().y(), resp.local_target_m().z(),
                  resp.trajectory_start_s());
      // What the verifier certified for what is flown.
      const v1::VerificationReport& report = resp.envelope().verification();
      if (report.clearance_checked()) {
        stats_.verified_min_clearance_m = std::min(stats_.verified_min_clearance_m, report.min_clearance_m());
      } else {
        ++stats_.flown_without_clearance_check;
      }
      stats_.verified_max_speed_mps = std::max(stats_.verified_max_speed_mps, report.max_speed_mps());
      stats_.verified_max_acceleration_mps2 =
          std::max(stats_.verified_max_acceleration_mps2, report.max_acceleration_mps2());
    } else {
      ++stats_.trajectories_refused;
      log_->warn("bridge: trajectory refused: {}", std::string(offered.message()));
    }
  } else if (resp.decision() == v1::KEEP || resp.decision() == v1::GOAL_REACHED) {
    // Only an answer that vouches for the current trajectory against the
    // latest map endorses it: a failed plan does not (the trajectory server
    // brakes to HOLD if none follows).
    trajectory_.Endorse(clock_s_);
  } else if (resp.has_envelope()) {
    log_->warn("bridge: plan failed ({}): {}", v1::HorizonDecision_Name(resp.decision()), resp.envelope().reason());
  }
  if (resp.decision() == v1::COLLISION && !success) {
    // Known to collide, nothing to fly instead: brake along it now.
    if (trajectory_.state() == FlightState::kFollowing) log_->warn("bridge: HOLD: {}", resp.reason());
    trajectory_.CollisionAhead(clock_s_);
  }
  if (resp.decision() == v1::GOAL_REACHED && !stats_.goal_reached) {
    stats_.goal_reached = true;
    log_->info("bridge: goal reached");
  }
}

void Bridge::LinkDownLocked() {
  stats_.connected = false;
  trajectory_.LinkLost(clock_s_);
  // Unanswered scans were not committed (or may not have been): queue them
  // again, oldest first, ahead of what waited.
  const bool waiting = pending_.has_value();
  Scan newer;
  if (waiting) newer = std::move(*pending_);
  pending_.reset();
  for (InFlight& f : in_flight_) {
    if (f.has_scan) QueueScanLocked(std::move(f.scan));
  }
  in_flight_.clear();
  if (waiting) QueueScanLocked(std::move(newer));
  cv_.notify_all();
}

absl::Status Bridge::RunStream(client::Client& client) {
  grpc::ClientContext ctx;
  std::string session_id;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    session_id = stats_.session_id;
  }
  // The stream lives as long as the flight: no deadline, only the route.
  client.Authorize(&ctx, session_id);
  auto stream = client.stub().Navigate(&ctx);
  bool reader_done = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.connected = true;
    ever_connected_ = true;
  }
  cv_.notify_all();
  log_->info("bridge: Navigate stream open to {}", options_.server_address);
  std::thread reader([&] {
    v1::NavigateResponse resp;
    while (stream->Read(&resp)) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!in_flight_.empty()) DeliverLocked(resp);
      cv_.notify_all();
    }
    std::lock_guard<std::mutex> lock(mutex_);
    reader_done = true;
    cv_.notify_all();
  });
  bool first = true;
  std::string why;
  while (true) {
    std::unique_lock<std::mutex> lock(mutex_);
    const auto answer_overdue = [&] {
      return !in_flight_.empty() &&
             std::chrono::steady_clock::now() - in_flight_.front().sent > Seconds(options_.answer_timeout_s);
    };
    cv_.wait_for(lock, Seconds(0.05), [&] {
      return stopping_ || reader_done || answer_overdue() ||
             (pending_ && have_odometry_ && in_flight_.size() < static_cast<std::size_t>(options_.max_in_flight));
    });
    if (stopping_ || reader_done) break;
    if (answer_overdue()) {
      why = absl::StrFormat("no answer within %.2f s", options_.answer_timeout_s);
      log_->warn("bridge: {}; cancelling the stream", why);
      break;
    }
    if (!pending_ || !have_odometry_ || in_flight_.size() >= static_cast<std::size_t>(options_.max_in_flight)) {
      continue;
    }
    const v1::NavigateRequest req = NextRequestLocked(first);
    first = false;
    lock.unlock();
    if (!stream->Write(req)) break;
  }
  {
    // A stream the server ended keeps its status for Finish; one this
    // side gives up on is cancelled.
    std::lock_guard<std::mutex> lock(mutex_);
    if (!reader_done) ctx.TryCancel();
  }
  reader.join();
  const grpc::Status finished = stream->Finish();
  if (!why.empty()) return absl::DeadlineExceededError(why);
  return finished.ok() ? absl::UnavailableError("the stream ended") : client::FromGrpc(finished);
}

}  // namespace aloft::bridge
