// aloftd: the aloft planning server.
//
//   aloftd [--config FILE] [--KEY=VALUE ...]
//
// Keys are those of the YAML file, dotted for nested ones
// (--sessions.idle_ttl_s=60). SIGTERM or SIGINT drains and exits 0.
#include <csignal>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include <pthread.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "server/config.h"
#include "server/config_keys.h"
#include "server/server.h"

namespace {

void Usage(std::ostream& out) {
  out << "usage: aloftd [--config FILE] [--KEY=VALUE ...]\n\n"
         "Starts the aloft planning server. Configuration keys (YAML file or flags):\n"
      << aloft::server::ConfigHelp();
}

}  // namespace

int main(int argc, char** argv) {
  const auto command_line = aloft::config::ParseCommandLine(argc, argv);
  if (!command_line.ok()) {
    std::cerr << "aloftd: " << command_line.status().message() << "\n\n";
    Usage(std::cerr);
    return 2;
  }
  if (command_line->help) {
    Usage(std::cout);
    return 0;
  }
  const auto config = aloft::server::LoadConfig(command_line->config_path, command_line->overrides);
  if (!config.ok()) {
    std::cerr << "aloftd: " << config.status().message() << "\n";
    return 2;
  }

  auto log = spdlog::stderr_color_mt("aloftd");
  log->set_level(spdlog::level::from_str(config->log_level));
  log->set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%l%$ %v");

  // Block the stop signals in every thread; this one waits for them.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  auto server = aloft::server::AloftServer::Start(*config, log);
  if (!server.ok()) {
    log->error("{}", std::string(server.status().message()));
    return 1;
  }
  if (!config->port_file.empty()) {
    const std::string tmp = config->port_file + ".tmp";
    std::ofstream(tmp) << (*server)->port() << "\n";
    std::rename(tmp.c_str(), config->port_file.c_str());  // readers never see a partial file
  }

  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
  log->info("received {}", signal_number == SIGTERM ? "SIGTERM" : "SIGINT");
  (*server)->Shutdown(std::chrono::duration<double>(config->shutdown_grace_s));
  return 0;
}
