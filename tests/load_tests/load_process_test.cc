// A short load run in the default test suite: aloftd and aloft-load as a
// user starts them, on loopback. Thresholds are loose on purpose: they
// catch a collapse (errors, lost streams, unbounded queueing, leaks of
// sessions), not noise.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <google/protobuf/struct.pb.h>
#include <google/protobuf/util/json_util.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "clients/cpp/client.h"
#include "tests/server/aloftd_process.h"

namespace aloft {
namespace {

using google::protobuf::Struct;
using google::protobuf::Value;

// GET http://127.0.0.1:port/metrics: the body, "" when it cannot connect.
std::string ScrapeMetrics(int port) {
  const int fd = testing_process::ConnectLoopback(port);
  if (fd < 0) return "";
  const std::string request = "GET /metrics HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n";
  (void)!write(fd, request.data(), request.size());
  std::string response;
  char buf[4096];
  for (ssize_t n; (n = read(fd, buf, sizeof buf)) > 0;) response.append(buf, static_cast<std::size_t>(n));
  close(fd);
  const auto body = response.find("\r\n\r\n");
  return body == std::string::npos ? "" : response.substr(body + 4);
}

// The value of the sample whose name and labels start `prefix` (labels in
// the exposition's order), 0 when there is none.
double Sample(const std::string& metrics, const std::string& prefix) {
  std::istringstream in(metrics);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind(prefix, 0) == 0) return std::stod(line.substr(line.rfind(' ') + 1));
  }
  return 0.0;
}

class LoadProcessTest : public ::testing::Test {
 protected:
  void Start(std::vector<std::string> flags) {
    dir_ = ::testing::TempDir() + "/load_process_" + std::to_string(getpid());
    std::filesystem::create_directories(dir_);
    std::remove((dir_ + "/metrics_port").c_str());
    flags.push_back("--metrics_address=127.0.0.1:0");
    flags.push_back("--metrics_port_file=" + dir_ + "/metrics_port");
    std::remove((dir_ + "/calls.jsonl").c_str());
    flags.push_back("--call_log=" + dir_ + "/calls.jsonl");
    const auto [pid, port] = testing_process::StartAloftd(ALOFTD_PATH, dir_ + "/port", flags);
    pid_ = pid;
    port_ = port;
    ASSERT_GT(port_, 0) << "aloftd did not start";
    std::ifstream(dir_ + "/metrics_port") >> metrics_port_;
    ASSERT_GT(metrics_port_, 0) << "aloftd wrote no metrics port";
  }
  void TearDown() override {
    if (pid_ > 0) {
      kill(pid_, SIGTERM);
      int status = 0;
      waitpid(pid_, &status, 0);
      EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "aloftd did not exit cleanly";
    }
  }
  // Runs aloft-load on `scenario` with `args`; the JSON it wrote.
  Struct Load(const std::string& scenario, const std::string& args) {
    const std::string out = dir_ + "/" + scenario + ".json";
    std::remove(out.c_str());
    int code = -1;
    const std::string log = testing_process::RunCommand(
        std::string(ALOFT_LOAD_PATH) + " --scenario " + ALOFT_SOURCE_DIR + "/load_tests/scenarios/" + scenario +
            ".yaml --server 127.0.0.1:" + std::to_string(port_) + " --server_pid " + std::to_string(pid_) + " --out " +
            out + " " + args,
        &code);
    EXPECT_EQ(code, 0) << log;
    std::ifstream in(out);
    std::stringstream text;
    text << in.rdbuf();
    Struct json;
    EXPECT_TRUE(google::protobuf::util::JsonStringToMessage(text.str(), &json).ok()) << text.str();
    std::cout << log;
    return json;
  }
  static double Num(const Struct& s, const std::string& key) {
    const auto it = s.fields().find(key);
    return it == s.fields().end() ? -1.0 : it->second.number_value();
  }
  static const Struct& Obj(const Struct& s, const std::string& key) {
    const auto it = s.fields().find(key);
    return it == s.fields().end() ? Struct::default_instance() : it->second.struct_value();
  }
  static double Percentile(const Struct& stats, double p) {
    const auto it = stats.fields().find("latencyDistribution");
    if (it == stats.fields().end()) return -1.0;
    for (const Value& v : it->second.list_value().values()) {
      if (Num(v.struct_value(), "percentage") == p) return Num(v.struct_value(), "latency");
    }
    return -1.0;
  }
  // The calls of `stats` whose code is not OK, by code.
  static std::map<std::string, double> Failures(const Struct& stats) {
    std::map<std::string, double> out;
    for (const auto& [code, n] : Obj(stats, "statusCodeDistribution").fields()) {
      if (code != "OK") out[code] = n.number_value();
    }
    return out;
  }
  static double CodeSum(const Struct& stats) {
    double sum = 0.0;
    for (const auto& [code, n] : Obj(stats, "statusCodeDistribution").fields()) sum += n.number_value();
    return sum;
  }

  std::string dir_;
  pid_t pid_ = 0;
  int port_ = 0;
  int metrics_port_ = 0;
};

// aloftd's Prometheus counters, scraped while aloft-load runs and after it,
// add up to what the generator sent (no warm-up: every call is counted).
TEST_F(LoadProcessTest, MetricsCountWhatTheGeneratorSent) {
  Start({"--log_level=warn", "--worker_threads=2", "--shutdown_grace_s=1"});
  const std::string get_session =
      "grpc_server_handled_total{grpc_code=\"OK\",grpc_method=\"GetSession\",grpc_service=\"aloft.v1.Planner\","
      "grpc_type=\"unary\"}";
  EXPECT_EQ(Sample(ScrapeMetrics(metrics_port_), get_session), 0.0);
  Struct tiny;
  std::thread load([&] { tiny = Load("tiny", "--load.rate_per_s=100 --load.warmup_s=0 --load.duration_s=3"); });
  std::this_thread::sleep_for(std::chrono::milliseconds(2000));
  const std::string during = ScrapeMetrics(metrics_port_);
  load.join();
  const std::string after = ScrapeMetrics(metrics_port_);
  // Mid-run: the scenario's 4 sessions exist and calls are being counted.
  EXPECT_EQ(Sample(during, "aloft_sessions "), 4.0) << during;
  EXPECT_EQ(Sample(during, "aloft_worker_threads "), 2.0);
  EXPECT_GT(Sample(during, get_session), 0.0);
  EXPECT_LT(Sample(during, get_session), Num(tiny, "count"));
  // After: every GetSession the generator sent, started and handled OK.
  EXPECT_EQ(Sample(after, get_session), Num(tiny, "count"));
  EXPECT_EQ(Sample(after, "grpc_server_started_total{grpc_method=\"GetSession\""), Num(tiny, "count"));
  EXPECT_EQ(Sample(after, "grpc_server_handling_seconds_count{grpc_method=\"GetSession\""), Num(tiny, "count"));
  // Set-up: a CreateSession and a minimum-snap plan per session, answered
  // SUCCESS; the sessions deleted at the end.
  EXPECT_EQ(Sample(after, "grpc_server_handled_total{grpc_code=\"OK\",grpc_method=\"CreateSession\""), 4.0);
  EXPECT_EQ(Sample(after, "aloft_plan_outcomes_total{grpc_method=\"PlanTrajectory\",outcome=\"SUCCESS\","
                          "planner=\"MIN_SNAP_WAYPOINTS\"}"),
            4.0);
  EXPECT_GT(Sample(after, "aloft_plan_stage_seconds_count{grpc_method=\"PlanTrajectory\",planner=\"MIN_SNAP_WAYPOINTS\","
                          "stage=\"verify\"}"),
            0.0);
  EXPECT_EQ(Sample(after, "aloft_sessions "), 0.0);
  EXPECT_GT(Sample(after, "aloft_worker_busy_seconds_total "), 0.0);

  // The JSON call log: one object per call, GetSession's as many as sent.
  std::ifstream calls(dir_ + "/calls.jsonl");
  int get_sessions = 0, plans = 0;
  for (std::string line; std::getline(calls, line);) {
    Struct call;
    ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(line, &call).ok()) << line;
    ASSERT_FALSE(call.fields().at("request_id").string_value().empty()) << line;
    EXPECT_GT(Num(call, "duration_ms"), 0.0) << line;
    EXPECT_EQ(call.fields().at("code").string_value(), "OK") << line;
    const std::string& method = call.fields().at("method").string_value();
    if (method == "GetSession") ++get_sessions;
    if (method == "PlanTrajectory") {
      ++plans;
      EXPECT_EQ(call.fields().at("outcome").string_value(), "SUCCESS") << line;
      EXPECT_THAT(call.fields().at("session").string_value(), ::testing::StartsWith("s-")) << line;
    }
  }
  EXPECT_EQ(get_sessions, Num(tiny, "count"));
  EXPECT_EQ(plans, 4);
}

TEST_F(LoadProcessTest, HoldsOfferedRatesAnswersEveryCallAndLeavesNoSession) {
  Start({"--log_level=warn", "--worker_threads=2", "--shutdown_grace_s=1"});
  // The service's own overhead at 100 calls/s: all answered OK, in time.
  Struct tiny = Load("tiny", "--load.rate_per_s=100 --load.warmup_s=0.5 --load.duration_s=3");
  EXPECT_EQ(Failures(tiny), (std::map<std::string, double>{}));
  EXPECT_EQ(CodeSum(tiny), Num(tiny, "count"));
  EXPECT_EQ(Num(tiny, "count"), Num(tiny, "sent"));
  EXPECT_GT(Num(tiny, "ok_rps"), 80.0);
  EXPECT_LT(Percentile(tiny, 99), 50e6);
  EXPECT_GT(Percentile(tiny, 50), 0.0);

  // The planning mix, well below saturation: every plan verified.
  Struct mix = Load("plan-mix", "--load.rate_per_s=6 --load.warmup_s=1 --load.duration_s=5 --sessions.count=3");
  EXPECT_EQ(Failures(mix), (std::map<std::string, double>{}));
  EXPECT_GT(Num(mix, "count"), 15.0);
  for (const auto& [rpc, stats] : Obj(mix, "rpcs").fields()) {
    for (const auto& [outcome, n] : Obj(stats.struct_value(), "outcomeDistribution").fields()) {
      EXPECT_EQ(outcome, "SUCCESS") << rpc << ": " << n.number_value();
    }
    // Planning calls report the server's stage times: what is left is overhead.
    EXPECT_GT(Percentile(Obj(stats.struct_value(), "overhead"), 50), 0.0) << rpc;
  }
  EXPECT_LT(Percentile(mix, 99), 2e9);
  EXPECT_TRUE(Obj(mix, "server").fields().at("sampled").bool_value());
  EXPECT_GT(Num(Obj(mix, "server"), "cpu_s"), 0.0);

  // Sessions that come and go, and vehicles on Navigate streams.
  Struct churn = Load("session-churn", "--load.rate_per_s=3 --load.warmup_s=0.5 --load.duration_s=3");
  EXPECT_EQ(Failures(churn), (std::map<std::string, double>{}));
  EXPECT_EQ(Num(Obj(Obj(churn, "rpcs"), "DeleteSession"), "count"), Num(Obj(Obj(churn, "rpcs"), "CreateSession"), "count"));
  Struct nav = Load("navigate", "--navigate.vehicles=3 --load.warmup_s=1 --load.duration_s=3");
  EXPECT_EQ(Num(nav, "streams"), 3.0);
  EXPECT_EQ(Num(nav, "streams_dropped"), 0.0);
  EXPECT_EQ(Num(Obj(nav, "stream_ends"), "OK"), 3.0);
  EXPECT_GE(Num(nav, "count"), 80.0);  // 3 vehicles x 10 Hz x 3 s, every message answered
  EXPECT_EQ(Failures(nav), (std::map<std::string, double>{}));

  // Everything aloft-load created, it deleted.
  client::Client client = client::Client::Connect("127.0.0.1:" + std::to_string(port_));
  absl::StatusOr<std::vector<v1::SessionInfo>> left = client.ListSessions();
  ASSERT_TRUE(left.ok()) << left.status();
  EXPECT_EQ(left->size(), 0u);
}

TEST_F(LoadProcessTest, ClosedLoopAndSweepReportTheirShape) {
  Start({"--log_level=warn", "--worker_threads=2", "--shutdown_grace_s=1"});
  Struct closed = Load("tiny", "--load.mode=closed --load.concurrency=4 --load.warmup_s=0.5 --load.duration_s=2");
  EXPECT_EQ(Num(closed, "concurrency"), 4.0);
  EXPECT_GT(Num(closed, "count"), 200.0);
  EXPECT_EQ(Failures(closed), (std::map<std::string, double>{}));

  const std::string svg = dir_ + "/sweep.svg";
  Struct sweep = Load("tiny", "--sweep --svg " + svg + " --sweep.start_per_s=50 --sweep.factor=2 --sweep.steps=3 "
                      "--sweep.step_s=1 --load.warmup_s=0.3");
  const auto& steps = sweep.fields().at("steps").list_value().values();
  ASSERT_EQ(steps.size(), 3u);  // GetSession at 50-200/s is far from saturation: every step ran
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(Num(steps[i].struct_value(), "offered_rps"), 50.0 * (1 << i));
  }
  EXPECT_GT(Num(sweep, "saturation_ok_rps"), 150.0);
  std::ifstream in(svg);
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_THAT(text.str(), ::testing::StartsWith("<svg"));
  EXPECT_THAT(text.str(), ::testing::HasSubstr("<polyline"));
}

// Overload: one worker, a queue of 4, FMM_BEZIER offered far beyond what
// it plans. The server refuses what it cannot queue (RESOURCE_EXHAUSTED)
// instead of queueing without bound; the calls it accepts are answered
// within their deadline; nothing fails otherwise.
TEST_F(LoadProcessTest, OverloadIsShedNotQueued) {
  Start({"--log_level=error", "--worker_threads=1", "--queue_capacity=4", "--shutdown_grace_s=1"});
  Struct over = Load("plan-mix", "--mix.min_snap=0 --mix.point_cloud_rrt=0 --mix.optimize_time=0 --mix.fmm_bezier=1 "
                     "--load.rate_per_s=150 --load.warmup_s=0.5 --load.duration_s=3 --sessions.count=8");
  const std::map<std::string, double> failures = Failures(over);
  ASSERT_TRUE(failures.count("RESOURCE_EXHAUSTED")) << "nothing was shed";
  for (const auto& [code, n] : failures) {
    EXPECT_TRUE(code == "RESOURCE_EXHAUSTED" || code == "DEADLINE_EXCEEDED") << code << " " << n;
  }
  const Struct& fmm = Obj(Obj(over, "rpcs"), "PlanTrajectory/FMM_BEZIER");
  EXPECT_GT(Num(Obj(fmm, "statusCodeDistribution"), "OK"), 5.0);
  // Every call ended within its 2 s deadline (plus the answer's way back).
  EXPECT_LT(Num(over, "slowest"), 2.5e9);
}

}  // namespace
}  // namespace aloft
