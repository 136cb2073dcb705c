#include "clients/sim/node.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <thread>

#include "absl/strings/str_format.h"
#include "clients/bridge/autopilot.h"
#include "clients/bridge/frames.h"
#include "clients/bridge/sensor_stream.h"

namespace aloft::sim {

namespace mav = bridge::mavlink;

absl::StatusOr<std::unique_ptr<SimNode>> SimNode::Open(const World& world, const ForestScenario& scenario,
                                                       SimNodeOptions options, std::shared_ptr<spdlog::logger> log) {
  if (absl::Status s = Validate(options.flight.vehicle); !s.ok()) return s;
  if (absl::Status s = Validate(options.flight.camera); !s.ok()) return s;
  if (absl::Status s = Validate(options.flight.lidar_options); !s.ok()) return s;
  if (!options.flight.depth_camera && !options.flight.lidar) return absl::InvalidArgumentError("no sensor: enable the depth camera or the LiDAR");
  if (!(options.flight.setpoint_rate_hz >= 2.0)) return absl::InvalidArgumentError("odometry rate must be >= 2 Hz");
  absl::StatusOr<bridge::UdpPeer> bind = bridge::ParsePeer(options.mavlink_bind, /*allow_any_port=*/true);
  if (!bind.ok()) return bind.status();
  if (absl::StatusOr<bridge::UdpPeer> p = bridge::ParsePeer(options.sensor_peer); !p.ok()) return p.status();
  absl::StatusOr<bridge::UdpSocket> mavlink = bridge::UdpSocket::Bind(bind->host, bind->port);
  if (!mavlink.ok()) return mavlink.status();
  absl::StatusOr<bridge::UdpSocket> sensors = bridge::UdpSocket::Bind(bind->host, 0);
  if (!sensors.ok()) return sensors.status();
  std::unique_ptr<SimNode> node(new SimNode(world, scenario, std::move(options), *std::move(mavlink),
                                            *std::move(sensors), std::move(log)));
  if (!node->options_.bridge_mavlink.empty()) {
    absl::StatusOr<bridge::UdpPeer> peer = bridge::ParsePeer(node->options_.bridge_mavlink);
    if (!peer.ok()) return peer.status();
    node->bridge_peer_ = *peer;
  }
  return node;
}

void SimNode::SendMavlink(const mav::Message& m) {
  if (bridge_peer_) (void)mavlink_.SendTo(*bridge_peer_, encoder_.Encode(m));
}

std::vector<std::uint32_t> SimNode::Receive(std::chrono::duration<double> timeout, double t_s) {
  std::vector<std::uint32_t> stamps;
  bridge::UdpPeer from;
  auto wait = timeout;
  while (auto datagram = mavlink_.Receive(wait, &from)) {
    wait = std::chrono::duration<double>(0);
    if (!bridge_peer_) bridge_peer_ = from;
    for (const mav::Frame& f : parser_.Push(*datagram)) {
      if (const auto* sp = std::get_if<mav::SetPositionTargetLocalNed>(&f.message)) {
        stamps.push_back(sp->time_boot_ms);
        TrackingReference ref;
        ref.position_m = bridge::NedToEnu(Vec3(sp->x, sp->y, sp->z));
        // A set type-mask bit means "ignore": no feed-forward from it.
        if ((sp->type_mask & 0x38) == 0) ref.velocity_mps = bridge::NedToEnu(Vec3(sp->vx, sp->vy, sp->vz));
        if ((sp->type_mask & 0x1c0) == 0) ref.acceleration_mps2 = bridge::NedToEnu(Vec3(sp->afx, sp->afy, sp->afz));
        ref.yaw_rad = (sp->type_mask & 0x400) == 0 ? bridge::NedYawToEnu(sp->yaw) : vehicle_->reference().yaw_rad;
        setpoint_line_.emplace_back(t_s + options_.flight.link_delay_s, ref);
        last_setpoint_s_ = t_s;
      } else if (const auto* c = std::get_if<mav::CommandLong>(&f.message)) {
        mav::CommandAck ack;
        ack.command = c->command;
        ack.target_system = f.system_id;
        ack.target_component = f.component_id;
        if (c->command == bridge::kCmdComponentArmDisarm) {
          armed_ = c->param[0] > 0.5f;
        } else if (c->command == bridge::kCmdDoSetMode &&
                   static_cast<std::uint32_t>(std::lround(c->param[1])) == bridge::kPx4MainModeOffboard) {
          // PX4 enters offboard only while setpoints stream.
          if (t_s - last_setpoint_s_ <= options_.flight.vehicle.setpoint_timeout_s && armed_) {
            if (!offboard_) ++offboard_entries_;
            offboard_ = true;
          } else {
            ack.result = 1;  // MAV_RESULT_TEMPORARILY_REJECTED
          }
        } else {
          ack.result = 3;  // MAV_RESULT_UNSUPPORTED
        }
        SendMavlink(ack);
      }
    }
  }
  return stamps;
}

absl::StatusOr<FlightReport> SimNode::Run(const std::function<bool()>& stop) {
  const FlightOptions& fo = options_.flight;
  Rng rng(fo.seed);
  const Vec3 to_goal = scenario_.goal_m - scenario_.start_m;
  const double yaw0 = std::atan2(to_goal.y(), to_goal.x());
  vehicle_ = std::make_unique<Vehicle>(fo.vehicle, Quadrotor::HoverAt(fo.vehicle.quadrotor, scenario_.start_m, yaw0), rng);
  Vehicle& vehicle = *vehicle_;
  const bridge::PinholeIntrinsics intrinsics = IntrinsicsOf(fo.camera);
  const Eigen::Matrix3d body_from_optical = BodyFromOptical();
  const bridge::UdpPeer sensor_peer = *bridge::ParsePeer(options_.sensor_peer);
  const auto lockstep_timeout = std::chrono::duration<double>(options_.lockstep_timeout_s);

  const double dt = fo.vehicle.physics_dt_s;
  const int steps_per_tick = std::max(1, static_cast<int>(std::lround(1.0 / (fo.setpoint_rate_hz * dt))));
  const int steps_per_frame = std::max(1, static_cast<int>(std::lround(1.0 / (fo.camera.rate_hz * dt))));
  const int steps_per_scan = std::max(1, static_cast<int>(std::lround(1.0 / (fo.lidar_options.rate_hz * dt))));
  const int steps_per_heartbeat = static_cast<int>(std::lround(1.0 / dt));
  const auto max_steps = static_cast<long>(std::ceil(fo.max_flight_s / dt));
  std::deque<std::pair<double, RigidBodyState>> odometry_line;  // delivery time, estimate

  FlightReport report;
  report.min_clearance_m = std::numeric_limits<double>::infinity();
  std::vector<double> tracking;
  Vec3 last_p = vehicle.truth().position_m;
  bool in_collision = false, bridge_lost = false;
  double last_delivery_s = -1.0;
  std::uint32_t frame_number = 0;
  report.end = absl::StrFormat("time limit (%.0f s)", fo.max_flight_s);
  if (options_.lockstep) {
    // Lockstep starts when the bridge is there: its first datagram (a
    // heartbeat, repeated until answered) says so.
    log_->info("sim: waiting for the bridge");
    const auto deadline = std::chrono::steady_clock::now() + lockstep_timeout;
    bool heard = false;
    while (!heard && std::chrono::steady_clock::now() < deadline && !(stop && stop())) {
      bridge::UdpPeer from;
      if (auto d = mavlink_.Receive(std::chrono::duration<double>(0.05), &from)) {
        parser_.Push(*d);
        if (!bridge_peer_) bridge_peer_ = from;
        heard = true;
      }
    }
    if (!heard) return absl::DeadlineExceededError("no datagram from the bridge: is aloft-bridge running (lockstep)?");
  }
  auto paced_from = std::chrono::steady_clock::now();
  double paced_from_s = 0.0;
  // A sensor frame out on the stream; in lockstep, its acknowledgement in.
  const auto send_frame = [&](bridge::SensorFrame frame, double t) {
    frame.frame = ++frame_number;
    for (const auto& d : bridge::EncodeSensorFrame(frame)) (void)sensors_.SendTo(sensor_peer, d);
    if (!options_.lockstep || bridge_lost) return;
    const auto deadline = std::chrono::steady_clock::now() + lockstep_timeout;
    bool acked = false;
    while (!acked && std::chrono::steady_clock::now() < deadline) {
      if (auto d = sensors_.Receive(std::chrono::duration<double>(0.05))) acked = bridge::DecodeSensorAck(*d) == frame.frame;
    }
    if (!acked) {
      log_->error("sim: no acknowledgement of frame {} in {:.0f} s; flying on in real time", frame.frame,
                  options_.lockstep_timeout_s);
      bridge_lost = true;
      paced_from = std::chrono::steady_clock::now();
      paced_from_s = t;
    }
  };
  for (long step = 0; step < max_steps; ++step) {
    const double t = vehicle.time_s();
    if (stop && stop()) {
      report.end = "stopped";
      break;
    }
    if (!options_.lockstep || bridge_lost) {
      // Real time (or lockstep given up): keep pace with the wall clock.
      std::this_thread::sleep_until(paced_from + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                                     std::chrono::duration<double>(t - paced_from_s)));
    }
    if (step % steps_per_heartbeat == 0) {
      mav::Heartbeat h;
      h.type = 2;        // MAV_TYPE_QUADROTOR
      h.autopilot = 12;  // MAV_AUTOPILOT_PX4
      h.base_mode = static_cast<std::uint8_t>((armed_ ? bridge::kModeFlagSafetyArmed : 0) |
                                              bridge::kModeFlagCustomModeEnabled);
      h.custom_mode = bridge::Px4CustomMode(offboard_ ? bridge::kPx4MainModeOffboard : bridge::kPx4MainModePosctl);
      h.system_status = 4;  // MAV_STATE_ACTIVE
      SendMavlink(h);
    }
    if (fo.depth_camera && step % steps_per_frame == 0) {
      Eigen::Isometry3d true_pose = Eigen::Isometry3d::Identity();
      true_pose.linear() = vehicle.truth().attitude.toRotationMatrix() * body_from_optical;
      true_pose.translation() = vehicle.truth().position_m;
      const RigidBodyState est = vehicle.Estimate();  // the pose the driver stamps the frame with
      bridge::SensorFrame frame;
      frame.kind = bridge::SensorFrame::Kind::kDepthMillimetres;
      frame.stamp_s = t;
      frame.world_from_sensor.linear() = est.attitude.toRotationMatrix() * body_from_optical;
      frame.world_from_sensor.translation() = est.position_m;
      frame.intrinsics = intrinsics;
      frame.depth_mm = bridge::ToMillimetres(RenderDepth(world_, true_pose, fo.camera, rng));
      send_frame(std::move(frame), t);
    }
    if (fo.lidar && step % steps_per_scan == 0) {
      // Mounted at the centre, aligned with the body.
      Eigen::Isometry3d true_pose = Eigen::Isometry3d::Identity();
      true_pose.linear() = vehicle.truth().attitude.toRotationMatrix();
      true_pose.translation() = vehicle.truth().position_m;
      const RigidBodyState est = vehicle.Estimate();
      bridge::SensorFrame frame;
      frame.kind = bridge::SensorFrame::Kind::kPoints;
      frame.stamp_s = t;
      frame.world_from_sensor.linear() = est.attitude.toRotationMatrix();
      frame.world_from_sensor.translation() = est.position_m;
      frame.points = RenderLidar(world_, true_pose, fo.lidar_options, rng);
      send_frame(std::move(frame), t);
    }
    if (step % steps_per_tick == 0) {
      if (options_.on_tick) options_.on_tick(t);
      odometry_line.emplace_back(t + fo.link_delay_s, vehicle.Estimate());
      std::vector<std::uint32_t> answered;
      std::vector<std::uint32_t> sent;
      while (!odometry_line.empty() && odometry_line.front().first <= t + 1e-9) {
        // Stamped when it was measured, arriving late.
        const RigidBodyState& est = odometry_line.front().second;
        const double stamp = odometry_line.front().first - fo.link_delay_s;
        mav::Odometry o;
        o.time_usec = static_cast<std::uint64_t>(std::llround(stamp * 1e6));
        const Vec3 p = bridge::EnuToNed(est.position_m);
        const Eigen::Quaterniond q = bridge::EnuFluToNedFrd(est.attitude);
        const Vec3 v_frd = q.conjugate() * bridge::EnuToNed(est.velocity_mps);  // PX4 reports body-frame velocity
        o.x = static_cast<float>(p.x());
        o.y = static_cast<float>(p.y());
        o.z = static_cast<float>(p.z());
        o.q = {static_cast<float>(q.w()), static_cast<float>(q.x()), static_cast<float>(q.y()), static_cast<float>(q.z())};
        o.vx = static_cast<float>(v_frd.x());
        o.vy = static_cast<float>(v_frd.y());
        o.vz = static_cast<float>(v_frd.z());
        o.frame_id = bridge::kFrameLocalNed;
        o.child_frame_id = bridge::kFrameBodyFrd;
        o.estimator_type = 3;  // MAV_ESTIMATOR_TYPE_VIO, as good as any here
        SendMavlink(o);
        sent.push_back(static_cast<std::uint32_t>(std::llround(stamp * 1000.0)));
        odometry_line.pop_front();
      }
      // Lockstep: the setpoint answering the last odometry sent.
      const auto deadline = std::chrono::steady_clock::now() + lockstep_timeout;
      bool answered_last = sent.empty() || !options_.lockstep || bridge_lost || !bridge_peer_;
      do {
        for (std::uint32_t s : Receive(std::chrono::duration<double>(answered_last ? 0.0 : 0.05), t)) {
          if (!sent.empty() && s == sent.back()) answered_last = true;
        }
      } while (!answered_last && std::chrono::steady_clock::now() < deadline);
      if (!answered_last) {
        log_->error("sim: no setpoint answered odometry in {:.0f} s; flying on in real time",
                    options_.lockstep_timeout_s);
        bridge_lost = true;
        paced_from = std::chrono::steady_clock::now();
        paced_from_s = t;
      }
      while (!setpoint_line_.empty() && setpoint_line_.front().first <= t + 1e-9) {
        if (offboard_) {
          // Taken as of its arrival, as PX4 does (it ignores the sender's stamp).
          vehicle.SetSetpoint(setpoint_line_.front().second, t);
          if (last_delivery_s >= 0) report.max_setpoint_gap_s = std::max(report.max_setpoint_gap_s, t - last_delivery_s);
          last_delivery_s = t;
          ++report.setpoints_received;
        }
        setpoint_line_.pop_front();
      }
      report.t_s.push_back(t);
      report.position_m.push_back(vehicle.truth().position_m);
      if (offboard_) tracking.push_back((vehicle.truth().position_m - vehicle.reference().position_m).norm());
      const bool at_goal = (vehicle.truth().position_m - scenario_.goal_m).norm() <= fo.goal_tolerance_m &&
                           vehicle.truth().velocity_mps.norm() < 0.2;
      if (at_goal) {
        report.reached = true;
        report.end = "goal reached";
        break;
      }
    }
    const int failsafes_before = vehicle.failsafe_entries();
    vehicle.Step();
    if (vehicle.failsafe_entries() > failsafes_before && offboard_) {
      log_->warn("sim: no setpoint for {:.2f} s: leaving offboard mode, holding position", fo.vehicle.setpoint_timeout_s);
      offboard_ = false;
    }
    const Vec3 p = vehicle.truth().position_m;
    const double clearance = world_.Distance(p) - fo.vehicle_radius_m;
    report.min_clearance_m = std::min(report.min_clearance_m, clearance);
    if (clearance < 0.0) {
      ++report.collisions;
      if (!in_collision) log_->error("sim: collision at ({:.2f}, {:.2f}, {:.2f}), t = {:.2f} s", p.x(), p.y(), p.z(), t);
    }
    in_collision = clearance < 0.0;
    report.path_m += (p - last_p).norm();
    report.max_speed_mps = std::max(report.max_speed_mps, vehicle.truth().velocity_mps.norm());
    last_p = p;
  }
  report.flight_s = vehicle.time_s();
  report.mean_speed_mps = report.flight_s > 0 ? report.path_m / report.flight_s : 0.0;
  report.tracking_p50_m = Percentile(tracking, 0.5);
  report.tracking_p95_m = Percentile(tracking, 0.95);
  report.failsafes = vehicle.failsafe_entries();
  report.offboard_entries = offboard_entries_;
  return report;
}

}  // namespace aloft::sim
