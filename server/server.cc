#include "server/server.h"

#include <fstream>
#include <sstream>

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/sinks/basic_file_sink.h>
#include <spdlog/spdlog.h>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "server/store/restore.h"

namespace aloft::server {

AloftServer::AloftServer(const Config& config, std::shared_ptr<spdlog::logger> log,
                         std::shared_ptr<spdlog::logger> call_log, std::unique_ptr<Authenticator> auth,
                         std::unique_ptr<SessionStore> store, std::uint64_t seed)
    : config_(config),
      log_(std::move(log)),
      auth_(std::move(auth)),
      store_(std::move(store)),
      sessions_(config.sessions, seed, config.tenants),
      pool_(config.worker_threads, static_cast<std::size_t>(config.queue_capacity)),
      metrics_(sessions_, pool_, config.queue_capacity),
      service_(config, sessions_, pool_, metrics_, *auth_, store_.get(), log_, std::move(call_log)) {}

namespace {

absl::StatusOr<std::string> ReadPem(const std::string& key, const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  if (in) text << in.rdbuf();
  if (!in || text.str().empty()) {
    return absl::NotFoundError(absl::StrFormat("cannot read %s '%s'", key, path));
  }
  return text.str();
}

// TLS from the config's PEM files (mutual with tls.client_ca_file), else
// plaintext, which ParseConfig allowed on this address.
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> Credentials(const TlsConfig& tls) {
  if (!tls.enabled()) return grpc::InsecureServerCredentials();
  grpc::SslServerCredentialsOptions options(tls.client_ca_file.empty()
                                                ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                                                : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  grpc::SslServerCredentialsOptions::PemKeyCertPair pair;
  ALOFT_ASSIGN_OR_RETURN(pair.cert_chain, ReadPem("tls.cert_file", tls.cert_file));
  ALOFT_ASSIGN_OR_RETURN(pair.private_key, ReadPem("tls.key_file", tls.key_file));
  options.pem_key_cert_pairs.push_back(std::move(pair));
  if (!tls.client_ca_file.empty()) {
    ALOFT_ASSIGN_OR_RETURN(options.pem_root_certs, ReadPem("tls.client_ca_file", tls.client_ca_file));
  }
  return grpc::SslServerCredentials(options);
}

}  // namespace

absl::StatusOr<std::unique_ptr<AloftServer>> AloftServer::Start(const Config& config,
                                                                std::shared_ptr<spdlog::logger> log,
                                                                std::uint64_t seed) {
  std::shared_ptr<spdlog::logger> call_log;
  if (!config.call_log.empty()) {
    try {
      call_log = std::make_shared<spdlog::logger>(
          "aloftd-calls", std::make_shared<spdlog::sinks::basic_file_sink_mt>(config.call_log));
    } catch (const spdlog::spdlog_ex& e) {
      return absl::UnavailableError(absl::StrFormat("cannot open call_log '%s': %s", config.call_log, e.what()));
    }
    call_log->set_pattern("%v");
    call_log->flush_on(spdlog::level::info);
  }
  ALOFT_ASSIGN_OR_RETURN(std::unique_ptr<Authenticator> auth, Authenticator::Create(config.tokens_file));
  ALOFT_ASSIGN_OR_RETURN(const std::shared_ptr<grpc::ServerCredentials> credentials, Credentials(config.tls));
  std::unique_ptr<SessionStore> store;
  if (!config.store_path.empty()) {
    ALOFT_ASSIGN_OR_RETURN(store, OpenSqliteStore(config.store_path));
  } else if (!config.redis_address.empty()) {
    // This server's name as the owner of what it creates or loads.
    ALOFT_ASSIGN_OR_RETURN(store, OpenRedisStore(config.redis_address, config.redis_prefix,
                                                 absl::StrFormat("aloftd-%016x", seed * 0x9e3779b97f4a7c15ULL)));
  }
  std::unique_ptr<AloftServer> s(
      new AloftServer(config, std::move(log), std::move(call_log), std::move(auth), std::move(store), seed));
  if (s->store_ && s->store_->shared()) {
    s->log_->info("sessions in {}, restored on their first call", s->store_->Describe());
  } else if (s->store_) {
    ALOFT_ASSIGN_OR_RETURN(const RestoreReport restored, RestoreSessions(*s->store_, s->sessions_, *s->log_));
    s->log_->info("restored {} sessions ({} records, {} points) from {} in {:.3f} s{}", restored.sessions,
                  restored.records, restored.points, s->store_->Describe(), restored.seconds,
                  restored.failed > 0 ? absl::StrFormat("; %d could not be restored", restored.failed) : "");
  }
  if (!config.metrics_address.empty()) {
    if (absl::Status served = s->metrics_.Serve(config.metrics_address); !served.ok()) return served;
    s->log_->info("metrics on port {} (/metrics)", s->metrics_.port());
  }
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(config.listen_address, credentials, &s->port_);
  builder.SetMaxReceiveMessageSize(static_cast<int>(config.max_receive_message_bytes));
  builder.RegisterService(&s->service_);
  s->server_ = builder.BuildAndStart();
  if (!s->server_ || s->port_ == 0) {
    return absl::UnavailableError(
        absl::StrFormat("cannot listen on '%s' (address in use or invalid)", config.listen_address));
  }
  // The overall status ("") and the service's own name: orchestrators and
  // grpc_health_probe --service ask for either.
  s->server_->GetHealthCheckService()->SetServingStatus(true);
  s->server_->GetHealthCheckService()->SetServingStatus(v1::Planner::service_full_name(), true);
  auto* raw_log = s->log_.get();
  SessionStore* raw_store = s->store_.get();
  s->sessions_.StartReaper([raw_log, raw_store](const std::string& id) {
    raw_log->info("session {} expired after its idle TTL", id);
    if (raw_store == nullptr) return;
    if (absl::Status deleted = raw_store->Expire(id); !deleted.ok()) {
      raw_log->error("session {}: its stored copy could not be deleted: {}", id, std::string(deleted.message()));
    }
  });
  s->log_->info("aloftd listening on port {} ({}, {}; {} workers, queue {}, max message {} bytes)", s->port_,
                !config.tls.enabled()               ? "plaintext"
                : config.tls.client_ca_file.empty() ? "TLS"
                                                    : "mutual TLS",
                s->auth_->enabled() ? "bearer tokens" : "no authentication", config.worker_threads,
                config.queue_capacity, config.max_receive_message_bytes);
  return s;
}

void AloftServer::Shutdown(std::chrono::duration<double> grace) {
  if (stopped_) return;
  stopped_ = true;
  log_->info("draining: refusing new calls, {:.1f} s grace for in-flight ones", grace.count());
  service_.SetDraining();
  server_->GetHealthCheckService()->SetServingStatus(false);
  server_->GetHealthCheckService()->SetServingStatus(v1::Planner::service_full_name(), false);
  server_->Shutdown(std::chrono::system_clock::now() +
                    std::chrono::duration_cast<std::chrono::system_clock::duration>(grace));
  pool_.Shutdown();
  log_->info("aloftd stopped");
}

AloftServer::~AloftServer() { Shutdown(std::chrono::seconds(0)); }

}  // namespace aloft::server
