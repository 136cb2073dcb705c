// One validation function per request message (server/validate.h): a
// well-formed request passes, and each single bad field is refused with the
// code and the field's name.
#include "server/validate.h"

#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace aloft::server {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

SessionParams Params() {
  SessionParams p;
  p.bounds = {Vec3(0, 0, 0), Vec3(20, 20, 4)};
  return p;
}

void SetVec(v1::Vec3* v, double x, double y, double z) {
  v->set_x(x);
  v->set_y(y);
  v->set_z(z);
}

// A mutation of a valid request, the code it must earn, and a word of the
// message that names the field.
template <typename Request>
struct Case {
  const char* what;
  std::function<void(Request&)> mutate;
  absl::StatusCode code;
  const char* names;
};

template <typename Request>
void ExpectRefusals(const Request& valid, const std::vector<Case<Request>>& cases) {
  ASSERT_TRUE(Validate(valid, Params()).ok()) << Validate(valid, Params());
  for (const auto& c : cases) {
    Request r = valid;
    c.mutate(r);
    const absl::Status s = Validate(r, Params());
    EXPECT_EQ(s.code(), c.code) << c.what << ": " << s;
    EXPECT_NE(s.message().find(c.names), std::string::npos) << c.what << ": " << s;
  }
}

v1::PlanTrajectoryRequest PlanRequest(v1::PlannerKind planner) {
  v1::PlanTrajectoryRequest r;
  r.set_planner(planner);
  SetVec(r.mutable_start()->mutable_position_m(), 1, 10, 1.5);
  SetVec(r.mutable_goal()->mutable_position_m(), 19, 10, 1.5);
  SetVec(r.add_waypoints_m(), 10, 12, 2);
  return r;
}

TEST(ValidateTest, PlanTrajectory) {
  using R = v1::PlanTrajectoryRequest;
  const auto bad = absl::StatusCode::kInvalidArgument;
  const auto out = absl::StatusCode::kOutOfRange;
  ExpectRefusals<R>(PlanRequest(v1::MIN_SNAP_WAYPOINTS),
                    {{"no planner", [](R& r) { r.set_planner(v1::PLANNER_KIND_UNSPECIFIED); }, bad, "unknown planner"},
                     {"teach-repeat", [](R& r) { r.set_planner(v1::TEACH_REPEAT); }, bad, "PlanRepeat"},
                     {"NaN start", [](R& r) { r.mutable_start()->mutable_position_m()->set_x(kNaN); }, bad, "start"},
                     {"NaN goal velocity", [](R& r) { r.mutable_goal()->mutable_velocity_mps()->set_y(kNaN); }, bad,
                      "goal"},
                     {"goal outside", [](R& r) { r.mutable_goal()->mutable_position_m()->set_z(9); }, out, "goal"},
                     {"waypoint outside", [](R& r) { r.mutable_waypoints_m(0)->set_x(-1); }, out, "waypoints_m[0]"},
                     {"NaN waypoint", [](R& r) { r.mutable_waypoints_m(0)->set_y(kNaN); }, bad, "waypoints_m[0]"},
                     {"zero speed limit",
                      [](R& r) {
                        r.mutable_limits()->set_max_speed_mps(0);
                        r.mutable_limits()->set_max_acceleration_mps2(2);
                      },
                      bad, "speed"}});
  // FMM_BEZIER and POINT_CLOUD_RRT do not read waypoints: theirs pass.
  R fmm = PlanRequest(v1::FMM_BEZIER);
  fmm.mutable_waypoints_m(0)->set_x(-1);
  ExpectRefusals<R>(fmm, {{"order", [](R& r) { r.mutable_fmm_bezier()->set_order(2); }, bad, "fmm_bezier.order"},
                          {"heuristic", [](R& r) { r.mutable_fmm_bezier()->set_heuristic_weight(0.5); }, bad,
                           "fmm_bezier.heuristic_weight"},
                          {"coarsening", [](R& r) { r.mutable_fmm_bezier()->set_coarsening(17); }, bad,
                           "fmm_bezier.coarsening"},
                          {"subdivisions", [](R& r) { r.mutable_fmm_bezier()->set_limit_subdivisions(0); }, bad,
                           "fmm_bezier.limit_subdivisions"},
                          {"time weight", [](R& r) { r.mutable_fmm_bezier()->mutable_space_time()->set_time_weight(-1); },
                           bad, "fmm_bezier.space_time.time_weight"},
                          {"NaN speed", [](R& r) { r.mutable_fmm_bezier()->set_average_speed_mps(kNaN); }, bad,
                           "fmm_bezier.average_speed_mps"}});
  ExpectRefusals<R>(PlanRequest(v1::POINT_CLOUD_RRT),
                    {{"trees", [](R& r) { r.mutable_point_cloud_rrt()->set_trees(33); }, bad, "point_cloud_rrt.trees"},
                     {"iterations", [](R& r) { r.mutable_point_cloud_rrt()->set_max_iterations(-1); }, bad,
                      "max_iterations"},
                     {"budget", [](R& r) { r.mutable_point_cloud_rrt()->mutable_space_time()->set_budget_s(kNaN); },
                      bad, "point_cloud_rrt.space_time.budget_s"}});
  ExpectRefusals<R>(PlanRequest(v1::GRADIENT),
                    {{"backend", [](R& r) { r.mutable_gradient()->set_backend(static_cast<v1::GradientBackend>(99)); },
                      bad, "gradient.backend"},
                     {"weight", [](R& r) { r.mutable_gradient()->set_collision_weight(-1); }, bad,
                      "gradient.collision_weight"},
                     {"iterations", [](R& r) { r.mutable_gradient()->set_max_iterations(10001); }, bad,
                      "gradient.max_iterations"}});
}

TEST(ValidateTest, OptimizeTime) {
  using R = v1::OptimizeTimeRequest;
  const auto bad = absl::StatusCode::kInvalidArgument;
  R valid;
  for (int i = 0; i < 10; ++i) valid.mutable_trajectory()->add_pieces();
  ExpectRefusals<R>(valid, {{"kind", [](R& r) { r.set_limit_kind(static_cast<v1::TimeLimitKind>(7)); }, bad,
                             "limit_kind"},
                            {"NaN rho", [](R& r) { r.set_rho(kNaN); }, bad, "rho"},
                            {"cell_ds", [](R& r) { r.set_cell_ds(1.5); }, bad, "cell_ds"},
                            {"lambda", [](R& r) { r.set_lambda_a_mps2(-1); }, bad, "lambda_a_mps2"},
                            {"cells", [](R& r) { r.set_grid_points(2001); }, bad, "exceeds the limit"},
                            {"fine cell_ds", [](R& r) { r.set_cell_ds(1e-4); }, bad, "exceeds the limit"},
                            // request_fuzz: 1 / cell_ds beyond an int.
                            {"tiny cell_ds", [](R& r) { r.set_cell_ds(1e-300); }, bad, "exceeds the limit"},
                            {"method", [](R& r) { r.set_method(static_cast<v1::TimeOptimalMethod>(9)); }, bad,
                             "method"},
                            {"reachability with rho",
                             [](R& r) {
                               r.set_method(v1::REACHABILITY);
                               r.set_rho(0.1);
                             },
                             bad, "REACHABILITY"},
                            {"reachability with lambda",
                             [](R& r) {
                               r.set_method(v1::REACHABILITY);
                               r.set_lambda_a_mps2(1.0);
                             },
                             bad, "REACHABILITY"}});
}

TEST(ValidateTest, CorridorReplanRepeatAndDistance) {
  const auto bad = absl::StatusCode::kInvalidArgument;
  const auto out = absl::StatusCode::kOutOfRange;
  using F = v1::FindCorridorRequest;
  F corridor;
  corridor.set_method(v1::CUBES);
  SetVec(corridor.mutable_start_m(), 1, 1, 1);
  SetVec(corridor.mutable_goal_m(), 5, 5, 1);
  ExpectRefusals<F>(corridor, {{"method", [](F& r) { r.set_method(static_cast<v1::CorridorMethod>(9)); }, bad,
                                "corridor method"},
                               {"start outside", [](F& r) { r.mutable_start_m()->set_x(30); }, out, "start_m"},
                               {"NaN goal", [](F& r) { r.mutable_goal_m()->set_y(kNaN); }, bad, "goal_m"}});
  F taught;  // POLYTOPES without endpoints: the taught corridor
  taught.set_method(v1::POLYTOPES);
  EXPECT_TRUE(Validate(taught, Params()).ok());

  using P = v1::ReplanRequest;
  P replan;
  SetVec(replan.mutable_current()->mutable_position_m(), 1, 1, 1);
  ExpectRefusals<P>(replan, {{"planner", [](P& r) { r.set_planner(v1::FMM_BEZIER); }, bad, "Replan supports"},
                             {"horizon", [](P& r) { r.set_horizon_s(-1); }, bad, "horizon_s"},
                             {"current", [](P& r) { r.mutable_current()->mutable_position_m()->set_z(-1); }, out,
                              "current"},
                             {"repeat time",
                              [](P& r) {
                                r.set_planner(v1::TEACH_REPEAT);
                                r.set_repeat_time_s(kNaN);
                              },
                              bad, "repeat_time_s"}});

  using Q = v1::QueryDistanceRequest;
  Q query;
  SetVec(query.add_points_m(), 1, 1, 1);
  SetVec(query.add_points_m(), 2, 2, 2);
  ExpectRefusals<Q>(query, {{"outside", [](Q& r) { r.mutable_points_m(1)->set_x(21); }, out, "points_m[1]"},
                            {"NaN", [](Q& r) { r.mutable_points_m(0)->set_z(kNaN); }, bad, "points_m[0]"}});

  using R = v1::PlanRepeatRequest;
  R repeat;
  SetVec(repeat.mutable_start()->mutable_position_m(), 1, 1, 1);
  ExpectRefusals<R>(repeat, {{"start", [](R& r) { r.mutable_start()->mutable_acceleration_mps2()->set_x(kNaN); }, bad,
                              "start"}});
}

TEST(ValidateTest, StreamsAndUploads) {
  const auto bad = absl::StatusCode::kInvalidArgument;
  const auto out = absl::StatusCode::kOutOfRange;
  using N = v1::NavigateRequest;
  N navigate;
  SetVec(navigate.mutable_odometry()->mutable_position_m(), 1, 1, 1);
  SetVec(navigate.mutable_goal_m(), 5, 5, 1);
  navigate.mutable_scan()->set_xyz_f32(std::string(24, '\0'));
  ExpectRefusals<N>(navigate,
                    {{"planner", [](N& r) { r.set_planner(v1::MIN_SNAP_WAYPOINTS); }, bad, "Navigate supports"},
                     {"stamp", [](N& r) { r.set_stamp_s(kNaN); }, bad, "stamp_s"},
                     {"goal", [](N& r) { r.mutable_goal_m()->set_x(-3); }, out, "goal_m"},
                     {"bytes", [](N& r) { r.mutable_scan()->set_xyz_f32(std::string(13, '\0')); }, bad,
                      "scan.xyz_f32"},
                     {"frame", [](N& r) { r.mutable_scan()->mutable_header()->set_frame_id("body"); }, bad,
                      "frame_id 'body'"},
                     {"origin",
                      [](N& r) { r.mutable_scan()->mutable_header()->mutable_sensor_origin_m()->set_x(kNaN); }, bad,
                      "scan.header.sensor_origin_m"}});
  N repeat = navigate;  // a repeat flight ignores goal_m
  repeat.set_planner(v1::TEACH_REPEAT);
  repeat.mutable_goal_m()->set_x(-3);
  EXPECT_TRUE(Validate(repeat, Params()).ok());

  v1::PointCloudChunk chunk;
  chunk.mutable_header()->set_frame_id("sensor");
  SetVec(chunk.mutable_header()->mutable_sensor_origin_m(), 1, 1, 1);
  chunk.mutable_header()->mutable_sensor_orientation()->set_w(1);
  chunk.set_xyz_f32(std::string(36, '\0'));
  EXPECT_TRUE(Validate(chunk, 1).ok());
  v1::PointCloudChunk truncated = chunk;
  truncated.set_xyz_f32(std::string(35, '\0'));
  EXPECT_NE(Validate(truncated, 3).message().find("chunk 3 holds 35 bytes"), std::string::npos);
  v1::PointCloudChunk skewed = chunk;
  skewed.mutable_header()->mutable_sensor_orientation()->set_x(0.5);
  EXPECT_NE(Validate(skewed, 1).message().find("unit quaternion"), std::string::npos);
  v1::PointCloudChunk posed = chunk;
  posed.mutable_header()->clear_sensor_orientation();
  EXPECT_EQ(Validate(posed, 1).code(), bad);

  v1::TeachChunk teach;
  for (double x : {1.0, 2.0, 25.0, 3.0}) SetVec(teach.add_poses()->mutable_position_m(), x, 1, 1);
  int first_bad = -1;
  EXPECT_EQ(Validate(teach, Params(), &first_bad).code(), out);
  EXPECT_EQ(first_bad, 2);  // the poses before it are taught
  teach.mutable_poses(2)->mutable_position_m()->set_x(4);
  EXPECT_TRUE(Validate(teach, Params(), &first_bad).ok());
  EXPECT_EQ(first_bad, 4);

  v1::CreateSessionRequest create;
  EXPECT_EQ(Validate(create).code(), bad);  // no params
  create.mutable_params()->mutable_bounds();
  EXPECT_NE(Validate(create).message().find("params.limits"), std::string::npos);
  create.mutable_params()->mutable_limits();
  EXPECT_TRUE(Validate(create).ok());
  create.mutable_params()->add_layers(static_cast<v1::MapLayer>(12));
  EXPECT_NE(Validate(create).message().find("unknown map layer 12"), std::string::npos);
}

}  // namespace
}  // namespace aloft::server
