// Writes the fuzz targets' seed corpus: one well-formed input per RPC
// (request_fuzz) and per decoder (decoder_fuzz), each a selector byte and
// the input's bytes. Run it to regenerate tests/fuzz/corpus/:
//   build/tests/fuzz/make_fuzz_seeds tests/fuzz/corpus
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "aloft/v1/planner.pb.h"
#include "clients/cpp/cloud_io.h"
#include "planners/map/occupancy.h"
#include "server/auth.h"
#include "server/store/records.h"

namespace {

using namespace aloft;

void Write(const std::filesystem::path& dir, const std::string& name, char selector, const std::string& bytes) {
  std::filesystem::create_directories(dir);
  std::ofstream(dir / name, std::ios::binary) << selector << bytes;
}

void SetVec(v1::Vec3* v, double x, double y, double z) {
  v->set_x(x);
  v->set_y(y);
  v->set_z(z);
}

std::string FileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_fuzz_seeds CORPUS_DIR\n");
    return 2;
  }
  const std::filesystem::path requests = std::filesystem::path(argv[1]) / "request_fuzz";
  const std::filesystem::path decoders = std::filesystem::path(argv[1]) / "decoder_fuzz";

  // request_fuzz: the selector is the RPC's index in its method table.
  v1::CreateSessionRequest create;
  SetVec(create.mutable_params()->mutable_bounds()->mutable_max_m(), 10, 10, 3);
  create.mutable_params()->set_resolution_m(0.2);
  create.mutable_params()->mutable_limits()->set_max_speed_mps(2);
  create.mutable_params()->mutable_limits()->set_max_acceleration_mps2(2);
  create.mutable_params()->add_layers(v1::MAP_LAYER_ESDF);
  Write(requests, "create_session", 0, create.SerializeAsString());
  v1::GetSessionRequest get;
  get.set_session_id("s");
  Write(requests, "get_session", 1, get.SerializeAsString());
  Write(requests, "list_sessions", 2, "");
  v1::PointCloudChunk chunk;
  chunk.mutable_header()->set_session_id("s");
  chunk.mutable_header()->set_frame_id("sensor");
  SetVec(chunk.mutable_header()->mutable_sensor_origin_m(), 1, 1, 1);
  chunk.mutable_header()->mutable_sensor_orientation()->set_w(1);
  const std::vector<Point3f> points = {Point3f(2, 2, 1), Point3f(3, 2, 1), Point3f(4, 2.5f, 1.2f)};
  chunk.set_xyz_f32(client::PackXyzF32(points.data(), points.size()));
  Write(requests, "upload", 4, chunk.SerializeAsString());
  v1::QueryDistanceRequest query;
  SetVec(query.add_points_m(), 5, 5, 1);
  Write(requests, "query_distance", 6, query.SerializeAsString());
  Write(requests, "map_info", 7, v1::GetMapInfoRequest().SerializeAsString());
  for (auto method : {v1::CUBES, v1::SPHERES, v1::POLYTOPES}) {
    v1::FindCorridorRequest corridor;
    corridor.set_method(method);
    SetVec(corridor.mutable_start_m(), 1, 1, 1);
    SetVec(corridor.mutable_goal_m(), 9, 9, 1);
    Write(requests, "find_corridor_" + v1::CorridorMethod_Name(method), 8, corridor.SerializeAsString());
  }
  for (auto planner : {v1::MIN_SNAP_WAYPOINTS, v1::FMM_BEZIER, v1::GRADIENT, v1::POINT_CLOUD_RRT}) {
    v1::PlanTrajectoryRequest plan;
    plan.set_planner(planner);
    SetVec(plan.mutable_start()->mutable_position_m(), 1, 1, 1);
    SetVec(plan.mutable_goal()->mutable_position_m(), 9, 8, 1.5);
    SetVec(plan.add_waypoints_m(), 5, 6, 1.2);
    plan.set_include_native(true);
    Write(requests, "plan_" + v1::PlannerKind_Name(planner), 9, plan.SerializeAsString());
  }
  v1::OptimizeTimeRequest retime;
  v1::PolynomialPiece* piece = retime.mutable_trajectory()->add_pieces();
  piece->set_duration_s(4);
  for (double c : {1.0, 1.0, 0.0, 0.0}) piece->add_x(c);
  for (double c : {1.0, 0.5, 0.0, 0.0}) piece->add_y(c);
  for (double c : {1.0, 0.0, 0.0, 0.0}) piece->add_z(c);
  retime.set_grid_points(20);
  Write(requests, "optimize_time", 10, retime.SerializeAsString());
  v1::TeachChunk teach;
  for (double x : {1.0, 2.0, 3.0, 4.0}) SetVec(teach.add_poses()->mutable_position_m(), x, 1.5, 1);
  Write(requests, "teach", 11, teach.SerializeAsString());
  v1::PlanRepeatRequest repeat;
  SetVec(repeat.mutable_start()->mutable_position_m(), 1, 1.5, 1);
  Write(requests, "plan_repeat", 12, repeat.SerializeAsString());
  for (auto planner : {v1::GRADIENT, v1::POINT_CLOUD_RRT, v1::TEACH_REPEAT}) {
    v1::ReplanRequest replan;
    replan.set_planner(planner);
    SetVec(replan.mutable_current()->mutable_position_m(), 2, 2, 1);
    replan.set_horizon_s(2);
    Write(requests, "replan_" + v1::PlannerKind_Name(planner), 13, replan.SerializeAsString());
  }
  v1::NavigateRequest navigate;
  SetVec(navigate.mutable_odometry()->mutable_position_m(), 1, 1, 1);
  SetVec(navigate.mutable_goal_m(), 9, 9, 1.5);
  *navigate.mutable_scan() = chunk;
  navigate.mutable_scan()->mutable_header()->clear_session_id();
  Write(requests, "navigate", 14, navigate.SerializeAsString());
  Write(requests, "undecodable", 9, std::string("\xff\xff\xff\x0f", 4));

  // decoder_fuzz.
  Write(decoders, "point_batch", 0, server::EncodePointBatch(points, Vec3(1, 1, 1), true));
  auto occupancy = OccupancyMap::Create(0.2);
  occupancy->InsertScan(Vec3(0, 0, 1), points, 10.0);
  Write(decoders, "octomap_record", 1, server::EncodeOctomap(occupancy->ToBinary()));
  Write(decoders, "octomap_bt", 2, occupancy->ToBinary());
  Write(decoders, "tokens", 3,
        "tokens:\n  - {tenant: acme, sha256: " + server::Sha256Hex("t") +
            ", vehicle: d-1, expires_unix_s: 1798761600}\n");
  Write(decoders, "chunk", 4, chunk.SerializeAsString());
  const std::string dir = std::filesystem::temp_directory_path() / "aloft-seeds";
  std::filesystem::create_directories(dir);
  for (const auto& [name, encoding] : {std::pair<const char*, client::PcdEncoding>{"ascii", client::PcdEncoding::kAscii},
                                       {"binary", client::PcdEncoding::kBinary},
                                       {"compressed", client::PcdEncoding::kBinaryCompressed}}) {
    const std::string path = dir + "/" + name + ".pcd";
    if (!client::WritePcd(path, points, encoding).ok()) return 1;
    Write(decoders, std::string("cloud_pcd_") + name, 5, FileBytes(path));
  }
  if (!client::WritePly(dir + "/c.ply", points).ok()) return 1;
  Write(decoders, "cloud_ply", 6, FileBytes(dir + "/c.ply"));
  Write(decoders, "cloud_xyz", 7, "1 2 3\n4 5 6\n# a comment\n7 8 9\n");
  Write(decoders, "teach_record", 8, server::EncodeTeach(true, {Vec3(1, 1, 1), Vec3(2, 1, 1)}));
  PolynomialPiece line{2.0, CoeffMatrix::Zero(3, 2)};
  line.coeffs.col(0) = Vec3(1, 1, 1);
  line.coeffs(0, 1) = 1.0;
  Write(decoders, "trajectory_record", 9, server::EncodeTrajectory(PiecewisePolynomial({line})));
  v1::PlanTrajectoryRequest mission;
  mission.set_planner(v1::GRADIENT);
  SetVec(mission.mutable_start()->mutable_position_m(), 1, 1, 1);
  SetVec(mission.mutable_goal()->mutable_position_m(), 9, 9, 1.5);
  SetVec(mission.add_waypoints_m(), 1, 1, 1);
  SetVec(mission.add_waypoints_m(), 9, 9, 1.5);
  Write(decoders, "mission_record", 10, server::EncodeMission(server::MissionSource::kNavigate, mission));
  std::filesystem::remove_all(dir);
  std::printf("seeds written under %s\n", argv[1]);
  return 0;
}
