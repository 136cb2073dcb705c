#include "server/process.h"

#include <iostream>

#include <pthread.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

namespace aloft::config {

std::variant<Startup, int> ReadStartup(int argc, const char* const* argv, const std::string& program,
                                       const std::function<void(std::ostream&)>& usage) {
  absl::StatusOr<CommandLine> command_line = ParseCommandLine(argc, argv);
  if (!command_line.ok()) {
    std::cerr << program << ": " << command_line.status().message() << "\n\n";
    usage(std::cerr);
    return 2;
  }
  if (command_line->help) {
    usage(std::cout);
    return 0;
  }
  Startup out;
  out.command_line = *std::move(command_line);
  if (!out.command_line.config_path.empty()) {
    absl::StatusOr<std::string> text = ReadConfigFile(out.command_line.config_path);
    if (!text.ok()) {
      std::cerr << program << ": " << text.status().message() << "\n";
      return 2;
    }
    out.config_text = *std::move(text);
  }
  return out;
}

std::shared_ptr<spdlog::logger> StderrLogger(const std::string& program, const std::string& level) {
  auto log = spdlog::stderr_color_mt(program);
  log->set_level(spdlog::level::from_str(level));
  log->set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ %v");
  return log;
}

sigset_t BlockStopSignals() {
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);
  return stop_signals;
}

}  // namespace aloft::config
