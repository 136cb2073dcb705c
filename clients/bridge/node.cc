#include "clients/bridge/node.h"

#include <chrono>
#include <cmath>
#include <optional>

namespace aloft::bridge {

absl::Status Validate(const BridgeNodeOptions& o) {
  if (!(o.setpoint_rate_hz >= 2.0) || !std::isfinite(o.setpoint_rate_hz)) {
    return absl::InvalidArgumentError("bridge: setpoint_rate_hz must be at least 2 (PX4 leaves offboard below it)");
  }
  if (!(o.heartbeat_period_s > 0) || !(o.flush_timeout_s > 0) || !(o.offboard_after_s >= 0) ||
      !(o.offboard_retry_s > 0)) {
    return absl::InvalidArgumentError(
        "bridge: heartbeat_period_s, flush_timeout_s and offboard_retry_s must be positive, offboard_after_s >= 0");
  }
  if (absl::StatusOr<UdpPeer> p = ParsePeer(o.sensor_bind, /*allow_any_port=*/true); !p.ok()) return p.status();
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<BridgeNode>> BridgeNode::Start(BridgeOptions bridge, BridgeNodeOptions node,
                                                              std::shared_ptr<spdlog::logger> log) {
  if (absl::Status s = Validate(node); !s.ok()) return s;
  absl::StatusOr<AutopilotLink> link = AutopilotLink::Open(node.autopilot);
  if (!link.ok()) return link.status();
  const UdpPeer sensor_bind = *ParsePeer(node.sensor_bind, /*allow_any_port=*/true);
  absl::StatusOr<UdpSocket> sensors = UdpSocket::Bind(sensor_bind.host, sensor_bind.port);
  if (!sensors.ok()) return sensors.status();
  absl::StatusOr<std::unique_ptr<Bridge>> b = Bridge::Start(std::move(bridge), log);
  if (!b.ok()) return b.status();
  return std::unique_ptr<BridgeNode>(
      new BridgeNode(std::move(node), *std::move(b), *std::move(link), *std::move(sensors), std::move(log)));
}

BridgeNodeStats BridgeNode::Stats() const {
  std::lock_guard<std::mutex> lock(stats_mutex_);
  BridgeNodeStats s = stats_;
  s.sensor_datagrams_malformed = assembler_.malformed();
  return s;
}

void BridgeNode::HandleSensors() {
  UdpPeer from;
  while (auto datagram = sensors_.Receive(std::chrono::duration<double>(0), &from)) {
    std::optional<SensorFrame> frame = assembler_.Push(*datagram);
    if (!frame) continue;
    {
      std::lock_guard<std::mutex> lock(stats_mutex_);
      ++stats_.frames_received;
    }
    absl::Status s;
    if (frame->kind == SensorFrame::Kind::kDepthMillimetres) {
      const DepthImage image =
          DepthImage::FromMillimetres(frame->intrinsics.width_px, frame->intrinsics.height_px, frame->depth_mm.data());
      s = frame->depth_mm.size() == static_cast<std::size_t>(frame->intrinsics.width_px) *
                                        static_cast<std::size_t>(std::max(0, frame->intrinsics.height_px))
              ? bridge_->OnDepth(image, frame->intrinsics, frame->world_from_sensor, frame->stamp_s)
              : absl::InvalidArgumentError("depth frame size does not match its intrinsics");
    } else {
      s = bridge_->OnScan(frame->points, frame->world_from_sensor, frame->stamp_s);
    }
    if (!s.ok()) log_->warn("bridge: sensor frame {} refused: {}", frame->frame, std::string(s.message()));
    if (options_.lockstep) {
      if (!bridge_->Flush(std::chrono::duration<double>(options_.flush_timeout_s))) {
        log_->warn("bridge: frame {} waited {:.1f} s for the server", frame->frame, options_.flush_timeout_s);
      }
      (void)sensors_.SendTo(from, EncodeSensorAck(frame->frame));
    }
  }
}

void BridgeNode::Send(const Setpoint& setpoint) {
  if (absl::Status s = link_.SendSetpoint(setpoint); !s.ok()) {
    log_->warn("bridge: setpoint not sent: {}", std::string(s.message()));
    return;
  }
  std::lock_guard<std::mutex> lock(stats_mutex_);
  ++stats_.setpoints_sent;
}

void BridgeNode::ManageMode(double vehicle_s) {
  if (vehicle_s - last_heartbeat_s_ >= options_.heartbeat_period_s) {
    (void)link_.SendHeartbeat();
    last_heartbeat_s_ = vehicle_s;
  }
  bool offboard;
  {
    std::lock_guard<std::mutex> lock(stats_mutex_);
    offboard = stats_.offboard;
  }
  if (streaming_since_s_ < 0) streaming_since_s_ = vehicle_s;
  // PX4 takes offboard mode only while setpoints stream; ask once they
  // have for a while, and again if it drops out.
  if (!offboard && vehicle_s - streaming_since_s_ >= options_.offboard_after_s &&
      vehicle_s - last_mode_request_s_ >= options_.offboard_retry_s) {
    (void)link_.SendCommand(kCmdComponentArmDisarm, {1, 0, 0, 0, 0, 0, 0});
    (void)link_.SendCommand(kCmdDoSetMode, {static_cast<float>(kModeFlagCustomModeEnabled),
                                            static_cast<float>(kPx4MainModeOffboard), 0, 0, 0, 0, 0});
    last_mode_request_s_ = vehicle_s;
    std::lock_guard<std::mutex> lock(stats_mutex_);
    ++stats_.mode_requests;
  }
}

void BridgeNode::Run(const std::function<bool()>& stop) {
  using Clock = std::chrono::steady_clock;
  const auto period = std::chrono::duration<double>(1.0 / options_.setpoint_rate_hz);
  auto next_tick = Clock::now();
  std::optional<double> odometry_s;
  Clock::time_point odometry_wall = Clock::now();
  (void)link_.SendHeartbeat();  // the autopilot learns where the bridge is
  Clock::time_point last_hello = Clock::now();
  while (!stop()) {
    if (!odometry_s && Clock::now() - last_hello > std::chrono::milliseconds(200)) {
      // Until the autopilot answers, say hello on the wall clock (an
      // autopilot started after the bridge missed the first one).
      (void)link_.SendHeartbeat();
      last_hello = Clock::now();
    }
    HandleSensors();
    const auto timeout = options_.lockstep ? std::chrono::duration<double>(0.002)
                                           : std::max(std::chrono::duration<double>(0),
                                                      std::chrono::duration<double>(next_tick - Clock::now()));
    const AutopilotLink::Events events = link_.Poll(std::min(timeout, std::chrono::duration<double>(0.005)));
    if (events.heartbeat) {
      const bool offboard = (events.heartbeat->base_mode & kModeFlagCustomModeEnabled) != 0 &&
                            Px4MainMode(events.heartbeat->custom_mode) == kPx4MainModeOffboard;
      std::lock_guard<std::mutex> lock(stats_mutex_);
      if (offboard != stats_.offboard) log_->info("bridge: autopilot {} offboard mode", offboard ? "in" : "out of");
      stats_.offboard = offboard;
    }
    for (const VehicleOdometry& o : events.odometry) {
      bridge_->OnOdometry(o.state, o.yaw_rad, o.stamp_s);
      odometry_s = o.stamp_s;
      odometry_wall = Clock::now();
      {
        std::lock_guard<std::mutex> lock(stats_mutex_);
        ++stats_.odometry_received;
      }
      if (options_.lockstep) {
        HandleSensors();  // a frame stamped before this odometry is handled first
        // Whatever went up (a first request waiting for odometry, say) is
        // answered before sim time moves on.
        (void)bridge_->Flush(std::chrono::duration<double>(options_.flush_timeout_s));
        // Commands before the setpoint: the simulator reads up to the
        // setpoint that answers its odometry, so they land in this step.
        ManageMode(o.stamp_s);
        Send(bridge_->Tick(o.stamp_s));
      }
    }
    if (!options_.lockstep && Clock::now() >= next_tick) {
      next_tick += std::chrono::duration_cast<Clock::duration>(period);
      if (Clock::now() > next_tick) next_tick = Clock::now();  // fell behind: no burst
      if (odometry_s) {
        const double vehicle_s = *odometry_s + std::chrono::duration<double>(Clock::now() - odometry_wall).count();
        Send(bridge_->Tick(vehicle_s));
        ManageMode(vehicle_s);
      }
    }
    std::lock_guard<std::mutex> lock(stats_mutex_);
    stats_.mavlink_bytes_skipped = link_.parser().bytes_skipped();
  }
}

}  // namespace aloft::bridge
