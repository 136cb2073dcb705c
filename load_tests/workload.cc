#include "load_tests/workload.h"

#include <utility>

#include "absl/strings/str_format.h"
#include "clients/cpp/client.h"
#include "planners/common/rng.h"
#include "server/convert/convert.h"

namespace aloft::load {

using convert::ToProto;

namespace {

Vec3 ToVec(const std::array<double, 3>& a) { return {a[0], a[1], a[2]}; }

std::int64_t Since(Clock::time_point origin) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - origin).count();
}

// The state a unary call keeps until it ends.
template <typename Request, typename Response>
struct Unary {
  grpc::ClientContext ctx;
  Request request;
  Response response;
};

// The call's deadline, and its session's routing key (a proxy in front of
// several replicas hashes it: client::kRouteHeader).
void PrepareCall(grpc::ClientContext* ctx, double deadline_s, const std::string& route) {
  ctx->set_deadline(std::chrono::system_clock::now() +
                    std::chrono::duration_cast<std::chrono::system_clock::duration>(std::chrono::duration<double>(deadline_s)));
  if (!route.empty()) ctx->AddMetadata(client::kRouteHeader, route);
}

// A planning call's result: its envelope's outcome and stage times.
CallResult PlanResult(const char* rpc, const grpc::Status& status, const v1::PlanResponseEnvelope& envelope,
                      Clock::time_point origin, bool last = true) {
  return {rpc, status.error_code(), status.ok() ? v1::Outcome_Name(envelope.outcome()) : "", Since(origin),
          status.ok() ? ServerTimeNs(envelope) : -1, last};
}

v1::PlanTrajectoryRequest PlanRequest(const Scenario& s, CallKind kind, const std::string& session_id) {
  v1::PlanTrajectoryRequest r;
  r.set_session_id(session_id);
  const std::vector<Vec3> route = Route(s);
  ToProto(route.front(), r.mutable_start()->mutable_position_m());
  ToProto(route.back(), r.mutable_goal()->mutable_position_m());
  if (kind == CallKind::kMinSnap) {
    r.set_planner(v1::MIN_SNAP_WAYPOINTS);
    for (std::size_t i = 1; i + 1 < route.size(); ++i) ToProto(route[i], r.add_waypoints_m());
  } else {
    r.set_planner(kind == CallKind::kFmmBezier ? v1::FMM_BEZIER : v1::POINT_CLOUD_RRT);
  }
  return r;
}

// Streams one upload on the callback API and reports its status.
class UploadReactor final : public grpc::ClientWriteReactor<v1::PointCloudChunk> {
 public:
  UploadReactor(std::vector<v1::PointCloudChunk> chunks, double deadline_s, const std::string& route,
                std::function<void(const grpc::Status&)> done)
      : chunks_(std::move(chunks)), done_(std::move(done)) {
    PrepareCall(&ctx_, deadline_s, route);
  }
  void Start(v1::Planner::Stub& stub) {
    stub.async()->UploadPointCloud(&ctx_, &response_, this);
    StartWrite(&chunks_[0]);
    StartCall();
  }
  void OnWriteDone(bool ok) override {
    if (!ok) return;  // the server ended the call: OnDone has its status
    if (++next_ < chunks_.size()) {
      StartWrite(&chunks_[next_]);
    } else {
      StartWritesDone();
    }
  }
  void OnDone(const grpc::Status& status) override {
    done_(status);
    delete this;
  }

 private:
  grpc::ClientContext ctx_;
  v1::UploadPointCloudResponse response_;
  std::vector<v1::PointCloudChunk> chunks_;
  std::size_t next_ = 0;
  std::function<void(const grpc::Status&)> done_;
};

}  // namespace

std::vector<Vec3> Route(const Scenario& s) {
  return {ToVec(s.sessions.start_m), ToVec(s.sessions.via1_m), ToVec(s.sessions.via2_m), ToVec(s.sessions.goal_m)};
}

Forest SessionForest(const Scenario& s, std::size_t index) {
  if (s.sessions.pillars == 0) return {};
  ForestOptions fo;
  fo.bounds = {ToVec(s.sessions.bounds_min_m), ToVec(s.sessions.bounds_max_m)};
  fo.pillar_count = s.sessions.pillars;
  fo.max_height_m = s.sessions.bounds_max_m[2] - s.sessions.bounds_min_m[2];
  fo.keep_clear_path_m = Route(s);
  fo.keep_clear_m = s.sessions.keep_clear_m;
  Rng rng(static_cast<std::uint64_t>(s.load.seed) * 7919u + index);
  return GenerateForest(fo, rng);
}

v1::SessionParams SessionParamsOf(const Scenario& s, const std::string& vehicle) {
  v1::SessionParams p;
  p.set_vehicle(vehicle);
  ToProto(Box{ToVec(s.sessions.bounds_min_m), ToVec(s.sessions.bounds_max_m)}, p.mutable_bounds());
  p.set_resolution_m(s.sessions.resolution_m);
  p.set_robot_radius_m(s.sessions.robot_radius_m);
  p.mutable_limits()->set_max_speed_mps(s.sessions.max_speed_mps);
  p.mutable_limits()->set_max_acceleration_mps2(s.sessions.max_acceleration_mps2);
  // Validated by ParseScenario's caller (Prepare): an unknown name fails there.
  absl::StatusOr<std::vector<v1::MapLayer>> layers = client::ParseLayers(s.sessions.layers);
  if (layers.ok()) {
    for (const v1::MapLayer layer : *layers) p.add_layers(layer);
  }
  return p;
}

std::vector<std::shared_ptr<grpc::Channel>> MakeChannels(const std::string& address, int count) {
  std::vector<std::shared_ptr<grpc::Channel>> channels;
  for (int i = 0; i < count; ++i) {
    grpc::ChannelArguments args;
    // A channel of its own subchannel pool opens its own connection.
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
    args.SetInt("aloft.load.channel", i);
    args.SetMaxReceiveMessageSize(64 << 20);
    channels.push_back(grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args));
  }
  return channels;
}

std::int64_t ServerTimeNs(const v1::PlanResponseEnvelope& envelope) {
  double seconds = 0.0;
  for (const v1::StageTiming& t : envelope.timings()) seconds += t.seconds();
  return static_cast<std::int64_t>(seconds * 1e9);
}

absl::StatusOr<std::unique_ptr<Workload>> Workload::Prepare(const Scenario& scenario, const std::string& address) {
  if (absl::StatusOr<std::vector<v1::MapLayer>> layers = client::ParseLayers(scenario.sessions.layers); !layers.ok()) {
    return absl::InvalidArgumentError("sessions.layers: " + std::string(layers.status().message()));
  }
  std::unique_ptr<Workload> w(new Workload(scenario));
  w->channels_ = MakeChannels(address, scenario.load.channels);
  for (const auto& channel : w->channels_) w->stubs_.push_back(v1::Planner::NewStub(channel));
  client::ClientOptions options;
  options.timeout = std::chrono::duration<double>(120.0);  // set-up uploads and builds maps
  client::Client client(w->channels_[0], options);
  for (int i = 0; i < scenario.sessions.count; ++i) {
    const std::string vehicle = absl::StrFormat("load-%s-%d", scenario.name, i);
    absl::StatusOr<v1::SessionInfo> info = client.CreateSession(SessionParamsOf(scenario, vehicle));
    if (!info.ok()) return absl::Status(info.status().code(), "CreateSession: " + std::string(info.status().message()));
    w->sessions_.push_back(info->session_id());
    w->routes_.push_back(vehicle);
    const Forest forest = SessionForest(scenario, static_cast<std::size_t>(i));
    if (!forest.cloud.empty()) {
      if (auto up = client.UploadPoints(info->session_id(), forest.cloud); !up.ok()) {
        return absl::Status(up.status().code(), "UploadPointCloud: " + std::string(up.status().message()));
      }
    }
    if (i == 0) w->churn_cloud_ = forest.cloud;
    absl::StatusOr<v1::PlanTrajectoryResponse> plan =
        client.PlanTrajectory(PlanRequest(scenario, CallKind::kMinSnap, info->session_id()));
    if (!plan.ok()) return absl::Status(plan.status().code(), "PlanTrajectory: " + std::string(plan.status().message()));
    w->min_snap_.push_back(plan->trajectory());
  }
  return w;
}

Workload::~Workload() {
  if (sessions_.empty()) return;
  client::Client client(channels_[0]);
  for (std::size_t i = 0; i < sessions_.size(); ++i) {
    client.SetRoute(sessions_[i], routes_[i]);
    (void)client.DeleteSession(sessions_[i]);
  }
}

void Workload::Start(CallKind kind, std::size_t session, Clock::time_point origin, CallDone done) {
  const std::size_t index = session % sessions_.size();
  v1::Planner::Stub& s = stub(next_call_++);
  const double deadline_s = scenario_.load.deadline_s;
  const std::string& route = routes_[index];
  switch (kind) {
    case CallKind::kGetSession: {
      auto* call = new Unary<v1::GetSessionRequest, v1::GetSessionResponse>;
      call->request.set_session_id(sessions_[index]);
      PrepareCall(&call->ctx, deadline_s, route);
      s.async()->GetSession(&call->ctx, &call->request, &call->response,
                            [call, origin, done = std::move(done)](grpc::Status status) {
                              done({CallName(CallKind::kGetSession), status.error_code(), "", Since(origin), -1, true});
                              delete call;
                            });
      return;
    }
    case CallKind::kMinSnap:
    case CallKind::kFmmBezier:
    case CallKind::kPointCloudRrt: {
      auto* call = new Unary<v1::PlanTrajectoryRequest, v1::PlanTrajectoryResponse>;
      call->request = PlanRequest(scenario_, kind, sessions_[index]);
      PrepareCall(&call->ctx, deadline_s, route);
      s.async()->PlanTrajectory(&call->ctx, &call->request, &call->response,
                                [call, kind, origin, done = std::move(done)](grpc::Status status) {
                                  done(PlanResult(CallName(kind), status, call->response.envelope(), origin));
                                  delete call;
                                });
      return;
    }
    case CallKind::kOptimizeTime: {
      auto* call = new Unary<v1::OptimizeTimeRequest, v1::OptimizeTimeResponse>;
      call->request.set_session_id(sessions_[index]);
      *call->request.mutable_trajectory() = min_snap_[index];
      PrepareCall(&call->ctx, deadline_s, route);
      s.async()->OptimizeTime(&call->ctx, &call->request, &call->response,
                              [call, origin, done = std::move(done)](grpc::Status status) {
                                done(PlanResult(CallName(CallKind::kOptimizeTime), status, call->response.envelope(),
                                                origin));
                                delete call;
                              });
      return;
    }
    case CallKind::kSessionChurn: StartChurn(origin, std::move(done)); return;
  }
}

namespace {

// CreateSession -> UploadPointCloud -> PlanTrajectory(MIN_SNAP) ->
// DeleteSession, each started from the last one's callback. A failed step
// ends the sequence with its code; a created session is deleted still.
struct Churn : std::enable_shared_from_this<Churn> {
  Workload* workload = nullptr;
  v1::Planner::Stub* stub = nullptr;
  const std::vector<Point3f>* cloud = nullptr;
  Clock::time_point origin;
  CallDone done;
  std::string session_id;
  std::string route;  // its vehicle's name
  grpc::StatusCode first_error = grpc::StatusCode::OK;

  void Report(const CallResult& r) {
    done(r);
    if (r.code != grpc::StatusCode::OK && first_error == grpc::StatusCode::OK) first_error = r.code;
  }
  void Report(const char* rpc, const grpc::Status& status, Clock::time_point sent) {
    Report({rpc, status.error_code(), "", Since(sent), -1, false});
  }
  void Finish() { done({CallName(CallKind::kSessionChurn), first_error, "", Since(origin), -1, true}); }

  void Create() {
    auto call = std::make_shared<Unary<v1::CreateSessionRequest, v1::CreateSessionResponse>>();
    *call->request.mutable_params() = SessionParamsOf(workload->scenario(), route);
    PrepareCall(&call->ctx, workload->scenario().load.deadline_s, route);
    const Clock::time_point sent = Clock::now();
    stub->async()->CreateSession(&call->ctx, &call->request, &call->response,
                                 [self = shared_from_this(), call, sent](grpc::Status status) {
                                   self->Report("CreateSession", status, sent);
                                   if (!status.ok()) return self->Finish();
                                   self->session_id = call->response.session().session_id();
                                   self->Upload();
                                 });
  }
  void Upload() {
    if (cloud->empty()) return Plan();
    const Clock::time_point sent = Clock::now();
    auto* reactor = new UploadReactor(client::UploadChunks(session_id, *cloud, {}, 1 << 20),
                                      workload->scenario().load.deadline_s, route,
                                      [self = shared_from_this(), sent](const grpc::Status& status) {
                                        self->Report("UploadPointCloud", status, sent);
                                        if (!status.ok()) return self->Delete();
                                        self->Plan();
                                      });
    reactor->Start(*stub);
  }
  void Plan() {
    auto call = std::make_shared<Unary<v1::PlanTrajectoryRequest, v1::PlanTrajectoryResponse>>();
    call->request = PlanRequest(workload->scenario(), CallKind::kMinSnap, session_id);
    PrepareCall(&call->ctx, workload->scenario().load.deadline_s, route);
    const Clock::time_point sent = Clock::now();
    stub->async()->PlanTrajectory(&call->ctx, &call->request, &call->response,
                                  [self = shared_from_this(), call, sent](grpc::Status status) {
                                    self->Report(PlanResult(CallName(CallKind::kMinSnap), status,
                                                            call->response.envelope(), sent, false));
                                    self->Delete();
                                  });
  }
  void Delete() {
    auto call = std::make_shared<Unary<v1::DeleteSessionRequest, v1::DeleteSessionResponse>>();
    call->request.set_session_id(session_id);
    PrepareCall(&call->ctx, workload->scenario().load.deadline_s, route);
    const Clock::time_point sent = Clock::now();
    stub->async()->DeleteSession(&call->ctx, &call->request, &call->response,
                                 [self = shared_from_this(), call, sent](grpc::Status status) {
                                   self->Report("DeleteSession", status, sent);
                                   self->Finish();
                                 });
  }
};

}  // namespace

void Workload::StartChurn(Clock::time_point origin, CallDone done) {
  auto churn = std::make_shared<Churn>();
  churn->workload = this;
  churn->stub = &stub(next_call_++);
  churn->cloud = &churn_cloud_;
  churn->origin = origin;
  churn->route = absl::StrFormat("load-churn-%d", next_churn_++);
  churn->done = std::move(done);
  churn->Create();
}

}  // namespace aloft::load
