// The v1 contract through a real channel: aloftd's server object on a free
// loopback port, driven by the generated stub and the C++ client.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <thread>
#include <tuple>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <spdlog/spdlog.h>

#include "absl/strings/str_format.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "planners/map/forest.h"
#include "planners/map/kd_tree.h"
#include "planners/map/occupancy.h"
#include "server/convert/convert.h"
#include "tests/server/contract_fixture.h"

namespace aloft {
namespace {

TEST_F(ContractTest, HealthIsServing) {
  auto health = grpc::health::v1::Health::NewStub(channel_);
  grpc::ClientContext ctx;
  Deadline(&ctx);
  grpc::health::v1::HealthCheckResponse resp;
  ASSERT_TRUE(health->Check(&ctx, {}, &resp).ok());
  EXPECT_EQ(resp.status(), grpc::health::v1::HealthCheckResponse::SERVING);
}

TEST_F(ContractTest, SessionLifecycle) {
  const std::string id = NewSession();
  auto got = client_->GetSession(id);
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->params().vehicle(), "test");
  EXPECT_EQ(got->params().layers(0), v1::MAP_LAYER_RAW_POINTS);
  EXPECT_GT(got->idle_ttl_s(), 0);
  const std::string other = NewSession();
  auto list = client_->ListSessions();
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list->size(), 2u);
  EXPECT_TRUE(client_->DeleteSession(id).ok());
  EXPECT_CODE(client_->GetSession(id).status(), kNotFound, id);
  EXPECT_CODE(client_->DeleteSession(id), kNotFound, id);
  EXPECT_EQ(client_->ListSessions()->size(), 1u);
}

TEST_F(ContractTest, RequestIdIsEchoed) {
  grpc::ClientContext ctx;
  Deadline(&ctx);
  ctx.AddMetadata("x-request-id", "mission-42");
  v1::ListSessionsResponse resp;
  ASSERT_TRUE(stub_->ListSessions(&ctx, {}, &resp).ok());
  const auto& md = ctx.GetServerInitialMetadata();
  const auto it = md.find("x-request-id");
  ASSERT_NE(it, md.end());
  EXPECT_EQ(std::string(it->second.data(), it->second.size()), "mission-42");
}

TEST_F(ContractTest, BadSessionParamsAreInvalidArgument) {
  auto p = Params();
  p.mutable_bounds()->mutable_min_m()->set_x(std::nan(""));
  EXPECT_CODE(client_->CreateSession(p).status(), kInvalidArgument, "bounds.min_m");
  p = Params();
  p.mutable_limits()->set_max_speed_mps(0);
  EXPECT_CODE(client_->CreateSession(p).status(), kInvalidArgument, "max_speed_mps");
  p = Params();
  p.set_resolution_m(10);
  EXPECT_CODE(client_->CreateSession(p).status(), kInvalidArgument, "resolution_m");
  p = Params();
  p.clear_limits();
  EXPECT_CODE(client_->CreateSession(p).status(), kInvalidArgument, "limits");
  p = Params();
  p.set_raw_point_spacing_m(0.3);  // above the 0.2 m resolution
  EXPECT_CODE(client_->CreateSession(p).status(), kInvalidArgument, "raw_point_spacing_m");
  p.set_raw_point_spacing_m(-0.01);
  EXPECT_CODE(client_->CreateSession(p).status(), kInvalidArgument, "raw_point_spacing_m");
  p = Params();
  p.add_layers(static_cast<v1::MapLayer>(77));
  EXPECT_CODE(client_->CreateSession(p).status(), kInvalidArgument, "unknown map layer");
  grpc::ClientContext ctx;
  Deadline(&ctx);
  v1::CreateSessionResponse resp;
  EXPECT_EQ(stub_->CreateSession(&ctx, {}, &resp).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
}

TEST_F(ContractTest, UploadCountsAndDropsBadPoints) {
  const std::string id = NewSession();
  const float nan = std::nanf("");
  std::vector<Point3f> points = {{1, 1, 1}, {2, 2, 2}, {nan, 0, 0}, {1, 1, 1e9f}, {100, 1, 1}};
  v1::UploadPointCloudResponse resp;
  ASSERT_TRUE(Upload({Chunk(id, points, 5)}, &resp).ok());
  EXPECT_EQ(resp.points_received(), 5u);
  EXPECT_EQ(resp.points_accepted(), 2u);
  EXPECT_EQ(resp.points_dropped_non_finite(), 1u);
  EXPECT_EQ(resp.points_dropped_out_of_bounds(), 2u);
  EXPECT_EQ(resp.session_point_count(), 2u);

  // Several chunks, appended; then replaced.
  auto more = client_->UploadPoints(id, Grid(1000));
  ASSERT_TRUE(more.ok()) << more.status();
  EXPECT_EQ(more->session_point_count(), 1002u);
  EXPECT_EQ(more->points_merged(), 0u);
  // The same point 1000 times, and points within the raw layer's spacing
  // (a quarter of the 0.2 m resolution) of one already kept, are merged:
  // the layer keeps one, and reports how far a merged point lay from it.
  const double spacing_m = client_->GetSession(id)->params().raw_point_spacing_m();
  EXPECT_NEAR(spacing_m, 0.05, 1e-12);
  std::vector<Point3f> repeated(1000, Point3f(5, 5, 3));
  repeated.emplace_back(0.05f, 0.05f, 1.04f);  // 0.04 m from the first grid point: merged
  repeated.emplace_back(0.05f, 0.05f, 0.94f);  // 0.06 m: kept
  more = client_->UploadPoints(id, repeated);
  ASSERT_TRUE(more.ok()) << more.status();
  EXPECT_EQ(more->points_accepted(), 1002u);
  EXPECT_EQ(more->points_merged(), 1000u);
  EXPECT_EQ(more->session_point_count(), 1004u);
  auto merged_info = client_->GetMapInfo(id);
  ASSERT_TRUE(merged_info.ok());
  EXPECT_NEAR(merged_info->layers(0).merge_offset_m(), 0.04, 1e-6);
  client::UploadOptions replace;
  replace.replace = true;
  more = client_->UploadPoints(id, {Point3f(3, 3, 3)}, replace);
  ASSERT_TRUE(more.ok());
  EXPECT_EQ(more->session_point_count(), 1u);
  EXPECT_EQ(client_->GetSession(id)->point_count(), 1u);
  auto info = client_->GetMapInfo(id);
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(info->layers(0).bounds().max_m().x(), 3.0);
}

TEST_F(ContractTest, RefusedUploadsLeaveTheMapIntact) {
  const std::string id = NewSession();
  ASSERT_TRUE(client_->UploadPoints(id, {Point3f(1, 1, 1), Point3f(2, 2, 2)}).ok());
  v1::UploadPointCloudResponse resp;
  // Empty stream: no header.
  EXPECT_CODE(client::FromGrpc(Upload({}, &resp)), kInvalidArgument, "no header");
  // Header, but no points.
  EXPECT_CODE(client::FromGrpc(Upload({Chunk(id, {})}, &resp)), kInvalidArgument, "no points");
  EXPECT_CODE(client_->UploadPoints(id, {}).status(), kInvalidArgument, "no points");
  // A chunk whose length is not a multiple of 12 bytes.
  auto chunk = Chunk(id, {Point3f(1, 2, 3), Point3f(4, 5, 6)});
  chunk.mutable_xyz_f32()->resize(20);
  EXPECT_CODE(client::FromGrpc(Upload({chunk}, &resp)), kInvalidArgument, "multiple of 12");
  // Fewer points than the header promised.
  EXPECT_CODE(client::FromGrpc(Upload({Chunk(id, {Point3f(1, 2, 3)}, 50)}, &resp)), kInvalidArgument,
              "truncated upload");
  // Header on a later chunk.
  EXPECT_CODE(client::FromGrpc(Upload({Chunk(id, {Point3f(1, 2, 3)}), Chunk(id, {Point3f(1, 2, 3)})}, &resp)),
              kInvalidArgument, "only the first chunk");
  // Unknown session, unknown frame.
  EXPECT_CODE(client::FromGrpc(Upload({Chunk("s-nope", {Point3f(1, 2, 3)})}, &resp)), kNotFound, "s-nope");
  auto framed = Chunk(id, {Point3f(1, 2, 3)});
  framed.mutable_header()->set_frame_id("body");
  EXPECT_CODE(client::FromGrpc(Upload({framed}, &resp)), kInvalidArgument, "frame_id");
  EXPECT_EQ(PointCount(id), 2u);
}

TEST_F(ContractTest, QuotaIsResourceExhaustedAndMapIntact) {
  server_.reset();
  StartServer({"sessions.max_points=100"});
  const std::string id = NewSession();
  ASSERT_TRUE(client_->UploadPoints(id, Grid(60, 1.0f)).ok());
  EXPECT_CODE(client_->UploadPoints(id, Grid(60, 2.0f)).status(), kResourceExhausted, "quota");
  EXPECT_EQ(PointCount(id), 60u);
  // The quota counts the points kept: the same 60 again merge into those.
  EXPECT_TRUE(client_->UploadPoints(id, Grid(60, 1.0f)).ok());
  EXPECT_EQ(PointCount(id), 60u);
  // One upload may not hold more than the quota, merged or not.
  EXPECT_CODE(client_->UploadPoints(id, std::vector<Point3f>(101, Point3f(1, 1, 1))).status(), kResourceExhausted,
              "quota");
  client::UploadOptions replace;
  replace.replace = true;
  EXPECT_TRUE(client_->UploadPoints(id, Grid(90, 2.0f), replace).ok());
  EXPECT_EQ(PointCount(id), 90u);
}

TEST_F(ContractTest, OversizeMessageIsRefused) {
  server_.reset();
  StartServer({"max_receive_message_bytes=65536"});
  const std::string id = NewSession();
  const std::vector<Point3f> big = Grid(10000);  // 120 kB in one message
  client::ClientOptions options;
  options.upload_chunk_bytes = 1 << 20;
  client::Client one_chunk(channel_, options);
  EXPECT_CODE(one_chunk.UploadPoints(id, big).status(), kResourceExhausted, "larger than max");
  options.upload_chunk_bytes = 32 << 10;  // the same cloud in chunks that fit
  client::Client chunked(channel_, options);
  EXPECT_TRUE(chunked.UploadPoints(id, big).ok());
  EXPECT_EQ(PointCount(id), 10000u);
}

TEST_F(ContractTest, PlanTrajectoryReturnsAVerifiedTrajectory) {
  const std::string id = NewSession();
  ForestOptions fo;
  fo.bounds = {Vec3(0, 0, 0), Vec3(20, 20, 4)};
  fo.pillar_count = 60;
  fo.keep_clear_path_m = {Vec3(2, 10, 1.5), Vec3(10, 12, 2.0), Vec3(18, 10, 1.5)};
  fo.keep_clear_m = 1.2;
  Rng rng(5);
  ASSERT_TRUE(client_->UploadPoints(id, GenerateForest(fo, rng).cloud).ok());

  auto req = PlanRequest(id);
  req.set_include_native(true);
  auto resp = client_->PlanTrajectory(req);
  ASSERT_TRUE(resp.ok()) << resp.status();
  const auto& env = resp->envelope();
  EXPECT_EQ(env.outcome(), v1::SUCCESS) << env.reason();
  const auto& rep = env.verification();
  EXPECT_TRUE(rep.passed());
  EXPECT_TRUE(rep.violations().empty());
  EXPECT_LE(rep.max_speed_mps(), 2.0 * (1 + 1e-6));
  EXPECT_LE(rep.max_acceleration_mps2(), 2.0 * (1 + 1e-6));
  EXPECT_TRUE(rep.clearance_checked());
  EXPECT_GE(rep.min_clearance_m(), 0.0);
  ASSERT_GE(rep.continuity_error_size(), 3);
  EXPECT_LT(rep.continuity_error(2), 1e-6);
  EXPECT_FALSE(env.timings().empty());
  ASSERT_EQ(env.solver_size(), 1);
  EXPECT_EQ(env.solver(0).status(), "SOLVED");

  // The universal form evaluates to the requested end points...
  auto traj = client::ToTrajectory(resp->trajectory());
  ASSERT_TRUE(traj.ok()) << traj.status();
  EXPECT_LT((traj->Evaluate(0) - Vec3(2, 10, 1.5)).norm(), 1e-9);
  EXPECT_LT((traj->Evaluate(traj->Duration()) - Vec3(18, 10, 1.5)).norm(), 1e-6);
  EXPECT_NEAR(traj->Duration(), rep.duration_s(), 1e-9);
  // ...and the native Bezier form is the same curve.
  ASSERT_EQ(resp->trajectory().bezier_size(), resp->trajectory().pieces_size());
  const auto& first = resp->trajectory().bezier(0);
  const auto& c0 = first.control_points_m(0);
  EXPECT_LT((Vec3(c0.x(), c0.y(), c0.z()) - Vec3(2, 10, 1.5)).norm(), 1e-9);

  // A request's limits override the session's (`rep` belongs to the
  // response about to be replaced: keep what is compared).
  const double default_duration_s = rep.duration_s();
  req.mutable_limits()->set_max_speed_mps(0.5);
  req.mutable_limits()->set_max_acceleration_mps2(0.5);
  resp = client_->PlanTrajectory(req);
  ASSERT_TRUE(resp.ok());
  EXPECT_LE(resp->envelope().verification().max_speed_mps(), 0.5 * (1 + 1e-6));
  EXPECT_GT(resp->envelope().verification().duration_s(), default_duration_s);
}

TEST_F(ContractTest, PlanTrajectoryBadInput) {
  const std::string id = NewSession();
  auto req = PlanRequest(id);
  req.mutable_start()->mutable_position_m()->set_y(std::nan(""));
  EXPECT_CODE(client_->PlanTrajectory(req).status(), kInvalidArgument, "start.position_m");
  req = PlanRequest(id);
  req.mutable_goal()->mutable_velocity_mps()->set_x(INFINITY);
  EXPECT_CODE(client_->PlanTrajectory(req).status(), kInvalidArgument, "goal.velocity_mps");
  req = PlanRequest(id);
  req.mutable_goal()->mutable_position_m()->set_x(25);
  EXPECT_CODE(client_->PlanTrajectory(req).status(), kOutOfRange, "outside the session's map bounds");
  req = PlanRequest(id);
  Set(req.mutable_waypoints_m(0), 10, -3, 1);
  EXPECT_CODE(client_->PlanTrajectory(req).status(), kOutOfRange, "waypoints_m[0]");
  req = PlanRequest(id);
  req.mutable_limits()->set_max_speed_mps(-1);
  EXPECT_CODE(client_->PlanTrajectory(req).status(), kInvalidArgument, "max_speed_mps");
  req = PlanRequest(id);
  Set(req.mutable_waypoints_m(0), 18, 10, 1.5);  // coincides with the goal
  EXPECT_CODE(client_->PlanTrajectory(req).status(), kInvalidArgument, "coincide");
  req = PlanRequest(id);
  req.set_planner(static_cast<v1::PlannerKind>(99));
  EXPECT_CODE(client_->PlanTrajectory(req).status(), kInvalidArgument, "unknown planner 99");
  req.set_planner(v1::PLANNER_KIND_UNSPECIFIED);
  EXPECT_CODE(client_->PlanTrajectory(req).status(), kInvalidArgument, "MIN_SNAP_WAYPOINTS");
  req.set_planner(v1::FMM_BEZIER);  // this session has no ESDF layer
  EXPECT_CODE(client_->PlanTrajectory(req).status(), kFailedPrecondition, "ESDF layer");
  req = PlanRequest("s-does-not-exist");
  EXPECT_CODE(client_->PlanTrajectory(req).status(), kNotFound, "s-does-not-exist");
}

TEST_F(ContractTest, OptimizeTimeRetimesAPlannedTrajectory) {
  const std::string id = NewSession();
  auto plan = client_->PlanTrajectory(PlanRequest(id));
  ASSERT_TRUE(plan.ok()) << plan.status();
  const double planned_s = plan->envelope().verification().duration_s();

  v1::OptimizeTimeRequest req;
  req.set_session_id(id);
  *req.mutable_trajectory() = plan->trajectory();
  req.set_grid_points(20);
  grpc::ClientContext ctx;
  Deadline(&ctx, 30s);
  v1::OptimizeTimeResponse resp;
  ASSERT_TRUE(stub_->OptimizeTime(&ctx, req, &resp).ok());
  const auto& env = resp.envelope();
  EXPECT_EQ(env.outcome(), v1::SUCCESS) << env.reason();
  const auto& rep = env.verification();
  EXPECT_TRUE(rep.passed());
  // Within the session's limits everywhere, continuous in position and
  // velocity at every joint, faster than the heuristic timing it came with.
  EXPECT_LE(rep.max_speed_mps(), 2.0 * (1 + 1e-5));
  EXPECT_LE(rep.max_acceleration_mps2(), 2.0 * (1 + 1e-5));
  EXPECT_LT(rep.continuity_error(0), 1e-6);
  EXPECT_LT(rep.continuity_error(1), 1e-4);
  EXPECT_LT(resp.total_time_s(), planned_s);
  EXPECT_EQ(resp.profile_size(), resp.trajectory().pieces_size());
  EXPECT_EQ(resp.trajectory().pieces_size(), 20 * plan->trajectory().pieces_size());
  auto traj = client::ToTrajectory(resp.trajectory());
  ASSERT_TRUE(traj.ok());
  EXPECT_NEAR(traj->Duration(), resp.total_time_s(), 1e-9);
  EXPECT_LT((traj->Evaluate(traj->Duration()) - Vec3(18, 10, 1.5)).norm(), 1e-6);
  // Minimum time without lambda_a: by reachability unless asked otherwise;
  // the SOCP (the thesis program) gives the same optimum to its margin.
  EXPECT_EQ(resp.method(), v1::REACHABILITY);
  EXPECT_EQ(env.timings(0).stage(), "time_optimal_reachability");
  EXPECT_EQ(env.solver(0).solver(), "aloft reachability");
  req.set_method(v1::SOCP);
  grpc::ClientContext socp_ctx;
  Deadline(&socp_ctx, 30s);
  v1::OptimizeTimeResponse socp;
  ASSERT_TRUE(stub_->OptimizeTime(&socp_ctx, req, &socp).ok());
  EXPECT_EQ(socp.envelope().outcome(), v1::SUCCESS) << socp.envelope().reason();
  EXPECT_TRUE(socp.envelope().verification().passed());
  EXPECT_EQ(socp.method(), v1::SOCP);
  EXPECT_EQ(socp.envelope().solver(0).solver(), "aloft conic IPM");
  EXPECT_NEAR(socp.total_time_s(), resp.total_time_s(), 1e-3 * resp.total_time_s());
  EXPECT_LE(resp.total_time_s(), socp.total_time_s());
  // Smoothness (rho > 0) is the SOCP's alone.
  req.clear_method();
  req.set_rho(0.01);
  grpc::ClientContext rho_ctx;
  Deadline(&rho_ctx, 30s);
  ASSERT_TRUE(stub_->OptimizeTime(&rho_ctx, req, &socp).ok());
  EXPECT_EQ(socp.method(), v1::SOCP);
  EXPECT_EQ(socp.envelope().outcome(), v1::SUCCESS) << socp.envelope().reason();
  req.set_method(v1::REACHABILITY);
  grpc::ClientContext refused_ctx;
  Deadline(&refused_ctx);
  EXPECT_CODE(client::FromGrpc(stub_->OptimizeTime(&refused_ctx, req, &resp)), kInvalidArgument, "REACHABILITY");
  req.clear_method();
  req.set_rho(0);
  // A SOCP request on a grid finer than the SOCP keeps its accuracy on:
  // answered by reachability, and said so.
  req.set_method(v1::SOCP);
  req.set_grid_points(400);
  grpc::ClientContext fine_ctx;
  Deadline(&fine_ctx, 30s);
  ASSERT_TRUE(stub_->OptimizeTime(&fine_ctx, req, &socp).ok());
  EXPECT_EQ(socp.envelope().outcome(), v1::SUCCESS) << socp.envelope().reason();
  EXPECT_EQ(socp.method(), v1::REACHABILITY);
  EXPECT_THAT(socp.envelope().reason(), HasSubstr("in place of SOCP"));
  req.clear_method();
  req.set_grid_points(20);

  // Boundary speeds no profile within the limits joins: 1 m from rest to
  // 2 m/s at 1 m/s^2 (it takes 2 m). An outcome, not an error or a wrong
  // answer.
  v1::OptimizeTimeRequest impossible;
  impossible.set_session_id(id);
  v1::PolynomialPiece* line = impossible.mutable_trajectory()->add_pieces();
  line->set_duration_s(1.0);
  for (const double c : {2.0, 1.0}) line->add_x(c);
  for (const double c : {10.0, 0.0}) line->add_y(c);
  for (const double c : {1.5, 0.0}) line->add_z(c);
  Set(impossible.mutable_goal()->mutable_velocity_mps(), 2, 0, 0);
  impossible.mutable_limits()->set_max_speed_mps(2);
  impossible.mutable_limits()->set_max_acceleration_mps2(1);
  grpc::ClientContext impossible_ctx;
  Deadline(&impossible_ctx);
  v1::OptimizeTimeResponse refused;
  ASSERT_TRUE(stub_->OptimizeTime(&impossible_ctx, impossible, &refused).ok());
  EXPECT_EQ(refused.envelope().outcome(), v1::INFEASIBLE) << refused.envelope().reason();
  EXPECT_THAT(refused.envelope().reason(), HasSubstr("the goal's"));
  EXPECT_EQ(refused.trajectory().pieces_size(), 0);

  // Bad input: a start velocity the curve cannot have, a malformed trajectory.
  req.mutable_start()->mutable_velocity_mps()->set_y(1.0);
  grpc::ClientContext ctx2;
  Deadline(&ctx2);
  EXPECT_CODE(client::FromGrpc(stub_->OptimizeTime(&ctx2, req, &resp)), kInvalidArgument, "tangent");
  req.clear_start();
  req.mutable_trajectory()->mutable_pieces(0)->add_x(1.0);
  grpc::ClientContext ctx3;
  Deadline(&ctx3);
  EXPECT_CODE(client::FromGrpc(stub_->OptimizeTime(&ctx3, req, &resp)), kInvalidArgument, "coefficients");
}

TEST_F(ContractTest, StartInCollisionIsFailedPrecondition) {
  const std::string id = NewSession();
  ASSERT_TRUE(client_->UploadPoints(id, {Point3f(2.1f, 10.0f, 1.5f)}).ok());
  EXPECT_CODE(client_->PlanTrajectory(PlanRequest(id)).status(), kFailedPrecondition,
              "start (2, 10, 1.5) is in collision");
}

TEST_F(ContractTest, AnObstacleOnTheRouteIsReportedNotHidden) {
  const std::string id = NewSession();
  // A wall across the route between the waypoint and the goal.
  std::vector<Point3f> wall;
  for (float y = 5; y <= 15; y += 0.1f) {
    for (float z = 0; z <= 4; z += 0.1f) wall.emplace_back(14.0f, y, z);
  }
  ASSERT_TRUE(client_->UploadPoints(id, wall).ok());
  auto resp = client_->PlanTrajectory(PlanRequest(id));
  ASSERT_TRUE(resp.ok()) << resp.status();
  EXPECT_EQ(resp->envelope().outcome(), v1::VERIFICATION_FAILED);
  EXPECT_FALSE(resp->envelope().verification().passed());
  EXPECT_LT(resp->envelope().verification().min_clearance_m(), 0.0);
  EXPECT_THAT(resp->envelope().reason(), HasSubstr("clearance"));
}

// A deadline already past when the call starts ends it on the client's side
// (gRPC's own check). The server's path, a deadline that passes while the
// request waits in its session's queue, is call_contract_test's
// AQueuedRequestPastItsDeadlineIsLoggedAsADeadlineNotACancel.
TEST_F(ContractTest, AnAlreadyExpiredDeadlineFailsTheCallOnTheClient) {
  const std::string id = NewSession();
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() - 1s);
  v1::PlanTrajectoryResponse resp;
  EXPECT_EQ(stub_->PlanTrajectory(&ctx, PlanRequest(id), &resp).error_code(),
            grpc::StatusCode::DEADLINE_EXCEEDED);
}

// A taught path along the forest session's lane, every 0.05 m.
std::vector<Vec3> LanePoses() {
  std::vector<Vec3> poses;
  for (double x = 1.0; x <= 19.0 + 1e-9; x += 0.05) poses.push_back(Vec3(x, 10, 1.5));
  return poses;
}

v1::TeachChunk TeachChunkOf(const std::string& id, const std::vector<Vec3>& poses, std::size_t from, std::size_t to) {
  v1::TeachChunk chunk;
  chunk.set_session_id(id);
  for (std::size_t i = from; i < to && i < poses.size(); ++i) {
    convert::ToProto(poses[i], chunk.add_poses()->mutable_position_m());
  }
  return chunk;
}

int TaughtPolytopes(v1::Planner::Stub& stub, const std::string& id, grpc::Status* status = nullptr) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 10s);
  v1::FindCorridorRequest req;
  req.set_session_id(id);
  req.set_method(v1::POLYTOPES);
  v1::FindCorridorResponse resp;
  const grpc::Status s = stub.FindCorridor(&ctx, req, &resp);
  if (status != nullptr) *status = s;
  return s.ok() ? resp.corridor().polytopes_size() : -1;
}

// Teaches LanePoses to the session in chunks of 50 and plans the repeat
// trajectory from the first pose.
void TeachLaneAndPlanRepeat(v1::Planner::Stub& stub, const std::string& id, v1::TeachResponse* taught,
                            v1::PlanRepeatResponse* repeat) {
  const std::vector<Vec3> poses = LanePoses();
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 30s);
  auto writer = stub.Teach(&ctx, taught);
  for (std::size_t i = 0; i < poses.size(); i += 50) ASSERT_TRUE(writer->Write(TeachChunkOf(i == 0 ? id : "", poses, i, i + 50)));
  writer->WritesDone();
  ASSERT_TRUE(writer->Finish().ok());
  ASSERT_EQ(taught->envelope().outcome(), v1::SUCCESS);
  ASSERT_GE(taught->corridor().polytopes_size(), 1);
  grpc::ClientContext rctx;
  rctx.set_deadline(std::chrono::system_clock::now() + 30s);
  v1::PlanRepeatRequest req;
  req.set_session_id(id);
  convert::ToProto(poses.front(), req.mutable_start()->mutable_position_m());
  ASSERT_TRUE(stub.PlanRepeat(&rctx, req, repeat).ok());
}

// Teach (thesis §7.3.4) a path along the lane in chunks, then PlanRepeat
// from its start: a verified trajectory with one piece per polytope,
// ending at the last taught pose; FindCorridor(POLYTOPES) without start
// and goal returns the taught corridor.
TEST_F(ContractTest, TeachThenRepeatFliesTheTaughtCorridor) {
  const std::string id = ForestSession(*client_, 11);
  grpc::Status none;
  EXPECT_EQ(TaughtPolytopes(*stub_, id, &none), -1);
  EXPECT_CODE(client::FromGrpc(none), kFailedPrecondition, "Teach");
  {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    v1::PlanRepeatRequest req;
    req.set_session_id(id);
    v1::PlanRepeatResponse resp;
    EXPECT_CODE(client::FromGrpc(stub_->PlanRepeat(&ctx, req, &resp)), kFailedPrecondition, "Teach");
  }
  const std::vector<Vec3> poses = LanePoses();
  v1::TeachResponse taught;
  v1::PlanRepeatResponse resp;
  TeachLaneAndPlanRepeat(*stub_, id, &taught, &resp);
  const int polytopes = taught.corridor().polytopes_size();
  EXPECT_NE(taught.envelope().reason().find(absl::StrFormat("%d poses", poses.size())), std::string::npos)
      << taught.envelope().reason();
  EXPECT_EQ(TaughtPolytopes(*stub_, id), polytopes);
  ASSERT_EQ(resp.envelope().outcome(), v1::SUCCESS) << resp.envelope().reason();
  EXPECT_TRUE(resp.envelope().verification().passed());
  EXPECT_TRUE(resp.envelope().verification().clearance_checked());
  EXPECT_LE(resp.envelope().verification().max_speed_mps(), 2.0 * (1 + 1e-6));
  EXPECT_EQ(resp.trajectory().pieces_size(), polytopes);
  auto flown = convert::FromProto(resp.trajectory());
  ASSERT_TRUE(flown.ok()) << flown.status();
  EXPECT_LT((flown->Evaluate(flown->Duration()) - poses.back()).norm(), 1e-6);
  std::printf("taught %zu poses: %d polytopes, repeat %.2f s\n", poses.size(), polytopes,
              resp.envelope().verification().duration_s());
}

// The session taught the lane (TeachLaneAndPlanRepeat): its verified
// repeat trajectory, or none (with the failure reported).
PiecewisePolynomial RepeatOfTaughtLane(v1::Planner::Stub& stub, const std::string& id) {
  v1::TeachResponse taught;
  v1::PlanRepeatResponse repeat;
  TeachLaneAndPlanRepeat(stub, id, &taught, &repeat);
  EXPECT_EQ(repeat.envelope().outcome(), v1::SUCCESS) << repeat.envelope().reason();
  if (repeat.envelope().outcome() != v1::SUCCESS) return {};
  auto trajectory = convert::FromProto(repeat.trajectory());
  EXPECT_TRUE(trajectory.ok()) << trajectory.status();
  return trajectory.ok() ? *std::move(trajectory) : PiecewisePolynomial();
}

// Points of a column of radius 0.15 m standing on the floor at (x, y).
std::vector<Point3f> ColumnAt(double x, double y) {
  std::vector<Point3f> column;
  for (double z = 0.0; z <= 4.0; z += 0.05) {
    for (int k = 0; k < 24; ++k) {
      const double a = 2.0 * M_PI * k / 24;
      column.emplace_back(static_cast<float>(x + 0.15 * std::cos(a)), static_cast<float>(y + 0.15 * std::sin(a)),
                          static_cast<float>(z));
    }
  }
  return column;
}

v1::ReplanResponse ReplanRepeat(v1::Planner::Stub& stub, const std::string& id, const State& current, double time_s,
                                grpc::Status* status) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 10s);
  v1::ReplanRequest req;
  req.set_session_id(id);
  req.set_planner(v1::TEACH_REPEAT);
  convert::ToProto(current, req.mutable_current());
  req.set_repeat_time_s(time_s);
  v1::ReplanResponse resp;
  *status = stub.Replan(&ctx, req, &resp);
  return resp;
}

// Replan(TEACH_REPEAT) on the taught lane: the window itself while it is
// clear; after a column is uploaded onto the lane (an obstacle that was
// not there when the path was taught), a verified local plan from the
// vehicle's state around it, ending in the repeat trajectory's state where
// it rejoins. Bad times and states are refused, and so is a session with
// no repeat trajectory.
TEST_F(ContractTest, ReplanTeachRepeatGoesAroundWhatWasNotThereWhenTaught) {
  const std::string id = ForestSession(*client_, 11);
  grpc::Status status;
  ReplanRepeat(*stub_, id, State{}, 0.0, &status);
  EXPECT_CODE(client::FromGrpc(status), kFailedPrecondition, "PlanRepeat");
  const PiecewisePolynomial global = RepeatOfTaughtLane(*stub_, id);
  ASSERT_FALSE(global.empty());
  const double total_s = global.Duration();

  v1::ReplanResponse clear = ReplanRepeat(*stub_, id, global.StateAt(1.0), 1.0, &status);
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(clear.envelope().outcome(), v1::SUCCESS) << clear.envelope().reason();
  EXPECT_FALSE(clear.repeat().replanned());
  EXPECT_TRUE(clear.envelope().verification().passed());

  const double hit_s = 0.5 * total_s;
  const Vec3 column_m = global.Evaluate(hit_s);
  ASSERT_TRUE(client_->UploadPoints(id, ColumnAt(column_m.x(), column_m.y())).ok());
  const double t = hit_s - 2.5;
  const State current = global.StateAt(t);
  v1::ReplanResponse around = ReplanRepeat(*stub_, id, current, t, &status);
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(around.envelope().outcome(), v1::SUCCESS) << around.envelope().reason();
  EXPECT_TRUE(around.repeat().replanned());
  EXPECT_LT(around.repeat().window_clearance_m(), 0.0);
  EXPECT_GT(around.repeat().rejoin_time_s(), hit_s);
  const v1::VerificationReport& v = around.envelope().verification();
  EXPECT_TRUE(v.passed());
  EXPECT_TRUE(v.clearance_checked());
  EXPECT_GE(v.min_clearance_m(), 0.0);
  EXPECT_LE(v.max_speed_mps(), 2.0 * (1 + 1e-6));
  const PiecewisePolynomial local = *convert::FromProto(around.trajectory());
  EXPECT_LT((local.Evaluate(0.0) - current.position_m).norm(), 1e-9);
  EXPECT_LT((local.Evaluate(0.0, 1) - current.velocity_mps).norm(), 1e-9);
  const double rejoin_s = around.repeat().rejoin_time_s();
  for (int order = 0; order <= 2; ++order) {
    EXPECT_LT((local.Evaluate(local.Duration(), order) - global.Evaluate(rejoin_s, order)).norm(), 1e-8) << order;
  }
  EXPECT_LT((convert::FromProto(around.local_target_m()) - global.Evaluate(rejoin_s)).norm(), 1e-9);

  for (const double bad_s : {-0.5, total_s, std::nan("")}) {
    ReplanRepeat(*stub_, id, current, bad_s, &status);
    EXPECT_CODE(client::FromGrpc(status), kInvalidArgument, "repeat_time_s");
  }
  State nan = current;
  nan.position_m.y() = std::nan("");
  ReplanRepeat(*stub_, id, nan, t, &status);
  EXPECT_CODE(client::FromGrpc(status), kInvalidArgument, "current");
  std::printf("repeat %.2f s: column at %.2f s, local plan %.2f s rejoining at %.2f s, %u refinements\n", total_s,
              hit_s, local.Duration(), rejoin_s, around.repeat().refinements());
}

// Replan(TEACH_REPEAT) under tight deadlines: answered by then (or
// refused with DEADLINE_EXCEEDED), and a SUCCESS is always a complete,
// passing verification: a plan cut short by its deadline is never claimed.
TEST_F(ContractTest, ReplanTeachRepeatHonoursItsDeadline) {
  const std::string id = ForestSession(*client_, 11);
  const PiecewisePolynomial global = RepeatOfTaughtLane(*stub_, id);
  ASSERT_FALSE(global.empty());
  const Vec3 column_m = global.Evaluate(0.5 * global.Duration());
  ASSERT_TRUE(client_->UploadPoints(id, ColumnAt(column_m.x(), column_m.y())).ok());
  const double t = 0.5 * global.Duration() - 2.5;
  int answered = 0;
  for (const auto deadline : {2ms, 5ms, 10ms, 20ms, 40ms}) {
    grpc::ClientContext ctx;
    const auto sent = std::chrono::steady_clock::now();
    ctx.set_deadline(std::chrono::system_clock::now() + deadline);
    v1::ReplanRequest req;
    req.set_session_id(id);
    req.set_planner(v1::TEACH_REPEAT);
    convert::ToProto(global.StateAt(t), req.mutable_current());
    req.set_repeat_time_s(t);
    v1::ReplanResponse resp;
    const grpc::Status status = stub_->Replan(&ctx, req, &resp);
    const auto took = std::chrono::steady_clock::now() - sent;
    EXPECT_LT(took, deadline + 200ms);
    if (!status.ok()) {
      EXPECT_EQ(status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << status.error_message();
      continue;
    }
    ++answered;
    if (resp.envelope().outcome() == v1::SUCCESS) {
      // An unfinished check never passes (VerificationReport::complete).
      EXPECT_TRUE(resp.envelope().verification().passed());
      EXPECT_TRUE(resp.envelope().verification().clearance_checked());
    }
  }
  std::printf("%d of 5 tight deadlines answered\n", answered);
}

// Navigate(TEACH_REPEAT): the repeat trajectory flown from the first
// message (FIRST_PLAN carries it); a column uploaded onto the lane during
// the flight is met by COLLISION with a local plan and the rest of the
// repeat trajectory after it, which the vehicle flies past the column to
// the taught path's end (GOAL_REACHED). A stream away from the start is
// refused.
TEST_F(ContractTest, NavigateTeachRepeatFliesAroundAnObstacleAddedAfterTeaching) {
  const std::string id = ForestSession(*client_, 11);
  const PiecewisePolynomial global = RepeatOfTaughtLane(*stub_, id);
  ASSERT_FALSE(global.empty());
  {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    auto stream = stub_->Navigate(&ctx);
    v1::NavigateRequest req;
    req.set_session_id(id);
    req.set_planner(v1::TEACH_REPEAT);
    convert::ToProto(Vec3(10, 10, 1.5), req.mutable_odometry()->mutable_position_m());
    ASSERT_TRUE(stream->Write(req));
    v1::NavigateResponse ignored;
    EXPECT_FALSE(stream->Read(&ignored));
    EXPECT_CODE(client::FromGrpc(stream->Finish()), kFailedPrecondition, "start");
  }
  const Vec3 column_m = global.Evaluate(0.5 * global.Duration());
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 60s);
  auto stream = stub_->Navigate(&ctx);
  PiecewisePolynomial flying;
  double flying_start_s = 0.0, closest_m = 1e9;
  std::map<v1::HorizonDecision, int> decisions;
  bool dropped = false;
  for (int k = 0; k < 600 && decisions[v1::GOAL_REACHED] == 0; ++k) {
    const double t = 0.1 * k;
    const State state = flying.empty() ? global.StateAt(0.0) : flying.StateAt(t - flying_start_s);
    if (dropped) closest_m = std::min(closest_m, (state.position_m - column_m).head<2>().norm());
    if (!dropped && t >= 0.2 * global.Duration()) {
      // Seen by a sensor: uploaded between two messages.
      ASSERT_TRUE(client_->UploadPoints(id, ColumnAt(column_m.x(), column_m.y())).ok());
      dropped = true;
    }
    v1::NavigateRequest req;
    if (k == 0) req.set_session_id(id);
    req.set_planner(v1::TEACH_REPEAT);
    convert::ToProto(state, req.mutable_odometry());
    req.set_stamp_s(t + 1.0);
    ASSERT_TRUE(stream->Write(req));
    v1::NavigateResponse resp;
    ASSERT_TRUE(stream->Read(&resp));
    ++decisions[resp.decision()];
    if (k == 0) {
      EXPECT_EQ(resp.decision(), v1::FIRST_PLAN);
    }
    if (resp.decision() == v1::COLLISION) {
      ASSERT_EQ(resp.envelope().outcome(), v1::SUCCESS) << resp.reason();
      EXPECT_TRUE(resp.repeat().replanned());
      EXPECT_TRUE(resp.envelope().verification().passed());
    }
    if (resp.has_trajectory()) {
      flying = *convert::FromProto(resp.trajectory());
      flying_start_s = resp.trajectory_start_s() - 1.0;
      EXPECT_DOUBLE_EQ(resp.trajectory_start_s(), t + 1.0);
    }
  }
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
  EXPECT_TRUE(dropped);
  EXPECT_EQ(decisions[v1::FIRST_PLAN], 1);
  EXPECT_GE(decisions[v1::COLLISION], 1);
  EXPECT_EQ(decisions[v1::GOAL_REACHED], 1);
  EXPECT_GT(closest_m, 0.15 + 0.25);  // column radius + robot radius
  std::printf("repeat flight: %d COLLISION plans, closest %.2f m from the column's axis\n", decisions[v1::COLLISION],
              closest_m);
}

// What a Teach stream taught stays when the stream breaks; a pose the
// corridor cannot take (inside a pillar, NaN) ends the stream with the
// reason, the poses before it kept.
TEST_F(ContractTest, ABrokenTeachStreamKeepsWhatItTaught) {
  Forest forest;
  const std::string id = ForestSession(*client_, 11, &forest);
  const std::vector<Vec3> poses = LanePoses();
  {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    v1::TeachResponse resp;
    auto writer = stub_->Teach(&ctx, &resp);
    ASSERT_TRUE(writer->Write(TeachChunkOf(id, poses, 0, 100)));
    // The chunk is taught before the next read: wait until the session shows it.
    int seen = -1;
    for (int tries = 0; tries < 100 && seen <= 0; ++tries) {
      seen = TaughtPolytopes(*stub_, id);
      if (seen <= 0) std::this_thread::sleep_for(50ms);
    }
    ASSERT_GT(seen, 0);
    ctx.TryCancel();
    EXPECT_FALSE(writer->Finish().ok());
    EXPECT_EQ(TaughtPolytopes(*stub_, id), seen) << "the broken stream kept its corridor";
  }
  const Pillar& p = forest.pillars.front();
  for (const auto& [bad, code, what] :
       {std::tuple<Vec3, absl::StatusCode, const char*>{Vec3(p.center_m.x(), p.center_m.y(), 1.0),
                                                        absl::StatusCode::kFailedPrecondition, "traversable"},
        {Vec3(NAN, 10, 1.5), absl::StatusCode::kInvalidArgument, "position_m"},
        {Vec3(50, 10, 1.5), absl::StatusCode::kOutOfRange, "position_m"}}) {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    v1::TeachResponse resp;
    auto writer = stub_->Teach(&ctx, &resp);
    v1::TeachChunk chunk = TeachChunkOf(id, poses, 0, 60);
    convert::ToProto(bad, chunk.add_poses()->mutable_position_m());
    ASSERT_TRUE(writer->Write(chunk));
    writer->WritesDone();
    const absl::Status s = client::FromGrpc(writer->Finish());
    EXPECT_EQ(s.code(), code) << s;
    EXPECT_NE(s.message().find(what), std::string::npos) << s;
    EXPECT_NE(s.message().find("the 60 poses before it are kept"), std::string::npos) << s;
    EXPECT_GT(TaughtPolytopes(*stub_, id), 0);
  }
  // A stream whose first chunk names no session.
  grpc::ClientContext ctx;
  Deadline(&ctx);
  v1::TeachResponse resp;
  auto writer = stub_->Teach(&ctx, &resp);
  ASSERT_TRUE(writer->Write(TeachChunkOf("", poses, 0, 10)));
  writer->WritesDone();
  EXPECT_CODE(client::FromGrpc(writer->Finish()), kInvalidArgument, "session_id");
}

grpc::Status QueryDistance(v1::Planner::Stub& stub, const std::string& id, const std::vector<Vec3>& points,
                           v1::QueryDistanceResponse* resp) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 10s);
  v1::QueryDistanceRequest req;
  req.set_session_id(id);
  for (const Vec3& p : points) convert::ToProto(p, req.add_points_m());
  return stub.QueryDistance(&ctx, req, resp);
}

TEST_F(ContractTest, EsdfLayerAnswersDistanceQueriesAfterUploads) {
  v1::SessionParams params = Params();  // 20 x 20 x 4 m at 0.2 m, radius 0.3 m
  params.add_layers(v1::MAP_LAYER_RAW_POINTS);
  params.add_layers(v1::MAP_LAYER_POINT_CLOUD);
  params.add_layers(v1::MAP_LAYER_ESDF);
  auto info = client_->CreateSession(params);
  ASSERT_TRUE(info.ok()) << info.status();
  const std::string id = info->session_id();
  // A wall x = 10.1 m, y in [5, 15], sampled every 0.1 m.
  std::vector<Point3f> wall;
  for (int i = 0; i <= 100; ++i) {
    for (int j = 0; j <= 39; ++j) {
      wall.emplace_back(10.1f, 5.0f + 0.1f * static_cast<float>(i), 0.05f + 0.1f * static_cast<float>(j));
    }
  }
  v1::UploadPointCloudResponse up;
  ASSERT_TRUE(Upload({Chunk(id, wall)}, &up).ok());

  v1::QueryDistanceResponse resp;
  ASSERT_TRUE(QueryDistance(*stub_, id, {Vec3(5.1, 10.1, 2.1)}, &resp).ok());
  ASSERT_EQ(resp.distance_m_size(), 1);
  // 25 voxels between centres, minus the robot radius.
  EXPECT_NEAR(resp.distance_m(0), 5.0 - 0.3, 1e-9);
  EXPECT_NEAR(resp.gradient(0).x(), -1.0, 1e-9);
  EXPECT_NEAR(resp.gradient(0).y(), 0.0, 1e-9);

  // Against the exact distance to the points: the field is measured between
  // voxel centres, so it overstates the clearance by at most half a voxel
  // diagonal (plus interpolation error), and understates it by at most a
  // voxel diagonal (a voxel counts as occupied wherever its point lies).
  Rng rng(4);
  std::vector<Vec3> queries;
  for (int i = 0; i < 200; ++i) queries.push_back(rng.UniformInBox({Vec3(1, 1, 0.5), Vec3(19, 19, 3.5)}));
  v1::QueryDistanceResponse batch;
  ASSERT_TRUE(QueryDistance(*stub_, id, queries, &batch).ok());
  ASSERT_EQ(batch.distance_m_size(), 200);
  ASSERT_EQ(batch.gradient_size(), 200);
  for (int i = 0; i < 200; ++i) {
    double best = std::numeric_limits<double>::infinity();
    for (const Point3f& p : wall) best = std::min(best, (p.cast<double>() - queries[i]).norm());
    const double error_m = batch.distance_m(i) - (best - 0.3);
    EXPECT_LE(error_m, 0.2 * std::sqrt(3.0) / 2 + 0.05) << queries[i].transpose();
    EXPECT_GE(error_m, -0.2 * std::sqrt(3.0) - 0.05) << queries[i].transpose();
  }

  auto map_info = client_->GetMapInfo(id);
  ASSERT_TRUE(map_info.ok()) << map_info.status();
  ASSERT_EQ(map_info->layers_size(), 3);
  EXPECT_EQ(map_info->layers(0).layer(), v1::MAP_LAYER_RAW_POINTS);
  EXPECT_EQ(map_info->layers(0).element_count(), wall.size());
  EXPECT_EQ(map_info->layers(1).layer(), v1::MAP_LAYER_POINT_CLOUD);
  // The density limit keeps one point per 0.2 m voxel: 51 x 20 of the 101 x 40.
  EXPECT_EQ(map_info->layers(1).element_count(), 51u * 20u);
  EXPECT_EQ(map_info->layers(2).layer(), v1::MAP_LAYER_ESDF);
  EXPECT_EQ(map_info->layers(2).element_count(), 51u * 20u);  // occupied voxels
  EXPECT_GT(map_info->layers(2).memory_bytes(), 100u * 100u * 20u * 30u);
  EXPECT_GT(map_info->layers(2).last_update_s(), 0.0);

  // Replacing the map moves the wall: the distance follows.
  std::vector<Point3f> moved = wall;
  for (Point3f& p : moved) p.x() = 7.1f;
  v1::PointCloudChunk replace = Chunk(id, moved);
  replace.mutable_header()->set_replace(true);
  ASSERT_TRUE(Upload({replace}, &up).ok());
  ASSERT_TRUE(QueryDistance(*stub_, id, {Vec3(5.1, 10.1, 2.1)}, &resp).ok());
  EXPECT_NEAR(resp.distance_m(0), 2.0 - 0.3, 1e-9);

  // Scans with a sensor origin clear what their rays cross: a ray through
  // the wall frees its voxel after three misses outweigh the upload's hit
  // (OctoMap's log-odds model), and the distance there turns from one voxel
  // inside (-0.2 m) to one voxel outside (+0.2 m), minus the radius.
  const Vec3 in_wall(7.1, 10.1, 2.1);
  ASSERT_TRUE(QueryDistance(*stub_, id, {in_wall}, &resp).ok());
  EXPECT_NEAR(resp.distance_m(0), -0.2 - 0.3, 1e-9);
  for (int k = 1; k <= 3; ++k) {
    v1::PointCloudChunk scan = Chunk(id, {Point3f(12.1f, 10.1f, 2.1f)});
    convert::ToProto(Vec3(5.1, 10.1, 2.1), scan.mutable_header()->mutable_sensor_origin_m());
    ASSERT_TRUE(Upload({scan}, &up).ok());
    v1::QueryDistanceResponse after;
    ASSERT_TRUE(QueryDistance(*stub_, id, {in_wall}, &after).ok());
    EXPECT_NEAR(after.distance_m(0), (k < 3 ? -0.2 : 0.2) - 0.3, 1e-9) << "after scan " << k;
  }
}

TEST_F(ContractTest, SensorFramePointsAreTransformedByTheSensorPose) {
  const std::string id = NewSession();
  v1::PointCloudChunk c = Chunk(id, {Point3f(1, 0, 0), Point3f(2, 0, 0.5f)});
  c.mutable_header()->set_frame_id("sensor");
  convert::ToProto(Vec3(5, 5, 1), c.mutable_header()->mutable_sensor_origin_m());
  // 90 degrees about z: sensor x is world y.
  v1::Quaternion* q = c.mutable_header()->mutable_sensor_orientation();
  q->set_w(std::sqrt(0.5));
  q->set_z(std::sqrt(0.5));
  v1::UploadPointCloudResponse up;
  ASSERT_TRUE(Upload({c}, &up).ok());
  EXPECT_EQ(up.points_accepted(), 2u);
  auto info = client_->GetMapInfo(id);
  ASSERT_TRUE(info.ok());
  const v1::Box& b = info->layers(0).bounds();
  EXPECT_NEAR(b.min_m().x(), 5.0, 1e-5);
  EXPECT_NEAR(b.max_m().x(), 5.0, 1e-5);
  EXPECT_NEAR(b.min_m().y(), 6.0, 1e-5);
  EXPECT_NEAR(b.max_m().y(), 7.0, 1e-5);
  EXPECT_NEAR(b.max_m().z(), 1.5, 1e-5);
  // A quaternion that is not a rotation, or a sensor frame without a pose.
  q->set_w(2.0);
  EXPECT_CODE(client::FromGrpc(Upload({c}, &up)), kInvalidArgument, "unit quaternion");
  c.mutable_header()->clear_sensor_orientation();
  EXPECT_CODE(client::FromGrpc(Upload({c}, &up)), kInvalidArgument, "sensor_orientation");
  EXPECT_EQ(client_->GetMapInfo(id)->layers(0).element_count(), 2u);
}

TEST_F(ContractTest, DistanceQueryBadInput) {
  v1::SessionParams params = Params();
  params.add_layers(v1::MAP_LAYER_ESDF);
  auto info = client_->CreateSession(params);
  ASSERT_TRUE(info.ok()) << info.status();
  const std::string id = info->session_id();
  v1::QueryDistanceResponse resp;
  EXPECT_CODE(client::FromGrpc(QueryDistance(*stub_, id, {Vec3(1, 1, 1), Vec3(1, std::nan(""), 1)}, &resp)),
              kInvalidArgument, "points_m[1]");
  EXPECT_CODE(client::FromGrpc(QueryDistance(*stub_, id, {Vec3(25, 1, 1)}, &resp)), kOutOfRange, "points_m[0]");
  EXPECT_CODE(client::FromGrpc(QueryDistance(*stub_, "s-nope", {Vec3(1, 1, 1)}, &resp)), kNotFound, "s-nope");
  EXPECT_CODE(client::FromGrpc(QueryDistance(*stub_, NewSession(), {Vec3(1, 1, 1)}, &resp)), kFailedPrecondition,
              "no ESDF layer");
  v1::PointCloudChunk bad_origin = Chunk(id, {Point3f(1, 1, 1)});
  convert::ToProto(Vec3(std::nan(""), 0, 0), bad_origin.mutable_header()->mutable_sensor_origin_m());
  v1::UploadPointCloudResponse up;
  EXPECT_CODE(client::FromGrpc(Upload({bad_origin}, &up)), kInvalidArgument, "sensor_origin_m");
  // An ESDF too large for the server is refused when the session is created.
  params.set_resolution_m(0.01);
  EXPECT_CODE(client_->CreateSession(params).status(), kResourceExhausted, "max_esdf_voxels");
}

grpc::Status LoadOccupancy(v1::Planner::Stub& stub, const std::string& id, const std::string& bt,
                           v1::LoadOccupancyResponse* resp) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 10s);
  v1::LoadOccupancyRequest req;
  req.set_session_id(id);
  req.set_octomap_bt(bt);
  return stub.LoadOccupancy(&ctx, req, resp);
}

TEST_F(ContractTest, LoadOccupancyReplacesTheOccupancyAndTheEsdfFollows) {
  v1::SessionParams params = Params();  // 20 x 20 x 4 m at 0.2 m
  params.add_layers(v1::MAP_LAYER_OCCUPANCY);
  params.add_layers(v1::MAP_LAYER_ESDF);
  auto info = client_->CreateSession(params);
  ASSERT_TRUE(info.ok()) << info.status();
  const std::string id = info->session_id();
  // A .bt made elsewhere: one occupied 0.2 m cell at (10.1, 10.1, 2.1).
  OccupancyMap octree = *OccupancyMap::Create(0.2);
  octree.InsertHits({Point3f(10.1f, 10.1f, 2.1f)});
  const std::string bt = octree.ToBinary();
  v1::LoadOccupancyResponse loaded;
  ASSERT_TRUE(LoadOccupancy(*stub_, id, bt, &loaded).ok());
  EXPECT_EQ(loaded.occupied_leaf_count(), 1u);
  v1::QueryDistanceResponse d;
  ASSERT_TRUE(QueryDistance(*stub_, id, {Vec3(13.1, 10.1, 2.1)}, &d).ok());
  EXPECT_NEAR(d.distance_m(0), 3.0 - 0.3, 1e-9);
  auto map_info = client_->GetMapInfo(id);
  ASSERT_TRUE(map_info.ok());
  ASSERT_EQ(map_info->layers_size(), 3);
  EXPECT_EQ(map_info->layers(1).layer(), v1::MAP_LAYER_OCCUPANCY);
  const std::uint64_t leaves = map_info->layers(1).element_count();
  EXPECT_GE(leaves, 1u);

  // Corrupt files are refused and change nothing.
  EXPECT_CODE(client::FromGrpc(LoadOccupancy(*stub_, id, "garbage", &loaded)), kInvalidArgument, "unchanged");
  EXPECT_CODE(client::FromGrpc(LoadOccupancy(*stub_, id, bt.substr(0, bt.size() - 3), &loaded)), kInvalidArgument,
              "corrupt");
  ASSERT_TRUE(QueryDistance(*stub_, id, {Vec3(13.1, 10.1, 2.1)}, &d).ok());
  EXPECT_NEAR(d.distance_m(0), 3.0 - 0.3, 1e-9);
  EXPECT_EQ(client_->GetMapInfo(id)->layers(1).element_count(), leaves);
  // A session without the layer says so.
  EXPECT_CODE(client::FromGrpc(LoadOccupancy(*stub_, NewSession(), bt, &loaded)), kFailedPrecondition,
              "no OCCUPANCY layer");

  // GRADIENT on a session with no points: distances from the ESDF. A wall
  // of occupied cells across the straight line from start to goal.
  OccupancyMap wall = *OccupancyMap::Create(0.2);
  std::vector<Point3f> cells;
  for (float y = 7.1f; y < 13.0f; y += 0.2f) {
    for (float z = 0.1f; z < 4.0f; z += 0.2f) cells.emplace_back(10.1f, y, z);
  }
  wall.InsertHits(cells);
  ASSERT_TRUE(LoadOccupancy(*stub_, id, wall.ToBinary(), &loaded).ok());
  v1::PlanTrajectoryRequest req;
  req.set_session_id(id);
  req.set_planner(v1::GRADIENT);
  Set(req.mutable_start()->mutable_position_m(), 6, 10, 2);
  Set(req.mutable_goal()->mutable_position_m(), 14, 10, 2);
  // Without points, clearance is certified against the ESDF's obstacle
  // voxels as whole cubes, and the certificate must hold against them,
  // brute force: the distance of each sample to every wall cell's cube.
  const auto cube_clearance = [&cells](const Vec3& p) {
    double best = std::numeric_limits<double>::infinity();
    for (const Point3f& c : cells) {
      const Vec3 lo = c.cast<double>() - Vec3::Constant(0.1), hi = c.cast<double>() + Vec3::Constant(0.1);
      best = std::min(best, (p.cwiseMax(lo).cwiseMin(hi) - p).norm());
    }
    return best - 0.3;  // the robot radius
  };
  for (const v1::PlannerKind planner : {v1::GRADIENT, v1::FMM_BEZIER}) {
    SCOPED_TRACE(v1::PlannerKind_Name(planner));
    req.set_planner(planner);
    auto plan = client_->PlanTrajectory(req);
    ASSERT_TRUE(plan.ok()) << plan.status();
    ASSERT_EQ(plan->envelope().outcome(), v1::SUCCESS) << plan->envelope().reason();
    const v1::VerificationReport& rep = plan->envelope().verification();
    EXPECT_TRUE(rep.clearance_checked());
    EXPECT_GE(rep.min_clearance_m(), planner == v1::GRADIENT ? 0.1 : 0.0);
    const PiecewisePolynomial curve = *convert::FromProto(plan->trajectory());
    double sampled = std::numeric_limits<double>::infinity();
    for (int k = 0; k <= 400; ++k) sampled = std::min(sampled, cube_clearance(curve.Evaluate(curve.Duration() * k / 400)));
    EXPECT_GE(sampled, rep.min_clearance_m() - 1e-9);  // the certificate is a lower bound
    EXPECT_LE(rep.min_clearance_m(), sampled);
  }
}

// A successful corridor plan: verified, clear of the points, within the
// session's 2 m/s and 2 m/s^2 (norms, the default), native form included.
void ExpectVerifiedPlan(const v1::PlanTrajectoryResponse& resp) {
  const v1::PlanResponseEnvelope& env = resp.envelope();
  ASSERT_EQ(env.outcome(), v1::SUCCESS) << env.reason();
  const v1::VerificationReport& rep = env.verification();
  EXPECT_TRUE(rep.passed());
  EXPECT_EQ(rep.violations_size(), 0);
  EXPECT_TRUE(rep.clearance_checked());
  EXPECT_GE(rep.min_clearance_m(), 0.0);
  EXPECT_LE(rep.max_speed_mps(), 2.0 * (1 + 1e-6));
  EXPECT_LE(rep.max_acceleration_mps2(), 2.0 * (1 + 1e-6));
  EXPECT_TRUE(rep.bounds_checked());
  EXPECT_LE(rep.max_bounds_violation_m(), 1e-6 * 20);  // the map's scale
  EXPECT_EQ(rep.tolerance(), 1e-6);
  EXPECT_GT(resp.trajectory().pieces_size(), 1);
  EXPECT_EQ(resp.trajectory().bezier_size(), resp.trajectory().pieces_size());
}

// The stage names of an envelope's timings, in order.
std::vector<std::string> StageNames(const v1::PlanResponseEnvelope& env) {
  std::vector<std::string> stages;
  for (const auto& t : env.timings()) stages.push_back(t.stage());
  return stages;
}

// FindCorridor along the forest session's lane.
grpc::Status LaneCorridor(v1::Planner::Stub& stub, const std::string& id, v1::CorridorMethod method,
                          v1::FindCorridorResponse* resp) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 30s);
  v1::FindCorridorRequest req;
  req.set_session_id(id);
  req.set_method(method);
  convert::ToProto(Vec3(1, 10, 1.5), req.mutable_start_m());
  convert::ToProto(Vec3(19, 10, 1.5), req.mutable_goal_m());
  return stub.FindCorridor(&ctx, req, resp);
}

TEST_F(ContractTest, FmmBezierPlansAVerifiedTrajectoryThroughTheForest) {
  const std::string id = ForestSession(*client_, 11);
  auto resp = client_->PlanTrajectory(LaneRequest(id, v1::FMM_BEZIER));
  ASSERT_TRUE(resp.ok()) << resp.status();
  ExpectVerifiedPlan(*resp);
  EXPECT_THAT(StageNames(resp->envelope()),
              ::testing::IsSupersetOf({"fast_marching", "shorten_path", "corridor", "bezier_qp", "space_time", "verify"}));
  // The single-shot planner of ch. 4 on request: no joint optimization, and
  // a slower flight along the path as marched.
  v1::PlanTrajectoryRequest single = LaneRequest(id, v1::FMM_BEZIER);
  single.mutable_fmm_bezier()->mutable_space_time()->set_single_shot(true);
  single.mutable_fmm_bezier()->set_keep_path(true);
  single.mutable_fmm_bezier()->set_clearance_shift_m(2.718);
  auto once = client_->PlanTrajectory(single);
  ASSERT_TRUE(once.ok()) << once.status();
  ExpectVerifiedPlan(*once);
  EXPECT_THAT(StageNames(once->envelope()), ::testing::Not(::testing::Contains("space_time")));
  EXPECT_THAT(StageNames(once->envelope()), ::testing::Not(::testing::Contains("shorten_path")));
  EXPECT_LT(resp->envelope().verification().duration_s(), once->envelope().verification().duration_s());
  for (const auto& [field, bad] : {std::pair<const char*, double>{"time_weight", -1.0}, {"budget_s", std::nan("")}}) {
    v1::PlanTrajectoryRequest wrong = LaneRequest(id, v1::FMM_BEZIER);
    v1::SpaceTimeOptions* st = wrong.mutable_fmm_bezier()->mutable_space_time();
    if (std::string(field) == "time_weight") st->set_time_weight(bad);
    else st->set_budget_s(bad);
    EXPECT_CODE(client_->PlanTrajectory(wrong).status(), kInvalidArgument, field);
  }
  // The wave on voxels alone (no blocks first) plans a verified curve too.
  v1::PlanTrajectoryRequest voxels = LaneRequest(id, v1::FMM_BEZIER);
  voxels.mutable_fmm_bezier()->set_coarsening(1);
  auto fine = client_->PlanTrajectory(voxels);
  ASSERT_TRUE(fine.ok()) << fine.status();
  ExpectVerifiedPlan(*fine);
  // Limits on the halves of each hodograph: verified too; 0 and 9 parts
  // are refused.
  v1::PlanTrajectoryRequest halves = LaneRequest(id, v1::FMM_BEZIER);
  halves.mutable_fmm_bezier()->set_limit_subdivisions(2);
  auto halved = client_->PlanTrajectory(halves);
  ASSERT_TRUE(halved.ok()) << halved.status();
  ExpectVerifiedPlan(*halved);
  for (const int bad : {0, 9}) {
    halves.mutable_fmm_bezier()->set_limit_subdivisions(bad);
    EXPECT_CODE(client_->PlanTrajectory(halves).status(), kInvalidArgument, "limit_subdivisions");
  }

  // The corridor alone, with a time per box.
  v1::FindCorridorResponse cresp;
  ASSERT_TRUE(LaneCorridor(*stub_, id, v1::CUBES, &cresp).ok());
  EXPECT_EQ(cresp.envelope().outcome(), v1::SUCCESS);
  EXPECT_EQ(cresp.corridor().boxes_size(), resp->trajectory().pieces_size());
  EXPECT_EQ(cresp.corridor().region_time_s_size(), cresp.corridor().boxes_size());
  EXPECT_GT(cresp.path_m_size(), 50);

  // Convex polytopes along the same path (thesis §7.3): unit normals, every
  // path node inside one, in order along the path, and none reaching into a
  // pillar: every point of the forest's cloud lies outside every polytope
  // (beyond one of its faces), with the smallest such margin printed.
  Forest forest;
  const std::string pid = ForestSession(*client_, 11, &forest);
  v1::FindCorridorResponse presp;
  ASSERT_TRUE(LaneCorridor(*stub_, pid, v1::POLYTOPES, &presp).ok());
  ASSERT_EQ(presp.envelope().outcome(), v1::SUCCESS) << presp.envelope().reason();
  ASSERT_GE(presp.corridor().polytopes_size(), 1);
  EXPECT_THAT(StageNames(presp.envelope()), ::testing::Contains("convex_clusters"));
  std::vector<Polytope> polys;
  for (const v1::Polytope& p : presp.corridor().polytopes()) {
    ASSERT_EQ(p.normals_size(), p.offsets_m_size());
    ASSERT_GE(p.normals_size(), 4);
    Polytope q;
    q.normals.resize(p.normals_size(), 3);
    q.offsets_m.resize(p.normals_size());
    for (int r = 0; r < p.normals_size(); ++r) {
      q.normals.row(r) = convert::FromProto(p.normals(r)).transpose();
      q.offsets_m(r) = p.offsets_m(r);
      EXPECT_NEAR(q.normals.row(r).norm(), 1.0, 1e-9);
    }
    polys.push_back(std::move(q));
  }
  const auto inside = [](const Polytope& q, const Vec3& x, double by_m) {
    return (q.normals * x - q.offsets_m).maxCoeff() <= -by_m;
  };
  std::vector<int> holder;
  for (const v1::Vec3& node : presp.path_m()) {
    int first = -1;
    for (std::size_t j = 0; j < polys.size() && first < 0; ++j) {
      if (inside(polys[j], convert::FromProto(node), -1e-9)) first = static_cast<int>(j);
    }
    EXPECT_GE(first, 0) << "a path node outside every polytope";
    holder.push_back(first);
  }
  EXPECT_TRUE(std::is_sorted(holder.begin(), holder.end())) << "the path runs through the polytopes in order";
  double closest_m = std::numeric_limits<double>::infinity();
  for (const Polytope& q : polys) {
    for (const Point3f& pt : forest.cloud) closest_m = std::min(closest_m, (q.normals * pt.cast<double>() - q.offsets_m).maxCoeff());
  }
  EXPECT_GT(closest_m, 0.0) << "a pillar point inside a polytope";
  std::printf("%d polytopes along %d path nodes; the cloud's nearest point is %.3f m beyond a face\n",
              presp.corridor().polytopes_size(), presp.path_m_size(), closest_m);
  v1::FindCorridorResponse none;
  EXPECT_CODE(client::FromGrpc(LaneCorridor(*stub_, NewSession(), v1::POLYTOPES, &none)), kFailedPrecondition, "ESDF");
}

TEST_F(ContractTest, PointCloudRrtPlansAVerifiedTrajectory) {
  const std::string id = ForestSession(*client_, 13);
  v1::PlanTrajectoryRequest req = LaneRequest(id, v1::POINT_CLOUD_RRT);
  auto resp = client_->PlanTrajectory(req);
  ASSERT_TRUE(resp.ok()) << resp.status();
  ExpectVerifiedPlan(*resp);
  EXPECT_THAT(StageNames(resp->envelope()), ::testing::Contains("space_time"));
  v1::PlanTrajectoryRequest bad = req;
  bad.mutable_point_cloud_rrt()->mutable_space_time()->set_max_iterations(-1);
  EXPECT_CODE(client_->PlanTrajectory(bad).status(), kInvalidArgument, "max_iterations");
  v1::PlanTrajectoryRequest halves = req;
  halves.mutable_point_cloud_rrt()->set_limit_subdivisions(2);
  auto halved = client_->PlanTrajectory(halves);
  ASSERT_TRUE(halved.ok()) << halved.status();
  ExpectVerifiedPlan(*halved);
  halves.mutable_point_cloud_rrt()->set_limit_subdivisions(0);
  EXPECT_CODE(client_->PlanTrajectory(halves).status(), kInvalidArgument, "limit_subdivisions");
  // One tree, planted anew (the thesis' planner), verified too; 0 refused.
  v1::PlanTrajectoryRequest single = req;
  single.mutable_point_cloud_rrt()->set_trees(1);
  single.mutable_point_cloud_rrt()->set_new_tree(true);
  auto one = client_->PlanTrajectory(single);
  ASSERT_TRUE(one.ok()) << one.status();
  ExpectVerifiedPlan(*one);
  EXPECT_FALSE(one->point_cloud_rrt().refined());
  single.mutable_point_cloud_rrt()->set_trees(0);
  EXPECT_CODE(client_->PlanTrajectory(single).status(), kInvalidArgument, "trees");
  // The sphere corridor alone: overlapping spheres from start to goal.
  v1::FindCorridorResponse cresp;
  ASSERT_TRUE(LaneCorridor(*stub_, id, v1::SPHERES, &cresp).ok());
  ASSERT_EQ(cresp.envelope().outcome(), v1::SUCCESS) << cresp.envelope().reason();
  ASSERT_GE(cresp.corridor().spheres_size(), 2);
  EXPECT_EQ(cresp.path_m_size(), cresp.corridor().spheres_size() + 2);
  for (int j = 0; j + 1 < cresp.corridor().spheres_size(); ++j) {
    const v1::Sphere& a = cresp.corridor().spheres(j);
    const v1::Sphere& b = cresp.corridor().spheres(j + 1);
    EXPECT_LT((convert::FromProto(a.center_m()) - convert::FromProto(b.center_m())).norm(), a.radius_m() + b.radius_m());
  }
  // A session without points says so.
  req.set_session_id(NewSession());
  EXPECT_CODE(client_->PlanTrajectory(req).status(), kFailedPrecondition, "points");
}

TEST_F(ContractTest, GradientPlansAVerifiedTrajectoryAndReportsBadInput) {
  Forest forest;
  const std::string id = ForestSession(*client_, 14, &forest);
  v1::PlanTrajectoryRequest req = LaneRequest(id, v1::GRADIENT);
  // Off the lane, so that the front end has pillars to go around.
  Set(req.mutable_goal()->mutable_position_m(), 19, 10, 3.5);
  auto resp = client_->PlanTrajectory(req);
  ASSERT_TRUE(resp.ok()) << resp.status();
  ExpectVerifiedPlan(*resp);
  EXPECT_GE(resp->envelope().verification().min_clearance_m(), 0.1);  // the default safety margin
  EXPECT_THAT(StageNames(resp->envelope()),
              ::testing::IsSupersetOf({"fast_marching", "gradient_stage_1", "gradient_stage_2", "verify"}));
  ASSERT_EQ(resp->envelope().solver_size(), 2);

  // A given initial path replaces the front end; L-BFGS behind the same request.
  req.mutable_gradient()->set_backend(v1::LBFGS);
  req.mutable_gradient()->set_max_iterations(300);
  Set(req.add_waypoints_m(), 10, 10, 2.5);
  resp = client_->PlanTrajectory(req);
  ASSERT_TRUE(resp.ok()) << resp.status();
  ExpectVerifiedPlan(*resp);
  EXPECT_THAT(StageNames(resp->envelope()), ::testing::Not(::testing::Contains("fast_marching")));

  v1::PlanTrajectoryRequest bad = req;
  bad.mutable_gradient()->set_collision_weight(-1);
  EXPECT_CODE(client_->PlanTrajectory(bad).status(), kInvalidArgument, "collision_weight");
  bad = req;
  bad.mutable_gradient()->set_backend(static_cast<v1::GradientBackend>(77));
  EXPECT_CODE(client_->PlanTrajectory(bad).status(), kInvalidArgument, "backend");
  bad = req;
  Set(bad.mutable_waypoints_m(0), 10, 10, std::nan(""));
  EXPECT_CODE(client_->PlanTrajectory(bad).status(), kInvalidArgument, "waypoints_m[0]");
  // Start within the robot radius of a map point.
  bad = LaneRequest(id, v1::GRADIENT);
  const Vec3 q = forest.cloud.front().cast<double>();
  Set(bad.mutable_start()->mutable_position_m(), q.x(), q.y(), q.z() + 0.1);
  EXPECT_CODE(client_->PlanTrajectory(bad).status(), kFailedPrecondition, "start");
  // A wall across the map: no path, and no trajectory.
  std::vector<Point3f> wall;
  for (float y = 0.05f; y < 20.0f; y += 0.1f) {
    for (float z = 0.05f; z < 4.0f; z += 0.1f) wall.emplace_back(10.05f, y, z);
  }
  ASSERT_TRUE(client_->UploadPoints(id, wall).ok());
  resp = client_->PlanTrajectory(LaneRequest(id, v1::GRADIENT));
  ASSERT_TRUE(resp.ok()) << resp.status();
  EXPECT_EQ(resp->envelope().outcome(), v1::NO_PATH) << resp->envelope().reason();
  EXPECT_EQ(resp->trajectory().pieces_size(), 0);
}

grpc::Status Replan(v1::Planner::Stub& stub, const v1::ReplanRequest& req, v1::ReplanResponse* resp) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 30s);
  return stub.Replan(&ctx, req, resp);
}

TEST_F(ContractTest, ReplanContinuesTheGradientMissionFromTheVehiclesState) {
  const std::string id = ForestSession(*client_, 15);
  v1::ReplanRequest rreq;
  rreq.set_session_id(id);
  Set(rreq.mutable_current()->mutable_position_m(), 1, 10, 1.5);
  v1::ReplanResponse rresp;
  EXPECT_CODE(client::FromGrpc(Replan(*stub_, rreq, &rresp)), kFailedPrecondition, "mission");

  auto plan = client_->PlanTrajectory(LaneRequest(id, v1::GRADIENT));
  ASSERT_TRUE(plan.ok()) << plan.status();
  ASSERT_EQ(plan->envelope().outcome(), v1::SUCCESS);
  // The vehicle is 1.2 s into the plan, moving: replan from there.
  const PiecewisePolynomial flown = *convert::FromProto(plan->trajectory());
  State current;
  current.position_m = flown.Evaluate(1.2, 0);
  current.velocity_mps = flown.Evaluate(1.2, 1);
  current.acceleration_mps2 = flown.Evaluate(1.2, 2);
  convert::ToProto(current, rreq.mutable_current());
  rreq.set_horizon_s(2.0);  // 4 m at the session's 2 m/s
  ASSERT_TRUE(Replan(*stub_, rreq, &rresp).ok());
  ASSERT_EQ(rresp.envelope().outcome(), v1::SUCCESS) << rresp.envelope().reason();
  EXPECT_TRUE(rresp.envelope().verification().passed());
  const PiecewisePolynomial next = *convert::FromProto(rresp.trajectory());
  EXPECT_LT((next.Evaluate(0.0, 0) - current.position_m).norm(), 1e-6);
  EXPECT_LT((next.Evaluate(0.0, 1) - current.velocity_mps).norm(), 1e-6);
  // The local target lies on the lane about 4 m further on.
  const Vec3 target = convert::FromProto(rresp.local_target_m());
  EXPECT_NEAR(target.x(), current.position_m.x() + 4.0, 0.5);
  EXPECT_LT((next.Evaluate(next.Duration()) - target).norm(), 1e-6);
  rreq.set_horizon_s(-1);
  EXPECT_CODE(client::FromGrpc(Replan(*stub_, rreq, &rresp)), kInvalidArgument, "horizon_s");
}

// What one simulated Navigate flight saw.
struct NavigateFlight {
  bool reached = false;
  double worst_clearance_m = 1e9;
  std::map<v1::HorizonDecision, int> decisions;
  Vec3 last_position_m = Vec3::Zero();
};

// Flies a vehicle that tracks every trajectory exactly from (1, 10, 1.5) to
// (19, 10, 1.5) through `world`, unknown to the session: each 0.1 s message
// carries the odometry and the world's points newly within 5 m.
NavigateFlight FlyNavigate(v1::Planner::Stub& stub, const std::string& id, const Forest& world,
                           v1::PlannerKind planner) {
  NavigateFlight flight;
  const KdTree world_tree(world.cloud);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 120s);
  auto stream = stub.Navigate(&ctx);
  std::vector<std::uint8_t> seen(world.cloud.size(), 0);
  const Vec3 goal(19, 10, 1.5);
  const Box bounds{Vec3(0, 0, 0), Vec3(20, 20, 4)};
  State state;
  state.position_m = Vec3(1, 10, 1.5);
  PiecewisePolynomial trajectory;
  double trajectory_start_s = 0.0;
  for (int k = 0; k < 400 && !flight.reached; ++k) {
    const double t = 0.1 * (k + 1);
    if (!trajectory.empty()) {
      const double tau = std::clamp(t - trajectory_start_s, 0.0, trajectory.Duration());
      const bool moving = tau < trajectory.Duration();
      state.position_m = trajectory.Evaluate(tau, 0);
      state.velocity_mps = moving ? trajectory.Evaluate(tau, 1) : Vec3::Zero();
      state.acceleration_mps2 = moving ? trajectory.Evaluate(tau, 2) : Vec3::Zero();
      state.jerk_mps3 = moving ? trajectory.Evaluate(tau, 3) : Vec3::Zero();
    }
    flight.worst_clearance_m = std::min(flight.worst_clearance_m, world_tree.NearestDistance(state.position_m) - 0.25);
    v1::NavigateRequest req;
    if (k == 0) {
      req.set_session_id(id);
      convert::ToProto(goal, req.mutable_goal_m());
    }
    req.set_planner(planner);
    convert::ToProto(state, req.mutable_odometry());
    req.set_stamp_s(t);
    std::vector<Point3f> scan;
    for (std::size_t i = 0; i < world.cloud.size(); ++i) {
      if (!seen[i] && (world.cloud[i].cast<double>() - state.position_m).norm() <= 5.0) {
        seen[i] = 1;
        scan.push_back(world.cloud[i]);
      }
    }
    if (!scan.empty()) req.mutable_scan()->set_xyz_f32(client::PackXyzF32(scan.data(), scan.size()));
    EXPECT_TRUE(stream->Write(req));
    v1::NavigateResponse resp;
    if (!stream->Read(&resp)) break;
    EXPECT_EQ(resp.scan_points_accepted(),
              std::count_if(scan.begin(), scan.end(), [&](const Point3f& p) { return bounds.Contains(p.cast<double>()); }));
    ++flight.decisions[resp.decision()];
    if (resp.decision() == v1::GOAL_REACHED) flight.reached = true;
    if (resp.has_envelope() && resp.envelope().outcome() == v1::SUCCESS) {
      EXPECT_TRUE(resp.envelope().verification().passed());
      trajectory = *convert::FromProto(resp.trajectory());
      trajectory_start_s = resp.trajectory_start_s();
      EXPECT_DOUBLE_EQ(trajectory_start_s, t);
    }
  }
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
  flight.last_position_m = state.position_m;
  return flight;
}

// A vehicle hovering in front of the same surfaces sends the same points
// with every scan: the raw layer keeps them once.
TEST_F(ContractTest, NavigateScansOfTheSameSurfacesDoNotGrowTheRawLayer) {
  const Forest world = LaneForest(16, 0.6);
  auto info = client_->CreateSession(ForestParams("hover"));
  ASSERT_TRUE(info.ok()) << info.status();
  const std::string id = info->session_id();
  State hover;
  hover.position_m = Vec3(1, 10, 1.5);
  const Box bounds{Vec3(0, 0, 0), Vec3(20, 20, 4)};  // the session's
  std::vector<Point3f> scan;
  for (const Point3f& p : world.cloud) {
    if ((p.cast<double>() - hover.position_m).norm() <= 5.0 && bounds.Contains(p.cast<double>())) scan.push_back(p);
  }
  ASSERT_GT(scan.size(), 50u);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 60s);
  auto stream = stub_->Navigate(&ctx);
  std::uint64_t first_count = 0;
  int plans = 0;
  for (int k = 0; k < 20; ++k) {
    v1::NavigateRequest req;
    if (k == 0) {
      req.set_session_id(id);
      convert::ToProto(Vec3(19, 10, 1.5), req.mutable_goal_m());
    }
    convert::ToProto(hover, req.mutable_odometry());
    req.set_stamp_s(0.1 * (k + 1));
    req.mutable_scan()->set_xyz_f32(client::PackXyzF32(scan.data(), scan.size()));
    ASSERT_TRUE(stream->Write(req));
    v1::NavigateResponse resp;
    ASSERT_TRUE(stream->Read(&resp));
    EXPECT_EQ(resp.scan_points_accepted(), scan.size());
    // Plans made on the merged layer are certified on it (clearance less
    // the merge offset).
    if (resp.has_envelope() && resp.envelope().outcome() == v1::SUCCESS) {
      EXPECT_TRUE(resp.envelope().verification().passed());
      EXPECT_TRUE(resp.envelope().verification().clearance_checked());
      EXPECT_GE(resp.envelope().verification().min_clearance_m(), 0.0);
      ++plans;
    }
    const std::uint64_t count = client_->GetSession(id)->point_count();
    if (k == 0) {
      first_count = count;
      EXPECT_EQ(count + resp.scan_points_merged(), scan.size());
    } else {
      EXPECT_EQ(resp.scan_points_merged(), scan.size()) << k;
      EXPECT_EQ(count, first_count) << k;
    }
  }
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
  EXPECT_GE(plans, 1);
}

TEST_F(ContractTest, NavigateFliesAMissionThroughScansOfAnUnknownForest) {
  const Forest world = LaneForest(16, 0.6);
  for (const v1::PlannerKind planner : {v1::GRADIENT, v1::POINT_CLOUD_RRT}) {
    SCOPED_TRACE(v1::PlannerKind_Name(planner));
    auto info = client_->CreateSession(ForestParams("navigate"));
    ASSERT_TRUE(info.ok());
    NavigateFlight flight = FlyNavigate(*stub_, info->session_id(), world, planner);
    EXPECT_TRUE(flight.reached) << "stopped at " << flight.last_position_m.transpose();
    EXPECT_GE(flight.worst_clearance_m, 0.0);
    EXPECT_EQ(flight.decisions.at(v1::FIRST_PLAN), 1);
    EXPECT_GE(flight.decisions[v1::EXECUTION_HORIZON], 3);
    EXPECT_GT(flight.decisions[v1::KEEP], flight.decisions[v1::EXECUTION_HORIZON]);
  }
  const std::string id = client_->CreateSession(ForestParams("navigate"))->session_id();

  // Bad first messages end the stream with the reason.
  grpc::ClientContext bad_ctx;
  bad_ctx.set_deadline(std::chrono::system_clock::now() + 10s);
  auto bad = stub_->Navigate(&bad_ctx);
  v1::NavigateRequest no_goal;
  no_goal.set_session_id(id);
  Set(no_goal.mutable_odometry()->mutable_position_m(), 1, 10, 1.5);
  no_goal.set_stamp_s(1.0);
  Set(no_goal.mutable_goal_m(), 40, 10, 1.5);  // outside the bounds
  bad->Write(no_goal);
  v1::NavigateResponse ignored;
  EXPECT_FALSE(bad->Read(&ignored));
  EXPECT_CODE(client::FromGrpc(bad->Finish()), kOutOfRange, "goal_m");
}

// A first Navigate message: session, the lane's goal, the vehicle at rest
// at the lane's start.
v1::NavigateRequest FirstNavigateRequest(const std::string& id) {
  v1::NavigateRequest req;
  req.set_session_id(id);
  convert::ToProto(Vec3(19, 10, 1.5), req.mutable_goal_m());
  convert::ToProto(Vec3(1, 10, 1.5), req.mutable_odometry()->mutable_position_m());
  req.set_stamp_s(1.0);
  return req;
}

TEST_F(ContractTest, NavigateSurvivesCancellationAndRefusesBadScans) {
  const std::string id = ForestSession(*client_, 17);
  // Cancelled while a plan may be running: the server stays well and the
  // session serves the next call.
  for (int round = 0; round < 5; ++round) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + 10s);
    auto stream = stub_->Navigate(&ctx);
    stream->Write(FirstNavigateRequest(id));
    if (round % 2 == 1) std::this_thread::sleep_for(std::chrono::milliseconds(20 * round));
    ctx.TryCancel();
    v1::NavigateResponse ignored;
    while (stream->Read(&ignored)) {
    }
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  auto after = client_->PlanTrajectory(LaneRequest(id, v1::GRADIENT));
  ASSERT_TRUE(after.ok()) << after.status();
  EXPECT_EQ(after->envelope().outcome(), v1::SUCCESS);

  // A scan whose bytes are not whole points ends the stream by name.
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 10s);
  auto stream = stub_->Navigate(&ctx);
  v1::NavigateRequest req = FirstNavigateRequest(id);
  req.mutable_scan()->set_xyz_f32(std::string(13, '\0'));
  stream->Write(req);
  v1::NavigateResponse ignored;
  EXPECT_FALSE(stream->Read(&ignored));
  EXPECT_CODE(client::FromGrpc(stream->Finish()), kInvalidArgument, "multiple of 12");
}

TEST_F(ContractTest, PointCloudRrtTreesLiveInTheirSessionsAndImproveAcrossCalls) {
  // Two sessions on different forests, planned from two threads at once:
  // each keeps its own tree, whose path never lengthens on its static map,
  // and each trajectory is verified against its own session's points.
  const std::string a = ForestSession(*client_, 21), b = ForestSession(*client_, 22);
  auto run = [this](const std::string& id, std::vector<double>* costs, std::vector<bool>* refined, bool* ok) {
    *ok = true;
    for (int call = 0; call < 4; ++call) {
      v1::PlanTrajectoryRequest req = LaneRequest(id, v1::POINT_CLOUD_RRT);
      req.mutable_point_cloud_rrt()->set_max_iterations(3000);
      auto resp = client_->PlanTrajectory(req);
      if (!resp.ok() || resp->envelope().outcome() != v1::SUCCESS || !resp->envelope().verification().passed()) {
        *ok = false;
        return;
      }
      costs->push_back(resp->point_cloud_rrt().path_cost_m());
      refined->push_back(resp->point_cloud_rrt().refined());
    }
  };
  std::vector<double> costs_a, costs_b;
  std::vector<bool> refined_a, refined_b;
  bool ok_a = false, ok_b = false;
  std::thread ta(run, a, &costs_a, &refined_a, &ok_a), tb(run, b, &costs_b, &refined_b, &ok_b);
  ta.join();
  tb.join();
  ASSERT_TRUE(ok_a);
  ASSERT_TRUE(ok_b);
  for (const auto* refined : {&refined_a, &refined_b}) {
    EXPECT_FALSE(refined->front());  // planted by the first call
    for (std::size_t k = 1; k < refined->size(); ++k) EXPECT_TRUE((*refined)[k]) << k;
  }
  for (const auto* costs : {&costs_a, &costs_b}) {
    for (std::size_t k = 1; k < costs->size(); ++k) EXPECT_LE((*costs)[k], (*costs)[k - 1] + 1e-9) << k;
  }
  // Replan(POINT_CLOUD_RRT): the vehicle, 1 s into a plan, moving; the
  // kept tree is re-rooted there and refined toward its goal.
  {
    auto plan = client_->PlanTrajectory(LaneRequest(a, v1::POINT_CLOUD_RRT));
    ASSERT_TRUE(plan.ok());
    const PiecewisePolynomial flown = *convert::FromProto(plan->trajectory());
    State current;
    current.position_m = flown.Evaluate(1.0, 0);
    current.velocity_mps = flown.Evaluate(1.0, 1);
    current.acceleration_mps2 = flown.Evaluate(1.0, 2);
    v1::ReplanRequest rreq;
    rreq.set_session_id(a);
    rreq.set_planner(v1::POINT_CLOUD_RRT);
    convert::ToProto(current, rreq.mutable_current());
    v1::ReplanResponse rresp;
    ASSERT_TRUE(Replan(*stub_, rreq, &rresp).ok());
    ASSERT_EQ(rresp.envelope().outcome(), v1::SUCCESS) << rresp.envelope().reason();
    EXPECT_TRUE(rresp.point_cloud_rrt().refined());
    const PiecewisePolynomial next = *convert::FromProto(rresp.trajectory());
    EXPECT_LT((next.Evaluate(0.0, 0) - current.position_m).norm(), 1e-6);
    EXPECT_LT((next.Evaluate(0.0, 1) - current.velocity_mps).norm(), 1e-6);
    EXPECT_LT((next.Evaluate(next.Duration()) - Vec3(19, 10, 1.5)).norm(), 1e-6);
    rreq.set_session_id(NewSession());
    EXPECT_CODE(client::FromGrpc(Replan(*stub_, rreq, &rresp)), kFailedPrecondition, "tree");
    rreq.set_planner(v1::FMM_BEZIER);
    EXPECT_CODE(client::FromGrpc(Replan(*stub_, rreq, &rresp)), kInvalidArgument, "Replan supports");
  }
  // Another goal plants a new tree; so does new_tree.
  v1::PlanTrajectoryRequest other = LaneRequest(a, v1::POINT_CLOUD_RRT);
  Set(other.mutable_goal()->mutable_position_m(), 18, 10, 2.0);
  auto resp = client_->PlanTrajectory(other);
  ASSERT_TRUE(resp.ok());
  EXPECT_FALSE(resp->point_cloud_rrt().refined());
  other.mutable_point_cloud_rrt()->set_new_tree(true);
  resp = client_->PlanTrajectory(other);
  ASSERT_TRUE(resp.ok());
  EXPECT_FALSE(resp->point_cloud_rrt().refined());

  // A wall of new points across part of the lane: the kept tree is
  // re-validated (spheres cut or shrunk) and the new trajectory clears it.
  v1::PlanTrajectoryRequest lane = LaneRequest(b, v1::POINT_CLOUD_RRT);
  std::vector<Point3f> wall;
  for (float y = 9.0f; y <= 11.0f; y += 0.1f) {
    for (float z = 0.05f; z < 4.0f; z += 0.1f) wall.emplace_back(10.0f, y, z);
  }
  ASSERT_TRUE(client_->UploadPoints(b, wall).ok());
  resp = client_->PlanTrajectory(lane);
  ASSERT_TRUE(resp.ok()) << resp.status();
  EXPECT_TRUE(resp->point_cloud_rrt().refined());
  EXPECT_GT(resp->point_cloud_rrt().cut_spheres() + resp->point_cloud_rrt().shrunk_spheres(), 0u);
  ASSERT_EQ(resp->envelope().outcome(), v1::SUCCESS) << resp->envelope().reason();
  EXPECT_TRUE(resp->envelope().verification().passed());
  EXPECT_GE(resp->envelope().verification().min_clearance_m(), 0.0);
}

TEST_F(ContractTest, FmmBezierBadInputAndNoPath) {
  Forest forest;
  const std::string id = ForestSession(*client_, 12, &forest);
  v1::PlanTrajectoryRequest req;
  req.set_session_id(id);
  req.set_planner(v1::FMM_BEZIER);
  Set(req.mutable_start()->mutable_position_m(), 1, 10, 1.5);
  Set(req.mutable_goal()->mutable_position_m(), 25, 10, 1.5);
  EXPECT_CODE(client_->PlanTrajectory(req).status(), kOutOfRange, "goal");
  // Start inside a pillar.
  const Pillar& p = forest.pillars.front();
  Set(req.mutable_start()->mutable_position_m(), p.center_m.x(), p.center_m.y(), 0.5);
  Set(req.mutable_goal()->mutable_position_m(), 19, 10, 1.5);
  EXPECT_CODE(client_->PlanTrajectory(req).status(), kFailedPrecondition, "start");
  Set(req.mutable_start()->mutable_position_m(), 1, 10, 1.5);
  req.mutable_fmm_bezier()->set_order(20);
  EXPECT_CODE(client_->PlanTrajectory(req).status(), kInvalidArgument, "order");
  req.clear_fmm_bezier();
  req.mutable_fmm_bezier()->set_coarsening(0);
  EXPECT_CODE(client_->PlanTrajectory(req).status(), kInvalidArgument, "coarsening");
  req.clear_fmm_bezier();
  // A wall across the map: no path.
  std::vector<Point3f> wall;
  for (float y = 0.05f; y < 20.0f; y += 0.1f) {
    for (float z = 0.05f; z < 4.0f; z += 0.1f) wall.emplace_back(10.05f, y, z);
  }
  ASSERT_TRUE(client_->UploadPoints(id, wall).ok());
  auto resp = client_->PlanTrajectory(req);
  ASSERT_TRUE(resp.ok()) << resp.status();
  EXPECT_EQ(resp->envelope().outcome(), v1::NO_PATH) << resp->envelope().reason();
  EXPECT_EQ(resp->trajectory().pieces_size(), 0);
}

TEST_F(ContractTest, OneSessionsQueueIsBounded) {
  server_.reset();
  StartServer({"worker_threads=1", "sessions.max_queued_requests=1"});
  const std::string id = NewSession();
  LongJob long_job(*stub_, *client_, id);
  std::vector<std::thread> threads;
  std::atomic<int> ok{0}, exhausted{0};
  for (int i = 0; i < 5; ++i) {
    threads.emplace_back([&] {
      auto r = client_->PlanTrajectory(PlanRequest(id));
      if (r.ok()) ++ok;
      if (r.status().code() == absl::StatusCode::kResourceExhausted) {
        EXPECT_THAT(std::string(r.status().message()), HasSubstr("queued"));
        ++exhausted;
      }
    });
  }
  for (auto& t : threads) t.join();
  long_job.Cancel();
  // One request fits in the queue behind the running one; the rest are refused.
  EXPECT_EQ(ok.load(), 1);
  EXPECT_EQ(exhausted.load(), 4);
}

TEST_F(ContractTest, IdleSessionsExpire) {
  server_.reset();
  StartServer({"sessions.idle_ttl_s=1"});
  const std::string id = NewSession();
  EXPECT_TRUE(client_->GetSession(id).ok());
  std::this_thread::sleep_for(2500ms);
  EXPECT_CODE(client_->GetSession(id).status(), kNotFound, "expired");
}

TEST_F(ContractTest, DrainingRefusesNewCalls) {
  const std::string id = NewSession();
  server_->Shutdown(std::chrono::seconds(1));
  grpc::ClientContext ctx;
  Deadline(&ctx, 2s);
  v1::CreateSessionRequest req;
  *req.mutable_params() = Params();
  v1::CreateSessionResponse resp;
  const grpc::Status s = stub_->CreateSession(&ctx, req, &resp);
  EXPECT_FALSE(s.ok());
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAVAILABLE);
}

}  // namespace
}  // namespace aloft
