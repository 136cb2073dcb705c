#include "clients/cpp/client.h"

#include <algorithm>
#include <fstream>
#include <map>
#include <sstream>

#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"

#include "grpc/health/v1/health.grpc.pb.h"
#include "server/convert/convert.h"

namespace aloft::client {

absl::Status FromGrpc(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()), status.error_message());
}

std::vector<v1::PointCloudChunk> UploadChunks(const std::string& session_id, const std::vector<Point3f>& points,
                                              const UploadOptions& options, std::size_t chunk_bytes) {
  const std::size_t per_chunk = std::max<std::size_t>(1, chunk_bytes / 12);
  std::vector<v1::PointCloudChunk> chunks;
  std::size_t sent = 0;
  // The header goes with the first chunk; an empty cloud still sends it.
  while (chunks.empty() || sent < points.size()) {
    v1::PointCloudChunk& chunk = chunks.emplace_back();
    if (chunks.size() == 1) {
      auto* h = chunk.mutable_header();
      h->set_session_id(session_id);
      h->set_frame_id("world");
      h->set_sequence(options.sequence);
      h->set_expected_points(points.size());
      h->set_replace(options.replace);
      h->mutable_sensor_origin_m()->set_x(options.sensor_origin_m.x());
      h->mutable_sensor_origin_m()->set_y(options.sensor_origin_m.y());
      h->mutable_sensor_origin_m()->set_z(options.sensor_origin_m.z());
    }
    const std::size_t n = std::min(per_chunk, points.size() - sent);
    chunk.set_xyz_f32(PackXyzF32(points.data() + sent, n));
    sent += n;
  }
  return chunks;
}

absl::StatusOr<std::vector<v1::MapLayer>> ParseLayers(const std::string& names) {
  const std::map<std::string, v1::MapLayer> kLayers = {{"raw", v1::MAP_LAYER_RAW_POINTS},
                                                       {"points", v1::MAP_LAYER_POINT_CLOUD},
                                                       {"occupancy", v1::MAP_LAYER_OCCUPANCY},
                                                       {"esdf", v1::MAP_LAYER_ESDF}};
  std::vector<v1::MapLayer> layers;
  for (const absl::string_view part : absl::StrSplit(names, ',', absl::SkipEmpty())) {
    const std::string name(part);
    const auto it = kLayers.find(name);
    if (it == kLayers.end()) {
      return absl::InvalidArgumentError("unknown map layer '" + name + "'; use raw, points, occupancy, esdf");
    }
    layers.push_back(it->second);
  }
  return layers;
}

Client::Client(std::shared_ptr<grpc::Channel> channel, ClientOptions options)
    : channel_(std::move(channel)), stub_(v1::Planner::NewStub(channel_)), options_(options) {}

namespace {

grpc::ChannelArguments ChannelArgs() {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(256 << 20);
  return args;
}

absl::StatusOr<std::string> ReadPem(const char* what, const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  if (in) text << in.rdbuf();
  if (!in || text.str().empty()) {
    return absl::InvalidArgumentError(absl::StrFormat("cannot read the %s '%s'", what, path));
  }
  return text.str();
}

}  // namespace

absl::StatusOr<Client> Client::ConnectSecure(const std::string& address, ClientOptions options) {
  const TlsOptions& tls = options.tls;
  if (tls.ca_file.empty()) {
    if (!tls.cert_file.empty() || !tls.key_file.empty()) {
      return absl::InvalidArgumentError("a client certificate needs TLS: give the server's CA file too");
    }
    return Connect(address, std::move(options));
  }
  if (tls.cert_file.empty() != tls.key_file.empty()) {
    return absl::InvalidArgumentError("the client certificate and its key go together: give both or neither");
  }
  grpc::SslCredentialsOptions ssl;
  absl::StatusOr<std::string> ca = ReadPem("CA file", tls.ca_file);
  if (!ca.ok()) return ca.status();
  ssl.pem_root_certs = *std::move(ca);
  if (!tls.cert_file.empty()) {
    absl::StatusOr<std::string> cert = ReadPem("client certificate", tls.cert_file);
    if (!cert.ok()) return cert.status();
    absl::StatusOr<std::string> key = ReadPem("client key", tls.key_file);
    if (!key.ok()) return key.status();
    ssl.pem_cert_chain = *std::move(cert);
    ssl.pem_private_key = *std::move(key);
  }
  grpc::ChannelArguments args = ChannelArgs();
  if (!tls.server_name.empty()) args.SetSslTargetNameOverride(tls.server_name);
  return Client(grpc::CreateCustomChannel(address, grpc::SslCredentials(ssl), args), std::move(options));
}

Client Client::Connect(const std::string& address, ClientOptions options) {
  return Client(grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), ChannelArgs()),
                std::move(options));
}

void Client::Prepare(grpc::ClientContext* ctx, const std::string& session_id) const {
  ctx->set_deadline(std::chrono::system_clock::now() +
                    std::chrono::duration_cast<std::chrono::system_clock::duration>(options_.timeout));
  Authorize(ctx, session_id);
}

void Client::Authorize(grpc::ClientContext* ctx, const std::string& session_id) const {
  if (!options_.token.empty()) ctx->AddMetadata("authorization", "Bearer " + options_.token);
  if (const std::string key = RouteKey(session_id); !key.empty()) ctx->AddMetadata(kRouteHeader, key);
}

std::string Client::RouteKey(const std::string& session_id) const {
  if (!options_.route_key.empty()) return options_.route_key;
  std::lock_guard<std::mutex> lock(routes_->mu);
  const auto it = routes_->keys.find(session_id);
  return it == routes_->keys.end() ? "" : it->second;
}

void Client::SetRoute(const std::string& session_id, const std::string& key) {
  std::lock_guard<std::mutex> lock(routes_->mu);
  routes_->keys[session_id] = key;
}

absl::StatusOr<v1::SessionInfo> Client::CreateSession(const v1::SessionParams& params) {
  grpc::ClientContext ctx;
  Prepare(&ctx);
  // The session's routing key exists before the session does: its vehicle.
  const std::string key = options_.route_key.empty() ? params.vehicle() : options_.route_key;
  if (options_.route_key.empty() && !key.empty()) ctx.AddMetadata(kRouteHeader, key);
  v1::CreateSessionRequest req;
  *req.mutable_params() = params;
  v1::CreateSessionResponse resp;
  if (absl::Status s = FromGrpc(stub_->CreateSession(&ctx, req, &resp)); !s.ok()) return s;
  if (!key.empty()) SetRoute(resp.session().session_id(), key);
  return resp.session();
}

absl::StatusOr<v1::SessionInfo> Client::GetSession(const std::string& session_id) {
  grpc::ClientContext ctx;
  Prepare(&ctx, session_id);
  v1::GetSessionRequest req;
  req.set_session_id(session_id);
  v1::GetSessionResponse resp;
  if (absl::Status s = FromGrpc(stub_->GetSession(&ctx, req, &resp)); !s.ok()) return s;
  return resp.session();
}

absl::StatusOr<std::vector<v1::SessionInfo>> Client::ListSessions() {
  grpc::ClientContext ctx;
  Prepare(&ctx);
  v1::ListSessionsResponse resp;
  if (absl::Status s = FromGrpc(stub_->ListSessions(&ctx, {}, &resp)); !s.ok()) return s;
  return std::vector<v1::SessionInfo>(resp.sessions().begin(), resp.sessions().end());
}

absl::Status Client::DeleteSession(const std::string& session_id) {
  grpc::ClientContext ctx;
  Prepare(&ctx, session_id);
  v1::DeleteSessionRequest req;
  req.set_session_id(session_id);
  v1::DeleteSessionResponse resp;
  return FromGrpc(stub_->DeleteSession(&ctx, req, &resp));
}

absl::StatusOr<v1::UploadPointCloudResponse> Client::UploadPoints(
    const std::string& session_id, const std::vector<Point3f>& points, const UploadOptions& options) {
  grpc::ClientContext ctx;
  Prepare(&ctx, session_id);
  v1::UploadPointCloudResponse resp;
  auto writer = stub_->UploadPointCloud(&ctx, &resp);
  for (const v1::PointCloudChunk& chunk : UploadChunks(session_id, points, options, options_.upload_chunk_bytes)) {
    if (!writer->Write(chunk)) break;  // the server ended the call; Finish says why
  }
  writer->WritesDone();
  if (absl::Status s = FromGrpc(writer->Finish()); !s.ok()) return s;
  return resp;
}

absl::StatusOr<v1::UploadPointCloudResponse> Client::UploadFile(const std::string& session_id,
                                                                const std::string& path,
                                                                const UploadOptions& options) {
  auto points = ReadPointCloudFile(path);
  if (!points.ok()) return points.status();
  return UploadPoints(session_id, *points, options);
}

absl::StatusOr<std::string> Client::CheckHealth(const std::string& service) {
  grpc::ClientContext ctx;
  Prepare(&ctx);
  grpc::health::v1::HealthCheckRequest req;
  req.set_service(service);
  grpc::health::v1::HealthCheckResponse resp;
  if (absl::Status s = FromGrpc(grpc::health::v1::Health::NewStub(channel_)->Check(&ctx, req, &resp)); !s.ok()) {
    return s;
  }
  return grpc::health::v1::HealthCheckResponse::ServingStatus_Name(resp.status());
}

absl::StatusOr<v1::GetMapInfoResponse> Client::GetMapInfo(const std::string& session_id) {
  grpc::ClientContext ctx;
  Prepare(&ctx, session_id);
  v1::GetMapInfoRequest req;
  req.set_session_id(session_id);
  v1::GetMapInfoResponse resp;
  if (absl::Status s = FromGrpc(stub_->GetMapInfo(&ctx, req, &resp)); !s.ok()) return s;
  return resp;
}

absl::StatusOr<v1::QueryDistanceResponse> Client::QueryDistance(const std::string& session_id,
                                                                const std::vector<Vec3>& points_m) {
  grpc::ClientContext ctx;
  Prepare(&ctx, session_id);
  v1::QueryDistanceRequest req;
  req.set_session_id(session_id);
  for (const Vec3& p : points_m) {
    v1::Vec3* out = req.add_points_m();
    out->set_x(p.x());
    out->set_y(p.y());
    out->set_z(p.z());
  }
  v1::QueryDistanceResponse resp;
  if (absl::Status s = FromGrpc(stub_->QueryDistance(&ctx, req, &resp)); !s.ok()) return s;
  return resp;
}

absl::StatusOr<v1::LoadOccupancyResponse> Client::LoadOccupancyFile(const std::string& session_id,
                                                                    const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError("cannot open " + path);
  std::ostringstream bytes;
  bytes << in.rdbuf();
  grpc::ClientContext ctx;
  Prepare(&ctx, session_id);
  v1::LoadOccupancyRequest req;
  req.set_session_id(session_id);
  req.set_octomap_bt(bytes.str());
  v1::LoadOccupancyResponse resp;
  if (absl::Status s = FromGrpc(stub_->LoadOccupancy(&ctx, req, &resp)); !s.ok()) return s;
  return resp;
}

absl::StatusOr<v1::PlanTrajectoryResponse> Client::PlanTrajectory(
    const v1::PlanTrajectoryRequest& request) {
  grpc::ClientContext ctx;
  Prepare(&ctx, request.session_id());
  v1::PlanTrajectoryResponse resp;
  if (absl::Status s = FromGrpc(stub_->PlanTrajectory(&ctx, request, &resp)); !s.ok()) return s;
  return resp;
}

absl::StatusOr<v1::OptimizeTimeResponse> Client::OptimizeTime(const v1::OptimizeTimeRequest& request) {
  grpc::ClientContext ctx;
  Prepare(&ctx, request.session_id());
  v1::OptimizeTimeResponse resp;
  if (absl::Status s = FromGrpc(stub_->OptimizeTime(&ctx, request, &resp)); !s.ok()) return s;
  return resp;
}

absl::StatusOr<v1::TeachResponse> Client::Teach(const std::string& session_id, const std::vector<Vec3>& poses_m,
                                                int chunk_poses) {
  if (chunk_poses < 1) return absl::InvalidArgumentError("chunk_poses must be >= 1");
  grpc::ClientContext ctx;
  Prepare(&ctx, session_id);
  v1::TeachResponse resp;
  auto writer = stub_->Teach(&ctx, &resp);
  for (std::size_t i = 0; i < poses_m.size() || i == 0; i += static_cast<std::size_t>(chunk_poses)) {
    v1::TeachChunk chunk;
    if (i == 0) chunk.set_session_id(session_id);
    for (std::size_t k = i; k < std::min(poses_m.size(), i + static_cast<std::size_t>(chunk_poses)); ++k) {
      convert::ToProto(poses_m[k], chunk.add_poses()->mutable_position_m());
    }
    if (!writer->Write(chunk)) break;  // the server ended the stream: Finish says why
  }
  writer->WritesDone();
  if (absl::Status s = FromGrpc(writer->Finish()); !s.ok()) return s;
  return resp;
}

absl::StatusOr<v1::PlanRepeatResponse> Client::PlanRepeat(const v1::PlanRepeatRequest& request) {
  grpc::ClientContext ctx;
  Prepare(&ctx, request.session_id());
  v1::PlanRepeatResponse resp;
  if (absl::Status s = FromGrpc(stub_->PlanRepeat(&ctx, request, &resp)); !s.ok()) return s;
  return resp;
}

absl::StatusOr<Session> Session::Create(Client& client, const v1::SessionParams& params) {
  auto info = client.CreateSession(params);
  if (!info.ok()) return info.status();
  return Session(&client, *std::move(info));
}

absl::StatusOr<PiecewisePolynomial> ToTrajectory(const v1::Trajectory& trajectory) {
  return convert::FromProto(trajectory);
}

}  // namespace aloft::client
