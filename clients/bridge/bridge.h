// aloft-bridge's core: the thin onboard client between a vehicle's sensors
// and autopilot and aloftd. Sensors come in through OnScan / OnDepth /
// OnOdometry (any driver; the simulator is one), are filtered (sensors.h)
// and go up one Navigate stream; trajectories come back into the
// trajectory server, whose setpoints Tick() hands to the autopilot. No
// planning happens here.
//
// The server link runs on its own thread:
//  - creates the session, opens the stream, sends one request per scan
//    (scans that arrive while a request waits are merged into it), at most
//    max_in_flight unanswered;
//  - every answer must come within answer_timeout_s, or the stream is
//    cancelled; every unary call has a deadline of call_timeout_s;
//  - when the stream or the server goes away: the trajectory server goes
//    to HOLD, unanswered scans are queued again, and the link reconnects
//    with exponential backoff (seeded jitter);
//  - when the server answers NOT_FOUND (it restarted and lost the
//    session), the session is created again and the recent scans
//    re-uploaded before the stream reopens.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <spdlog/logger.h>

#include "absl/status/statusor.h"
#include "aloft/v1/planner.pb.h"
#include "clients/bridge/sensors.h"
#include "clients/bridge/trajectory_server.h"
#include "planners/common/rng.h"

namespace aloft::client {
class Client;
}

namespace aloft::bridge {

struct BridgeOptions {
  std::string server_address = "127.0.0.1:50051";
  // aloftd's bearer token (empty: none) and TLS: the CA of its
  // certificate (empty: plaintext), and the bridge's own certificate and
  // key for mutual TLS.
  std::string token;
  std::string ca_file, cert_file, key_file;
  // The session the bridge creates (and re-creates). Its resolution is
  // the voxel filter's leaf unless filter.leaf_m says otherwise (> 0).
  v1::SessionParams session;
  // Added to session.robot_radius_m when the session keeps raw points:
  // a filtered point stands for returns up to the leaf's diagonal away,
  // and the raw layer's clearance is measured to the filtered points. (The
  // ESDF needs no margin: a centroid lies in its returns' voxel.)
  bool inflate_radius_for_filter = true;
  v1::PlannerKind planner = v1::GRADIENT;
  Vec3 goal_m = Vec3::Zero();
  // Fly in this existing session instead of creating one: a repeat flight
  // (planner TEACH_REPEAT) flies the trajectory planned in the session its
  // path was taught to. Such a session cannot be re-created: when the
  // server has lost it the link stays down (the trajectory server holds)
  // and says why.
  std::string existing_session_id;
  ScanFilterOptions filter;
  int depth_stride = 1;
  TrajectoryServerOptions trajectory;
  double call_timeout_s = 2.0;
  double answer_timeout_s = 2.0;
  double reconnect_initial_s = 0.1;
  double reconnect_max_s = 2.0;
  int max_in_flight = 2;
  // Recent filtered scans kept to re-upload into a re-created session: the
  // last resend_scans taken from distinct viewpoints (a scan from within
  // resend_min_move_m and resend_min_turn_rad of the last one kept is not
  // kept: a vehicle hovering in HOLD would otherwise fill the buffer with
  // one view).
  int resend_scans = 300;
  double resend_min_move_m = 0.25;
  double resend_min_turn_rad = 0.15;
  // Points a waiting request may gather while the link is down; the
  // oldest beyond this are dropped (counted).
  std::size_t max_pending_points = 500'000;
  // Without scans, odometry still goes up this often (vehicle time).
  double odometry_period_s = 0.2;
  std::uint64_t seed = 1;  // backoff jitter
};
absl::Status Validate(const BridgeOptions& options);

// A session for a Navigate mission with `planner`: the given volume,
// voxels, radius and limits, and the layers the planner needs (the ESDF,
// and the raw points for POINT_CLOUD_RRT).
v1::SessionParams NavigateSession(const std::string& vehicle, const Box& bounds, double resolution_m,
                                  double robot_radius_m, double max_speed_mps, double max_acceleration_mps2,
                                  v1::PlannerKind planner);

struct BridgeStats {
  std::uint64_t scans = 0;
  std::uint64_t points_in = 0;    // finite returns handed in
  std::uint64_t points_sent = 0;  // after the filter
  std::uint64_t requests = 0;
  std::uint64_t answers = 0;
  std::uint64_t plans = 0;
  std::uint64_t trajectories_flown = 0;    // accepted by the trajectory server
  std::uint64_t trajectories_refused = 0;  // verification failed or malformed
  // Over the verification reports of the trajectories flown: the smallest
  // certified clearance (among reports that checked it), the largest
  // certified speed and acceleration, and how many reports did not check
  // clearance.
  double verified_min_clearance_m = std::numeric_limits<double>::infinity();
  double verified_max_speed_mps = 0.0;
  double verified_max_acceleration_mps2 = 0.0;
  std::uint64_t flown_without_clearance_check = 0;
  std::uint64_t reconnects = 0;
  std::uint64_t sessions_created = 0;
  std::uint64_t scans_resent = 0;
  std::uint64_t points_dropped = 0;
  std::vector<double> plan_latency_s;  // wall time, request sent to answer, for answers with a plan
  std::string session_id;
  bool connected = false;
  bool goal_reached = false;
};

class Bridge {
 public:
  // Validates the options and starts the link thread (which connects in
  // the background).
  static absl::StatusOr<std::unique_ptr<Bridge>> Start(BridgeOptions options, std::shared_ptr<spdlog::logger> log);
  ~Bridge();
  Bridge(const Bridge&) = delete;
  Bridge& operator=(const Bridge&) = delete;

  // The vehicle's state estimate at stamp_s (vehicle time, which drives
  // the bridge's clock).
  void OnOdometry(const State& measured, double yaw_rad, double stamp_s);
  // A point cloud in the sensor frame with the sensor's pose at capture.
  absl::Status OnScan(const std::vector<Point3f>& cloud_sensor, const Eigen::Isometry3d& world_from_sensor,
                      double stamp_s);
  // A depth image with the optical frame's pose at capture.
  absl::Status OnDepth(const DepthImage& image, const PinholeIntrinsics& intrinsics,
                       const Eigen::Isometry3d& world_from_optical, double stamp_s);
  // The setpoint for the autopilot now.
  Setpoint Tick(double now_s);

  // Lockstep: blocks until every scan handed in has been answered, or the
  // link is down, or the timeout passed; true unless it timed out.
  bool Flush(std::chrono::duration<double> timeout);

  BridgeStats Stats() const;
  FlightState flight_state() const;

 private:
  struct Scan {
    std::vector<Point3f> points_world;
    Vec3 origin_m = Vec3::Zero();
    double stamp_s = 0.0;
    Eigen::Quaterniond orientation = Eigen::Quaterniond::Identity();
  };
  struct InFlight {
    Scan scan;
    bool has_scan = false;
    std::chrono::steady_clock::time_point sent;
  };

  Bridge(BridgeOptions options, std::shared_ptr<spdlog::logger> log);
  void Run();
  absl::Status EnsureSession(client::Client& client);
  absl::Status RunStream(client::Client& client);
  v1::NavigateRequest NextRequestLocked(bool first);
  void DeliverLocked(const v1::NavigateResponse& resp);
  void QueueScanLocked(Scan scan);
  void LinkDownLocked();
  void Advance(double stamp_s);

  BridgeOptions options_;
  std::shared_ptr<spdlog::logger> log_;
  v1::SessionParams session_params_;

  mutable std::mutex mutex_;
  std::condition_variable cv_;
  bool stopping_ = false;
  double clock_s_ = 0.0;
  State measured_;
  double measured_yaw_rad_ = 0.0;
  bool have_odometry_ = false;
  TrajectoryServer trajectory_;
  std::optional<Scan> pending_;
  std::deque<InFlight> in_flight_;
  std::deque<Scan> recent_;
  bool recreate_ = false;
  bool ever_connected_ = false;
  // Vehicle time of the next reconnection attempt while the link is down.
  double retry_at_s_ = std::numeric_limits<double>::infinity();
  double last_request_clock_s_ = -1e9;
  BridgeStats stats_;
  Rng rng_;
  std::thread link_;
};

}  // namespace aloft::bridge
