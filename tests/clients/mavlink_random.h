// Random MAVLink messages (every field drawn, seeded) for the codec's tests
// and the cross-check against node-mavlink.
#pragma once

#include <random>
#include <vector>

#include "clients/bridge/mavlink.h"

namespace aloft::bridge::mavlink {

// A message of each type with every field random (seeded).
inline std::vector<Message> RandomMessages(std::mt19937& g, int per_type) {
  std::uniform_real_distribution<float> f(-100, 100);
  std::uniform_int_distribution<int> byte(0, 255);
  std::uniform_int_distribution<std::uint32_t> u32;
  auto b = [&] { return static_cast<std::uint8_t>(byte(g)); };
  std::vector<Message> out;
  for (int i = 0; i < per_type; ++i) {
    Heartbeat h;
    h.custom_mode = u32(g);
    h.type = b(), h.autopilot = b(), h.base_mode = b(), h.system_status = b(), h.mavlink_version = b();
    out.emplace_back(h);
    AttitudeQuaternion a;
    a.time_boot_ms = u32(g);
    a.q1 = f(g), a.q2 = f(g), a.q3 = f(g), a.q4 = f(g), a.rollspeed = f(g), a.pitchspeed = f(g), a.yawspeed = f(g);
    for (float& x : a.repr_offset_q) x = i % 2 ? f(g) : 0.0f;  // half with the extension left at zero
    out.emplace_back(a);
    LocalPositionNed l;
    l.time_boot_ms = u32(g);
    l.x = f(g), l.y = f(g), l.z = f(g), l.vx = f(g), l.vy = f(g), l.vz = f(g);
    out.emplace_back(l);
    CommandLong c;
    for (float& x : c.param) x = f(g);
    c.command = static_cast<std::uint16_t>(u32(g)), c.target_system = b(), c.target_component = b();
    c.confirmation = b();
    out.emplace_back(c);
    CommandAck k;
    k.command = static_cast<std::uint16_t>(u32(g)), k.result = b(), k.progress = b();
    k.result_param2 = static_cast<std::int32_t>(u32(g)), k.target_system = b(), k.target_component = b();
    out.emplace_back(k);
    SetPositionTargetLocalNed s;
    s.time_boot_ms = u32(g);
    s.x = f(g), s.y = f(g), s.z = f(g), s.vx = f(g), s.vy = f(g), s.vz = f(g), s.afx = f(g), s.afy = f(g);
    s.afz = f(g), s.yaw = f(g), s.yaw_rate = f(g);
    s.type_mask = static_cast<std::uint16_t>(u32(g)), s.target_system = b(), s.target_component = b();
    s.coordinate_frame = b();
    out.emplace_back(s);
    Odometry o;
    o.time_usec = (static_cast<std::uint64_t>(u32(g)) << 32) | u32(g);
    o.x = f(g), o.y = f(g), o.z = f(g), o.vx = f(g), o.vy = f(g), o.vz = f(g);
    o.rollspeed = f(g), o.pitchspeed = f(g), o.yawspeed = f(g);
    for (float& x : o.q) x = f(g);
    for (float& x : o.pose_covariance) x = f(g);
    for (float& x : o.velocity_covariance) x = f(g);
    o.frame_id = b(), o.child_frame_id = b(), o.reset_counter = b(), o.estimator_type = b();
    o.quality = static_cast<std::int8_t>(b());
    out.emplace_back(o);
  }
  return out;
}

}  // namespace aloft::bridge::mavlink
