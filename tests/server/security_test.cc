// TLS, bearer tokens and tenant isolation, against a real aloftd (in
// process, and as the binary for SIGHUP) with a throwaway PKI made by
// scripts/make-test-pki.sh.
#include <signal.h>
#include <stdlib.h>

#include <fstream>
#include <functional>

#include "absl/strings/str_replace.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "server/auth.h"
#include "tests/server/aloftd_process.h"
#include "tests/server/contract_fixture.h"

namespace aloft {
namespace {

using testing_process::RunCommand;

// Tokens of the test's tenants. Only their SHA-256 is in the tokens file.
constexpr char kAlpha[] = "alpha-7f3a9c1e5b2d4f60";
constexpr char kBeta[] = "beta-0c8e2a4b6d1f3e57";
constexpr char kAlphaDrone[] = "alpha-drone-93b1d7e5c2a4";  // tenant alpha, vehicle "drone-1" only
constexpr char kExpired[] = "alpha-expired-1d5f7b9e";

std::string TokensYaml(const std::vector<std::string>& lines) {
  std::string out = "tokens:\n";
  for (const auto& l : lines) out += l + "\n";
  return out;
}

std::string Entry(const std::string& tenant, const std::string& token, const std::string& extra = "") {
  return "  - {tenant: " + tenant + ", sha256: " + server::Sha256Hex(token) + extra + "}";
}

void WriteFile(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  std::ofstream(tmp) << text;
  std::rename(tmp.c_str(), path.c_str());  // a reader never sees half a file
}

std::string AllTokens() {
  return TokensYaml({Entry("alpha", kAlpha), Entry("beta", kBeta), Entry("alpha", kAlphaDrone, ", vehicle: drone-1"),
                     Entry("alpha", kExpired, ", expires_unix_s: 1")});
}

class SecurityTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = testing_process::MakeTempDir("security");
    int code = 0;
    const std::string out = RunCommand(std::string(ALOFT_SOURCE_DIR "/scripts/make-test-pki.sh ") + dir_, &code);
    ASSERT_EQ(code, 0) << out;
  }
  static void TearDownTestSuite() { testing_process::RemoveTempDir(dir_); }

  static std::string Pki(const std::string& name) { return dir_ + "/" + name; }

  void StartServer(std::vector<std::string> overrides = {}) {
    WriteFile(Pki("tokens.yaml"), AllTokens());
    overrides.insert(overrides.end(), {"listen_address=127.0.0.1:0", "tls.cert_file=" + Pki("server.pem"),
                                       "tls.key_file=" + Pki("server.key"), "auth.tokens_file=" + Pki("tokens.yaml")});
    auto config = server::ParseConfig("", overrides);
    ASSERT_TRUE(config.ok()) << config.status();
    log_ = std::make_shared<CapturedLog>();
    auto s = server::AloftServer::Start(*config, std::make_shared<spdlog::logger>("test", log_));
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = *std::move(s);
    address_ = "127.0.0.1:" + std::to_string(server_->port());
  }

  std::shared_ptr<grpc::Channel> Channel(const std::string& cert = "", const std::string& key = "") const {
    grpc::SslCredentialsOptions ssl;
    std::ifstream ca(Pki("ca.pem"));
    ssl.pem_root_certs.assign(std::istreambuf_iterator<char>(ca), {});
    if (!cert.empty()) {
      std::ifstream c(cert), k(key);
      ssl.pem_cert_chain.assign(std::istreambuf_iterator<char>(c), {});
      ssl.pem_private_key.assign(std::istreambuf_iterator<char>(k), {});
    }
    return grpc::CreateChannel(address_, grpc::SslCredentials(ssl));
  }

  client::Client ClientWith(const std::string& token) const {
    client::ClientOptions options;
    options.token = token;
    options.tls.ca_file = Pki("ca.pem");
    options.timeout = std::chrono::seconds(10);
    auto c = client::Client::ConnectSecure(address_, options);
    EXPECT_TRUE(c.ok()) << c.status();
    return *std::move(c);
  }

  static std::string dir_;
  std::shared_ptr<CapturedLog> log_;
  std::unique_ptr<server::AloftServer> server_;
  std::string address_;
};
std::string SecurityTest::dir_;

// A call on the raw stub with `token` (none when empty).
void Prepare(grpc::ClientContext* ctx, const std::string& token) {
  ctx->set_deadline(std::chrono::system_clock::now() + 10s);
  if (!token.empty()) ctx->AddMetadata("authorization", "Bearer " + token);
}

// One call of every RPC that names a session, on `id`.
struct Rpc {
  const char* name;
  std::function<grpc::Status(v1::Planner::Stub&, grpc::ClientContext*, const std::string& id)> call;
};

std::vector<Rpc> SessionRpcs() {
  auto state = [](v1::State* s, double x) {
    s->mutable_position_m()->set_x(x);
    s->mutable_position_m()->set_y(10);
    s->mutable_position_m()->set_z(1.5);
  };
  return {
      {"GetSession",
       [](v1::Planner::Stub& stub, grpc::ClientContext* ctx, const std::string& id) {
         v1::GetSessionRequest r;
         r.set_session_id(id);
         v1::GetSessionResponse p;
         return stub.GetSession(ctx, r, &p);
       }},
      {"UploadPointCloud",
       [](v1::Planner::Stub& stub, grpc::ClientContext* ctx, const std::string& id) {
         v1::UploadPointCloudResponse p;
         auto writer = stub.UploadPointCloud(ctx, &p);
         const std::vector<Point3f> points = {Point3f(5, 5, 1), Point3f(6, 5, 1)};
         for (const auto& chunk : client::UploadChunks(id, points, {}, 1 << 20)) writer->Write(chunk);
         writer->WritesDone();
         return writer->Finish();
       }},
      {"LoadOccupancy",
       [](v1::Planner::Stub& stub, grpc::ClientContext* ctx, const std::string& id) {
         v1::LoadOccupancyRequest r;
         r.set_session_id(id);
         v1::LoadOccupancyResponse p;
         return stub.LoadOccupancy(ctx, r, &p);
       }},
      {"QueryDistance",
       [](v1::Planner::Stub& stub, grpc::ClientContext* ctx, const std::string& id) {
         v1::QueryDistanceRequest r;
         r.set_session_id(id);
         r.add_points_m()->set_x(1);
         v1::QueryDistanceResponse p;
         return stub.QueryDistance(ctx, r, &p);
       }},
      {"GetMapInfo",
       [](v1::Planner::Stub& stub, grpc::ClientContext* ctx, const std::string& id) {
         v1::GetMapInfoRequest r;
         r.set_session_id(id);
         v1::GetMapInfoResponse p;
         return stub.GetMapInfo(ctx, r, &p);
       }},
      {"FindCorridor",
       [](v1::Planner::Stub& stub, grpc::ClientContext* ctx, const std::string& id) {
         v1::FindCorridorRequest r;
         r.set_session_id(id);
         r.set_method(v1::SPHERES);
         v1::FindCorridorResponse p;
         return stub.FindCorridor(ctx, r, &p);
       }},
      {"PlanTrajectory",
       [](v1::Planner::Stub& stub, grpc::ClientContext* ctx, const std::string& id) {
         v1::PlanTrajectoryResponse p;
         return stub.PlanTrajectory(ctx, MinSnapRequest(id), &p);
       }},
      {"OptimizeTime",
       [](v1::Planner::Stub& stub, grpc::ClientContext* ctx, const std::string& id) {
         v1::OptimizeTimeRequest r;
         r.set_session_id(id);
         v1::OptimizeTimeResponse p;
         return stub.OptimizeTime(ctx, r, &p);
       }},
      {"Teach",
       [](v1::Planner::Stub& stub, grpc::ClientContext* ctx, const std::string& id) {
         v1::TeachResponse p;
         auto writer = stub.Teach(ctx, &p);
         v1::TeachChunk chunk;
         chunk.set_session_id(id);
         chunk.add_poses()->mutable_position_m()->set_x(2);
         writer->Write(chunk);
         writer->WritesDone();
         return writer->Finish();
       }},
      {"PlanRepeat",
       [state](v1::Planner::Stub& stub, grpc::ClientContext* ctx, const std::string& id) {
         v1::PlanRepeatRequest r;
         r.set_session_id(id);
         state(r.mutable_start(), 2);
         v1::PlanRepeatResponse p;
         return stub.PlanRepeat(ctx, r, &p);
       }},
      {"Replan",
       [state](v1::Planner::Stub& stub, grpc::ClientContext* ctx, const std::string& id) {
         v1::ReplanRequest r;
         r.set_session_id(id);
         state(r.mutable_current(), 2);
         v1::ReplanResponse p;
         return stub.Replan(ctx, r, &p);
       }},
      {"Navigate",
       [state](v1::Planner::Stub& stub, grpc::ClientContext* ctx, const std::string& id) {
         auto stream = stub.Navigate(ctx);
         v1::NavigateRequest m;
         m.set_session_id(id);
         state(m.mutable_odometry(), 2);
         m.mutable_goal_m()->set_x(18);
         m.mutable_goal_m()->set_y(10);
         m.mutable_goal_m()->set_z(1.5);
         stream->Write(m);
         stream->WritesDone();
         v1::NavigateResponse r;
         while (stream->Read(&r)) {
         }
         return stream->Finish();
       }},
      {"DeleteSession",  // last: the owner's call deletes it
       [](v1::Planner::Stub& stub, grpc::ClientContext* ctx, const std::string& id) {
         v1::DeleteSessionRequest r;
         r.set_session_id(id);
         v1::DeleteSessionResponse p;
         return stub.DeleteSession(ctx, r, &p);
       }},
  };
}

TEST(TokenTableTest, HashesAndParses) {
  // FIPS 180-2's first example, and the file's documented recipe.
  EXPECT_EQ(server::Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  int code = 0;
  const std::string shell = RunCommand(std::string("printf %s '") + kAlpha + "' | sha256sum", &code);
  ASSERT_EQ(code, 0);
  EXPECT_EQ(shell.substr(0, 64), server::Sha256Hex(kAlpha));

  const auto table = server::TokenTable::Parse(AllTokens());
  ASSERT_TRUE(table.ok()) << table.status();
  EXPECT_EQ(table->size(), 4u);
  const std::string bearer = std::string("Bearer ") + kAlphaDrone;
  const auto drone = table->Authenticate(&bearer, 1e9);
  ASSERT_TRUE(drone.ok()) << drone.status();
  EXPECT_EQ(drone->tenant, "alpha");
  EXPECT_EQ(drone->vehicle, "drone-1");

  for (const std::string& bad :
       {std::string("tokens:\n  - {tenant: a, sha256: abc}\n"),                          // not a SHA-256
        "tokens:\n  - {tenant: a, sha256: " + std::string(64, 'A') + "}\n",             // uppercase
        "tokens:\n  - {tenant: 'a b', sha256: " + server::Sha256Hex("x") + "}\n",       // a bad name
        "tokens:\n  - {tenant: a, sha256: " + server::Sha256Hex("x") + ", role: x}\n",  // an unknown key
        TokensYaml({Entry("a", "x"), Entry("b", "x")}),                                  // twice
        std::string("tokens: 3\n"), std::string("users: []\n"), std::string("tokens: [\n")}) {
    EXPECT_EQ(server::TokenTable::Parse(bad).status().code(), absl::StatusCode::kInvalidArgument) << bad;
  }
}

TEST_F(SecurityTest, EveryRpcRefusesACallWithoutAValidToken) {
  StartServer();
  auto stub = v1::Planner::NewStub(Channel());
  const std::string wrong = "not-a-token-of-this-server";
  for (const Rpc& rpc : SessionRpcs()) {
    for (const std::string& token : {std::string(), wrong, std::string(kExpired)}) {
      grpc::ClientContext ctx;
      Prepare(&ctx, token);
      const grpc::Status s = rpc.call(*stub, &ctx, "s-0000000000000000");
      EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << rpc.name << " token '" << token << "'";
      EXPECT_EQ(s.error_message().find(token.empty() ? "\x01" : token), std::string::npos) << s.error_message();
      EXPECT_EQ(s.error_message().find("alpha"), std::string::npos) << s.error_message();
    }
  }
  for (auto call : {+[](v1::Planner::Stub& s, grpc::ClientContext* ctx) {
                      v1::ListSessionsResponse p;
                      return s.ListSessions(ctx, {}, &p);
                    },
                    +[](v1::Planner::Stub& s, grpc::ClientContext* ctx) {
                      v1::CreateSessionRequest r;
                      *r.mutable_params() = BaseParams();
                      v1::CreateSessionResponse p;
                      return s.CreateSession(ctx, r, &p);
                    }}) {
    grpc::ClientContext ctx;
    Prepare(&ctx, "");
    EXPECT_EQ(call(*stub, &ctx).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  }
  {  // "Bearer" alone, and another scheme
    for (const std::string& header : {std::string("Bearer "), std::string("Basic ") + kAlpha}) {
      grpc::ClientContext ctx;
      ctx.AddMetadata("authorization", header);
      v1::ListSessionsResponse p;
      EXPECT_EQ(stub->ListSessions(&ctx, {}, &p).error_code(), grpc::StatusCode::UNAUTHENTICATED) << header;
    }
  }
  // Health stays reachable without a token, for orchestrators.
  auto health = grpc::health::v1::Health::NewStub(Channel());
  grpc::ClientContext ctx;
  Prepare(&ctx, "");
  grpc::health::v1::HealthCheckRequest hr;
  grpc::health::v1::HealthCheckResponse hp;
  ASSERT_TRUE(health->Check(&ctx, hr, &hp).ok());
  EXPECT_EQ(hp.status(), grpc::health::v1::HealthCheckResponse::SERVING);
  // And a valid token works.
  auto alpha = ClientWith(kAlpha).ListSessions();
  EXPECT_TRUE(alpha.ok()) << alpha.status();
}

TEST_F(SecurityTest, PlaintextAgainstTlsIsRefused) {
  StartServer();
  client::ClientOptions options;
  options.token = kAlpha;
  options.timeout = std::chrono::seconds(3);
  client::Client plain = client::Client::Connect(address_, options);
  const auto listed = plain.ListSessions();
  EXPECT_EQ(listed.status().code(), absl::StatusCode::kUnavailable) << listed.status();
}

TEST_F(SecurityTest, MutualTlsRefusesClientsWithoutACertificateOfItsCa) {
  StartServer({"tls.client_ca_file=" + Pki("ca.pem")});
  const auto list = [&](const std::shared_ptr<grpc::Channel>& channel) {
    auto stub = v1::Planner::NewStub(channel);
    grpc::ClientContext ctx;
    Prepare(&ctx, kAlpha);
    ctx.set_deadline(std::chrono::system_clock::now() + 3s);
    v1::ListSessionsResponse p;
    return stub->ListSessions(&ctx, {}, &p).error_code();
  };
  EXPECT_EQ(list(Channel()), grpc::StatusCode::UNAVAILABLE);  // no certificate
  EXPECT_EQ(list(Channel(Pki("other-client.pem"), Pki("other-client.key"))), grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(list(Channel(Pki("client.pem"), Pki("client.key"))), grpc::StatusCode::OK);

  // The client library over mutual TLS.
  client::ClientOptions options;
  options.token = kAlpha;
  options.tls = {Pki("ca.pem"), Pki("client.pem"), Pki("client.key"), ""};
  auto c = client::Client::ConnectSecure(address_, options);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_TRUE(c->ListSessions().ok());
  options.tls.key_file = "";
  EXPECT_EQ(client::Client::ConnectSecure(address_, options).status().code(), absl::StatusCode::kInvalidArgument);
}

// Another tenant's session id answers exactly as an unknown id, on every
// RPC, and nothing of it changes; its owner reaches it on every RPC.
TEST_F(SecurityTest, NoTenantReachesAnothersSession) {
  StartServer();
  client::Client alpha = ClientWith(kAlpha);
  v1::SessionParams params = ForestParams("alpha-1");
  auto info = alpha.CreateSession(params);
  ASSERT_TRUE(info.ok()) << info.status();
  const std::string id = info->session_id();
  ASSERT_TRUE(alpha.UploadPoints(id, {Point3f(5, 5, 1), Point3f(5, 6, 1)}).ok());
  // The session as its owner sees it once its strand is idle: GetMapInfo
  // runs after every task before it, and the served count is published
  // just after each task.
  const auto settled = [&] {
    auto map = alpha.GetMapInfo(id);
    EXPECT_TRUE(map.ok()) << map.status();
    std::this_thread::sleep_for(200ms);
    auto session = alpha.GetSession(id);
    EXPECT_TRUE(session.ok()) << session.status();
    return std::make_pair(map.ok() ? map->DebugString() : "", session.ok() ? session->requests_served() : 0);
  };
  const auto before = settled();

  auto stub = v1::Planner::NewStub(Channel());
  const std::string unknown = "s-00000000deadbeef";
  for (const Rpc& rpc : SessionRpcs()) {
    grpc::ClientContext foreign_ctx, unknown_ctx;
    Prepare(&foreign_ctx, kBeta);
    Prepare(&unknown_ctx, kBeta);
    const grpc::Status foreign = rpc.call(*stub, &foreign_ctx, id);
    const grpc::Status missing = rpc.call(*stub, &unknown_ctx, unknown);
    EXPECT_EQ(foreign.error_code(), grpc::StatusCode::NOT_FOUND) << rpc.name << ": " << foreign.error_message();
    EXPECT_EQ(missing.error_code(), grpc::StatusCode::NOT_FOUND) << rpc.name;
    EXPECT_EQ(absl::StrReplaceAll(foreign.error_message(), {{id, "ID"}}),
              absl::StrReplaceAll(missing.error_message(), {{unknown, "ID"}}))
        << rpc.name;
  }
  auto beta_list = ClientWith(kBeta).ListSessions();
  ASSERT_TRUE(beta_list.ok());
  EXPECT_TRUE(beta_list->empty());
  const auto after = settled();
  EXPECT_EQ(after.first, before.first);  // every layer as it was
  EXPECT_EQ(after.second, before.second + 1);  // only the owner's GetMapInfo ran on its strand

  // A vehicle's token reaches its own vehicle's sessions only.
  client::Client drone = ClientWith(kAlphaDrone);
  EXPECT_EQ(drone.GetSession(id).status().code(), absl::StatusCode::kPermissionDenied);
  EXPECT_EQ(drone.CreateSession(params).status().code(), absl::StatusCode::kPermissionDenied);
  params.set_vehicle("drone-1");
  auto own = drone.CreateSession(params);
  ASSERT_TRUE(own.ok()) << own.status();
  auto drone_list = drone.ListSessions();
  ASSERT_TRUE(drone_list.ok());
  ASSERT_EQ(drone_list->size(), 1u);
  EXPECT_EQ((*drone_list)[0].session_id(), own->session_id());
  auto alpha_list = alpha.ListSessions();
  ASSERT_TRUE(alpha_list.ok());
  EXPECT_EQ(alpha_list->size(), 2u);  // the tenant sees both

  // The owner's requests reach the session (whatever each then answers).
  for (const Rpc& rpc : SessionRpcs()) {
    grpc::ClientContext ctx;
    Prepare(&ctx, kAlpha);
    const grpc::Status s = rpc.call(*stub, &ctx, id);
    EXPECT_NE(s.error_code(), grpc::StatusCode::NOT_FOUND) << rpc.name << ": " << s.error_message();
    EXPECT_NE(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << rpc.name;
  }
  EXPECT_EQ(alpha.GetSession(id).status().code(), absl::StatusCode::kNotFound);  // DeleteSession ran
  EXPECT_THAT(log_->Text(), HasSubstr("tenant=beta"));
}

TEST_F(SecurityTest, QuotasHoldPerTenant) {
  StartServer({"tenants.max_sessions=2", "tenants.max_points=5"});
  client::Client alpha = ClientWith(kAlpha), beta = ClientWith(kBeta);
  auto a1 = alpha.CreateSession(BaseParams());
  auto a2 = alpha.CreateSession(BaseParams());
  ASSERT_TRUE(a1.ok() && a2.ok());
  const auto third = alpha.CreateSession(BaseParams());
  EXPECT_EQ(third.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(std::string(third.status().message()), HasSubstr("tenants.max_sessions"));
  auto b1 = beta.CreateSession(BaseParams());
  ASSERT_TRUE(b1.ok()) << b1.status();  // another tenant's room is its own

  const std::vector<Point3f> three = {Point3f(1, 1, 1), Point3f(2, 2, 1), Point3f(3, 3, 1)};
  ASSERT_TRUE(alpha.UploadPoints(a1->session_id(), three).ok());
  const auto over = alpha.UploadPoints(a2->session_id(), three);  // 6 > 5 over the tenant
  EXPECT_EQ(over.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(std::string(over.status().message()), HasSubstr("tenants.max_points"));
  EXPECT_TRUE(beta.UploadPoints(b1->session_id(), three).ok());
  auto a2_info = alpha.GetSession(a2->session_id());
  ASSERT_TRUE(a2_info.ok());
  EXPECT_EQ(a2_info->point_count(), 0u);  // the refused upload left nothing
}

// Queued requests per tenant: with one worker busy on alpha's long job,
// alpha's queue over both its sessions is full at one; beta's is its own.
TEST_F(SecurityTest, QueuedRequestsPerTenant) {
  StartServer({"worker_threads=1", "tenants.max_queued_requests=1"});
  client::Client alpha = ClientWith(kAlpha), beta = ClientWith(kBeta);
  auto a1 = alpha.CreateSession(BaseParams());
  auto a2 = alpha.CreateSession(BaseParams());
  auto b1 = beta.CreateSession(BaseParams());
  ASSERT_TRUE(a1.ok() && a2.ok() && b1.ok());
  auto stub = v1::Planner::NewStub(Channel());
  LongJob job(*stub, alpha, a1->session_id(), kAlpha);  // running: holds the worker, queues nothing
  const auto map_info = [&](const char* token, const std::string& id, std::unique_ptr<grpc::ClientContext>* ctx,
                            v1::GetMapInfoResponse* resp, grpc::Status* status, std::thread* t) {
    *ctx = std::make_unique<grpc::ClientContext>();
    Prepare(ctx->get(), token);
    *t = std::thread([&stub, ctx, id, resp, status] {
      v1::GetMapInfoRequest r;
      r.set_session_id(id);
      *status = stub->GetMapInfo(ctx->get(), r, resp);
    });
  };
  std::unique_ptr<grpc::ClientContext> c1, c2;
  v1::GetMapInfoResponse r1, r2;
  grpc::Status s1, s2;
  std::thread t1, t2;
  map_info(kAlpha, a2->session_id(), &c1, &r1, &s1, &t1);  // queued behind the long job: alpha's one
  std::this_thread::sleep_for(300ms);
  const auto refused = alpha.GetMapInfo(a1->session_id());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kResourceExhausted) << refused.status();
  EXPECT_THAT(std::string(refused.status().message()), HasSubstr("tenants.max_queued_requests"));
  map_info(kBeta, b1->session_id(), &c2, &r2, &s2, &t2);  // beta's queue is empty
  job.Cancel();
  t1.join();
  t2.join();
  EXPECT_TRUE(s1.ok()) << s1.error_message();
  EXPECT_TRUE(s2.ok()) << s2.error_message();
  EXPECT_TRUE(alpha.GetMapInfo(a1->session_id()).ok());  // the share comes back as requests run
}

// Revocation and expiry by SIGHUP, on the aloftd binary: a token taken
// out of the file stops working, one added starts, and a file that does not
// parse leaves the tokens in force.
TEST_F(SecurityTest, SighupReloadsTheTokens) {
  const std::string tokens = Pki("process-tokens.yaml");
  WriteFile(tokens, TokensYaml({Entry("alpha", kAlpha)}));
  const auto [pid, port] = testing_process::StartAloftd(
      ALOFTD_PATH, Pki("port"),
      {"--tls.cert_file=" + Pki("server.pem"), "--tls.key_file=" + Pki("server.key"), "--auth.tokens_file=" + tokens});
  ASSERT_GT(port, 0);
  address_ = "127.0.0.1:" + std::to_string(port);
  const auto code = [&](const char* token) { return ClientWith(token).ListSessions().status().code(); };
  EXPECT_EQ(code(kAlpha), absl::StatusCode::kOk);
  EXPECT_EQ(code(kBeta), absl::StatusCode::kUnauthenticated);

  const auto reload_until = [&](const char* token, absl::StatusCode want) {
    kill(pid, SIGHUP);
    for (int i = 0; i < 100 && code(token) != want; ++i) std::this_thread::sleep_for(50ms);
    return code(token);
  };
  WriteFile(tokens, TokensYaml({Entry("beta", kBeta)}));  // alpha revoked, beta added
  EXPECT_EQ(reload_until(kAlpha, absl::StatusCode::kUnauthenticated), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(code(kBeta), absl::StatusCode::kOk);

  WriteFile(tokens, "tokens: [\n");  // broken: beta stays
  kill(pid, SIGHUP);
  std::this_thread::sleep_for(300ms);
  EXPECT_EQ(code(kBeta), absl::StatusCode::kOk);

  // Expired by the clock: an entry whose expiry passes while it is in force.
  const double soon = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count() + 1.0;
  WriteFile(tokens, TokensYaml({Entry("beta", kBeta, ", expires_unix_s: " + std::to_string(soon))}));
  EXPECT_EQ(reload_until(kBeta, absl::StatusCode::kOk), absl::StatusCode::kOk);
  std::this_thread::sleep_for(1200ms);
  EXPECT_EQ(code(kBeta), absl::StatusCode::kUnauthenticated);

  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
}

}  // namespace
}  // namespace aloft
