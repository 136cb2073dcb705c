// What aloftd, aloft-bridge and aloft-sim do alike at start-up: read the
// command line (--config FILE, --help, --KEY=VALUE) and the configuration
// text, log to stderr, and leave SIGTERM and SIGINT to the thread that
// waits for them.
#pragma once

#include <csignal>
#include <functional>
#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <variant>

#include <spdlog/logger.h>

#include "server/config_keys.h"

namespace aloft::config {

// The command line and the configuration file's text, or the exit code
// main should return: 0 after printing usage for --help, 2 (with the
// message and usage on stderr) for a bad argument or an unreadable file.
struct Startup {
  CommandLine command_line;
  std::string config_text;
};
std::variant<Startup, int> ReadStartup(int argc, const char* const* argv, const std::string& program,
                                       const std::function<void(std::ostream&)>& usage);

// A stderr logger named `program`, at `level`, with aloft's line format.
std::shared_ptr<spdlog::logger> StderrLogger(const std::string& program, const std::string& level);

// Blocks SIGTERM and SIGINT in this thread and the threads it starts
// afterwards; returns the set, for sigwait or sigtimedwait.
sigset_t BlockStopSignals();

}  // namespace aloft::config
