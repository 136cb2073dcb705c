// aloftd as a child process, for tests that drive the binaries a user runs.
#pragma once

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace aloft::testing_process {

// A fresh folder <parent>/aloft-<what>-XXXXXX (mkdtemp fills in the X's)
// for a test's files; "" when none could be made.
inline std::string MakeTempDir(const std::string& what, const std::string& parent = "/tmp") {
  std::string pattern = parent + "/aloft-" + what + "-XXXXXX";
  return mkdtemp(pattern.data()) != nullptr ? pattern : "";
}
// Removes it with everything in it.
inline void RemoveTempDir(const std::string& dir) {
  std::error_code ignored;
  if (!dir.empty()) std::filesystem::remove_all(dir, ignored);
}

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

// A TCP connection to 127.0.0.1:port (the caller closes it), -1 when
// nothing accepts there.
inline int ConnectLoopback(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0) return fd;
  close(fd);
  return -1;
}

// Whether something accepts connections on the loopback port, polled for
// up to 10 s.
inline bool WaitForListener(int port) {
  for (int i = 0; i < 200; ++i) {
    if (const int fd = ConnectLoopback(port); fd >= 0) {
      close(fd);
      return true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return false;
}

// A loopback port nothing listens on now.
inline int FreeLoopbackPort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr);
  socklen_t len = sizeof addr;
  getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  close(fd);
  return ntohs(addr.sin_port);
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
