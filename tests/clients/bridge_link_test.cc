// The bridge's links: the sensor stream's framing, the MAVLink conversions
// at the autopilot boundary, and the real-time setpoint loop with the
// server unreachable.
#include <atomic>
#include <chrono>
#include <cmath>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <spdlog/sinks/null_sink.h>
#include <spdlog/spdlog.h>

#include "clients/bridge/autopilot.h"
#include "clients/bridge/frames.h"
#include "clients/bridge/node.h"
#include "clients/bridge/sensor_stream.h"
#include "planners/common/rng.h"

namespace aloft::bridge {
namespace {

SensorFrame PointsFrame(std::uint32_t number, std::size_t n) {
  SensorFrame f;
  f.kind = SensorFrame::Kind::kPoints;
  f.frame = number;
  f.stamp_s = 12.345;
  f.world_from_sensor = Eigen::Translation3d(1, 2, 3) * Eigen::AngleAxisd(0.4, Eigen::Vector3d(0, 0.6, 0.8));
  for (std::size_t i = 0; i < n; ++i) f.points.emplace_back(0.001f * float(i), -float(i % 7), 2.5f);
  return f;
}

TEST(SensorStreamTest, FramesSplitIntoDatagramsAndComeBackWhole) {
  const SensorFrame sent = PointsFrame(7, 15000);  // 180 kB: four datagrams
  auto datagrams = EncodeSensorFrame(sent);
  ASSERT_EQ(datagrams.size(), 4u);
  for (const auto& d : datagrams) EXPECT_LE(d.size(), 60000u);
  std::swap(datagrams[0], datagrams[2]);  // order does not matter
  SensorFrameAssembler assembler;
  std::optional<SensorFrame> got;
  for (const auto& d : datagrams) {
    EXPECT_FALSE(got.has_value());
    got = assembler.Push(d);
  }
  ASSERT_TRUE(got.has_value());
  EXPECT_EQ(got->frame, 7u);
  EXPECT_EQ(got->stamp_s, 12.345);
  EXPECT_EQ(got->points, sent.points);
  EXPECT_TRUE(got->world_from_sensor.isApprox(sent.world_from_sensor, 1e-12));

  SensorFrame depth;
  depth.frame = 8;
  depth.intrinsics = {4, 2, 3.0, 3.0, 1.5, 0.5};
  depth.depth_mm = {0, 1, 2, 3, 65535, 5, 6, 7};
  const auto d = EncodeSensorFrame(depth);
  ASSERT_EQ(d.size(), 1u);
  const auto back = assembler.Push(d[0]);
  ASSERT_TRUE(back.has_value());
  EXPECT_EQ(back->depth_mm, depth.depth_mm);
  EXPECT_EQ(back->intrinsics.width_px, 4);
  EXPECT_EQ(back->intrinsics.cx_px, 1.5);
}

TEST(SensorStreamTest, AnIncompleteFrameIsDroppedAndGarbageCounted) {
  SensorFrameAssembler assembler;
  auto first = EncodeSensorFrame(PointsFrame(1, 15000));
  auto second = EncodeSensorFrame(PointsFrame(2, 15000));
  for (std::size_t i = 0; i + 1 < first.size(); ++i) EXPECT_FALSE(assembler.Push(first[i]));  // last one lost
  std::optional<SensorFrame> got;
  for (const auto& d : second) got = assembler.Push(d);
  ASSERT_TRUE(got.has_value());
  EXPECT_EQ(got->frame, 2u);
  EXPECT_EQ(assembler.frames_dropped(), 1u);
  Rng rng(3);
  for (int i = 0; i < 200; ++i) {
    std::vector<std::uint8_t> junk(static_cast<std::size_t>(rng.UniformInt(0, 300)));
    for (auto& b : junk) b = static_cast<std::uint8_t>(rng.UniformInt(0, 255));
    if (i % 2 == 0 && junk.size() >= 4) std::copy_n("ALSF", 4, junk.begin());
    EXPECT_FALSE(assembler.Push(junk).has_value());
  }
  EXPECT_EQ(assembler.malformed(), 200u);
  std::vector<std::uint8_t> truncated = second[0];
  truncated.resize(truncated.size() - 5);
  EXPECT_FALSE(assembler.Push(truncated).has_value());
  EXPECT_EQ(DecodeSensorAck(EncodeSensorAck(42)), 42u);
  EXPECT_FALSE(DecodeSensorAck(truncated).has_value());
}

TEST(SensorStreamTest, DepthRoundsToMillimetres) {
  DepthImage image{3, 1, 1.0, {1.2344f, 0.0f, 70.0f}};
  EXPECT_EQ(ToMillimetres(image), (std::vector<std::uint16_t>{1234, 0, 0}));
}

// A trajectory sample flown east at 2 m/s, 1.5 m up, accelerating north,
// facing east: in NED that is north 0 / east x, down -1.5, velocity east,
// acceleration north, yaw pi/2.
TEST(AutopilotTest, ASetpointHasTheKnownNedValues) {
  Setpoint s;
  s.stamp_s = 3.21;
  s.position_m = Vec3(4.0, 1.0, 1.5);
  s.velocity_mps = Vec3(2.0, 0.0, 0.0);
  s.acceleration_mps2 = Vec3(0.0, 0.5, 0.1);
  s.yaw_rad = 0.0;
  const mavlink::SetPositionTargetLocalNed m = ToMavlink(s, 1, 1);
  EXPECT_EQ(m.time_boot_ms, 3210u);
  EXPECT_FLOAT_EQ(m.x, 1.0f);
  EXPECT_FLOAT_EQ(m.y, 4.0f);
  EXPECT_FLOAT_EQ(m.z, -1.5f);
  EXPECT_FLOAT_EQ(m.vx, 0.0f);
  EXPECT_FLOAT_EQ(m.vy, 2.0f);
  EXPECT_FLOAT_EQ(m.afx, 0.5f);
  EXPECT_FLOAT_EQ(m.afz, -0.1f);
  EXPECT_FLOAT_EQ(m.yaw, static_cast<float>(M_PI / 2));
  EXPECT_EQ(m.type_mask, 0x0800);  // yaw rate ignored; position, velocity, acceleration, yaw used
  EXPECT_EQ(m.coordinate_frame, kFrameLocalNed);
}

// PX4's ODOMETRY: NED position, the FRD-to-NED quaternion and body-frame
// velocity. A vehicle facing north (ENU yaw pi/2) flying forward at 1 m/s
// is moving north in ENU.
TEST(AutopilotTest, OdometryInBodyFrameComesBackInEnu) {
  const Eigen::Quaterniond enu_flu(Eigen::AngleAxisd(M_PI / 2, Vec3::UnitZ()));
  const Eigen::Quaterniond ned_frd = EnuFluToNedFrd(enu_flu);
  mavlink::Odometry o;
  o.time_usec = 5'500'000;
  o.x = 3.0f;   // north
  o.y = -2.0f;  // west
  o.z = -1.0f;  // 1 m up
  o.q = {float(ned_frd.w()), float(ned_frd.x()), float(ned_frd.y()), float(ned_frd.z())};
  o.vx = 1.0f;  // forward
  o.child_frame_id = kFrameBodyFrd;
  const VehicleOdometry v = FromMavlink(o);
  EXPECT_DOUBLE_EQ(v.stamp_s, 5.5);
  EXPECT_TRUE(v.state.position_m.isApprox(Vec3(-2.0, 3.0, 1.0)));
  EXPECT_LT((v.state.velocity_mps - Vec3(0, 1, 0)).norm(), 1e-6);
  EXPECT_NEAR(v.yaw_rad, M_PI / 2, 1e-6);
  o.child_frame_id = kFrameLocalNed;  // velocity already in NED: north 1
  EXPECT_LT((FromMavlink(o).state.velocity_mps - Vec3(0, 1, 0)).norm(), 1e-6);
  o.vx = 0.0f;
  o.vy = 1.0f;  // east in NED
  EXPECT_LT((FromMavlink(o).state.velocity_mps - Vec3(1, 0, 0)).norm(), 1e-6);
}

// Real time, aloftd unreachable: the setpoints keep coming at the
// configured rate (HOLD at the first position), far above PX4's 2 Hz.
TEST(BridgeNodeTest, SetpointsKeepTheirRateWhileTheServerIsUnreachable) {
  auto log = std::make_shared<spdlog::logger>("bridge", std::make_shared<spdlog::sinks::null_sink_mt>());
  auto autopilot = UdpSocket::Bind("127.0.0.1", 0);
  ASSERT_TRUE(autopilot.ok());
  BridgeOptions options;
  options.server_address = "127.0.0.1:1";  // nothing listens there
  options.session.set_resolution_m(0.1);
  BridgeNodeOptions node_options;
  node_options.autopilot.bind = "127.0.0.1:0";
  node_options.autopilot.autopilot = "127.0.0.1:" + std::to_string(autopilot->port());
  node_options.sensor_bind = "127.0.0.1:0";
  auto node = BridgeNode::Start(options, node_options, log);
  ASSERT_TRUE(node.ok()) << node.status();
  std::atomic<bool> done{false};
  std::thread loop([&] { (*node)->Run([&] { return done.load(); }); });

  mavlink::Encoder encoder(1, 1);
  mavlink::Parser parser;
  UdpPeer bridge_peer;
  bool have_peer = false;
  std::vector<double> arrivals;
  const auto t0 = std::chrono::steady_clock::now();
  auto next_odometry = t0;
  while (std::chrono::steady_clock::now() - t0 < std::chrono::seconds(2)) {
    UdpPeer from;
    if (auto d = autopilot->Receive(std::chrono::duration<double>(0.002), &from)) {
      if (!have_peer) bridge_peer = from;
      have_peer = true;
      for (const auto& f : parser.Push(*d)) {
        if (const auto* sp = std::get_if<mavlink::SetPositionTargetLocalNed>(&f.message)) {
          arrivals.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
          EXPECT_NEAR(sp->z, -1.5f, 1e-6f) << "hovering where it was";
        }
      }
    }
    if (have_peer && std::chrono::steady_clock::now() >= next_odometry) {
      mavlink::Odometry o;
      o.time_usec = static_cast<std::uint64_t>(
          std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() - t0).count());
      o.z = -1.5f;
      ASSERT_TRUE(autopilot->SendTo(bridge_peer, encoder.Encode(o)).ok());
      next_odometry += std::chrono::milliseconds(20);
    }
  }
  done = true;
  loop.join();
  ASSERT_GT(arrivals.size(), 10u);
  double max_gap = 0.0;
  for (std::size_t i = 1; i < arrivals.size(); ++i) max_gap = std::max(max_gap, arrivals[i] - arrivals[i - 1]);
  const double rate = static_cast<double>(arrivals.size() - 1) / (arrivals.back() - arrivals.front());
  std::printf("setpoints at %.1f Hz, largest gap %.3f s, server unreachable (%d reconnect attempts)\n", rate, max_gap,
              static_cast<int>((*node)->bridge().Stats().reconnects));
  EXPECT_GT(rate, 40.0);
  EXPECT_LT(max_gap, 0.5);  // PX4 leaves offboard below 2 Hz
  EXPECT_FALSE((*node)->bridge().Stats().connected);
  EXPECT_GE((*node)->Stats().mode_requests, 1u) << "asked for offboard once setpoints streamed";
}

}  // namespace
}  // namespace aloft::bridge
