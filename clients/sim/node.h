// aloft-sim's main loop: the vehicle, its world and camera, speaking to the
// bridge as PX4 SITL would (MAVLink over UDP: HEARTBEAT and ODOMETRY out,
// SET_POSITION_TARGET_LOCAL_NED and COMMAND_LONG in, COMMAND_ACK back) and
// sending its camera frames on the sensor stream.
//
// Like PX4, the vehicle flies the setpoints only in offboard mode, which it
// enters on request while setpoints stream and leaves (hovering where it
// is) when they stop for the vehicle's setpoint timeout.
//
// Lockstep: after each camera frame the simulation waits for the bridge's
// acknowledgement, and after each odometry message for the setpoint that
// answers it; sim time runs as fast as the bridge and the server allow.
// Real time: the loop keeps pace with the wall clock.
#pragma once

#include <functional>
#include <deque>
#include <memory>
#include <optional>

#include "clients/bridge/mavlink.h"
#include "clients/bridge/udp.h"
#include "clients/sim/flight.h"

namespace aloft::sim {

struct SimNodeOptions {
  FlightOptions flight;
  std::string mavlink_bind = "127.0.0.1:14580";
  // Where the bridge listens; empty: learnt from its first datagram.
  std::string bridge_mavlink = "127.0.0.1:14540";
  std::string sensor_peer = "127.0.0.1:14600";
  bool lockstep = true;
  double lockstep_timeout_s = 30.0;  // wall time to wait for the bridge before flying on without it
  std::function<void(double sim_time_s)> on_tick;
};

class SimNode {
 public:
  static absl::StatusOr<std::unique_ptr<SimNode>> Open(const World& world, const ForestScenario& scenario,
                                                       SimNodeOptions options, std::shared_ptr<spdlog::logger> log);
  int mavlink_port() const { return mavlink_.port(); }
  // Where the camera frames go (before Run).
  void set_sensor_peer(const bridge::UdpPeer& peer) { options_.sensor_peer = peer.host + ":" + std::to_string(peer.port); }
  // Flies until the goal is reached (the vehicle at rest within the
  // tolerance), the time limit, or `stop`.
  absl::StatusOr<FlightReport> Run(const std::function<bool()>& stop = nullptr);

 private:
  SimNode(const World& world, ForestScenario scenario, SimNodeOptions options, bridge::UdpSocket mavlink,
          bridge::UdpSocket sensors, std::shared_ptr<spdlog::logger> log)
      : world_(world), scenario_(std::move(scenario)), options_(std::move(options)), mavlink_(std::move(mavlink)),
        sensors_(std::move(sensors)), log_(std::move(log)), encoder_(1, 1) {}

  // Handles what arrived; returns the stamps (ms) of the setpoints received.
  std::vector<std::uint32_t> Receive(std::chrono::duration<double> timeout, double t_s);
  void SendMavlink(const bridge::mavlink::Message& m);

  const World& world_;
  ForestScenario scenario_;
  SimNodeOptions options_;
  bridge::UdpSocket mavlink_;
  bridge::UdpSocket sensors_;
  std::shared_ptr<spdlog::logger> log_;
  bridge::mavlink::Encoder encoder_;
  bridge::mavlink::Parser parser_;
  std::optional<bridge::UdpPeer> bridge_peer_;
  std::unique_ptr<Vehicle> vehicle_;
  std::deque<std::pair<double, TrackingReference>> setpoint_line_;
  bool armed_ = true;  // airborne at the start, as after a take-off
  bool offboard_ = false;
  double last_setpoint_s_ = -1e9;
  int offboard_entries_ = 0;
};

}  // namespace aloft::sim
