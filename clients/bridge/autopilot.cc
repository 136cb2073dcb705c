#include "clients/bridge/autopilot.h"

#include <cmath>

#include "clients/bridge/frames.h"

namespace aloft::bridge {

namespace {

Eigen::Quaterniond Quaternion(float w, float x, float y, float z) {
  Eigen::Quaterniond q(w, x, y, z);
  return q.norm() > 1e-6 ? q.normalized() : Eigen::Quaterniond::Identity();
}

double YawOf(const Eigen::Quaterniond& q_enu_flu) {
  const Vec3 forward = q_enu_flu * Vec3::UnitX();
  return std::atan2(forward.y(), forward.x());
}

}  // namespace

VehicleOdometry FromMavlink(const mavlink::Odometry& m) {
  VehicleOdometry out;
  out.stamp_s = static_cast<double>(m.time_usec) * 1e-6;
  const Eigen::Quaterniond q_ned_frd = Quaternion(m.q[0], m.q[1], m.q[2], m.q[3]);
  out.state.position_m = NedToEnu(Vec3(m.x, m.y, m.z));
  Vec3 v(m.vx, m.vy, m.vz);
  if (m.child_frame_id == kFrameBodyFrd) v = q_ned_frd * v;  // body FRD -> NED
  out.state.velocity_mps = NedToEnu(v);
  out.attitude = NedFrdToEnuFlu(q_ned_frd);
  out.yaw_rad = YawOf(out.attitude);
  return out;
}

mavlink::SetPositionTargetLocalNed ToMavlink(const Setpoint& s, std::uint8_t target_system,
                                             std::uint8_t target_component) {
  mavlink::SetPositionTargetLocalNed m;
  m.time_boot_ms = static_cast<std::uint32_t>(std::llround(s.stamp_s * 1000.0));
  const Vec3 p = EnuToNed(s.position_m), v = EnuToNed(s.velocity_mps), a = EnuToNed(s.acceleration_mps2);
  m.x = static_cast<float>(p.x());
  m.y = static_cast<float>(p.y());
  m.z = static_cast<float>(p.z());
  m.vx = static_cast<float>(v.x());
  m.vy = static_cast<float>(v.y());
  m.vz = static_cast<float>(v.z());
  m.afx = static_cast<float>(a.x());
  m.afy = static_cast<float>(a.y());
  m.afz = static_cast<float>(a.z());
  m.yaw = static_cast<float>(std::remainder(EnuYawToNed(s.yaw_rad), 2.0 * M_PI));
  m.type_mask = mavlink::kUsePositionVelocityAccelerationYaw;
  m.coordinate_frame = kFrameLocalNed;
  m.target_system = target_system;
  m.target_component = target_component;
  return m;
}

absl::StatusOr<AutopilotLink> AutopilotLink::Open(const AutopilotOptions& options) {
  absl::StatusOr<UdpPeer> bind = ParsePeer(options.bind, /*allow_any_port=*/true);
  if (!bind.ok()) return bind.status();
  absl::StatusOr<UdpPeer> peer = ParsePeer(options.autopilot);
  if (!peer.ok()) return peer.status();
  absl::StatusOr<UdpSocket> socket = UdpSocket::Bind(bind->host, bind->port);
  if (!socket.ok()) return socket.status();
  return AutopilotLink(options, *std::move(socket), *peer);
}

AutopilotLink::Events AutopilotLink::Poll(std::chrono::duration<double> timeout) {
  Events events;
  auto wait = timeout;
  while (auto datagram = socket_.Receive(wait)) {
    wait = std::chrono::duration<double>(0);
    for (const mavlink::Frame& f : parser_.Push(*datagram)) {
      if (const auto* odometry = std::get_if<mavlink::Odometry>(&f.message)) {
        events.odometry.push_back(FromMavlink(*odometry));
      } else if (const auto* a = std::get_if<mavlink::AttitudeQuaternion>(&f.message)) {
        attitude_ = *a;
      } else if (const auto* l = std::get_if<mavlink::LocalPositionNed>(&f.message)) {
        // Position and velocity in NED, with the latest attitude.
        mavlink::Odometry o;
        o.time_usec = static_cast<std::uint64_t>(l->time_boot_ms) * 1000;
        o.x = l->x;
        o.y = l->y;
        o.z = l->z;
        o.vx = l->vx;
        o.vy = l->vy;
        o.vz = l->vz;
        o.child_frame_id = kFrameLocalNed;
        if (attitude_) o.q = {attitude_->q1, attitude_->q2, attitude_->q3, attitude_->q4};
        events.odometry.push_back(FromMavlink(o));
      } else if (const auto* h = std::get_if<mavlink::Heartbeat>(&f.message)) {
        events.heartbeat = *h;
      } else if (const auto* ack = std::get_if<mavlink::CommandAck>(&f.message)) {
        events.acks.push_back(*ack);
      }
    }
  }
  return events;
}

absl::Status AutopilotLink::Send(const mavlink::Message& message) {
  return socket_.SendTo(peer_, encoder_.Encode(message));
}

absl::Status AutopilotLink::SendSetpoint(const Setpoint& setpoint) {
  return Send(ToMavlink(setpoint, options_.target_system, options_.target_component));
}

absl::Status AutopilotLink::SendHeartbeat() {
  mavlink::Heartbeat h;
  h.type = 18;       // MAV_TYPE_ONBOARD_CONTROLLER
  h.autopilot = 8;   // MAV_AUTOPILOT_INVALID: not a flight controller
  h.system_status = 4;  // MAV_STATE_ACTIVE
  return Send(h);
}

absl::Status AutopilotLink::SendCommand(std::uint16_t command, const std::array<float, 7>& params) {
  mavlink::CommandLong c;
  c.command = command;
  c.param = params;
  c.target_system = options_.target_system;
  c.target_component = options_.target_component;
  return Send(c);
}

}  // namespace aloft::bridge
