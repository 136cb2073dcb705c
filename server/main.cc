// aloftd: the aloft planning server.
//
//   aloftd [--config FILE] [--KEY=VALUE ...]
//
// Keys are those of the YAML file, dotted for nested ones
// (--sessions.idle_ttl_s=60). SIGTERM or SIGINT drains and exits 0;
// SIGHUP reads auth.tokens_file again.
#include <csignal>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include <pthread.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "server/config.h"
#include "server/process.h"
#include "server/server.h"

namespace {

void Usage(std::ostream& out) {
  out << "usage: aloftd [--config FILE] [--KEY=VALUE ...]\n\n"
         "Starts the aloft planning server. Configuration keys (YAML file or flags):\n"
      << aloft::server::ConfigHelp();
}

}  // namespace

int main(int argc, char** argv) {
  const auto startup = aloft::config::ReadStartup(argc, argv, "aloftd", Usage);
  if (const int* exit_code = std::get_if<int>(&startup)) return *exit_code;
  const auto& [command_line, config_text] = std::get<aloft::config::Startup>(startup);
  const auto config = aloft::server::ParseConfig(config_text, command_line.overrides);
  if (!config.ok()) {
    std::cerr << "aloftd: " << config.status().message() << "\n";
    return 2;
  }
  auto log = aloft::config::StderrLogger("aloftd", config->log_level);
  // Block the stop signals in every thread; this one waits for them.
  sigset_t stop_signals = aloft::config::BlockStopSignals();
  sigaddset(&stop_signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  // Replicas must not share session ids: an unset seed is drawn from the
  // system's entropy, and logged so that a run can be repeated.
  std::uint64_t seed = config->seed;
  if (seed == 0) {
    std::random_device entropy;
    seed = (static_cast<std::uint64_t>(entropy()) << 32 | entropy()) & 0x7fffffffffffffffULL;
    if (seed == 0) seed = 1;
  }
  log->info("seed {} (session ids, planner randomness)", seed);
  auto server = aloft::server::AloftServer::Start(*config, log, seed);
  if (!server.ok()) {
    log->error("{}", std::string(server.status().message()));
    return 1;
  }
  // Readers of a port file never see a partial one.
  const auto write_port = [](const std::string& path, int port) {
    if (path.empty()) return;
    const std::string tmp = path + ".tmp";
    std::ofstream(tmp) << port << "\n";
    std::rename(tmp.c_str(), path.c_str());
  };
  // The metrics' port first: a script that waits for port_file finds both.
  write_port(config->metrics_port_file, (*server)->metrics_port());
  write_port(config->port_file, (*server)->port());

  int signal_number = 0;
  while (sigwait(&stop_signals, &signal_number) == 0 && signal_number == SIGHUP) {
    if (config->tokens_file.empty()) {
      log->info("received SIGHUP; no auth.tokens_file to reload");
      continue;
    }
    const absl::StatusOr<std::size_t> tokens = (*server)->ReloadTokens();
    if (tokens.ok()) {
      log->info("received SIGHUP; {} tokens in force from {}", *tokens, config->tokens_file);
    } else {
      log->error("received SIGHUP; the tokens in force stay: {}", std::string(tokens.status().message()));
    }
  }
  log->info("received {}", signal_number == SIGTERM ? "SIGTERM" : "SIGINT");
  (*server)->Shutdown(std::chrono::duration<double>(config->shutdown_grace_s));
  return 0;
}
