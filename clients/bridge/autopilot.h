// The bridge's MAVLink link to the autopilot (PX4 or ArduPilot, or
// aloft-sim standing in for PX4 SITL) over UDP: setpoints, heartbeats and
// commands out; odometry, heartbeats and command acknowledgements in. The
// ENU/NED conversion happens here, at the MAVLink boundary, with frames.h.
#pragma once

#include <array>
#include <chrono>
#include <optional>
#include <vector>

#include <Eigen/Geometry>

#include "absl/status/statusor.h"
#include "clients/bridge/mavlink.h"
#include "clients/bridge/trajectory_server.h"
#include "clients/bridge/udp.h"

namespace aloft::bridge {

// MAV_CMD and PX4 values the bridge uses.
constexpr std::uint16_t kCmdDoSetMode = 176;
constexpr std::uint16_t kCmdComponentArmDisarm = 400;
constexpr std::uint8_t kModeFlagCustomModeEnabled = 1;
constexpr std::uint8_t kModeFlagSafetyArmed = 128;
constexpr std::uint32_t kPx4MainModePosctl = 3;
constexpr std::uint32_t kPx4MainModeOffboard = 6;
constexpr std::uint8_t kFrameLocalNed = 1;
constexpr std::uint8_t kFrameBodyFrd = 12;
// PX4 puts its main mode in bits 16-23 of HEARTBEAT.custom_mode.
inline std::uint32_t Px4CustomMode(std::uint32_t main_mode) { return main_mode << 16; }
inline std::uint32_t Px4MainMode(std::uint32_t custom_mode) { return (custom_mode >> 16) & 0xff; }

struct AutopilotOptions {
  std::string bind = "0.0.0.0:14540";       // PX4 SITL's offboard API port pair:
  std::string autopilot = "127.0.0.1:14580";  // it listens on 14580, sends to 14540
  std::uint8_t system_id = 1;
  std::uint8_t component_id = 191;  // MAV_COMP_ID_ONBOARD_COMPUTER
  std::uint8_t target_system = 1;
  std::uint8_t target_component = 1;
};

// The vehicle's estimate in the service's frames (ENU world, FLU body).
struct VehicleOdometry {
  double stamp_s = 0.0;  // the autopilot's clock
  State state;
  Eigen::Quaterniond attitude = Eigen::Quaterniond::Identity();
  double yaw_rad = 0.0;
};

// MAVLink to the service's frames: position and velocity NED to ENU, the
// FRD-to-NED quaternion to FLU-to-ENU, body-frame velocity rotated first.
VehicleOdometry FromMavlink(const mavlink::Odometry& odometry);
// A setpoint as SET_POSITION_TARGET_LOCAL_NED (position, velocity,
// acceleration and yaw; yaw rate ignored), stamped with time_boot_ms.
mavlink::SetPositionTargetLocalNed ToMavlink(const Setpoint& setpoint, std::uint8_t target_system,
                                             std::uint8_t target_component);

class AutopilotLink {
 public:
  static absl::StatusOr<AutopilotLink> Open(const AutopilotOptions& options);

  struct Events {
    std::vector<VehicleOdometry> odometry;  // in arrival order
    std::optional<mavlink::Heartbeat> heartbeat;
    std::vector<mavlink::CommandAck> acks;
  };
  // Everything that arrived, waiting at most `timeout` for the first
  // datagram.
  Events Poll(std::chrono::duration<double> timeout);

  absl::Status SendSetpoint(const Setpoint& setpoint);
  absl::Status SendHeartbeat();
  absl::Status SendCommand(std::uint16_t command, const std::array<float, 7>& params);

  const mavlink::Parser& parser() const { return parser_; }

 private:
  AutopilotLink(AutopilotOptions options, UdpSocket socket, UdpPeer peer)
      : options_(std::move(options)), socket_(std::move(socket)), peer_(std::move(peer)),
        encoder_(options_.system_id, options_.component_id) {}
  absl::Status Send(const mavlink::Message& message);

  AutopilotOptions options_;
  UdpSocket socket_;
  UdpPeer peer_;
  mavlink::Encoder encoder_;
  mavlink::Parser parser_;
  std::optional<mavlink::AttitudeQuaternion> attitude_;  // for LOCAL_POSITION_NED
};

}  // namespace aloft::bridge
