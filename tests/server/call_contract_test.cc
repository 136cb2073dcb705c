// How a call ends, through a real channel: streams that break before the
// client's half-close commit nothing, undecodable bodies are refused by name,
// deadlines are told from cancels in the log, planners answer before the
// deadline, and the small promises of the API (request ids in envelopes,
// health by service name, the verifier's tolerance, one definition of the
// session's bounds).
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <thread>
#include <tuple>
#include <utility>

#include <grpcpp/generic/generic_stub.h>

#include "absl/strings/str_format.h"

#include "grpc/health/v1/health.grpc.pb.h"
#include "planners/map/forest.h"
#include "server/service.h"
#include "tests/server/contract_fixture.h"

namespace aloft {
namespace {

using ::testing::Not;

// A loopback TCP relay in front of aloftd whose connections can be cut
// mid-stream: what a vehicle's link does when it drops.
class Relay {
 public:
  explicit Relay(int upstream_port) : upstream_port_(upstream_port) {
    listen_fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    addr.sin_port = 0;
    EXPECT_EQ(::bind(listen_fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
    EXPECT_EQ(::listen(listen_fd_, 4), 0);
    socklen_t len = sizeof addr;
    ::getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&addr), &len);
    port_ = ntohs(addr.sin_port);
    acceptor_ = std::thread([this] { Accept(); });
  }
  ~Relay() {
    stop_ = true;
    ::shutdown(listen_fd_, SHUT_RDWR);
    Cut();
    acceptor_.join();
    for (auto& t : pumps_) t.join();
    ::close(listen_fd_);
  }
  int port() const { return port_; }
  // Closes both ends of every relayed connection.
  void Cut() {
    std::lock_guard<std::mutex> lock(mu_);
    for (int fd : fds_) ::shutdown(fd, SHUT_RDWR);
  }

 private:
  void Accept() {
    while (!stop_) {
      const int client = ::accept(listen_fd_, nullptr, nullptr);
      if (client < 0) return;
      const int server = ::socket(AF_INET, SOCK_STREAM, 0);
      sockaddr_in addr{};
      addr.sin_family = AF_INET;
      addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
      addr.sin_port = htons(static_cast<std::uint16_t>(upstream_port_));
      if (::connect(server, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
        ::close(client);
        ::close(server);
        continue;
      }
      std::lock_guard<std::mutex> lock(mu_);
      fds_.push_back(client);
      fds_.push_back(server);
      pumps_.emplace_back([client, server] { Pump(client, server); });
    }
  }
  // Copies bytes both ways until either side closes, then closes both.
  static void Pump(int a, int b) {
    char buf[16384];
    pollfd fds[2] = {{a, POLLIN, 0}, {b, POLLIN, 0}};
    for (;;) {
      if (::poll(fds, 2, 1000) < 0) break;
      bool done = false;
      for (int i = 0; i < 2 && !done; ++i) {
        if (!(fds[i].revents & (POLLIN | POLLHUP | POLLERR))) continue;
        const ssize_t n = ::read(fds[i].fd, buf, sizeof buf);
        if (n <= 0 || ::write(fds[1 - i].fd, buf, static_cast<std::size_t>(n)) != n) done = true;
      }
      if (done) break;
    }
    ::shutdown(a, SHUT_RDWR);
    ::shutdown(b, SHUT_RDWR);
    ::close(a);
    ::close(b);
  }

  const int upstream_port_;
  int listen_fd_ = -1;
  int port_ = 0;
  std::atomic<bool> stop_{false};
  std::thread acceptor_;
  std::mutex mu_;
  std::vector<int> fds_;
  std::vector<std::thread> pumps_;
};

// Sends raw message bodies on `method` as a stream (a unary method takes
// one) through the generic stub, half-closes, and returns the status.
grpc::Status RawCall(const std::shared_ptr<grpc::Channel>& channel, const std::string& method,
                     const std::vector<std::string>& bodies) {
  grpc::GenericStub stub(channel);
  grpc::CompletionQueue cq;
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 10s);
  auto call = stub.PrepareCall(&ctx, method, &cq);
  auto await = [&cq] {
    void* tag = nullptr;
    bool ok = false;
    EXPECT_TRUE(cq.Next(&tag, &ok));
    return ok;
  };
  int tag = 0;
  call->StartCall(&tag);
  await();
  for (const std::string& body : bodies) {
    grpc::Slice slice(body);
    grpc::ByteBuffer buffer(&slice, 1);
    call->Write(buffer, &tag);
    if (!await()) break;
  }
  call->WritesDone(&tag);
  await();
  grpc::ByteBuffer response;
  call->Read(&response, &tag);
  await();
  grpc::Status status;
  call->Finish(&status, &tag);
  await();
  cq.Shutdown();
  void* ignored_tag;
  bool ignored_ok;
  while (cq.Next(&ignored_tag, &ignored_ok)) {
  }
  return status;
}

#if defined(__SANITIZE_ADDRESS__)
constexpr int kSlowdown = 6;
#else
constexpr int kSlowdown = 1;
#endif

// Bytes that are no protobuf message: a length-delimited field 1 that
// promises 5 bytes and holds 2.
const std::string kTruncatedField("\x0a\x05" "ab", 4);

class CallContractTest : public ContractTest {
 protected:
  // A session with every layer and a wall of points at x = 10.
  std::string MappedSession() {
    v1::SessionParams params = Params();
    for (auto layer : {v1::MAP_LAYER_RAW_POINTS, v1::MAP_LAYER_POINT_CLOUD, v1::MAP_LAYER_OCCUPANCY,
                       v1::MAP_LAYER_ESDF}) {
      params.add_layers(layer);
    }
    auto info = client_->CreateSession(params);
    EXPECT_TRUE(info.ok()) << info.status();
    std::vector<Point3f> wall;
    for (int i = 0; i < 40; ++i) {
      for (int k = 0; k < 10; ++k) wall.emplace_back(10.0f, 0.5f * static_cast<float>(i), 0.4f * static_cast<float>(k));
    }
    EXPECT_TRUE(client_->UploadPoints(info->session_id(), wall).ok());
    return info->session_id();
  }

  // Every layer's element count and the ESDF at a few points.
  struct MapState {
    std::vector<std::uint64_t> elements;
    std::vector<double> distances_m;
    bool operator==(const MapState& o) const { return elements == o.elements && distances_m == o.distances_m; }
  };
  MapState State(const std::string& id) {
    MapState s;
    auto info = client_->GetMapInfo(id);
    EXPECT_TRUE(info.ok()) << info.status();
    for (const auto& layer : info->layers()) s.elements.push_back(layer.element_count());
    auto d = client_->QueryDistance(id, {Vec3(5, 5, 1), Vec3(9, 10, 2), Vec3(15, 3, 3)});
    EXPECT_TRUE(d.ok()) << d.status();
    for (double x : d->distance_m()) s.distances_m.push_back(x);
    return s;
  }

  // The first chunk of an upload that would replace the whole map with two
  // points, and a second chunk.
  static std::vector<v1::PointCloudChunk> ReplacingUpload(const std::string& id) {
    v1::PointCloudChunk first;
    first.mutable_header()->set_session_id(id);
    first.mutable_header()->set_replace(true);
    const Point3f two[2] = {Point3f(1, 1, 1), Point3f(2, 2, 2)};
    first.set_xyz_f32(client::PackXyzF32(two, 2));
    v1::PointCloudChunk second;
    second.set_xyz_f32(client::PackXyzF32(two, 2));
    return {first, second};
  }

  // The log lines of one request id.
  std::string LogOf(const std::string& request_id) {
    std::string out;
    std::istringstream lines(Log());
    for (std::string line; std::getline(lines, line);) {
      if (line.find("[" + request_id + "]") != std::string::npos) out += line + "\n";
    }
    return out;
  }
  // The log once it holds `text`, waiting up to 5 s: a call's line is
  // written when gRPC reports it done, which may be after the client has
  // its answer.
  std::string LogOnce(const std::string& text) {
    for (int i = 0; i < 500 && Log().find(text) == std::string::npos; ++i) std::this_thread::sleep_for(10ms);
    return Log();
  }
  // Waits (up to 5 s) for the request's final log line.
  std::string FinalLogOf(const std::string& request_id) {
    for (int i = 0; i < 500; ++i) {
      const std::string lines = LogOf(request_id);
      if (lines.find(" ms") != std::string::npos) return lines;
      std::this_thread::sleep_for(10ms);
    }
    return LogOf(request_id);
  }
};

TEST_F(CallContractTest, AnUploadCancelledBeforeItsHalfCloseChangesNoLayer) {
  const std::string id = MappedSession();
  const MapState before = State(id);
  for (int round = 0; round < 12; ++round) {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    const std::string rid = "cancelled-upload-" + std::to_string(round);
    ctx.AddMetadata("x-request-id", rid);
    v1::UploadPointCloudResponse resp;
    auto writer = stub_->UploadPointCloud(&ctx, &resp);
    for (const auto& chunk : ReplacingUpload(id)) ASSERT_TRUE(writer->Write(chunk));
    // Let the server read both chunks, then cancel without half-closing.
    std::this_thread::sleep_for(std::chrono::milliseconds(10 + 5 * round));
    ctx.TryCancel();
    EXPECT_EQ(writer->Finish().error_code(), grpc::StatusCode::CANCELLED);
    const std::string log = FinalLogOf(rid);
    EXPECT_THAT(log, HasSubstr("CANCELLED")) << log;
    EXPECT_THAT(log, Not(HasSubstr(" OK "))) << log;
  }
  EXPECT_TRUE(State(id) == before) << "a cancelled upload changed the map";
}

TEST_F(CallContractTest, AnUploadCancelledAfterItsHalfCloseButBeforeItsAnswerChangesNoLayer) {
  // The session's strand is busy, so the half-closed upload waits; the
  // client cancels before it is answered.
  const std::string id = MappedSession();
  const MapState before = State(id);
  {
    LongJob long_job(*stub_, *client_, id);
    grpc::ClientContext ctx;
    Deadline(&ctx);
    ctx.AddMetadata("x-request-id", "cancelled-after-half-close");
    v1::UploadPointCloudResponse resp;
    auto writer = stub_->UploadPointCloud(&ctx, &resp);
    for (const auto& chunk : ReplacingUpload(id)) ASSERT_TRUE(writer->Write(chunk));
    writer->WritesDone();
    std::this_thread::sleep_for(50ms);
    ctx.TryCancel();
    EXPECT_EQ(writer->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  const std::string log = FinalLogOf("cancelled-after-half-close");
  EXPECT_THAT(log, HasSubstr("CANCELLED")) << log;
  EXPECT_TRUE(State(id) == before) << "an upload cancelled before its answer changed the map";
}

TEST_F(CallContractTest, AnUploadWhoseConnectionDropsMidStreamChangesNoLayer) {
  const std::string id = MappedSession();
  const MapState before = State(id);
  for (int round = 0; round < 4; ++round) {
    Relay relay(server_->port());
    auto link = grpc::CreateChannel("127.0.0.1:" + std::to_string(relay.port()), grpc::InsecureChannelCredentials());
    auto stub = v1::Planner::NewStub(link);
    grpc::ClientContext ctx;
    Deadline(&ctx);
    v1::UploadPointCloudResponse resp;
    auto writer = stub->UploadPointCloud(&ctx, &resp);
    for (const auto& chunk : ReplacingUpload(id)) ASSERT_TRUE(writer->Write(chunk));
    std::this_thread::sleep_for(std::chrono::milliseconds(20 + 10 * round));
    relay.Cut();
    EXPECT_FALSE(writer->Finish().ok());
  }
  EXPECT_TRUE(State(id) == before) << "a dropped upload changed the map";
  // A whole upload still commits.
  auto up = client_->UploadPoints(id, {Point3f(3, 3, 3)});
  ASSERT_TRUE(up.ok()) << up.status();
  EXPECT_EQ(up->session_point_count(), 401u);
}

TEST_F(CallContractTest, ANavigateScanWhoseStreamBreaksBeforeItsStepIsNotCommitted) {
  const std::string id = MappedSession();
  const MapState before = State(id);
  {
    LongJob long_job(*stub_, *client_, id);
    grpc::ClientContext ctx;
    Deadline(&ctx);
    auto stream = stub_->Navigate(&ctx);
    v1::NavigateRequest req;
    req.set_session_id(id);
    convert::ToProto(Vec3(18, 10, 1.5), req.mutable_goal_m());
    convert::ToProto(Vec3(2, 10, 1.5), req.mutable_odometry()->mutable_position_m());
    const Point3f scan[3] = {Point3f(5, 5, 1), Point3f(5, 6, 1), Point3f(5, 7, 1)};
    req.mutable_scan()->set_xyz_f32(client::PackXyzF32(scan, 3));
    ASSERT_TRUE(stream->Write(req));
    std::this_thread::sleep_for(50ms);  // read, and queued behind the long job
    ctx.TryCancel();
    v1::NavigateResponse ignored;
    while (stream->Read(&ignored)) {
    }
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  EXPECT_TRUE(State(id) == before) << "a scan of a broken stream changed the map";
}

TEST_F(CallContractTest, AnUndecodableBodyIsInvalidArgumentByNameAndLogged) {
  const std::string id = NewSession();
  const grpc::Status unary = RawCall(channel_, "/aloft.v1.Planner/GetSession", {kTruncatedField});
  EXPECT_EQ(unary.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(unary.error_message(), HasSubstr("aloft.v1.GetSessionRequest"));
  EXPECT_THAT(LogOnce("GetSession session=- INVALID_ARGUMENT"), HasSubstr("GetSession session=- INVALID_ARGUMENT"));

  // In a stream: a good header chunk, then bytes that are no chunk. The
  // upload is refused and the map unchanged.
  v1::PointCloudChunk header = Chunk(id, {Point3f(1, 1, 1)});
  const grpc::Status upload =
      RawCall(channel_, "/aloft.v1.Planner/UploadPointCloud", {header.SerializeAsString(), kTruncatedField});
  EXPECT_EQ(upload.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(upload.error_message(), HasSubstr("chunk 2"));
  EXPECT_THAT(upload.error_message(), HasSubstr("aloft.v1.PointCloudChunk"));
  EXPECT_EQ(PointCount(id), 0u);

  // Navigate: the message is refused by name and its scan never committed.
  const grpc::Status navigate = RawCall(channel_, "/aloft.v1.Planner/Navigate", {kTruncatedField});
  EXPECT_EQ(navigate.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(navigate.error_message(), HasSubstr("aloft.v1.NavigateRequest"));
}

TEST_F(CallContractTest, AQueuedRequestPastItsDeadlineIsLoggedAsADeadlineNotACancel) {
  server_.reset();
  StartServer({"worker_threads=1"});
  const std::string id = NewSession();
  {
    LongJob long_job(*stub_, *client_, id);
    grpc::ClientContext ctx;
    ctx.AddMetadata("x-request-id", "queued-past-deadline");
    Deadline(&ctx, 100ms);
    v1::GetMapInfoRequest req;
    req.set_session_id(id);
    v1::GetMapInfoResponse resp;
    EXPECT_EQ(stub_->GetMapInfo(&ctx, req, &resp).error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  }  // the long job is cancelled; the queued request then runs and is answered
  const std::string log = FinalLogOf("queued-past-deadline");
  EXPECT_THAT(log, HasSubstr("GetMapInfo session=" + id + " DEADLINE_EXCEEDED")) << log;
  EXPECT_THAT(log, Not(HasSubstr("CANCELLED"))) << log;
  EXPECT_THAT(log, HasSubstr("waited in its session's queue")) << log;
}

TEST(AnswerReserveTest, IsATenthOfTheBudgetWithinItsBounds) {
  using server::AnswerReserve;
  EXPECT_EQ(AnswerReserve(2s), 200ms);
  EXPECT_EQ(AnswerReserve(100ms), 20ms);  // at least 20 ms
  EXPECT_EQ(AnswerReserve(30ms), 15ms);   // never more than half
  EXPECT_EQ(AnswerReserve(60s), 500ms);   // at most 500 ms
}

TEST_F(CallContractTest, APlannerStoppedByTheDeadlineAnswersBeforeIt) {
  // A re-timing on 8 000 cells takes most of a second, its solver's
  // iterations the last third of it. Stopped there by its deadline, it must
  // still reach the client (as BEST_EFFORT_TIMEOUT, or done if this run was
  // quicker), and the log must say OK: what the client saw. The deadlines
  // are placed from a first, unhurried run, so that the planners' stop (the
  // deadline less its 10 % reserve) falls among the iterations.
  const std::string id = NewSession();
  auto plan = client_->PlanTrajectory(PlanRequest(id));
  ASSERT_TRUE(plan.ok()) << plan.status();
  v1::OptimizeTimeRequest req;
  req.set_session_id(id);
  *req.mutable_trajectory() = plan->trajectory();
  req.set_grid_points(static_cast<std::uint32_t>(8000 / plan->trajectory().pieces_size()));
  // The SOCP (rho > 0 keeps it from answering by reachability): its
  // program takes long enough to build and solve for deadlines to fall
  // inside.
  req.set_rho(1e-9);
  auto unhurried = client_->OptimizeTime(req);
  ASSERT_TRUE(unhurried.ok()) << unhurried.status();
  // The machine's speed varies from run to run (other tests run beside
  // this one): a run that finished before its stop sets the next one's
  // reference, until two runs were stopped.
  double total_s = unhurried->envelope().timings(0).seconds();
  int stopped = 0;
  for (int round = 0; round < 8 && stopped < 2; ++round) {
    grpc::ClientContext ctx;
    const std::string rid = absl::StrFormat("retime-deadline-%d", round);
    ctx.AddMetadata("x-request-id", rid);
    Deadline(&ctx, std::chrono::milliseconds(static_cast<int>(1e3 * 0.85 * total_s / 0.9)));
    v1::OptimizeTimeResponse resp;
    const grpc::Status status = stub_->OptimizeTime(&ctx, req, &resp);
    ASSERT_TRUE(status.ok()) << status.error_code() << " " << status.error_message() << FinalLogOf(rid);
    if (resp.envelope().outcome() == v1::BEST_EFFORT_TIMEOUT) {
      ++stopped;
      EXPECT_THAT(resp.envelope().reason(), HasSubstr("stopped by deadline"));
    } else {
      total_s = resp.envelope().timings(0).seconds();
    }
    EXPECT_EQ(resp.envelope().request_id(), rid);
    EXPECT_THAT(FinalLogOf(rid), HasSubstr("OptimizeTime session=" + id + " OK"));
  }
  EXPECT_GE(stopped, 2);
  // The gradient planner on a forest with tight deadlines: answered in time,
  // verified when it says SUCCESS.
  const std::string forest = ForestSession(*client_, 5);
  for (const auto gradient_deadline : {100ms, 200ms, 400ms}) {
    grpc::ClientContext ctx;
    // A sanitizer build runs several times slower, and so does the work
    // after a stop that the reserve must cover.
    Deadline(&ctx, gradient_deadline * kSlowdown);
    v1::PlanTrajectoryRequest lane = LaneRequest(forest, v1::GRADIENT);
    lane.mutable_gradient()->set_max_iterations(10000);
    v1::PlanTrajectoryResponse resp;
    const grpc::Status status = stub_->PlanTrajectory(&ctx, lane, &resp);
    ASSERT_TRUE(status.ok()) << gradient_deadline.count() << " ms: " << status.error_message();
    const v1::Outcome outcome = resp.envelope().outcome();
    EXPECT_TRUE(outcome == v1::SUCCESS || outcome == v1::BEST_EFFORT_TIMEOUT) << resp.envelope().reason();
    if (outcome == v1::SUCCESS) {
      EXPECT_TRUE(resp.envelope().verification().passed());
    }
  }
  // FMM_BEZIER's space-time optimization with no budget of its own, an
  // iteration cap it never reaches and time weighted heavily (it goes on
  // descending): the request's deadline stops it, and the last kept curve
  // comes back verified, in time. The deadlines are placed from an
  // unhurried run, as above: the planners stop at half a deadline this
  // short (AnswerReserve), so a deadline of twice the time to the middle of
  // the unhurried space-time step stops it there, whatever the machine's
  // speed today (on the lane it converges in ~12 ms after ~3 ms of search
  // and corridor).
  const auto fmm_request = [&forest] {
    v1::PlanTrajectoryRequest lane = LaneRequest(forest, v1::FMM_BEZIER);
    lane.mutable_fmm_bezier()->mutable_space_time()->set_budget_s(0.0);
    lane.mutable_fmm_bezier()->mutable_space_time()->set_max_iterations(1000);
    lane.mutable_fmm_bezier()->mutable_space_time()->set_time_weight(1000.0);
    return lane;
  };
  // Seconds before the space-time step, and of it, in an answer.
  const auto stages = [](const v1::PlanTrajectoryResponse& r) {
    double before_s = 0.0, space_time_s = 0.0;
    for (const v1::StageTiming& t : r.envelope().timings()) {
      if (t.stage() == "space_time") {
        space_time_s = t.seconds();
        break;
      }
      before_s += t.seconds();
    }
    return std::pair<double, double>{before_s, space_time_s};
  };
  auto unhurried_fmm = client_->PlanTrajectory(fmm_request());
  ASSERT_TRUE(unhurried_fmm.ok()) << unhurried_fmm.status();
  auto [before_s, space_time_s] = stages(*unhurried_fmm);
  ASSERT_GT(space_time_s, 0.0);
  int cut = 0;
  for (int round = 0; round < 16 && cut < 2; ++round) {
    const auto fmm_deadline =
        std::chrono::milliseconds(std::max(4, static_cast<int>(std::lround(2e3 * (before_s + 0.5 * space_time_s)))));
    grpc::ClientContext ctx;
    Deadline(&ctx, fmm_deadline * kSlowdown);
    v1::PlanTrajectoryResponse resp;
    const auto t0 = std::chrono::steady_clock::now();
    const grpc::Status status = stub_->PlanTrajectory(&ctx, fmm_request(), &resp);
    const auto took = std::chrono::steady_clock::now() - t0;
    if (status.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED &&
        status.error_message().find("refused before it queued") != std::string::npos) {
      // Admission by deadline: the strand still counted the previous
      // round's task (its answer goes out before its bookkeeping ends) and
      // this deadline is shorter than a whole plan. A correct answer, but
      // not the stop this test is after: the round does not count.
      std::this_thread::sleep_for(50ms);
      continue;
    }
    ASSERT_TRUE(status.ok()) << fmm_deadline.count() << " ms: " << status.error_message();
    EXPECT_LT(took, fmm_deadline * kSlowdown);
    bool space_time_stopped = false;
    for (const auto& s : resp.envelope().solver()) {
      space_time_stopped = space_time_stopped || (s.solver() == "space_time" && s.status() == "stopped");
    }
    const v1::Outcome outcome = resp.envelope().outcome();
    EXPECT_TRUE(outcome == v1::SUCCESS || outcome == v1::BEST_EFFORT_TIMEOUT) << resp.envelope().reason();
    if (outcome == v1::SUCCESS) {
      EXPECT_TRUE(resp.envelope().verification().passed());
      EXPECT_LE(resp.envelope().verification().max_speed_mps(), 2.0 * (1 + 1e-6));
    }
    if (space_time_stopped || outcome != v1::SUCCESS) {
      ++cut;
    } else {
      std::tie(before_s, space_time_s) = stages(resp);  // quicker than the reference: the next one aims at this
    }
  }
  EXPECT_GE(cut, 2) << "the deadlines should stop the space-time step";
}

TEST_F(CallContractTest, EnvelopesCarryTheRequestId) {
  const std::string id = NewSession();
  {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    ctx.AddMetadata("x-request-id", "mission-42");
    v1::PlanTrajectoryResponse resp;
    ASSERT_TRUE(stub_->PlanTrajectory(&ctx, PlanRequest(id), &resp).ok());
    EXPECT_EQ(resp.envelope().request_id(), "mission-42");
  }
  grpc::ClientContext ctx;
  Deadline(&ctx);
  v1::PlanTrajectoryResponse resp;
  ASSERT_TRUE(stub_->PlanTrajectory(&ctx, PlanRequest(id), &resp).ok());
  const auto& md = ctx.GetServerInitialMetadata();
  const auto it = md.find("x-request-id");
  ASSERT_NE(it, md.end());
  EXPECT_FALSE(resp.envelope().request_id().empty());
  EXPECT_EQ(resp.envelope().request_id(), std::string(it->second.data(), it->second.size()));
}

TEST_F(CallContractTest, HealthAnswersForTheServiceByName) {
  auto health = grpc::health::v1::Health::NewStub(channel_);
  for (const std::string service : {"", "aloft.v1.Planner"}) {
    grpc::ClientContext ctx;
    Deadline(&ctx);
    grpc::health::v1::HealthCheckRequest req;
    req.set_service(service);
    grpc::health::v1::HealthCheckResponse resp;
    ASSERT_TRUE(health->Check(&ctx, req, &resp).ok()) << "service '" << service << "'";
    EXPECT_EQ(resp.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  }
  server_->Shutdown(std::chrono::seconds(0));
}

TEST_F(CallContractTest, TheReportStatesItsTolerance) {
  const std::string id = NewSession();
  auto plan = client_->PlanTrajectory(PlanRequest(id));
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ(plan->envelope().verification().tolerance(), 1e-6);
  v1::OptimizeTimeRequest req;
  req.set_session_id(id);
  *req.mutable_trajectory() = plan->trajectory();
  grpc::ClientContext ctx;
  Deadline(&ctx);
  v1::OptimizeTimeResponse resp;
  ASSERT_TRUE(stub_->OptimizeTime(&ctx, req, &resp).ok());
  EXPECT_EQ(resp.envelope().verification().tolerance(), 1e-6);
  EXPECT_EQ(resp.envelope().outcome(), v1::SUCCESS) << resp.envelope().reason();

  // A jerk limit is checked too: the program holds speed and acceleration
  // only, so a tight one fails verification, by name.
  *req.mutable_limits() = Params().limits();
  req.mutable_limits()->set_max_jerk_mps3(1.0);
  grpc::ClientContext jerk_ctx;
  Deadline(&jerk_ctx);
  ASSERT_TRUE(stub_->OptimizeTime(&jerk_ctx, req, &resp).ok());
  EXPECT_EQ(resp.envelope().outcome(), v1::VERIFICATION_FAILED);
  EXPECT_THAT(resp.envelope().reason(), HasSubstr("jerk"));
  EXPECT_GT(resp.envelope().verification().max_jerk_mps3(), 1.0);
}

TEST_F(CallContractTest, EveryPlannerKeepsToTheSessionBounds) {
  // Flights near the top of a 4 m forest whose pillars reach it: above the
  // map nothing is known. A SUCCESS stays inside, densely sampled, and its
  // report certifies it.
  int successes = 0;
  for (const std::uint64_t seed : {31, 32, 33}) {
    const std::string id = ForestSession(*client_, seed);
    for (const v1::PlannerKind planner : {v1::GRADIENT, v1::FMM_BEZIER, v1::POINT_CLOUD_RRT, v1::MIN_SNAP_WAYPOINTS}) {
      SCOPED_TRACE(v1::PlannerKind_Name(planner));
      v1::PlanTrajectoryRequest req = LaneRequest(id, planner);
      convert::ToProto(Vec3(1, 10, 3.6), req.mutable_start()->mutable_position_m());
      convert::ToProto(Vec3(19, 10, 3.7), req.mutable_goal()->mutable_position_m());
      if (planner == v1::MIN_SNAP_WAYPOINTS) convert::ToProto(Vec3(10, 10, 3.9), req.add_waypoints_m());
      auto resp = client_->PlanTrajectory(req);
      ASSERT_TRUE(resp.ok()) << resp.status();
      const v1::VerificationReport& rep = resp->envelope().verification();
      if (resp->trajectory().pieces_size() == 0) continue;
      EXPECT_TRUE(rep.bounds_checked());
      auto curve = client::ToTrajectory(resp->trajectory());
      ASSERT_TRUE(curve.ok());
      double top_m = -1e9;
      for (int k = 0; k <= 2000; ++k) top_m = std::max(top_m, curve->Evaluate(curve->Duration() * k / 2000).z());
      EXPECT_GE(rep.max_bounds_violation_m(), top_m - 4.0 - 1e-9);  // certified >= sampled
      if (resp->envelope().outcome() == v1::SUCCESS) {
        ++successes;
        EXPECT_LE(top_m, 4.0 + 1e-6) << "seed " << seed;
      } else if (top_m > 4.0 + 1e-4) {
        EXPECT_THAT(resp->envelope().reason(), HasSubstr("map bounds"));
      }
    }
  }
  EXPECT_GE(successes, 6);
}

TEST_F(CallContractTest, ASafetyMarginOfZeroCanBeAskedFor) {
  // A slot between two walls leaves the robot 5 cm of clearance at best:
  // too little for the default 0.1 m margin, enough for a margin of 0. The
  // walls' points are 5 cm apart, as wide as the slot's spare room: the
  // session keeps every point (no merging may cost clearance).
  v1::SessionParams params = Params();  // raw points, robot radius 0.3 m
  params.set_raw_point_spacing_m(0.0);
  auto created = client_->CreateSession(params);
  ASSERT_TRUE(created.ok()) << created.status();
  const std::string id = created->session_id();
  std::vector<Point3f> walls;
  for (float x = 8.0f; x <= 12.0f; x += 0.05f) {
    for (float z = 0.0f; z <= 4.0f; z += 0.05f) {
      walls.emplace_back(x, 9.65f, z);
      walls.emplace_back(x, 10.35f, z);
    }
  }
  ASSERT_TRUE(client_->UploadPoints(id, walls).ok());
  v1::PlanTrajectoryRequest req = LaneRequest(id, v1::GRADIENT);
  convert::ToProto(Vec3(2, 10, 2), req.mutable_start()->mutable_position_m());
  convert::ToProto(Vec3(18, 10, 2), req.mutable_goal()->mutable_position_m());
  convert::ToProto(Vec3(10, 10, 2), req.add_waypoints_m());
  auto by_default = client_->PlanTrajectory(req);
  ASSERT_TRUE(by_default.ok()) << by_default.status();
  EXPECT_EQ(by_default->envelope().outcome(), v1::VERIFICATION_FAILED) << by_default->envelope().reason();
  EXPECT_THAT(by_default->envelope().reason(), HasSubstr("required 0.100 m"));
  req.mutable_gradient()->set_safety_margin_m(0.0);
  auto zero = client_->PlanTrajectory(req);
  ASSERT_TRUE(zero.ok()) << zero.status();
  ASSERT_EQ(zero->envelope().outcome(), v1::SUCCESS) << zero->envelope().reason();
  EXPECT_GE(zero->envelope().verification().min_clearance_m(), 0.0);
  EXPECT_LT(zero->envelope().verification().min_clearance_m(), 0.1);
}

TEST_F(CallContractTest, QueryDistanceKeepsToTheSessionBounds) {
  // 20.1 m at 0.2 m: the grid holds 101 voxels, to 20.2 m; the session ends
  // at 20.1 m, and so do the queries.
  v1::SessionParams params = Params();
  params.mutable_bounds()->mutable_max_m()->set_x(20.1);
  params.add_layers(v1::MAP_LAYER_ESDF);
  auto info = client_->CreateSession(params);
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_TRUE(client_->QueryDistance(info->session_id(), {Vec3(20.05, 10, 2)}).ok());
  const auto outside = client_->QueryDistance(info->session_id(), {Vec3(20.15, 10, 2)});
  EXPECT_CODE(outside.status(), kOutOfRange, "[0, 20.1]");
  auto map = client_->GetMapInfo(info->session_id());
  ASSERT_TRUE(map.ok());
  for (const auto& layer : map->layers()) {
    if (layer.layer() == v1::MAP_LAYER_ESDF) {
      EXPECT_LE(layer.bounds().max_m().x(), 20.1);
    }
  }
}

}  // namespace
}  // namespace aloft
