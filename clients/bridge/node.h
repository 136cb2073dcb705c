// aloft-bridge's main loop: the autopilot link (MAVLink over UDP), the
// simulator's sensor stream, and the Bridge between them and aloftd.
//
// Real-time mode: setpoints go out at setpoint_rate_hz of wall time, on
// the vehicle clock extrapolated from the latest odometry, whatever the
// server link does (it runs on the bridge's own thread), so the autopilot
// never drops out of offboard control for want of setpoints.
// Lockstep mode: each odometry message is answered by the setpoint for
// its stamp, and each sensor frame, once the server has answered it, by an
// acknowledgement; the simulator waits for both, so sim time drives
// everything.
#pragma once

#include <atomic>
#include <functional>
#include <memory>

#include "clients/bridge/autopilot.h"
#include "clients/bridge/bridge.h"
#include "clients/bridge/sensor_stream.h"

namespace aloft::bridge {

struct BridgeNodeOptions {
  AutopilotOptions autopilot;
  std::string sensor_bind = "127.0.0.1:14600";  // where the sensor stream arrives
  bool lockstep = false;
  double setpoint_rate_hz = 50.0;  // real-time mode; PX4 leaves offboard below 2 Hz
  double heartbeat_period_s = 1.0;
  double flush_timeout_s = 10.0;  // lockstep: wall time a frame may wait for its answer
  // Ask for offboard mode (and arming) once setpoints have streamed this
  // long, and again every retry period while the autopilot is not in it.
  double offboard_after_s = 0.5;
  double offboard_retry_s = 1.0;
};
absl::Status Validate(const BridgeNodeOptions& options);

struct BridgeNodeStats {
  std::uint64_t setpoints_sent = 0;
  std::uint64_t odometry_received = 0;
  std::uint64_t frames_received = 0;
  std::uint64_t sensor_datagrams_malformed = 0;
  std::uint64_t mode_requests = 0;
  std::uint64_t mavlink_bytes_skipped = 0;
  bool offboard = false;  // the autopilot's last heartbeat said so
};

class BridgeNode {
 public:
  static absl::StatusOr<std::unique_ptr<BridgeNode>> Start(BridgeOptions bridge, BridgeNodeOptions node,
                                                           std::shared_ptr<spdlog::logger> log);
  // Runs until `stop` returns true (checked every few milliseconds).
  void Run(const std::function<bool()>& stop);

  Bridge& bridge() { return *bridge_; }
  const Bridge& bridge() const { return *bridge_; }
  BridgeNodeStats Stats() const;
  int sensor_port() const { return sensors_.port(); }

 private:
  BridgeNode(BridgeNodeOptions options, std::unique_ptr<Bridge> bridge, AutopilotLink link, UdpSocket sensors,
             std::shared_ptr<spdlog::logger> log)
      : options_(std::move(options)), bridge_(std::move(bridge)), link_(std::move(link)),
        sensors_(std::move(sensors)), log_(std::move(log)) {}
  void HandleSensors();
  void Send(const Setpoint& setpoint);
  void ManageMode(double vehicle_s);

  BridgeNodeOptions options_;
  std::unique_ptr<Bridge> bridge_;
  AutopilotLink link_;
  UdpSocket sensors_;
  SensorFrameAssembler assembler_;
  std::shared_ptr<spdlog::logger> log_;
  mutable std::mutex stats_mutex_;
  BridgeNodeStats stats_;
  double streaming_since_s_ = -1.0;
  double last_mode_request_s_ = -1e9;
  double last_heartbeat_s_ = -1e9;
};

}  // namespace aloft::bridge
