// Closed-loop flights through an unknown forest: the simulator, the bridge
// and aloftd's server object in-process on a loopback port, in lockstep.
#include <cstdio>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "clients/sim/flight.h"
#include "clients/sim/teach.h"
#include "server/server.h"

namespace aloft::sim {
namespace {

class ClosedLoopTest : public ::testing::Test {
 protected:
  void StartServer(int port = 0) {
    auto config = server::ParseConfig("", {"listen_address=127.0.0.1:" + std::to_string(port)});
    ASSERT_TRUE(config.ok()) << config.status();
    auto s = server::AloftServer::Start(*config, server_log_);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    port_ = server_->port();
  }
  void SetUp() override {
    server_log_ = std::make_shared<spdlog::logger>("aloftd");
    server_log_->set_level(spdlog::level::warn);
    log_ = spdlog::stderr_color_mt("flight-" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    log_->set_level(spdlog::level::info);
    StartServer();
  }
  void TearDown() override { spdlog::drop(log_->name()); }

  bridge::BridgeOptions Bridge(v1::PlannerKind planner, const ForestScenario& scenario) {
    bridge::BridgeOptions b;
    b.server_address = "127.0.0.1:" + std::to_string(port_);
    b.planner = planner;
    b.session = ScenarioSession(scenario, planner, 0.1, 0.3, 2.0, 2.0);
    return b;
  }

  // A flight through the short forest of seed 3 against this server.
  absl::StatusOr<FlightReport> FlyShort(v1::PlannerKind planner, const FlightOptions& options) {
    const ForestScenario scenario = ShortScenario();
    return Fly(BuildWorld(scenario, 3), scenario, Bridge(planner, scenario), options, log_);
  }

  std::shared_ptr<spdlog::logger> server_log_, log_;
  std::unique_ptr<server::AloftServer> server_;
  int port_ = 0;
};

// min_filter_ratio: returns per point sent (the depth camera's 19 200
// pixels a frame shrink by more than the LiDAR's sparser returns).
void ExpectCleanFlight(const FlightReport& r, double min_filter_ratio = 3.0) {
  std::printf("%s\n", Summary(r).c_str());

  EXPECT_TRUE(r.reached) << r.end;
  EXPECT_EQ(r.collisions, 0);
  EXPECT_GT(r.min_clearance_m, 0.0);
  EXPECT_EQ(r.trajectories_refused, 0u);
  // Every trajectory flown came with a passing verification report that
  // certified clearance and the session's 2 m/s and 2 m/s^2 (within the
  // verifier's relative tolerance).
  EXPECT_GT(r.trajectories_flown, 0u);
  EXPECT_EQ(r.flown_without_clearance_check, 0u);
  EXPECT_GE(r.verified_min_clearance_m, 0.0);
  EXPECT_LE(r.verified_max_speed_mps, 2.0 * (1.0 + 1e-6));
  EXPECT_LE(r.verified_max_acceleration_mps2, 2.0 * (1.0 + 1e-6));
  EXPECT_EQ(r.failsafes, 0) << "the setpoint stream never stopped";
  EXPECT_GT(r.replans, 2u);
  EXPECT_LT(r.uplink_points_sent_per_s * min_filter_ratio, r.uplink_points_in_per_s) << "the PCL filter shrinks the uplink";
}

TEST_F(ClosedLoopTest, GradientThroughAnUnknownForest) {
  FlightOptions options;
  options.max_flight_s = 40.0;
  auto report = FlyShort(v1::GRADIENT, options);
  ASSERT_TRUE(report.ok()) << report.status();
  ExpectCleanFlight(*report);
  // Local plans from a moving vehicle on one trapezoidal profile, not
  // stopping at every execution horizon (1.08 m/s along a detoured 24 m
  // here, at a 2 m/s limit; 0.6 m/s before).
  EXPECT_GT(report->mean_speed_mps, 0.8);
  // Lockstep: the same seed flies the same flight.
  auto again = FlyShort(v1::GRADIENT, options);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->flight_s, report->flight_s);
  EXPECT_EQ(again->path_m, report->path_m);
  EXPECT_EQ(again->replans, report->replans);
}

TEST_F(ClosedLoopTest, LidarOnlyThroughAnUnknownForest) {
  FlightOptions options;
  options.max_flight_s = 40.0;
  options.depth_camera = false;
  options.lidar = true;  // 16 beams, 10 Hz, 10 m
  auto report = FlyShort(v1::GRADIENT, options);
  ASSERT_TRUE(report.ok()) << report.status();
  ExpectCleanFlight(*report, 2.0);
}

TEST_F(ClosedLoopTest, PointCloudRrtThroughAnUnknownForest) {
  FlightOptions options;
  // Space-time optimized sphere-corridor trajectories (1.1-1.2 m/s here;
  // 0.3-0.4 m/s with the single-shot allocation).
  options.max_flight_s = 60.0;
  auto report = FlyShort(v1::POINT_CLOUD_RRT, options);
  ASSERT_TRUE(report.ok()) << report.status();
  ExpectCleanFlight(*report);
  EXPECT_GT(report->mean_speed_mps, 0.7);
}

// Teach and repeat (thesis ch. 7) closed loop: the path along the short
// forest's lane taught from the pilot's camera views, then a column is
// stood on it, which the repeat flight's camera sees and the local
// B-spline replanner goes around; the flight reaches the taught path's end
// with no collision, every trajectory flown verified.
TEST_F(ClosedLoopTest, TeachRepeatAroundAColumnAddedAfterTeaching) {
  const ForestScenario short_forest = ShortScenario();
  const std::vector<Vec3> path = {short_forest.start_m, short_forest.goal_m};
  RepeatFlightOptions ro;
  ro.columns = 1;
  auto flight = PrepareRepeatFlight(short_forest, 3, path, "127.0.0.1:" + std::to_string(port_), ro);
  ASSERT_TRUE(flight.ok()) << flight.status();
  const TeachReport* taught = &flight->taught;
  const ForestScenario& scenario = flight->scenario;
  EXPECT_GE(taught->polytopes, 1);
  EXPECT_GT(taught->points_uploaded, 0u);
  std::printf("taught %d poses from %d views: %d polytopes, repeat %.2f s over %.2f m (map %.1f s, teach %.1f s, "
              "plan %.1f s)\n",
              taught->poses, taught->views, taught->polytopes, taught->repeat_duration_s, taught->repeat_length_m,
              taught->map_s, taught->teach_s, taught->plan_s);

  EXPECT_TRUE(flight->world.SolidAt(0.5 * (scenario.start_m + scenario.goal_m)));
  EXPECT_EQ(flight->bridge.existing_session_id, taught->session_id);
  FlightOptions options;
  options.max_flight_s = 40.0;
  auto report = Fly(flight->world, scenario, flight->bridge, options, log_);
  ASSERT_TRUE(report.ok()) << report.status();
  std::printf("%s\n", Summary(*report).c_str());
  EXPECT_TRUE(report->reached) << report->end;
  EXPECT_EQ(report->collisions, 0);
  EXPECT_GT(report->min_clearance_m, 0.0);
  EXPECT_EQ(report->sessions_created, 0u);  // the taught session
  EXPECT_EQ(report->trajectories_refused, 0u);
  EXPECT_EQ(report->flown_without_clearance_check, 0u);
  EXPECT_GE(report->verified_min_clearance_m, 0.0);
  EXPECT_LE(report->verified_max_speed_mps, 2.0 * (1.0 + 1e-6));
  EXPECT_LE(report->verified_max_acceleration_mps2, 2.0 * (1.0 + 1e-6));
  // The repeat trajectory, then at least one local plan around the column.
  EXPECT_GE(report->trajectories_flown, 2u);
  EXPECT_EQ(report->failsafes, 0);
}

// aloftd restarted in the middle of a repeat flight loses the taught
// session, and with it what was taught: the bridge does not re-create it
// (a fresh session knows no taught path), so the vehicle holds where it
// braked, without a collision or a failsafe, until the flight's time runs
// out (docs/vehicle.md).
TEST_F(ClosedLoopTest, ARepeatFlightWhoseTaughtSessionIsLostHolds) {
  const ForestScenario short_forest = ShortScenario();
  RepeatFlightOptions ro;
  ro.columns = 0;
  auto flight = PrepareRepeatFlight(short_forest, 3, {short_forest.start_m, short_forest.goal_m},
                                    "127.0.0.1:" + std::to_string(port_), ro);
  ASSERT_TRUE(flight.ok()) << flight.status();
  FlightOptions options;
  options.max_flight_s = 12.0;  // the repeat trajectory takes ~9.6 s
  const int port = port_;
  bool restarted = false;
  options.on_tick = [&](double t, const bridge::Bridge&) {
    if (t >= 2.0 && server_ && !restarted) {
      server_->Shutdown(std::chrono::seconds(0));
      server_.reset();
    }
    if (t >= 3.0 && !restarted) {
      StartServer(port);
      restarted = true;
    }
  };
  auto report = Fly(flight->world, flight->scenario, flight->bridge, options, log_);
  ASSERT_TRUE(report.ok()) << report.status();
  std::printf("%s\n", Summary(*report).c_str());
  EXPECT_TRUE(restarted);
  EXPECT_FALSE(report->reached);
  EXPECT_EQ(report->collisions, 0);
  EXPECT_EQ(report->failsafes, 0);
  EXPECT_EQ(report->sessions_created, 0u);  // never a fresh, untaught one
  EXPECT_GE(report->reconnects, 1u);
  EXPECT_LT(report->path_m, 0.8 * flight->taught.repeat_length_m);
}

// aloftd goes away mid-flight (the server object shut down with no grace:
// its connections drop, as when the process dies) and stays away.
TEST_F(ClosedLoopTest, ServerKilledMidFlightHolds) {
  FlightOptions options;
  options.max_flight_s = 12.0;
  const double kill_s = 6.0;
  double hold_s = -1.0;
  options.on_tick = [&](double t, const bridge::Bridge& bridge) {
    if (t >= kill_s && server_) {
      server_->Shutdown(std::chrono::seconds(0));
      server_.reset();
    }
    if (t >= kill_s && hold_s < 0 && bridge.flight_state() == bridge::FlightState::kHold) hold_s = t;
  };
  auto report = FlyShort(v1::GRADIENT, options);
  ASSERT_TRUE(report.ok()) << report.status();
  std::printf("%s\n", Summary(*report).c_str());
  EXPECT_EQ(report->collisions, 0);
  EXPECT_EQ(report->failsafes, 0) << "setpoints kept coming while the server was gone";
  ASSERT_GE(hold_s, kill_s) << "HOLD after the kill";
  EXPECT_LE(hold_s - kill_s, 1.0) << "HOLD within 1 s of sim time";
  // Where it was at the kill, how far it went while braking, and how still
  // it hovered after.
  std::size_t k = 0;
  while (report->t_s[k] < kill_s) ++k;
  const Vec3 at_kill = report->position_m[k];
  // The speed at the kill (setpoint-rate samples), for the braking distance.
  const double speed_mps =
      (report->position_m[k + 1] - report->position_m[k - 1]).norm() / (report->t_s[k + 1] - report->t_s[k - 1]);
  std::size_t rest = k;
  while (rest + 1 < report->t_s.size() && report->t_s[rest] < hold_s + 1.0) ++rest;  // braked by then
  double travel = 0.0, hover = 0.0;
  for (std::size_t i = k; i < report->t_s.size(); ++i) {
    travel = std::max(travel, (report->position_m[i] - at_kill).norm());
    if (i >= rest) hover = std::max(hover, (report->position_m[i] - report->position_m[rest]).norm());
    EXPECT_NE(report->state[i], bridge::FlightState::kFollowing) << "t = " << report->t_s[i];
  }
  std::printf("HOLD %.2f s after the kill at %.2f m/s; %.3f m from where it was at the kill; hovered within %.3f m\n",
              hold_s - kill_s, speed_mps, travel, hover);
  EXPECT_LT(hover, 0.3);
  // Braking along the verified path at the trajectory server's 3 m/s^2
  // from the speed it had, plus 0.3 m for the HOLD's latency and the
  // controller's lag.
  EXPECT_LT(travel, speed_mps * speed_mps / (2.0 * 3.0) + 0.3);
  EXPECT_FALSE(report->reached);
}

// aloftd comes back (empty: the session is gone): the bridge re-creates
// the session, re-uploads its recent scans and finishes the mission.
TEST_F(ClosedLoopTest, ServerRestartedMidFlightTheMissionFinishes) {
  FlightOptions options;
  options.max_flight_s = 60.0;
  const int port = port_;
  bool restarted = false;
  options.on_tick = [&](double t, const bridge::Bridge&) {
    if (t >= 6.0 && server_ && !restarted) {
      server_->Shutdown(std::chrono::seconds(0));
      server_.reset();
    }
    if (t >= 8.0 && !restarted) {
      StartServer(port);
      restarted = true;
    }
  };
  auto report = FlyShort(v1::GRADIENT, options);
  ASSERT_TRUE(report.ok()) << report.status();
  std::printf("%s\n", Summary(*report).c_str());
  EXPECT_TRUE(restarted);
  EXPECT_TRUE(report->reached) << report->end;
  EXPECT_EQ(report->collisions, 0);
  EXPECT_EQ(report->sessions_created, 2u);
  EXPECT_GE(report->reconnects, 1u);
  EXPECT_GT(report->scans_resent, 0u);
}

TEST_F(ClosedLoopTest, FiftyMillisecondsOfLinkDelayStayCollisionFree) {
  FlightOptions options;
  options.max_flight_s = 40.0;
  options.link_delay_s = 0.05;
  auto report = FlyShort(v1::GRADIENT, options);
  ASSERT_TRUE(report.ok()) << report.status();
  ExpectCleanFlight(*report);
}

}  // namespace
}  // namespace aloft::sim
