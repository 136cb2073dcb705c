// C++ client of aloft.v1.Planner: a connection, session handles, point
// uploads (chunked), planning, and evaluation of returned trajectories.
#pragma once

#include <chrono>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "absl/status/statusor.h"
#include "aloft/v1/planner.grpc.pb.h"
#include "clients/cpp/cloud_io.h"
#include "planners/trajectory/polynomial.h"

namespace aloft::client {

// The metadata header that carries a call's routing key: a proxy in front
// of several aloftd replicas hashes it (consistently) to pick the replica,
// so that every call of a session reaches the replica that holds it.
inline constexpr char kRouteHeader[] = "x-aloft-route";

// The channel's security: TLS when ca_file is set (the CA that signed the
// server's certificate), with a client certificate for mutual TLS.
struct TlsOptions {
  std::string ca_file;
  std::string cert_file;  // with key_file: the client's certificate (mutual TLS)
  std::string key_file;
  // The name the server's certificate must carry, when it is not the
  // address's host (an IP address, a proxy).
  std::string server_name;
};

struct ClientOptions {
  // The bearer token sent with every call ("authorization: Bearer ..."),
  // for a server with auth.tokens_file. Empty: none.
  std::string token;
  TlsOptions tls;
  // Deadline of each call.
  std::chrono::duration<double> timeout{30.0};
  // The routing key of every call (kRouteHeader). Empty: each session's
  // vehicle name, from its CreateSession on (calls without a session, or
  // on a session this client did not create, carry none).
  std::string route_key;
  // Bytes of point data per stream message (12 bytes a point).
  std::size_t upload_chunk_bytes = 1 << 20;
};

struct UploadOptions {
  bool replace = false;
  std::uint64_t sequence = 0;
  Eigen::Vector3d sensor_origin_m = Eigen::Vector3d::Zero();
};

// gRPC status as absl::Status (same codes), keeping the server's message.
absl::Status FromGrpc(const grpc::Status& status);

// The UploadPointCloud stream for `points`: the header (session, world
// frame, the options, the point count) in the first message, then
// chunk_bytes of packed points a message; one message for an empty cloud.
std::vector<v1::PointCloudChunk> UploadChunks(const std::string& session_id, const std::vector<Point3f>& points,
                                              const UploadOptions& options, std::size_t chunk_bytes);

// Map layers by name, comma-separated: raw, points, occupancy, esdf.
// INVALID_ARGUMENT naming an unknown one.
absl::StatusOr<std::vector<v1::MapLayer>> ParseLayers(const std::string& names);

class Client {
 public:
  Client(std::shared_ptr<grpc::Channel> channel, ClientOptions options = {});
  // A channel to host:port: TLS when options.tls.ca_file is set, else
  // plaintext. INVALID_ARGUMENT when a PEM file cannot be read.
  static absl::StatusOr<Client> ConnectSecure(const std::string& address, ClientOptions options = {});
  // A plaintext channel to host:port.
  static Client Connect(const std::string& address, ClientOptions options = {});

  absl::StatusOr<v1::SessionInfo> CreateSession(const v1::SessionParams& params);
  absl::StatusOr<v1::SessionInfo> GetSession(const std::string& session_id);
  absl::StatusOr<std::vector<v1::SessionInfo>> ListSessions();
  absl::Status DeleteSession(const std::string& session_id);

  absl::StatusOr<v1::UploadPointCloudResponse> UploadPoints(const std::string& session_id,
                                                            const std::vector<Point3f>& points,
                                                            const UploadOptions& options = {});
  absl::StatusOr<v1::UploadPointCloudResponse> UploadFile(const std::string& session_id,
                                                          const std::string& path,
                                                          const UploadOptions& options = {});
  absl::StatusOr<v1::GetMapInfoResponse> GetMapInfo(const std::string& session_id);
  // ESDF distance (minus the robot radius) and gradient at each point.
  absl::StatusOr<v1::QueryDistanceResponse> QueryDistance(const std::string& session_id,
                                                          const std::vector<Vec3>& points_m);
  // Replaces the session's occupancy with the OctoMap .bt at path.
  absl::StatusOr<v1::LoadOccupancyResponse> LoadOccupancyFile(const std::string& session_id,
                                                              const std::string& path);
  absl::StatusOr<v1::PlanTrajectoryResponse> PlanTrajectory(const v1::PlanTrajectoryRequest& request);
  absl::StatusOr<v1::OptimizeTimeResponse> OptimizeTime(const v1::OptimizeTimeRequest& request);
  // Teaches the session a path (thesis §7.3.4), chunk_poses poses a Teach
  // message; the answer holds the corridor.
  absl::StatusOr<v1::TeachResponse> Teach(const std::string& session_id, const std::vector<Vec3>& poses_m,
                                          int chunk_poses = 200);
  absl::StatusOr<v1::PlanRepeatResponse> PlanRepeat(const v1::PlanRepeatRequest& request);

  // The standard gRPC health check of `service` ("": the server as a
  // whole): the status's name, "SERVING" when aloftd takes requests.
  absl::StatusOr<std::string> CheckHealth(const std::string& service = "");

  v1::Planner::Stub& stub() { return *stub_; }
  // What every call of this client sets on its context: the deadline
  // (options.timeout from now) and Authorize's metadata. For calls made on
  // stub() directly.
  void Prepare(grpc::ClientContext* ctx, const std::string& session_id = "") const;
  // The metadata alone, for a call without a deadline (a stream that lives
  // as long as a flight): the bearer token and the routing key of
  // `session_id`.
  void Authorize(grpc::ClientContext* ctx, const std::string& session_id = "") const;
  // The routing key calls on `session_id` carry ("" for none).
  std::string RouteKey(const std::string& session_id) const;
  // Routes calls on `session_id` by `key` (a session created elsewhere).
  void SetRoute(const std::string& session_id, const std::string& key);

 private:
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Planner::Stub> stub_;
  ClientOptions options_;
  struct Routes {  // session id -> routing key, shared by the client's threads
    std::mutex mu;
    std::map<std::string, std::string> keys;
  };
  std::unique_ptr<Routes> routes_ = std::make_unique<Routes>();  // held by pointer: the client stays movable
};

// A session on a server, deleted by the caller when done (Delete()).
class Session {
 public:
  static absl::StatusOr<Session> Create(Client& client, const v1::SessionParams& params);
  const std::string& id() const { return info_.session_id(); }
  const v1::SessionInfo& info() const { return info_; }

  absl::StatusOr<v1::UploadPointCloudResponse> Upload(const std::vector<Point3f>& points,
                                                      const UploadOptions& options = {}) {
    return client_->UploadPoints(id(), points, options);
  }
  absl::StatusOr<v1::UploadPointCloudResponse> UploadFile(const std::string& path) {
    return client_->UploadFile(id(), path);
  }
  // Fills in the session id.
  absl::StatusOr<v1::PlanTrajectoryResponse> Plan(v1::PlanTrajectoryRequest request) {
    request.set_session_id(id());
    return client_->PlanTrajectory(request);
  }
  // Fills in the session id.
  absl::StatusOr<v1::OptimizeTimeResponse> OptimizeTime(v1::OptimizeTimeRequest request) {
    request.set_session_id(id());
    return client_->OptimizeTime(request);
  }
  absl::Status Delete() { return client_->DeleteSession(id()); }

 private:
  Session(Client* client, v1::SessionInfo info) : client_(client), info_(std::move(info)) {}
  Client* client_;
  v1::SessionInfo info_;
};

// The universal form of a returned trajectory, ready to evaluate
// (PiecewisePolynomial::Evaluate(t, order)).
absl::StatusOr<PiecewisePolynomial> ToTrajectory(const v1::Trajectory& trajectory);

}  // namespace aloft::client
