// Every request message through an in-process aloftd: the first byte picks
// the RPC, the rest is the request's bytes. When they decode as the
// request, its session id is pointed at a live session (so that the input
// reaches validation, conversion and the planners rather than NOT_FOUND)
// and it is sent re-encoded; otherwise the raw bytes are sent as they are,
// exercising the server's own decoding. Each call carries a short
// deadline, which bounds what a planner may spend. A crash, a sanitizer
// report, a call not answered, and an answer INTERNAL or UNKNOWN (an input
// that got past validation and failed inside the server) are findings;
// every other status is an answer.
//
// A fuzzer's process holds one server for all inputs: the one place in
// aloft with state beyond a call (the harness, not the server).
#include <grpcpp/generic/generic_stub.h>
#include <spdlog/sinks/null_sink.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>

#include "aloft/v1/planner.grpc.pb.h"
#include "server/server.h"

namespace {

using namespace aloft;

struct Harness {
  std::unique_ptr<server::AloftServer> server;
  std::shared_ptr<grpc::Channel> channel;
  std::unique_ptr<grpc::GenericStub> generic;
  std::unique_ptr<v1::Planner::Stub> stub;
  std::string session_id;
};

Harness* Start() {
  auto* h = new Harness;
  auto config = server::ParseConfig("", {"listen_address=127.0.0.1:0", "worker_threads=2", "log_level=off",
                                         "sessions.max_points=200000", "sessions.max_esdf_voxels=200000"});
  if (!config.ok()) std::abort();
  auto s = server::AloftServer::Start(*config, std::make_shared<spdlog::logger>(
                                                   "fuzz", std::make_shared<spdlog::sinks::null_sink_mt>()));
  if (!s.ok()) std::abort();
  h->server = *std::move(s);
  h->channel = h->server->InProcessChannel();
  h->generic = std::make_unique<grpc::GenericStub>(h->channel);
  h->stub = v1::Planner::NewStub(h->channel);
  // A small session with every layer and a few points.
  v1::CreateSessionRequest create;
  v1::SessionParams* p = create.mutable_params();
  p->mutable_bounds()->mutable_max_m()->set_x(10);
  p->mutable_bounds()->mutable_max_m()->set_y(10);
  p->mutable_bounds()->mutable_max_m()->set_z(3);
  p->set_resolution_m(0.2);
  p->set_robot_radius_m(0.2);
  p->mutable_limits()->set_max_speed_mps(2);
  p->mutable_limits()->set_max_acceleration_mps2(2);
  for (auto layer : {v1::MAP_LAYER_RAW_POINTS, v1::MAP_LAYER_POINT_CLOUD, v1::MAP_LAYER_OCCUPANCY, v1::MAP_LAYER_ESDF}) {
    p->add_layers(layer);
  }
  grpc::ClientContext ctx;
  v1::CreateSessionResponse created;
  if (!h->stub->CreateSession(&ctx, create, &created).ok()) std::abort();
  h->session_id = created.session().session_id();
  v1::PointCloudChunk chunk;
  chunk.mutable_header()->set_session_id(h->session_id);
  std::string xyz;
  for (int i = 0; i < 50; ++i) {
    const float point[3] = {5.0f, 2.0f + 0.1f * static_cast<float>(i), 1.0f};
    xyz.append(reinterpret_cast<const char*>(point), sizeof point);
  }
  chunk.set_xyz_f32(xyz);
  grpc::ClientContext up_ctx;
  v1::UploadPointCloudResponse up;
  auto writer = h->stub->UploadPointCloud(&up_ctx, &up);
  writer->Write(chunk);
  writer->WritesDone();
  if (!writer->Finish().ok()) std::abort();
  return h;
}

enum class Shape { kUnary, kClientStream, kBidi };
struct Method {
  const char* path;
  Shape shape;
  google::protobuf::Message* (*make)();
};

template <typename M>
google::protobuf::Message* Make() {
  return new M;
}

const Method kMethods[] = {
    {"/aloft.v1.Planner/CreateSession", Shape::kUnary, Make<v1::CreateSessionRequest>},
    {"/aloft.v1.Planner/GetSession", Shape::kUnary, Make<v1::GetSessionRequest>},
    {"/aloft.v1.Planner/ListSessions", Shape::kUnary, Make<v1::ListSessionsRequest>},
    {"/aloft.v1.Planner/DeleteSession", Shape::kUnary, Make<v1::DeleteSessionRequest>},
    {"/aloft.v1.Planner/UploadPointCloud", Shape::kClientStream, Make<v1::PointCloudChunk>},
    {"/aloft.v1.Planner/LoadOccupancy", Shape::kUnary, Make<v1::LoadOccupancyRequest>},
    {"/aloft.v1.Planner/QueryDistance", Shape::kUnary, Make<v1::QueryDistanceRequest>},
    {"/aloft.v1.Planner/GetMapInfo", Shape::kUnary, Make<v1::GetMapInfoRequest>},
    {"/aloft.v1.Planner/FindCorridor", Shape::kUnary, Make<v1::FindCorridorRequest>},
    {"/aloft.v1.Planner/PlanTrajectory", Shape::kUnary, Make<v1::PlanTrajectoryRequest>},
    {"/aloft.v1.Planner/OptimizeTime", Shape::kUnary, Make<v1::OptimizeTimeRequest>},
    {"/aloft.v1.Planner/Teach", Shape::kClientStream, Make<v1::TeachChunk>},
    {"/aloft.v1.Planner/PlanRepeat", Shape::kUnary, Make<v1::PlanRepeatRequest>},
    {"/aloft.v1.Planner/Replan", Shape::kUnary, Make<v1::ReplanRequest>},
    {"/aloft.v1.Planner/Navigate", Shape::kBidi, Make<v1::NavigateRequest>},
};
constexpr std::size_t kMethodCount = sizeof kMethods / sizeof kMethods[0];

// Points the request at the live session (DeleteSession excepted: it
// would end the fuzzing session) when it decodes.
std::string Retarget(const Method& m, const std::string& bytes, const std::string& session_id) {
  std::unique_ptr<google::protobuf::Message> msg(m.make());
  if (!msg->ParseFromString(bytes)) return bytes;
  if (std::string(m.path).find("DeleteSession") != std::string::npos) return msg->SerializeAsString();
  const auto* field = msg->GetDescriptor()->FindFieldByName("session_id");
  if (field != nullptr && field->type() == google::protobuf::FieldDescriptor::TYPE_STRING) {
    msg->GetReflection()->SetString(msg.get(), field, session_id);
  }
  if (auto* chunk = dynamic_cast<v1::PointCloudChunk*>(msg.get()); chunk != nullptr && chunk->has_header()) {
    chunk->mutable_header()->set_session_id(session_id);
  }
  return msg->SerializeAsString();
}

grpc::ByteBuffer Buffer(const std::string& s) {
  grpc::Slice slice(s);
  return grpc::ByteBuffer(&slice, 1);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static Harness* harness = Start();
  if (size == 0) return 0;
  const Method& m = kMethods[data[0] % kMethodCount];
  const std::string body = Retarget(m, std::string(reinterpret_cast<const char*>(data + 1), size - 1),
                                    harness->session_id);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(500));
  grpc::CompletionQueue cq;
  grpc::ByteBuffer request = Buffer(body), response;
  grpc::Status status;
  void* tag = nullptr;
  bool ok = false;
  switch (m.shape) {
    case Shape::kUnary: {
      auto call = harness->generic->PrepareUnaryCall(&ctx, m.path, request, &cq);
      call->StartCall();
      call->Finish(&response, &status, reinterpret_cast<void*>(1));
      cq.Next(&tag, &ok);
      break;
    }
    case Shape::kClientStream:
    case Shape::kBidi: {
      auto call = harness->generic->PrepareCall(&ctx, m.path, &cq);
      call->StartCall(reinterpret_cast<void*>(1));
      cq.Next(&tag, &ok);
      call->WriteLast(request, grpc::WriteOptions(), reinterpret_cast<void*>(2));
      cq.Next(&tag, &ok);
      if (m.shape == Shape::kBidi) {
        call->Read(&response, reinterpret_cast<void*>(3));
        cq.Next(&tag, &ok);
      }
      call->Finish(&status, reinterpret_cast<void*>(4));
      cq.Next(&tag, &ok);
      break;
    }
  }
  cq.Shutdown();
  while (cq.Next(&tag, &ok)) {
  }
  if (status.error_code() == grpc::StatusCode::INTERNAL || status.error_code() == grpc::StatusCode::UNKNOWN) {
    std::fprintf(stderr, "%s answered %d: %s\n", m.path, status.error_code(), status.error_message().c_str());
    std::abort();
  }
  return 0;
}
