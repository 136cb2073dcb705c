// aloft: command-line client of aloftd.
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>
#include <map>
#include <string>
#include <vector>

#include <google/protobuf/util/json_util.h>

#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "clients/cli/commands.h"
#include "clients/cpp/cloud_io.h"
#include "planners/map/forest.h"

namespace aloft::cli {

namespace {

constexpr const char* kUsage = R"(usage: aloft [--server HOST:PORT] [--timeout S] [--route KEY]
             [--token-file FILE] [--ca FILE [--cert FILE --key FILE] [--server-name NAME]] COMMAND ...

Server
  health [SERVICE]                          (exit status 0 only when SERVING)
Sessions
  session create [--vehicle NAME] [--bounds X0,Y0,Z0,X1,Y1,Z1] [--resolution M]
                 [--radius M] [--max-speed MPS] [--max-accel MPS2] [--max-jerk MPS3]
                 [--layers raw,points,occupancy,esdf]
  session get ID | session list | session delete ID
Maps
  upload --session ID [--replace] FILE      (FILE: .pcd, .ply or "x y z" text)
  map-info --session ID
  distance --session ID X,Y,Z ...          (ESDF distance minus radius, gradient)
  load-octomap --session ID FILE.bt
Planning
  plan --session ID --start X,Y,Z --goal X,Y,Z [--via X,Y,Z ...]
       [--planner min-snap|gradient|fmm|rrt] [--average-speed MPS] [--per-axis]
       [--max-speed MPS] [--max-accel MPS2] [--native]
       (gradient: A* (or the --via path) + gradient-based optimization;
        fmm: fast marching + cubes + Bezier, needs the esdf layer;
        rrt: safe-region RRT* spheres + Bezier on the point cloud)
  teach --session ID FILE                   (FILE: the taught path, "x y z" per line; polytope
                                             corridor of thesis ch. 7, needs the esdf layer)
  repeat --session ID --start X,Y,Z         (the trajectory through the taught corridor)
Scenarios and demo
  forest --out FILE.{ply,pcd} [--seed N] [--pillars N] [--bounds ...] [--lane "X,Y,Z;X,Y,Z;..."]
  mission [--seed N] [--keep-session]       (create, upload a forest, plan, verify)
  fly [--world short|corridor] [--seed N] [--planner gradient|rrt] [--goal X,Y,Z] [--max-flight-s S] [--verbose]
       (a closed-loop flight: the simulator and the bridge in this process, over loopback
        MAVLink, through an unknown forest; prints the mission summary)
  fly --teach FILE [--world short|corridor] [--seed N] [--columns N] [--max-flight-s S] [--verbose]
       (teach and repeat, thesis ch. 7: the path of FILE ("x y z" a line) taught from the
        pilot's camera views in a forest kept 1.5 m clear of it, the repeat trajectory planned;
        then N columns (default 2) stood on that trajectory, and the repeat flight closed loop)

Results are printed as JSON. --server defaults to 127.0.0.1:50051. Behind a proxy
of several replicas (docs/deploy.md), --route KEY is the routing key of every call
(x-aloft-route): the session's vehicle name, which `session create` routes by.
A server with bearer tokens (docs/security.md) takes the token from the first line of
--token-file FILE, or from the environment variable ALOFT_TOKEN. --ca FILE connects
over TLS, trusting that CA; --cert and --key add a client certificate (mutual TLS).
)";

// The bearer token: --token-file's first line, else $ALOFT_TOKEN, else none.
absl::StatusOr<std::string> ReadToken(const Args& args) {
  const std::string path = args.Get("token-file", "");
  if (path.empty()) {
    const char* env = std::getenv("ALOFT_TOKEN");
    return std::string(env == nullptr ? "" : env);
  }
  std::ifstream in(path);
  std::string token;
  if (!in || !std::getline(in, token) || token.empty()) {
    return absl::InvalidArgumentError("cannot read a token from the first line of --token-file '" + path + "'");
  }
  return token;
}

int Fail(const absl::Status& status) {
  std::cerr << "aloft: " << absl::StatusCodeToString(status.code()) << ": " << status.message() << "\n";
  return 1;
}

int SessionCommand(client::Client& client, const Args& args) {
  if (args.positional.size() < 2) return Fail(absl::InvalidArgumentError("session needs a subcommand"));
  const std::string& sub = args.positional[1];
  if (sub == "create") {
    absl::Status status;
    const v1::SessionParams params = SessionParamsFromArgs(args, &status);
    if (!status.ok()) return Fail(status);
    auto info = client.CreateSession(params);
    if (!info.ok()) return Fail(info.status());
    PrintJson(*info);
    return 0;
  }
  if (sub == "list") {
    auto list = client.ListSessions();
    if (!list.ok()) return Fail(list.status());
    v1::ListSessionsResponse resp;
    for (const auto& s : *list) *resp.add_sessions() = s;
    PrintJson(resp);
    return 0;
  }
  if (args.positional.size() < 3) return Fail(absl::InvalidArgumentError("session " + sub + " needs an ID"));
  const std::string& id = args.positional[2];
  if (sub == "get") {
    auto info = client.GetSession(id);
    if (!info.ok()) return Fail(info.status());
    PrintJson(*info);
    return 0;
  }
  if (sub == "delete") {
    if (absl::Status s = client.DeleteSession(id); !s.ok()) return Fail(s);
    std::cout << "{\"deleted\": \"" << id << "\"}\n";
    return 0;
  }
  return Fail(absl::InvalidArgumentError("unknown session subcommand '" + sub + "'"));
}

int PlanCommand(client::Client& client, const Args& args) {
  v1::PlanTrajectoryRequest req;
  req.set_session_id(args.Get("session"));
  const std::string planner = args.Get("planner", "min-snap");
  if (planner == "min-snap") {
    req.set_planner(v1::MIN_SNAP_WAYPOINTS);
  } else if (planner == "fmm" || planner == "rrt") {
    // The corridor planners share their time-allocation flags.
    auto average = args.GetDouble("average-speed", 0.0);
    if (!average.ok()) return Fail(average.status());
    auto set_corridor_flags = [&](auto* options) {
      options->set_average_speed_mps(*average);
      options->set_per_axis_limits(args.Has("per-axis"));
    };
    if (planner == "fmm") {
      req.set_planner(v1::FMM_BEZIER);
      set_corridor_flags(req.mutable_fmm_bezier());
    } else {
      req.set_planner(v1::POINT_CLOUD_RRT);
      set_corridor_flags(req.mutable_point_cloud_rrt());
    }
  } else if (planner == "gradient") {
    // --via points, when given, are the corners of the initial path.
    req.set_planner(v1::GRADIENT);
    req.mutable_gradient()->set_per_axis_limits(args.Has("per-axis"));
  } else {
    return Fail(
        absl::InvalidArgumentError("--planner must be min-snap, gradient, fmm or rrt, got '" + planner + "'"));
  }
  req.set_include_native(args.Has("native"));
  auto start = args.GetVec3("start");
  auto goal = args.GetVec3("goal");
  if (!start.ok()) return Fail(start.status());
  if (!goal.ok()) return Fail(goal.status());
  req.mutable_start()->mutable_position_m()->set_x(start->x());
  req.mutable_start()->mutable_position_m()->set_y(start->y());
  req.mutable_start()->mutable_position_m()->set_z(start->z());
  req.mutable_goal()->mutable_position_m()->set_x(goal->x());
  req.mutable_goal()->mutable_position_m()->set_y(goal->y());
  req.mutable_goal()->mutable_position_m()->set_z(goal->z());
  if (args.Has("via")) {
    for (const auto& text : args.flags.at("via")) {
      auto v = ParseVec3(text);
      if (!v.ok()) return Fail(v.status());
      auto* w = req.add_waypoints_m();
      w->set_x(v->x());
      w->set_y(v->y());
      w->set_z(v->z());
    }
  }
  if (args.Has("max-speed") || args.Has("max-accel")) {
    auto v = args.GetDouble("max-speed", 2.0);
    auto a = args.GetDouble("max-accel", 2.0);
    if (!v.ok()) return Fail(v.status());
    if (!a.ok()) return Fail(a.status());
    req.mutable_limits()->set_max_speed_mps(*v);
    req.mutable_limits()->set_max_acceleration_mps2(*a);
  }
  auto resp = client.PlanTrajectory(req);
  if (!resp.ok()) return Fail(resp.status());
  PrintJson(*resp);
  return resp->envelope().outcome() == v1::SUCCESS ? 0 : 3;
}

int TeachCommand(client::Client& client, const Args& args) {
  if (args.positional.size() < 2) return Fail(absl::InvalidArgumentError("teach needs a FILE of poses"));
  auto poses = ReadPathFile(args.positional[1]);
  if (!poses.ok()) return Fail(poses.status());
  auto resp = client.Teach(args.Get("session"), *poses);
  if (!resp.ok()) return Fail(resp.status());
  PrintJson(*resp);
  return 0;
}

}  // namespace

absl::StatusOr<std::vector<Vec3>> ReadPathFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError("cannot read " + path);
  std::stringstream text;
  text << in.rdbuf();
  auto points = client::ParseXyzText(text.str());
  if (!points.ok()) return points.status();
  std::vector<Vec3> poses;
  for (const Point3f& p : *points) poses.push_back(p.cast<double>());
  return poses;
}

namespace {

int RepeatCommand(client::Client& client, const Args& args) {
  auto start = args.GetVec3("start");
  if (!start.ok()) return Fail(start.status());
  v1::PlanRepeatRequest req;
  req.set_session_id(args.Get("session"));
  req.mutable_start()->mutable_position_m()->set_x(start->x());
  req.mutable_start()->mutable_position_m()->set_y(start->y());
  req.mutable_start()->mutable_position_m()->set_z(start->z());
  auto resp = client.PlanRepeat(req);
  if (!resp.ok()) return Fail(resp.status());
  PrintJson(*resp);
  return resp->envelope().outcome() == v1::SUCCESS ? 0 : 3;
}

int ForestCommand(const Args& args) {
  ForestOptions options;
  auto seed = args.GetInt("seed", 1);
  auto pillars = args.GetInt("pillars", options.pillar_count);
  if (!seed.ok()) return Fail(seed.status());
  if (!pillars.ok()) return Fail(pillars.status());
  options.pillar_count = static_cast<int>(*pillars);
  if (args.Has("bounds")) {
    auto b = ParseNumbers(args.Get("bounds"), 6);
    if (!b.ok()) return Fail(b.status());
    options.bounds = {Vec3((*b)[0], (*b)[1], (*b)[2]), Vec3((*b)[3], (*b)[4], (*b)[5])};
  }
  if (args.Has("lane")) {
    for (const auto& part : absl::StrSplit(args.Get("lane"), ';')) {
      auto v = ParseVec3(std::string(part));
      if (!v.ok()) return Fail(v.status());
      options.keep_clear_path_m.push_back(*v);
    }
  }
  if (!args.Has("out")) return Fail(absl::InvalidArgumentError("forest needs --out FILE.ply or FILE.pcd"));
  Rng rng(static_cast<std::uint64_t>(*seed));
  const Forest forest = GenerateForest(options, rng);
  if (absl::Status s = client::WritePointCloudFile(args.Get("out"), forest.cloud); !s.ok()) return Fail(s);
  std::cout << absl::StrFormat("{\"file\": \"%s\", \"pillars\": %d, \"points\": %d}\n", args.Get("out"),
                               forest.pillars.size(), forest.cloud.size());
  return 0;
}

}  // namespace

void PrintJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.add_whitespace = true;
  options.preserve_proto_field_names = true;
  std::string json;
  (void)google::protobuf::util::MessageToJsonString(message, &json, options);
  std::cout << json;
}

v1::SessionParams SessionParamsFromArgs(const Args& args, absl::Status* status) {
  v1::SessionParams p;
  p.set_vehicle(args.Get("vehicle", "cli"));
  std::vector<double> b = {0, 0, 0, 50, 50, 5};
  if (args.Has("bounds")) {
    auto parsed = ParseNumbers(args.Get("bounds"), 6);
    if (!parsed.ok()) {
      *status = parsed.status();
      return p;
    }
    b = *parsed;
  }
  p.mutable_bounds()->mutable_min_m()->set_x(b[0]);
  p.mutable_bounds()->mutable_min_m()->set_y(b[1]);
  p.mutable_bounds()->mutable_min_m()->set_z(b[2]);
  p.mutable_bounds()->mutable_max_m()->set_x(b[3]);
  p.mutable_bounds()->mutable_max_m()->set_y(b[4]);
  p.mutable_bounds()->mutable_max_m()->set_z(b[5]);
  for (const auto& [flag, fallback, setter] :
       std::vector<std::tuple<const char*, double, void (*)(v1::SessionParams&, double)>>{
           {"resolution", 0.2, [](v1::SessionParams& q, double v) { q.set_resolution_m(v); }},
           {"radius", 0.3, [](v1::SessionParams& q, double v) { q.set_robot_radius_m(v); }},
           {"max-speed", 2.0, [](v1::SessionParams& q, double v) { q.mutable_limits()->set_max_speed_mps(v); }},
           {"max-accel", 2.0, [](v1::SessionParams& q, double v) { q.mutable_limits()->set_max_acceleration_mps2(v); }},
           {"max-jerk", 0.0, [](v1::SessionParams& q, double v) { q.mutable_limits()->set_max_jerk_mps3(v); }},
       }) {
    auto v = args.GetDouble(flag, fallback);
    if (!v.ok()) {
      *status = v.status();
      return p;
    }
    setter(p, *v);
  }
  if (args.Has("layers")) {
    absl::StatusOr<std::vector<v1::MapLayer>> layers = client::ParseLayers(args.Get("layers"));
    if (!layers.ok()) {
      *status = absl::InvalidArgumentError("--layers: " + std::string(layers.status().message()));
      return p;
    }
    for (const v1::MapLayer layer : *layers) p.add_layers(layer);
  }
  *status = absl::OkStatus();
  return p;
}

int Main(int argc, char** argv) {
  std::vector<std::string> tokens(argv + 1, argv + argc);
  if (tokens.empty() || tokens[0] == "--help" || tokens[0] == "-h" || tokens[0] == "help") {
    std::cout << kUsage;
    return tokens.empty() ? 2 : 0;
  }
  auto args = ParseArgs(tokens, {"replace", "native", "keep-session", "per-axis", "verbose"});
  if (!args.ok()) return Fail(args.status());
  if (args->positional.empty()) {
    std::cerr << kUsage;
    return 2;
  }
  auto timeout = args->GetDouble("timeout", 30.0);
  if (!timeout.ok() || *timeout <= 0) return Fail(absl::InvalidArgumentError("--timeout must be > 0 seconds"));
  client::ClientOptions options;
  options.timeout = std::chrono::duration<double>(*timeout);
  options.route_key = args->Get("route", "");
  absl::StatusOr<std::string> token = ReadToken(*args);
  if (!token.ok()) return Fail(token.status());
  options.token = *std::move(token);
  options.tls.ca_file = args->Get("ca", "");
  options.tls.cert_file = args->Get("cert", "");
  options.tls.key_file = args->Get("key", "");
  options.tls.server_name = args->Get("server-name", "");
  absl::StatusOr<client::Client> connected =
      client::Client::ConnectSecure(args->Get("server", "127.0.0.1:50051"), options);
  if (!connected.ok()) return Fail(connected.status());
  client::Client& client = *connected;

  const std::string& command = args->positional[0];
  if (command == "session") return SessionCommand(client, *args);
  if (command == "health") {
    const std::string service = args->positional.size() > 1 ? args->positional[1] : "";
    auto status = client.CheckHealth(service);
    if (!status.ok()) return Fail(status.status());
    std::cout << "{\"service\": \"" << service << "\", \"status\": \"" << *status << "\"}\n";
    return *status == "SERVING" ? 0 : 1;
  }
  if (command == "upload") {
    if (args->positional.size() < 2) return Fail(absl::InvalidArgumentError("upload needs a FILE"));
    client::UploadOptions upload;
    upload.replace = args->Has("replace");
    auto resp = client.UploadFile(args->Get("session"), args->positional[1], upload);
    if (!resp.ok()) return Fail(resp.status());
    PrintJson(*resp);
    return 0;
  }
  if (command == "map-info") {
    auto resp = client.GetMapInfo(args->Get("session"));
    if (!resp.ok()) return Fail(resp.status());
    PrintJson(*resp);
    return 0;
  }
  if (command == "distance") {
    std::vector<Vec3> points;
    for (std::size_t i = 1; i < args->positional.size(); ++i) {
      auto v = ParseVec3(args->positional[i]);
      if (!v.ok()) return Fail(v.status());
      points.push_back(*v);
    }
    if (points.empty()) return Fail(absl::InvalidArgumentError("distance needs at least one X,Y,Z"));
    auto resp = client.QueryDistance(args->Get("session"), points);
    if (!resp.ok()) return Fail(resp.status());
    PrintJson(*resp);
    return 0;
  }
  if (command == "load-octomap") {
    if (args->positional.size() < 2) return Fail(absl::InvalidArgumentError("load-octomap needs a FILE.bt"));
    auto resp = client.LoadOccupancyFile(args->Get("session"), args->positional[1]);
    if (!resp.ok()) return Fail(resp.status());
    PrintJson(*resp);
    return 0;
  }
  if (command == "plan") return PlanCommand(client, *args);
  if (command == "teach") return TeachCommand(client, *args);
  if (command == "repeat") return RepeatCommand(client, *args);
  if (command == "forest") return ForestCommand(*args);
  if (command == "mission") return RunMission(client, *args);
  if (command == "fly") return RunFly(*args, &Fail);
  std::cerr << "aloft: unknown command '" << command << "'\n\n" << kUsage;
  return 2;
}

}  // namespace aloft::cli

int main(int argc, char** argv) { return aloft::cli::Main(argc, argv); }
