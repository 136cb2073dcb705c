// `aloft mission`: the end-to-end demo. Creates a session, generates a seeded
// forest with a flyable lane, uploads it as a point cloud, plans a verified
// minimum-snap trajectory along the lane, evaluates setpoints from the
// returned polynomial, re-times the path time-optimally, and prints a
// readable summary.
#include <iostream>

#include "absl/strings/str_format.h"
#include "clients/cli/commands.h"
#include "planners/map/forest.h"

namespace aloft::cli {

namespace {

void SetVec(v1::Vec3* out, const Vec3& v) {
  out->set_x(v.x());
  out->set_y(v.y());
  out->set_z(v.z());
}

// "stage 1.23 ms ..." for one response's timings.
std::string Timings(const v1::PlanResponseEnvelope& env) {
  std::string out;
  for (const auto& t : env.timings()) out += absl::StrFormat(" %s %.2f ms", t.stage(), t.seconds() * 1e3);
  return out;
}

// Outcome, limits, clearance and timings of one plan.
void PrintPlan(const char* label, const v1::PlanResponseEnvelope& env) {
  const v1::VerificationReport& rep = env.verification();
  std::cout << absl::StrFormat("%-12s %s: %s\n", label, v1::Outcome_Name(env.outcome()), env.reason());
  std::cout << absl::StrFormat("  max speed         %.3f m/s, max acceleration %.3f m/s^2, min clearance %.3f m, "
                               "passed %s\n",
                               rep.max_speed_mps(), rep.max_acceleration_mps2(), rep.min_clearance_m(),
                               rep.passed() ? "yes" : "NO");
  std::cout << "  timings    " << Timings(env) << "\n";
}

int Fail(const char* step, const absl::Status& s) {
  std::cerr << "mission: " << step << " failed: " << absl::StatusCodeToString(s.code()) << ": "
            << s.message() << "\n";
  return 1;
}

}  // namespace

int RunMission(client::Client& client, const Args& args) {
  auto seed = args.GetInt("seed", 7);
  if (!seed.ok()) return Fail("parsing --seed", seed.status());

  // The scenario: a 40 x 20 x 5 m forest, a lane through it.
  const Box bounds{Vec3(0, 0, 0), Vec3(40, 20, 5)};
  const std::vector<Vec3> route = {Vec3(2, 10, 1.5), Vec3(12, 5, 2.0), Vec3(22, 15, 2.5),
                                   Vec3(32, 6, 2.0), Vec3(38, 10, 1.5)};
  Args session_args = args;
  session_args.flags["bounds"] = {"0,0,0,40,20,5"};
  session_args.flags["vehicle"] = {"demo-quadrotor"};
  if (!args.Has("layers")) session_args.flags["layers"] = {"raw,points,esdf"};
  absl::Status status;
  const v1::SessionParams params = SessionParamsFromArgs(session_args, &status);
  if (!status.ok()) return Fail("reading session options", status);

  auto session = client::Session::Create(client, params);
  if (!session.ok()) return Fail("CreateSession", session.status());
  std::cout << absl::StrFormat("session      %s (robot radius %.2f m, limits %.1f m/s, %.1f m/s^2)\n",
                               session->id(), params.robot_radius_m(),
                               params.limits().max_speed_mps(),
                               params.limits().max_acceleration_mps2());

  ForestOptions forest_options;
  forest_options.bounds = bounds;
  forest_options.pillar_count = 160;
  forest_options.keep_clear_path_m = route;
  forest_options.keep_clear_m = 1.5;
  Rng rng(static_cast<std::uint64_t>(*seed));
  const Forest forest = GenerateForest(forest_options, rng);
  auto upload = session->Upload(forest.cloud);
  if (!upload.ok()) return Fail("UploadPointCloud", upload.status());
  std::cout << absl::StrFormat("map          %d pillars, %d points uploaded, %d stored (%.1f ms ingest)\n",
                               forest.pillars.size(), upload->points_received(),
                               upload->session_point_count(), upload->ingest_s() * 1e3);
  if (auto info = client.GetMapInfo(session->id()); info.ok()) {
    for (const v1::LayerInfo& layer : info->layers()) {
      std::cout << absl::StrFormat("  layer %-22s %9d elements %8.1f MiB  %6.1f ms\n", v1::MapLayer_Name(layer.layer()),
                                   layer.element_count(), static_cast<double>(layer.memory_bytes()) / (1 << 20),
                                   layer.last_update_s() * 1e3);
    }
  }
  if (auto d = client.QueryDistance(session->id(), {route.front(), route.back()}); d.ok()) {
    std::cout << absl::StrFormat("clearance    start %.2f m, goal %.2f m (ESDF, from the robot's surface)\n",
                                 d->distance_m(0), d->distance_m(1));
  }

  v1::PlanTrajectoryRequest req;
  req.set_planner(v1::MIN_SNAP_WAYPOINTS);
  SetVec(req.mutable_start()->mutable_position_m(), route.front());
  SetVec(req.mutable_goal()->mutable_position_m(), route.back());
  for (std::size_t i = 1; i + 1 < route.size(); ++i) SetVec(req.add_waypoints_m(), route[i]);
  auto plan = session->Plan(req);
  if (!plan.ok()) return Fail("PlanTrajectory", plan.status());

  const v1::PlanResponseEnvelope& env = plan->envelope();
  const v1::VerificationReport& rep = env.verification();
  std::cout << absl::StrFormat("plan         %s: %s\n", v1::Outcome_Name(env.outcome()), env.reason());
  std::cout << absl::StrFormat("trajectory   %d pieces, %.2f s, %.2f m, jerk energy %.2f m^2/s^5\n",
                               plan->trajectory().pieces_size(), rep.duration_s(), rep.length_m(),
                               rep.jerk_energy());
  std::cout << "verification (independent, certified bounds)\n";
  std::cout << absl::StrFormat("  max speed         %.3f m/s    (limit %.3f)\n", rep.max_speed_mps(),
                               params.limits().max_speed_mps());
  std::cout << absl::StrFormat("  max acceleration  %.3f m/s^2  (limit %.3f)\n",
                               rep.max_acceleration_mps2(), params.limits().max_acceleration_mps2());
  std::cout << absl::StrFormat("  min clearance     %.3f m      (%s)\n", rep.min_clearance_m(),
                               rep.clearance_checked() ? "checked against the cloud" : "no map");
  std::string continuity;
  for (int k = 0; k < rep.continuity_error_size(); ++k) {
    continuity += absl::StrFormat("%sC%d %.1e", k ? ", " : "", k, rep.continuity_error(k));
  }
  std::cout << absl::StrFormat("  continuity        %s\n", continuity);
  std::cout << absl::StrFormat("  passed            %s\n", rep.passed() ? "yes" : "NO");
  for (const auto& v : rep.violations()) std::cout << "  violation: " << v << "\n";
  std::string timings;
  for (const auto& t : env.timings()) timings += absl::StrFormat(" %s %.2f ms", t.stage(), t.seconds() * 1e3);
  std::cout << "timings     " << timings << "\n";

  // Setpoints evaluated on the client from the universal form.
  auto traj = client::ToTrajectory(plan->trajectory());
  if (!traj.ok()) return Fail("decoding the trajectory", traj.status());
  std::cout << "setpoints    t [s]      position [m]              velocity [m/s]\n";
  const double duration = traj->Duration();
  for (double t = 0.0;; t = std::min(duration, t + 4.0)) {
    const Vec3 p = traj->Evaluate(t), v = traj->Evaluate(t, 1);
    std::cout << absl::StrFormat("          %7.2f   (%6.2f, %6.2f, %5.2f)   (%5.2f, %5.2f, %5.2f)\n", t,
                                 p.x(), p.y(), p.z(), v.x(), v.y(), v.z());
    if (t >= duration) break;
  }

  // Re-time the same path time-optimally (thesis ch. 6) and compare.
  v1::OptimizeTimeRequest retime;
  *retime.mutable_trajectory() = plan->trajectory();
  retime.set_grid_points(20);
  auto fast = session->OptimizeTime(retime);
  if (!fast.ok()) return Fail("OptimizeTime", fast.status());
  const v1::VerificationReport& frep = fast->envelope().verification();
  std::cout << absl::StrFormat("re-timed     %s: %s\n", v1::Outcome_Name(fast->envelope().outcome()),
                               fast->envelope().reason());
  std::cout << absl::StrFormat("  duration          %.2f s (%.0f%% of the heuristic timing's %.2f s)\n",
                               fast->total_time_s(), 100.0 * fast->total_time_s() / rep.duration_s(),
                               rep.duration_s());
  std::cout << absl::StrFormat("  max speed         %.3f m/s, max acceleration %.3f m/s^2 (certified)\n",
                               frep.max_speed_mps(), frep.max_acceleration_mps2());
  std::cout << absl::StrFormat("  min clearance     %.3f m, continuity C0 %.1e C1 %.1e, passed %s\n",
                               frep.min_clearance_m(), frep.continuity_error(0), frep.continuity_error(1),
                               frep.passed() ? "yes" : "NO");

  // The same start and goal with the ch. 4 planner: it finds its own way
  // through the forest on the ESDF, no waypoints given.
  v1::PlanTrajectoryRequest fmm;
  fmm.set_planner(v1::FMM_BEZIER);
  SetVec(fmm.mutable_start()->mutable_position_m(), route.front());
  SetVec(fmm.mutable_goal()->mutable_position_m(), route.back());
  auto avoid = session->Plan(fmm);
  if (!avoid.ok()) return Fail("PlanTrajectory(FMM_BEZIER)", avoid.status());
  const v1::PlanResponseEnvelope& aenv = avoid->envelope();
  const v1::VerificationReport& arep = aenv.verification();
  std::cout << absl::StrFormat("fmm+bezier   %s: %s\n", v1::Outcome_Name(aenv.outcome()), aenv.reason());
  std::cout << absl::StrFormat("  max speed         %.3f m/s, max acceleration %.3f m/s^2 (certified, norms)\n",
                               arep.max_speed_mps(), arep.max_acceleration_mps2());
  std::cout << absl::StrFormat("  min clearance     %.3f m, inside its %d boxes (worst %.1e m), passed %s\n",
                               arep.min_clearance_m(), avoid->trajectory().pieces_size(),
                               arep.max_corridor_violation_m(), arep.passed() ? "yes" : "NO");
  std::cout << "  timings    " << Timings(aenv) << "\n";

  // And with the ch. 5 planner, directly on the point cloud.
  v1::PlanTrajectoryRequest rrt = fmm;
  rrt.set_planner(v1::POINT_CLOUD_RRT);
  auto spheres = session->Plan(rrt);
  if (!spheres.ok()) return Fail("PlanTrajectory(POINT_CLOUD_RRT)", spheres.status());
  const v1::PlanResponseEnvelope& renv = spheres->envelope();
  PrintPlan("rrt+bezier", renv);

  // And with the ch. 3 planner: A* on the ESDF, then gradient-based
  // optimization against the point cloud's distances.
  v1::PlanTrajectoryRequest gradient = fmm;
  gradient.set_planner(v1::GRADIENT);
  auto smooth = session->Plan(gradient);
  if (!smooth.ok()) return Fail("PlanTrajectory(GRADIENT)", smooth.status());
  const v1::PlanResponseEnvelope& genv = smooth->envelope();
  PrintPlan("gradient", genv);

  if (!args.Has("keep-session")) {
    if (absl::Status s = session->Delete(); !s.ok()) return Fail("DeleteSession", s);
  }
  const bool ok = env.outcome() == v1::SUCCESS && rep.passed() && fast->envelope().outcome() == v1::SUCCESS &&
                  frep.passed() && aenv.outcome() == v1::SUCCESS && arep.passed() && renv.outcome() == v1::SUCCESS &&
                  renv.verification().passed() && genv.outcome() == v1::SUCCESS && genv.verification().passed();
  std::cout << (ok ? "mission      OK: verified trajectory\n" : "mission      FAILED\n");
  return ok ? 0 : 1;
}

}  // namespace aloft::cli
