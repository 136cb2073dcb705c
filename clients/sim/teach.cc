#include "clients/sim/teach.h"

#include <chrono>
#include <cmath>

#include "absl/strings/str_format.h"
#include "clients/bridge/sensors.h"
#include "clients/cpp/client.h"
#include "planners/common/rng.h"
#include "planners/corridor/taught_corridor.h"
#include "server/convert/convert.h"

namespace aloft::sim {

absl::StatusOr<TeachReport> TeachInSim(const World& world, const std::vector<Vec3>& path_m,
                                       const v1::SessionParams& params, const std::string& server_address,
                                       const TeachOptions& options) {
  if (path_m.size() < 2) return absl::InvalidArgumentError("teach: the path needs two points at least");
  for (const Vec3& p : path_m) {
    if (!p.allFinite() || !world.bounds().Contains(p)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("teach: path point (%g, %g, %g) is not finite or outside the world", p.x(), p.y(), p.z()));
    }
  }
  if (!(options.view_spacing_m > 0) || !(options.pose_spacing_m > 0) || options.depth_stride < 1) {
    return absl::InvalidArgumentError("teach: spacings must be > 0 and the stride >= 1");
  }
  if (absl::Status s = Validate(options.camera); !s.ok()) return s;
  client::ClientOptions co;
  co.timeout = std::chrono::duration<double>(options.call_timeout_s);
  client::Client client = client::Client::Connect(server_address, co);
  absl::StatusOr<v1::SessionInfo> info = client.CreateSession(params);
  if (!info.ok()) return info.status();
  TeachReport report;
  report.session_id = info->session_id();

  const auto since = [](std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  auto t0 = std::chrono::steady_clock::now();
  // The pilot's views: the optical frame turned to each heading about the
  // vertical, at the path's points every view_spacing_m.
  Rng rng(options.seed);
  const bridge::PinholeIntrinsics intrinsics = IntrinsicsOf(options.camera);
  const Eigen::Matrix3d body_from_optical = BodyFromOptical();
  const std::vector<Vec3> views = SamplePolyline(path_m, options.view_spacing_m);
  if (views.size() < 2) return absl::InvalidArgumentError("teach: the path has no length");
  for (std::size_t i = 0; i < views.size(); ++i) {
    const std::size_t a = i + 1 < views.size() ? i : i - 1;  // the segment ahead (at the end: the one before)
    const Vec3 ahead = views[a + 1] - views[a];
    const double heading = std::atan2(ahead.y(), ahead.x());
    for (int k = 0; k < 4; ++k) {
      Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
      pose.linear() = Eigen::AngleAxisd(heading + k * M_PI / 2, Vec3::UnitZ()).toRotationMatrix() * body_from_optical;
      pose.translation() = views[i];
      const bridge::DepthImage depth = RenderDepth(world, pose, options.camera, rng);
      absl::StatusOr<std::vector<Point3f>> optical = bridge::DepthToPoints(depth, intrinsics, options.depth_stride);
      if (!optical.ok()) return optical.status();
      std::vector<Point3f> points;
      points.reserve(optical->size());
      for (const Point3f& p : *optical) {
        const Vec3 w = pose * p.cast<double>();
        if (world.bounds().Contains(w)) points.push_back(w.cast<float>());
      }
      ++report.views;
      if (points.empty()) continue;
      client::UploadOptions upload;
      upload.sensor_origin_m = views[i];
      absl::StatusOr<v1::UploadPointCloudResponse> up = client.UploadPoints(report.session_id, points, upload);
      if (!up.ok()) return up.status();
      report.points_uploaded += points.size();
    }
  }
  report.map_s = since(t0);
  t0 = std::chrono::steady_clock::now();
  const std::vector<Vec3> poses = SamplePolyline(path_m, options.pose_spacing_m);
  absl::StatusOr<v1::TeachResponse> taught = client.Teach(report.session_id, poses);
  if (!taught.ok()) return taught.status();
  report.teach_s = since(t0);
  t0 = std::chrono::steady_clock::now();
  report.poses = static_cast<int>(poses.size());
  report.polytopes = taught->corridor().polytopes_size();
  v1::PlanRepeatRequest req;
  req.set_session_id(report.session_id);
  convert::ToProto(path_m.front(), req.mutable_start()->mutable_position_m());
  absl::StatusOr<v1::PlanRepeatResponse> repeat = client.PlanRepeat(req);
  if (!repeat.ok()) return repeat.status();
  report.plan_s = since(t0);
  report.reason = repeat->envelope().reason();
  if (repeat->envelope().outcome() != v1::SUCCESS) {
    return absl::FailedPreconditionError("teach: the repeat trajectory was not verified: " + report.reason);
  }
  report.repeat_duration_s = repeat->envelope().verification().duration_s();
  report.repeat_length_m = repeat->envelope().verification().length_m();
  absl::StatusOr<PiecewisePolynomial> trajectory = client::ToTrajectory(repeat->trajectory());
  if (!trajectory.ok()) return trajectory.status();
  report.repeat = *std::move(trajectory);
  return report;
}

absl::StatusOr<World> WithColumnsAt(const World& world, const std::vector<Vec3>& at_m, double width_m) {
  if (world.has_voxels()) return absl::InvalidArgumentError("columns: a world with voxels cannot take them");
  if (!(width_m > 0)) return absl::InvalidArgumentError("columns: the width must be > 0");
  std::vector<Box> solids = world.solids();
  for (const Vec3& at : at_m) {
    if (!at.allFinite()) return absl::InvalidArgumentError("columns: a point is not finite");
    const Vec3 half(0.5 * width_m, 0.5 * width_m, 0.0);
    Box column{at - half, at + half};
    column.min_m.z() = world.bounds().min_m.z();
    column.max_m.z() = world.bounds().max_m.z();
    solids.push_back(column);
  }
  return World(world.bounds(), std::move(solids), world.ground());
}

std::vector<Vec3> PointsAlong(const PiecewisePolynomial& trajectory, int count) {
  std::vector<Vec3> out;
  for (int c = 1; c <= count; ++c) out.push_back(trajectory.Evaluate(trajectory.Duration() * c / (count + 1)));
  return out;
}

absl::StatusOr<RepeatFlight> PrepareRepeatFlight(ForestScenario scenario, std::uint64_t seed,
                                                 const std::vector<Vec3>& path_m, const std::string& server_address,
                                                 const RepeatFlightOptions& o) {
  if (path_m.size() < 2) return absl::InvalidArgumentError("teach: the path needs two points at least");
  scenario.start_m = path_m.front();
  scenario.goal_m = path_m.back();
  scenario.forest.keep_clear_path_m = path_m;
  scenario.forest.keep_clear_m = o.lane_clear_m;
  const World taught_world = BuildWorld(scenario, seed);
  bridge::BridgeOptions b;
  b.server_address = server_address;
  b.planner = v1::TEACH_REPEAT;
  b.session = ScenarioSession(scenario, v1::TEACH_REPEAT, o.resolution_m, o.robot_radius_m, o.max_speed_mps,
                              o.max_acceleration_mps2);
  absl::StatusOr<TeachReport> taught = TeachInSim(taught_world, path_m, b.session, server_address, o.teach);
  if (!taught.ok()) return taught.status();
  absl::StatusOr<World> changed = WithColumnsAt(taught_world, PointsAlong(taught->repeat, o.columns), o.column_width_m);
  if (!changed.ok()) return changed.status();
  b.existing_session_id = taught->session_id;
  return RepeatFlight{std::move(scenario), *std::move(changed), *std::move(taught), std::move(b)};
}

}  // namespace aloft::sim
