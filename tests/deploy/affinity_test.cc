// Session affinity across replicas: three aloftd behind nginx (Debian's,
// with deploy/proxy's route.conf and grpc.conf) on loopback. Sessions made
// through the proxy stay on the replica that holds them; stopping a replica
// moves only its sessions, which then answer NOT_FOUND until the client
// creates them again.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "clients/cpp/client.h"
#include "tests/server/aloftd_process.h"

namespace aloft {
namespace {

constexpr const char* kNginx = "/usr/sbin/nginx";

v1::SessionParams Params(const std::string& vehicle) {
  v1::SessionParams p;
  p.set_vehicle(vehicle);
  p.mutable_bounds()->mutable_max_m()->set_x(10);
  p.mutable_bounds()->mutable_max_m()->set_y(10);
  p.mutable_bounds()->mutable_max_m()->set_z(3);
  p.set_resolution_m(0.2);
  p.mutable_limits()->set_max_speed_mps(2);
  p.mutable_limits()->set_max_acceleration_mps2(2);
  return p;
}

class AffinityTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (access(kNginx, X_OK) != 0) GTEST_SKIP() << "nginx is not installed (scripts/setup.sh installs it)";
    dir_ = ::testing::TempDir() + "/affinity_" + std::to_string(getpid());
    std::filesystem::create_directories(dir_ + "/logs");
    for (int i = 0; i < 3; ++i) {
      const auto [pid, port] = testing_process::StartAloftd(ALOFTD_PATH, dir_ + "/port" + std::to_string(i),
                                                            {"--log_level=warn", "--shutdown_grace_s=1"});
      ASSERT_GT(port, 0) << "replica " << i << " did not start";
      replicas_.push_back({pid, port});
    }
    proxy_port_ = testing_process::FreeLoopbackPort();
    std::ofstream conf(dir_ + "/nginx.conf");
    conf << "daemon off;\nworker_processes 1;\npid " << dir_ << "/nginx.pid;\nerror_log " << dir_
         << "/logs/error.log warn;\nevents {}\nhttp {\n  access_log off;\n  client_body_temp_path " << dir_
         << "/logs;\n  upstream aloftd {\n    include " << ALOFT_SOURCE_DIR << "/deploy/proxy/route.conf;\n";
    for (const auto& r : replicas_) conf << "    server 127.0.0.1:" << r.port << " max_fails=1 fail_timeout=30s;\n";
    conf << "  }\n  server {\n    listen 127.0.0.1:" << proxy_port_ << " http2;\n    location / {\n      include "
         << ALOFT_SOURCE_DIR << "/deploy/proxy/grpc.conf;\n    }\n  }\n}\n";
    conf.close();
    nginx_ = testing_process::Spawn({kNginx, "-p", dir_, "-c", dir_ + "/nginx.conf"});
    // The channel connects once nginx listens (a channel tried too early
    // backs off for seconds).
    ASSERT_TRUE(testing_process::WaitForListener(proxy_port_)) << "nginx did not come up on port " << proxy_port_;
    client::ClientOptions options;
    options.timeout = std::chrono::duration<double>(5.0);
    proxy_ = std::make_unique<client::Client>(client::Client::Connect("127.0.0.1:" + std::to_string(proxy_port_), options));
    const absl::StatusOr<std::string> health = proxy_->CheckHealth();
    ASSERT_TRUE(health.ok()) << health.status();
  }
  void TearDown() override {
    if (nginx_ > 0) {
      kill(nginx_, SIGQUIT);
      waitpid(nginx_, nullptr, 0);
    }
    for (const auto& r : replicas_) {
      if (r.pid > 0 && kill(r.pid, SIGTERM) == 0) waitpid(r.pid, nullptr, 0);
    }
  }
  // The replica that holds each session, from every live replica's own list.
  std::map<std::string, int> Holders() {
    std::map<std::string, int> out;
    for (int i = 0; i < static_cast<int>(replicas_.size()); ++i) {
      if (replicas_[i].pid <= 0) continue;
      client::Client direct = client::Client::Connect("127.0.0.1:" + std::to_string(replicas_[i].port));
      absl::StatusOr<std::vector<v1::SessionInfo>> list = direct.ListSessions();
      EXPECT_TRUE(list.ok()) << list.status();
      if (!list.ok()) continue;
      for (const v1::SessionInfo& s : *list) {
        EXPECT_FALSE(out.count(s.session_id())) << s.session_id() << " on two replicas";
        out[s.session_id()] = i;
      }
    }
    return out;
  }

  struct Replica {
    pid_t pid;
    int port;
  };
  std::string dir_;
  std::vector<Replica> replicas_;
  pid_t nginx_ = 0;
  int proxy_port_ = 0;
  std::unique_ptr<client::Client> proxy_;
};

TEST_F(AffinityTest, SessionsStayOnTheirReplicaAndOnlyAStoppedOnesMove) {
  // 30 vehicles' sessions, created through the proxy.
  std::map<std::string, std::string> vehicle_of;  // session id -> vehicle
  for (int v = 0; v < 30; ++v) {
    const std::string vehicle = "vehicle-" + std::to_string(v);
    absl::StatusOr<v1::SessionInfo> info = proxy_->CreateSession(Params(vehicle));
    ASSERT_TRUE(info.ok()) << info.status();
    vehicle_of[info->session_id()] = vehicle;
  }
  std::map<std::string, int> holder = Holders();
  ASSERT_EQ(holder.size(), 30u);
  std::map<int, int> per_replica;
  for (const auto& [id, r] : holder) ++per_replica[r];
  EXPECT_EQ(per_replica.size(), 3u) << "every replica holds some of the 30 sessions";
  // Every later call of each session lands on its replica: calls through
  // the proxy find their session (another replica would answer NOT_FOUND),
  // and each replica served exactly its own sessions' calls.
  for (int round = 0; round < 3; ++round) {
    for (const auto& [id, vehicle] : vehicle_of) {
      absl::StatusOr<v1::SessionInfo> got = proxy_->GetSession(id);
      ASSERT_TRUE(got.ok()) << id << " (" << vehicle << "): " << got.status();
      EXPECT_EQ(got->params().vehicle(), vehicle);
    }
  }
  EXPECT_EQ(Holders(), holder);
  // The CLI, a process of its own, reaches each session by its vehicle's
  // routing key (--route); without one nginx balances round-robin, and a
  // call finds its session only when it happens on its replica.
  int unrouted_found = 0;
  for (const auto& [id, vehicle] : vehicle_of) {
    int code = -1;
    testing_process::RunCommand(std::string(ALOFT_CLI_PATH) + " --server 127.0.0.1:" + std::to_string(proxy_port_) +
                                    " session get " + id,
                                &code);
    unrouted_found += code == 0 ? 1 : 0;
  }
  EXPECT_LT(unrouted_found, 30) << "calls without a route all found their session: the route proves nothing";
  for (const auto& [id, vehicle] : vehicle_of) {
    int code = -1;
    const std::string out = testing_process::RunCommand(std::string(ALOFT_CLI_PATH) + " --server 127.0.0.1:" +
                                                            std::to_string(proxy_port_) + " --route " + vehicle +
                                                            " session get " + id,
                                                        &code);
    EXPECT_EQ(code, 0) << vehicle << ": " << out;
    EXPECT_THAT(out, ::testing::HasSubstr(id));
  }

  // Stop the replica with the most sessions: only its sessions move.
  int stopped = 0;
  for (const auto& [r, n] : per_replica) {
    if (n > per_replica[stopped]) stopped = r;
  }
  kill(replicas_[stopped].pid, SIGTERM);
  waitpid(replicas_[stopped].pid, nullptr, 0);
  replicas_[stopped].pid = 0;
  int lost = 0;
  for (const auto& [id, vehicle] : vehicle_of) {
    absl::StatusOr<v1::SessionInfo> got = proxy_->GetSession(id);
    if (holder.at(id) == stopped) {
      ++lost;
      EXPECT_EQ(got.status().code(), absl::StatusCode::kNotFound) << id << ": " << got.status();
      // The client creates it again, under the same vehicle: it lands on
      // a live replica, and stays there.
      absl::StatusOr<v1::SessionInfo> again = proxy_->CreateSession(Params(vehicle));
      ASSERT_TRUE(again.ok()) << again.status();
      EXPECT_TRUE(proxy_->GetSession(again->session_id()).ok());
    } else {
      EXPECT_TRUE(got.ok()) << id << " moved though its replica " << holder.at(id) << " is up: " << got.status();
    }
  }
  EXPECT_EQ(lost, per_replica[stopped]);
  const std::map<std::string, int> after = Holders();
  EXPECT_EQ(after.size(), 30u);  // the 30 - lost that stayed, and the lost ones made again
  for (const auto& [id, r] : holder) {
    if (r != stopped) {
      EXPECT_EQ(after.at(id), r) << id;
    }
  }
}

}  // namespace
}  // namespace aloft
