// aloftd as a child process, for tests that drive the binaries a user runs.
#pragma once

#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace aloft::testing_process {

// Runs a shell command; its stdout and stderr, and its exit code in
// *exit_code (-1 when it did not exit normally).
inline std::string RunCommand(const std::string& command, int* exit_code) {
  std::string out;
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  char buf[512];
  while (pipe && fgets(buf, sizeof buf, pipe)) out += buf;
  const int status = pipe ? pclose(pipe) : -1;
  *exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return out;
}

// Starts argv[0] with `argv` as a child process; its pid.
inline pid_t Spawn(std::vector<std::string> argv) {
  const pid_t pid = fork();
  if (pid == 0) {
    std::vector<char*> args;
    for (auto& a : argv) args.push_back(a.data());
    args.push_back(nullptr);
    execv(args[0], args.data());
    _exit(127);
  }
  return pid;
}

// Starts the aloftd at `aloftd_path` on a free loopback port with `extra`
// flags; returns its pid and the port it wrote (0 if it wrote none within
// 10 s).
inline std::pair<pid_t, int> StartAloftd(const std::string& aloftd_path, const std::string& port_file,
                                         const std::vector<std::string>& extra) {
  std::remove(port_file.c_str());
  std::vector<std::string> args = {aloftd_path, "--listen_address=127.0.0.1:0", "--port_file=" + port_file};
  args.insert(args.end(), extra.begin(), extra.end());
  const pid_t pid = Spawn(std::move(args));
  int port = 0;
  for (int i = 0; i < 200 && port == 0 && pid > 0; ++i) {
    std::ifstream in(port_file);
    if (!(in >> port)) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return {pid, port};
}

}  // namespace aloft::testing_process
