// The navigate scenario: vehicles on Navigate streams (thesis §3.3.3's
// receding horizon, served by aloftd), each sending its odometry and a scan
// at a fixed rate and reading one answer per message.
#include <cmath>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <optional>
#include <thread>
#include <unordered_map>

#include "absl/strings/str_format.h"
#include "clients/cpp/client.h"
#include "load_tests/runner.h"
#include "server/convert/convert.h"

namespace aloft::load {

using convert::ToProto;

namespace {

// The forest's points bucketed on a grid of the scan range, so that a scan
// reads 27 cells instead of the whole cloud.
class PointGrid {
 public:
  PointGrid(const std::vector<Point3f>& points, double cell_m) : cell_m_(cell_m) {
    for (const Point3f& p : points) cells_[Key(p.x(), p.y(), p.z())].push_back(p);
  }
  // At most `limit` points within range_m of `center` (every k-th one of
  // those in range, k chosen so they fit).
  std::vector<Point3f> Scan(const Vec3& center, double range_m, std::size_t limit) const {
    std::vector<Point3f> in_range;
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = cells_.find(Key(center.x() + dx * cell_m_, center.y() + dy * cell_m_, center.z() + dz * cell_m_));
          if (it == cells_.end()) continue;
          for (const Point3f& p : it->second) {
            if ((p.cast<double>() - center).norm() <= range_m) in_range.push_back(p);
          }
        }
      }
    }
    if (in_range.size() <= limit) return in_range;
    std::vector<Point3f> out;
    const double step = static_cast<double>(in_range.size()) / static_cast<double>(limit);
    for (std::size_t i = 0; i < limit; ++i) out.push_back(in_range[static_cast<std::size_t>(static_cast<double>(i) * step)]);
    return out;
  }

 private:
  std::int64_t Key(double x, double y, double z) const {
    const auto c = [this](double v) { return static_cast<std::int64_t>(std::floor(v / cell_m_)) & 0x1fffff; };
    return (c(x) << 42) | (c(y) << 21) | c(z);
  }
  double cell_m_;
  std::unordered_map<std::int64_t, std::vector<Point3f>> cells_;
};

struct StreamRecord {
  std::mutex mu;
  RpcStats stats;
};

// One vehicle's stream. It flies the last trajectory it was sent exactly
// (a perfect tracker), and turns round at each end of its route, so the
// stream plans for as long as the run lasts.
class Vehicle final : public grpc::ClientBidiReactor<v1::NavigateRequest, v1::NavigateResponse> {
 public:
  Vehicle(const Scenario& s, std::string session_id, const PointGrid* grid, StreamRecord* record,
          Clock::time_point measured)
      : s_(s), session_id_(std::move(session_id)), grid_(grid), record_(record), measured_(measured) {
    const std::vector<Vec3> route = Route(s);
    a_ = route.front();
    b_ = route.back();
    goal_ = b_;
    position_ = a_;
  }
  void Start(v1::Planner::Stub& stub, Clock::time_point t0, const std::string& route) {
    t0_ = t0;
    if (!route.empty()) ctx_.AddMetadata(client::kRouteHeader, route);
    stub.async()->Navigate(&ctx_, this);
    StartRead(&response_);
    StartCall();
  }
  // Queues this step's message (scheduled now): written at once unless a
  // write is still out, then after it.
  void Send(Clock::time_point scheduled) {
    std::lock_guard<std::mutex> lock(mu_);
    if (closing_ || done_) return;
    const double stamp_s = std::chrono::duration<double>(scheduled - t0_).count();
    v1::NavigateRequest r;
    if (!sent_any_) r.set_session_id(session_id_);
    sent_any_ = true;
    State state;
    state.position_m = position_;
    if (trajectory_) {
      const double t = std::clamp(stamp_s - trajectory_start_s_, 0.0, trajectory_->Duration());
      state.position_m = trajectory_->Evaluate(t);
      state.velocity_mps = trajectory_->Evaluate(t, 1);
      state.acceleration_mps2 = trajectory_->Evaluate(t, 2);
      position_ = state.position_m;
    }
    if ((position_ - goal_).norm() < 0.5) goal_ = (goal_ - a_).norm() < 1e-9 ? b_ : a_;
    ToProto(state, r.mutable_odometry());
    ToProto(goal_, r.mutable_goal_m());
    r.set_stamp_s(stamp_s);
    const std::vector<Point3f> scan =
        grid_->Scan(position_, s_.navigate.scan_range_m, static_cast<std::size_t>(s_.navigate.scan_points));
    client::UploadOptions scan_options;
    scan_options.sensor_origin_m = position_;
    scan_options.sequence = ++sequence_;
    std::vector<v1::PointCloudChunk> chunk = client::UploadChunks("", scan, scan_options, scan.size() * 12 + 12);
    chunk[0].mutable_header()->clear_session_id();
    *r.mutable_scan() = std::move(chunk[0]);
    pending_.push_back({scheduled, scheduled >= measured_});
    queue_.push_back(std::move(r));
    if (!writing_) WriteNext();
  }
  void Close() {
    std::lock_guard<std::mutex> lock(mu_);
    closing_ = true;
    if (!writing_ && !done_) StartWritesDone();
  }
  void OnWriteDone(bool ok) override {
    std::lock_guard<std::mutex> lock(mu_);
    writing_ = false;
    if (!ok) return;  // the stream ended: OnDone says how
    if (!queue_.empty()) {
      WriteNext();
    } else if (closing_) {
      StartWritesDone();
    }
  }
  void OnReadDone(bool ok) override {
    if (!ok) return;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (!pending_.empty()) {
        const auto [scheduled, counted] = pending_.front();
        pending_.pop_front();
        if (counted) {
          CallResult r{"Navigate", grpc::StatusCode::OK, v1::HorizonDecision_Name(response_.decision()),
                       std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - scheduled).count(),
                       response_.has_envelope() ? ServerTimeNs(response_.envelope()) : -1, true};
          std::lock_guard<std::mutex> record_lock(record_->mu);
          record_->stats.Add(r);
        }
      }
      if (response_.has_trajectory() && response_.trajectory().pieces_size() > 0) {
        absl::StatusOr<PiecewisePolynomial> t = client::ToTrajectory(response_.trajectory());
        if (t.ok()) {
          trajectory_ = *std::move(t);
          trajectory_start_s_ = response_.trajectory_start_s();
        }
      }
    }
    StartRead(&response_);
  }
  void OnDone(const grpc::Status& status) override {
    std::lock_guard<std::mutex> lock(mu_);
    status_ = status;
    done_ = true;
    cv_.notify_all();
  }
  // Waits for the stream's end; its status, or DEADLINE_EXCEEDED after `limit`.
  grpc::Status Wait(std::chrono::duration<double> limit) {
    std::unique_lock<std::mutex> lock(mu_);
    if (!cv_.wait_for(lock, limit, [this] { return done_; })) {
      ctx_.TryCancel();
      cv_.wait(lock, [this] { return done_; });
      return grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, "the stream did not end");
    }
    return status_;
  }
  bool ended_early() {
    std::lock_guard<std::mutex> lock(mu_);
    return done_ && !closing_;
  }

 private:
  void WriteNext() {  // under mu_
    writing_ = true;
    current_ = std::move(queue_.front());
    queue_.pop_front();
    StartWrite(&current_);
  }

  const Scenario& s_;
  const std::string session_id_;
  const PointGrid* grid_;
  StreamRecord* record_;
  const Clock::time_point measured_;
  Clock::time_point t0_;
  grpc::ClientContext ctx_;
  std::mutex mu_;
  std::condition_variable cv_;
  v1::NavigateResponse response_;
  v1::NavigateRequest current_;
  std::deque<v1::NavigateRequest> queue_;
  std::deque<std::pair<Clock::time_point, bool>> pending_;
  bool writing_ = false, closing_ = false, done_ = false, sent_any_ = false;
  grpc::Status status_;
  Vec3 a_, b_, goal_, position_;
  std::uint64_t sequence_ = 0;
  std::optional<PiecewisePolynomial> trajectory_;
  double trajectory_start_s_ = 0.0;
};

}  // namespace

absl::StatusOr<RunResult> RunStreams(const Scenario& s, const std::string& address, const RunOptions& options) {
  const std::vector<std::shared_ptr<grpc::Channel>> channels = MakeChannels(address, s.load.channels);
  std::vector<std::unique_ptr<v1::Planner::Stub>> stubs;
  for (const auto& c : channels) stubs.push_back(v1::Planner::NewStub(c));
  client::Client client(channels[0]);
  std::vector<std::string> sessions;
  std::vector<PointGrid> grids;
  const auto cleanup = [&] {
    for (const std::string& id : sessions) (void)client.DeleteSession(id);
  };
  for (int i = 0; i < s.navigate.vehicles; ++i) {
    absl::StatusOr<v1::SessionInfo> info = client.CreateSession(SessionParamsOf(s, absl::StrFormat("load-nav-%d", i)));
    if (!info.ok()) {
      cleanup();
      return absl::Status(info.status().code(), "CreateSession: " + std::string(info.status().message()));
    }
    sessions.push_back(info->session_id());
    grids.emplace_back(SessionForest(s, static_cast<std::size_t>(i)).cloud, s.navigate.scan_range_m);
  }
  StreamRecord record;
  const Clock::time_point t0 = Clock::now();
  const auto seconds = [](double v) {
    return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(v));
  };
  const Clock::time_point measured = t0 + seconds(options.warmup_s);
  const Clock::time_point end = measured + seconds(options.duration_s);
  std::vector<std::unique_ptr<Vehicle>> vehicles;
  for (int i = 0; i < s.navigate.vehicles; ++i) {
    vehicles.push_back(std::make_unique<Vehicle>(s, sessions[static_cast<std::size_t>(i)],
                                                 &grids[static_cast<std::size_t>(i)], &record, measured));
    vehicles.back()->Start(*stubs[static_cast<std::size_t>(i) % stubs.size()], t0,
                           client.RouteKey(sessions[static_cast<std::size_t>(i)]));
  }
  // Every vehicle's messages at rate_hz, the vehicles' phases spread over a period.
  const double period_s = 1.0 / s.navigate.rate_hz;
  const std::size_t n = vehicles.size();
  ProcessSampler sampler(options.server_pid);
  bool sampling = false;
  std::int64_t max_lag_ns = 0;
  std::uint64_t sent = 0;
  for (std::uint64_t k = 0;; ++k) {
    const Clock::time_point tick = t0 + seconds(static_cast<double>(k / n) * period_s +
                                                 static_cast<double>(k % n) * period_s / static_cast<double>(n));
    if (tick >= end) break;
    std::this_thread::sleep_until(tick);
    if (!sampling && tick >= measured) {
      sampler.Start();
      sampling = true;
    }
    if (tick >= measured) {
      max_lag_ns = std::max<std::int64_t>(max_lag_ns, std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - tick).count());
      ++sent;
    }
    vehicles[k % n]->Send(tick);
  }
  std::this_thread::sleep_until(end);
  RunResult r;
  r.server = sampler.Stop();
  for (auto& v : vehicles) r.streams_dropped += v->ended_early() ? 1 : 0;
  for (auto& v : vehicles) v->Close();
  for (auto& v : vehicles) {
    const grpc::Status status = v->Wait(std::chrono::duration<double>(s.load.deadline_s + 10.0));
    ++r.stream_ends[absl::StatusCodeToString(static_cast<absl::StatusCode>(status.error_code()))];
  }
  cleanup();
  r.scenario = s.name;
  r.mode = "streams";
  r.offered_per_s = s.navigate.rate_hz * static_cast<double>(n);
  r.window_s = options.duration_s;
  r.max_send_lag_ns = max_lag_ns;
  r.sent = sent;
  r.streams = static_cast<int>(n);
  const auto ok_ends = r.stream_ends.find("OK");
  r.streams_dropped = std::max(r.streams_dropped, r.streams - static_cast<int>(ok_ends == r.stream_ends.end() ? 0 : ok_ends->second));
  r.total = record.stats;
  r.rpcs["Navigate"] = record.stats;
  return r;
}

}  // namespace aloft::load
