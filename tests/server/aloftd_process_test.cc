// The aloftd binary itself: start-up on a free port, a call through a real
// channel, the CLI's health check, graceful exit 0 on SIGTERM, SIGKILL in
// the middle of an `aloft fly` flight, and refusal of bad configuration.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "clients/cpp/client.h"
#include "tests/server/aloftd_process.h"

namespace aloft {
namespace {

using ::testing::HasSubstr;
using namespace std::chrono_literals;

using testing_process::RunCommand;

std::pair<pid_t, int> StartAloftd(const std::string& port_file, const std::vector<std::string>& extra) {
  return testing_process::StartAloftd(ALOFTD_PATH, port_file, extra);
}

TEST(AloftdProcessTest, ServesAndExitsCleanlyOnSigterm) {
  const std::string port_file =
      ::testing::TempDir() + "/aloftd_port_" + std::to_string(getpid());
  const auto [pid, port] = StartAloftd(port_file, {"--log_level=warn", "--shutdown_grace_s=1"});
  ASSERT_GT(pid, 0);
  ASSERT_GT(port, 0) << "aloftd did not write its port";

  client::Client client = client::Client::Connect("127.0.0.1:" + std::to_string(port));
  v1::SessionParams params;
  params.mutable_bounds()->mutable_max_m()->set_x(10);
  params.mutable_bounds()->mutable_max_m()->set_y(10);
  params.mutable_bounds()->mutable_max_m()->set_z(3);
  params.set_resolution_m(0.1);
  params.mutable_limits()->set_max_speed_mps(1);
  params.mutable_limits()->set_max_acceleration_mps2(1);
  EXPECT_TRUE(client.CreateSession(params).ok());

  // The CLI's health check, as a container's probe runs it.
  const std::string server = " --server 127.0.0.1:" + std::to_string(port);
  int code = -1;
  std::string out = RunCommand(std::string(ALOFT_CLI_PATH) + server + " health", &code);
  EXPECT_EQ(code, 0) << out;
  EXPECT_THAT(out, HasSubstr("\"status\": \"SERVING\""));
  out = RunCommand(std::string(ALOFT_CLI_PATH) + server + " health aloft.v1.Planner", &code);
  EXPECT_EQ(code, 0) << out;
  out = RunCommand(std::string(ALOFT_CLI_PATH) + server + " health no.such.Service", &code);
  EXPECT_NE(code, 0) << out;
  EXPECT_THAT(out, HasSubstr("NOT_FOUND"));

  ASSERT_EQ(kill(pid, SIGTERM), 0);
  int status = 0;
  for (int i = 0; i < 200; ++i) {
    if (waitpid(pid, &status, WNOHANG) == pid) break;
    std::this_thread::sleep_for(50ms);
  }
  ASSERT_TRUE(WIFEXITED(status)) << "aloftd did not exit within 10 s of SIGTERM";
  EXPECT_EQ(WEXITSTATUS(status), 0);
  std::remove(port_file.c_str());
}

// Teach and repeat as a user runs them: aloftd started, the CLI makes a
// forest, a session, uploads the forest, teaches a path from a file (out to
// x = 13 m, back to 10, on to 19: a loop the corridor removes) and flies it
// with `repeat`: a verified trajectory.
TEST(AloftdProcessTest, TeachAndRepeatFromTheCli) {
  const std::string dir = ::testing::TempDir() + "/aloft_teach_" + std::to_string(getpid());
  ASSERT_EQ(std::system(("mkdir -p " + dir).c_str()), 0);
  const auto [pid, port] = StartAloftd(dir + "/port", {"--log_level=warn", "--shutdown_grace_s=1"});
  ASSERT_GT(pid, 0);
  ASSERT_GT(port, 0) << "aloftd did not write its port";
  const std::string cli = std::string(ALOFT_CLI_PATH) + " --server 127.0.0.1:" + std::to_string(port);
  int code = -1;
  std::string out = RunCommand(std::string(ALOFT_CLI_PATH) + " forest --out " + dir +
                                   "/forest.ply --seed 3 --pillars 60 --bounds 0,0,0,20,20,4 --lane '1,10,1.5;19,10,1.5'",
                               &code);
  ASSERT_EQ(code, 0) << out;
  out = RunCommand(cli + " session create --bounds 0,0,0,20,20,4 --resolution 0.2 --radius 0.25 --layers raw,esdf", &code);
  ASSERT_EQ(code, 0) << out;
  const std::size_t at = out.find("\"session_id\": \"");
  ASSERT_NE(at, std::string::npos) << out;
  const std::string id = out.substr(at + 15, out.find('"', at + 15) - (at + 15));
  out = RunCommand(cli + " upload --session " + id + " " + dir + "/forest.ply", &code);
  ASSERT_EQ(code, 0) << out;
  {
    std::ofstream path(dir + "/path.txt");
    for (int i = 0; i <= 240; ++i) path << 1 + 0.05 * i << " 10 1.5\n";
    for (int i = 1; i <= 60; ++i) path << 13 - 0.05 * i << " 10 1.5\n";
    for (int i = 1; i <= 180; ++i) path << 10 + 0.05 * i << " 10 1.5\n";
  }
  out = RunCommand(cli + " teach --session " + id + " " + dir + "/path.txt", &code);
  ASSERT_EQ(code, 0) << out;
  EXPECT_THAT(out, HasSubstr("taught by 481 poses"));
  out = RunCommand(cli + " repeat --session " + id + " --start 1,10,1.5", &code);
  EXPECT_EQ(code, 0) << out;
  EXPECT_THAT(out, HasSubstr("\"outcome\": \"SUCCESS\""));
  EXPECT_THAT(out, HasSubstr("\"passed\": true"));
  // A pose inside no map: the stream is refused with the reason.
  {
    std::ofstream bad(dir + "/bad.txt");
    bad << "1 10 1.5\n40 10 1.5\n";
  }
  out = RunCommand(cli + " teach --session " + id + " " + dir + "/bad.txt", &code);
  EXPECT_NE(code, 0) << out;
  EXPECT_THAT(out, HasSubstr("OUT_OF_RANGE"));
  // The whole of ch. 7 closed loop, as a user runs it: a weaving path taught
  // in the simulator's short forest, two columns stood on its repeat
  // trajectory, the repeat flight round them to the path's end.
  {
    std::ofstream weave(dir + "/weave.txt");
    weave << "3 5 1.5\n8 4 1.5\n12 6 1.5\n17 5 1.5\n";
  }
  out = RunCommand(cli + " fly --teach " + dir + "/weave.txt --world short --seed 4 --max-flight-s 30", &code);
  EXPECT_EQ(code, 0) << out;
  EXPECT_THAT(out, HasSubstr("2 columns stood on the repeat trajectory"));
  EXPECT_THAT(out, HasSubstr("\"reached\": true"));
  EXPECT_THAT(out, HasSubstr("\"collisions\": 0"));
  EXPECT_THAT(out, HasSubstr("\"trajectories_refused\": 0"));
  out = RunCommand(cli + " fly --teach " + dir + "/missing.txt", &code);
  EXPECT_NE(code, 0) << out;
  EXPECT_THAT(out, HasSubstr("cannot read"));
  ASSERT_EQ(kill(pid, SIGTERM), 0);
  int status = 0;
  for (int i = 0; i < 200 && waitpid(pid, &status, WNOHANG) != pid; ++i) std::this_thread::sleep_for(50ms);
  EXPECT_TRUE(WIFEXITED(status));
  ASSERT_EQ(std::system(("rm -rf " + dir).c_str()), 0);
}

// aloftd killed with SIGKILL in the middle of `aloft fly` (the simulator
// and the bridge in the CLI's process, lockstep): the flight ends at its
// time limit in HOLD, without a collision and without the vehicle ever
// losing its setpoint stream.
TEST(AloftdProcessTest, SigkilledMidFlightTheVehicleHolds) {
  const std::string port_file = ::testing::TempDir() + "/aloftd_fly_port_" + std::to_string(getpid());
  const auto [pid, port] = StartAloftd(port_file, {"--log_level=warn"});
  ASSERT_GT(pid, 0);
  ASSERT_GT(port, 0) << "aloftd did not write its port";
  const pid_t child = pid;  // a structured binding is not capturable in C++17
  std::thread killer([child] {
    std::this_thread::sleep_for(1500ms);  // a few seconds into the flight (lockstep runs faster than real time)
    kill(child, SIGKILL);
  });
  int code = -1;
  const std::string out = RunCommand(std::string(ALOFT_CLI_PATH) + " --server 127.0.0.1:" + std::to_string(port) +
                                         " fly --world short --seed 3 --max-flight-s 20",
                                     &code);
  killer.join();
  int status = 0;
  waitpid(pid, &status, 0);
  EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL);
  EXPECT_EQ(code, 1) << out;  // the goal was not reached
  EXPECT_THAT(out, HasSubstr("\"reached\": false"));
  EXPECT_THAT(out, HasSubstr("\"collisions\": 0,"));
  EXPECT_THAT(out, HasSubstr("\"failsafes\": 0,"));
  EXPECT_THAT(out, HasSubstr("\"trajectories_refused\": 0"));
  EXPECT_THAT(out, ::testing::Not(HasSubstr("\"replans\": 0,"))) << "killed before the first plan";
  EXPECT_THAT(out, HasSubstr("\"reconnects\": ")) << out;
  std::remove(port_file.c_str());
}

TEST(AloftdProcessTest, RefusesBadConfigurationByName) {
  int code = 0;
  std::string out = RunCommand(std::string(ALOFTD_PATH) + " --worker_treads=4", &code);
  EXPECT_EQ(code, 2);
  EXPECT_THAT(out, HasSubstr("unknown config key 'worker_treads'"));
  out = RunCommand(std::string(ALOFTD_PATH) + " --sessions.idle_ttl_s=0", &code);
  EXPECT_EQ(code, 2);
  EXPECT_THAT(out, HasSubstr("'sessions.idle_ttl_s'"));
  out = RunCommand(std::string(ALOFTD_PATH) + " --config /nonexistent.yaml", &code);
  EXPECT_EQ(code, 2);
  EXPECT_THAT(out, HasSubstr("/nonexistent.yaml"));
  out = RunCommand(std::string(ALOFTD_PATH) + " --help", &code);
  EXPECT_EQ(code, 0);
  EXPECT_THAT(out, HasSubstr("--sessions.max_points=VALUE"));
}

}  // namespace
}  // namespace aloft
