// aloftd as a library: the same object runs in the daemon and in-process in
// the contract tests.
#pragma once

#include <chrono>
#include <memory>

#include <grpcpp/grpcpp.h>
#include <spdlog/logger.h>

#include "absl/status/statusor.h"
#include "server/auth.h"
#include "server/config.h"
#include "server/metrics.h"
#include "server/service.h"
#include "server/session.h"
#include "server/store/session_store.h"
#include "server/worker_pool.h"

namespace aloft::server {

class AloftServer {
 public:
  // Restores the stored sessions (store.sqlite_path), binds, starts the
  // workers and the session reaper. UNAVAILABLE when the address cannot be
  // bound or the store cannot be opened.
  static absl::StatusOr<std::unique_ptr<AloftServer>> Start(const Config& config,
                                                            std::shared_ptr<spdlog::logger> log,
                                                            std::uint64_t seed = 1);
  ~AloftServer();

  int port() const { return port_; }
  // A channel to this server inside the process (tests, fuzzing).
  std::shared_ptr<grpc::Channel> InProcessChannel() { return server_->InProcessChannel(grpc::ChannelArguments()); }
  int metrics_port() const { return metrics_.port(); }  // 0 without metrics_address
  const Metrics& metrics() const { return metrics_; }
  const Config& config() const { return config_; }

  // Reads auth.tokens_file again (SIGHUP); on error the tokens in force
  // stay. The count of tokens now in force.
  absl::StatusOr<std::size_t> ReloadTokens() { return auth_->Reload(); }

  // Graceful stop: health NOT_SERVING, new calls refused, in-flight calls get
  // `grace` to finish and are then cancelled (their planners see the cancel
  // through their StopCondition); then the workers are joined. Idempotent.
  void Shutdown(std::chrono::duration<double> grace);

 private:
  AloftServer(const Config& config, std::shared_ptr<spdlog::logger> log, std::shared_ptr<spdlog::logger> call_log,
              std::unique_ptr<Authenticator> auth, std::unique_ptr<SessionStore> store, std::uint64_t seed);

  const Config config_;
  std::shared_ptr<spdlog::logger> log_;
  std::unique_ptr<Authenticator> auth_;
  std::unique_ptr<SessionStore> store_;  // nullptr: memory only
  SessionManager sessions_;
  WorkerPool pool_;
  Metrics metrics_;
  PlannerService service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  bool stopped_ = false;
};

}  // namespace aloft::server
