// Closed-loop flights through an unknown forest: the simulator, the bridge
// and aloftd's server object in-process on a loopback port, in lockstep.
#include <cstdio>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "clients/sim/flight.h"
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

  std::shared_ptr<spdlog::logger> server_log_, log_;
  std::unique_ptr<server::AloftServer> server_;
  int port_ = 0;
};

void ExpectCleanFlight(const FlightReport& r) {
  std::printf("%s\n", Summary(r).c_str());

  EXPECT_TRUE(r.reached) << r.end;
  EXPECT_EQ(r.collisions, 0);
  EXPECT_GT(r.min_clearance_m, 0.0);
  EXPECT_EQ(r.trajectories_refused, 0u);
  EXPECT_EQ(r.failsafes, 0) << "the setpoint stream never stopped";
  EXPECT_GT(r.replans, 2u);
  EXPECT_LT(r.uplink_points_sent_per_s * 3, r.uplink_points_in_per_s) << "the PCL filter shrinks the uplink";
}

TEST_F(ClosedLoopTest, GradientThroughAnUnknownForest) {
  const ForestScenario scenario = ShortScenario();
  const World world = BuildWorld(scenario, 3);
  FlightOptions options;
  options.max_flight_s = 40.0;
  auto report = Fly(world, scenario, Bridge(v1::GRADIENT, scenario), options, log_);
  ASSERT_TRUE(report.ok()) << report.status();
  ExpectCleanFlight(*report);
  EXPECT_GT(report->mean_speed_mps, 0.5);
}

TEST_F(ClosedLoopTest, PointCloudRrtThroughAnUnknownForest) {
  const ForestScenario scenario = ShortScenario();
  const World world = BuildWorld(scenario, 3);
  FlightOptions options;
  // The ch. 5 planner's trajectories are slow to fly (0.3-0.4 m/s here;
  // issue #21 is about that): it gets more time.
  options.max_flight_s = 90.0;
  auto report = Fly(world, scenario, Bridge(v1::POINT_CLOUD_RRT, scenario), options, log_);
  ASSERT_TRUE(report.ok()) << report.status();
  ExpectCleanFlight(*report);
  EXPECT_GT(report->mean_speed_mps, 0.2);
}

}  // namespace
}  // namespace aloft::sim
