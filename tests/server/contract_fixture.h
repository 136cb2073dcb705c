// The contract tests' fixture: aloftd's server object on a free loopback
// port with its log captured, driven by the generated stub and the C++ client.
#pragma once

#include <chrono>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <spdlog/sinks/base_sink.h>
#include <spdlog/spdlog.h>

#include "clients/cpp/client.h"
#include "planners/common/rng.h"
#include "planners/map/forest.h"
#include "server/convert/convert.h"
#include "server/server.h"

namespace aloft {

using ::testing::HasSubstr;
using namespace std::chrono_literals;

// A log sink that keeps every line, for tests that read what aloftd logged.
class CapturedLog final : public spdlog::sinks::base_sink<std::mutex> {
 public:
  std::string Text() {
    std::lock_guard<std::mutex> lock(mutex_);
    return text_;
  }

 protected:
  void sink_it_(const spdlog::details::log_msg& msg) override {
    spdlog::memory_buf_t line;
    formatter_->format(msg, line);
    text_.append(line.data(), line.size());
  }
  void flush_() override {}

 private:
  std::string text_;
};

// A 20 x 20 x 4 m session at 0.2 m, robot radius 0.3 m, 2 m/s and 2 m/s^2.
inline v1::SessionParams BaseParams() {
  v1::SessionParams p;
  p.set_vehicle("test");
  p.mutable_bounds()->mutable_max_m()->set_x(20);
  p.mutable_bounds()->mutable_max_m()->set_y(20);
  p.mutable_bounds()->mutable_max_m()->set_z(4);
  p.set_resolution_m(0.2);
  p.set_robot_radius_m(0.3);
  p.mutable_limits()->set_max_speed_mps(2.0);
  p.mutable_limits()->set_max_acceleration_mps2(2.0);
  return p;
}

// Params of a 20 x 20 x 4 m session with raw points and an ESDF at 0.2 m,
// robot radius 0.25 m, 2 m/s and 2 m/s^2.
inline v1::SessionParams ForestParams(const std::string& vehicle) {
  v1::SessionParams params = BaseParams();
  params.set_vehicle(vehicle);
  params.set_robot_radius_m(0.25);
  params.add_layers(v1::MAP_LAYER_RAW_POINTS);
  params.add_layers(v1::MAP_LAYER_ESDF);
  return params;
}

// 60 pillars over those bounds, a lane kept clear_m clear along y = 10.
inline Forest LaneForest(std::uint64_t seed, double clear_m) {
  ForestOptions fo;
  fo.bounds = {Vec3(0, 0, 0), Vec3(20, 20, 4)};
  fo.pillar_count = 60;
  fo.max_height_m = 4.0;
  fo.keep_clear_path_m = {Vec3(1, 10, 1.5), Vec3(19, 10, 1.5)};
  fo.keep_clear_m = clear_m;
  Rng rng(seed);
  return GenerateForest(fo, rng);
}

// A session of ForestParams with a LaneForest (1 m lane) uploaded.
inline std::string ForestSession(client::Client& client, std::uint64_t seed, Forest* forest_out = nullptr) {
  auto info = client.CreateSession(ForestParams("fmm"));
  EXPECT_TRUE(info.ok()) << info.status();
  Forest forest = LaneForest(seed, 1.0);
  auto up = client.UploadPoints(info->session_id(), forest.cloud);
  EXPECT_TRUE(up.ok()) << up.status();
  if (forest_out != nullptr) *forest_out = std::move(forest);
  return info->session_id();
}

// A start-to-goal request along the forest session's lane, native form on.
inline v1::PlanTrajectoryRequest LaneRequest(const std::string& id, v1::PlannerKind planner) {
  v1::PlanTrajectoryRequest req;
  req.set_session_id(id);
  req.set_planner(planner);
  req.set_include_native(true);
  convert::ToProto(Vec3(1, 10, 1.5), req.mutable_start()->mutable_position_m());
  convert::ToProto(Vec3(19, 10, 1.5), req.mutable_goal()->mutable_position_m());
  return req;
}

// MIN_SNAP_WAYPOINTS across the base session, through one waypoint.
inline v1::PlanTrajectoryRequest MinSnapRequest(const std::string& id) {
  v1::PlanTrajectoryRequest req;
  req.set_session_id(id);
  req.set_planner(v1::MIN_SNAP_WAYPOINTS);
  convert::ToProto(Vec3(2, 10, 1.5), req.mutable_start()->mutable_position_m());
  convert::ToProto(Vec3(18, 10, 1.5), req.mutable_goal()->mutable_position_m());
  convert::ToProto(Vec3(10, 12, 2.0), req.add_waypoints_m());
  return req;
}

class ContractTest : public ::testing::Test {
 protected:
  void StartServer(std::vector<std::string> overrides = {}) {
    overrides.push_back("listen_address=127.0.0.1:0");
    auto config = server::ParseConfig("", overrides);
    ASSERT_TRUE(config.ok()) << config.status();
    log_text_ = std::make_shared<CapturedLog>();
    auto log = std::make_shared<spdlog::logger>("test", log_text_);
    auto s = server::AloftServer::Start(*config, log);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    address_ = "127.0.0.1:" + std::to_string(server_->port());
    channel_ = grpc::CreateChannel(address_, grpc::InsecureChannelCredentials());
    stub_ = v1::Planner::NewStub(channel_);
    client_ = std::make_unique<client::Client>(channel_);
  }
  void SetUp() override { StartServer(); }

  static v1::SessionParams Params() { return BaseParams(); }

  std::string NewSession() {
    auto info = client_->CreateSession(Params());
    EXPECT_TRUE(info.ok()) << info.status();
    return info.ok() ? info->session_id() : "";
  }

  // n distinct points 0.1 m apart (four times the raw layer's default
  // spacing at 0.1 m resolution: none is merged), 100 to a row at height z.
  static std::vector<Point3f> Grid(std::size_t n, float z = 1.0f) {
    std::vector<Point3f> out;
    for (std::size_t i = 0; i < n; ++i) {
      out.emplace_back(0.05f + 0.1f * static_cast<float>(i % 100), 0.05f + 0.1f * static_cast<float>(i / 100), z);
    }
    return out;
  }

  static void Set(v1::Vec3* v, double x, double y, double z) {
    v->set_x(x);
    v->set_y(y);
    v->set_z(z);
  }

  static v1::PlanTrajectoryRequest PlanRequest(const std::string& id) { return MinSnapRequest(id); }

  // A deadline-bounded context for stub calls.
  static void Deadline(grpc::ClientContext* ctx, std::chrono::milliseconds in = 10s) {
    ctx->set_deadline(std::chrono::system_clock::now() + in);
  }

  grpc::Status Upload(const std::vector<v1::PointCloudChunk>& chunks, v1::UploadPointCloudResponse* resp) {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    auto writer = stub_->UploadPointCloud(&ctx, resp);
    for (const auto& c : chunks) {
      if (!writer->Write(c)) break;
    }
    writer->WritesDone();
    return writer->Finish();
  }

  static v1::PointCloudChunk Chunk(const std::string& id, const std::vector<Point3f>& points,
                                   std::uint64_t expected = 0) {
    v1::PointCloudChunk c;
    if (!id.empty()) {
      c.mutable_header()->set_session_id(id);
      c.mutable_header()->set_expected_points(expected);
    }
    c.set_xyz_f32(client::PackXyzF32(points.data(), points.size()));
    return c;
  }

  std::uint64_t PointCount(const std::string& id) {
    auto info = client_->GetMapInfo(id);
    EXPECT_TRUE(info.ok()) << info.status();
    return info.ok() ? info->layers(0).element_count() : 0;
  }

  // What the server has logged so far (the sink flushes every line).
  std::string Log() const { return log_text_->Text(); }

  std::shared_ptr<CapturedLog> log_text_;
  std::unique_ptr<server::AloftServer> server_;
  std::string address_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Planner::Stub> stub_;
  std::unique_ptr<client::Client> client_;
};

// A long job on a session's strand: re-timing a planned trajectory by the
// SOCP (rho > 0: reachability would take milliseconds) on a grid of 8 000
// cells keeps it busy for seconds. It is started at
// construction (and given 300 ms to begin running) and cancelled by Cancel
// or at destruction, so that tests do not depend on how fast the solver is.
class LongJob {
 public:
  // `token`: the bearer token of a server with auth.tokens_file;
  // `server_killed`: the test kills the server under the job (its call
  // then ends UNAVAILABLE).
  LongJob(v1::Planner::Stub& stub, client::Client& client, const std::string& session_id,
          const std::string& token = "", bool server_killed = false) {
    v1::PlanTrajectoryRequest plan_req = MinSnapRequest(session_id);
    auto plan = client.PlanTrajectory(plan_req);
    EXPECT_TRUE(plan.ok()) << plan.status();
    ctx_.set_deadline(std::chrono::system_clock::now() + 120s);
    if (!token.empty()) ctx_.AddMetadata("authorization", "Bearer " + token);
    thread_ = std::thread([this, &stub, session_id, server_killed,
                           trajectory = plan.ok() ? plan->trajectory() : v1::Trajectory()] {
      v1::OptimizeTimeRequest req;
      req.set_session_id(session_id);
      *req.mutable_trajectory() = trajectory;
      req.set_grid_points(static_cast<std::uint32_t>(8000 / std::max(1, trajectory.pieces_size())));
      req.set_rho(1e-9);
      v1::OptimizeTimeResponse resp;
      const grpc::Status status = stub.OptimizeTime(&ctx_, req, &resp);
      EXPECT_TRUE(status.ok() || status.error_code() == grpc::StatusCode::CANCELLED ||
                  (server_killed && status.error_code() == grpc::StatusCode::UNAVAILABLE))
          << status.error_message();
    });
    std::this_thread::sleep_for(300ms);
  }
  ~LongJob() { Cancel(); }
  void Cancel() {
    ctx_.TryCancel();
    if (thread_.joinable()) thread_.join();
  }

 private:
  grpc::ClientContext ctx_;
  std::thread thread_;
};

#define EXPECT_CODE(status, code_, substring)                                      \
  do {                                                                            \
    const auto& st_ = (status);                                                   \
    EXPECT_EQ(st_.code(), absl::StatusCode::code_) << st_;                        \
    EXPECT_THAT(std::string(st_.message()), HasSubstr(substring));                \
  } while (false)

}  // namespace aloft
