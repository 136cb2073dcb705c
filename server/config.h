// aloftd configuration: built-in defaults, then a YAML file, then
// command-line overrides (--key=value, dotted keys as in the file). Every
// value is validated at start-up; unknown keys are refused by name.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace aloft::server {

struct SessionConfig {
  int max_sessions = 256;
  double idle_ttl_s = 600.0;
  // Raw points a session may hold.
  std::int64_t max_points = 10'000'000;
  // Voxels of a session's ESDF layer (about 31 bytes each): bounds and
  // resolution that need more are refused at CreateSession.
  std::int64_t max_esdf_voxels = 20'000'000;
  // Pending requests one session may queue behind the one running.
  int max_queued_requests = 16;
};

// Limits on one tenant's share of the server (a tenant: the owner of a
// bearer token, or everyone when authentication is off).
struct TenantConfig {
  int max_sessions = 256;
  // Raw points over all the tenant's sessions.
  std::int64_t max_points = 100'000'000;
  // Requests queued (not yet running) over all the tenant's sessions.
  int max_queued_requests = 256;
};

struct TlsConfig {
  // PEM files of the server's certificate chain and key: both or neither.
  std::string cert_file;
  std::string key_file;
  // When set, clients must present a certificate that this CA (PEM)
  // signed: mutual TLS.
  std::string client_ca_file;
  bool enabled() const { return !cert_file.empty(); }
};

struct Config {
  std::string listen_address = "127.0.0.1:50051";
  TlsConfig tls;
  // Without TLS: "loopback" serves plaintext on a loopback listen_address
  // only (another address is refused at start-up), "any" on any address
  // (a private network behind a TLS-terminating proxy), "never" refuses
  // to start without TLS.
  std::string plaintext = "loopback";
  // Bearer tokens (server/auth.h); empty: no authentication.
  std::string tokens_file;
  // SQLite file that keeps every session across restarts
  // (server/store/session_store.h); empty: sessions live in memory only.
  std::string store_path;
  // Redis host:port shared by replicas instead (keys under redis_prefix);
  // empty: none.
  std::string redis_address;
  std::string redis_prefix = "aloft";
  int worker_threads = 2;
  // Requests waiting for a worker across all sessions; beyond this a request
  // is answered RESOURCE_EXHAUSTED.
  int queue_capacity = 256;
  std::int64_t max_receive_message_bytes = 64LL << 20;
  double shutdown_grace_s = 10.0;
  std::string log_level = "info";
  // When set, the bound port is written here once the server listens (for
  // scripts that start aloftd on port 0).
  std::string port_file;
  // Prometheus metrics over HTTP at /metrics on this host:port, a listener
  // of their own (empty: none; port 0 picks one).
  std::string metrics_address;
  // When set, the metrics' bound port is written here.
  std::string metrics_port_file;
  // When set, one JSON object per finished call is appended to this file
  // (request id, session, method, code, duration, outcome), beside the
  // text log.
  std::string call_log;
  // Seeds the session ids and each session's random number generator. 0:
  // drawn from the system's entropy at start-up (and logged), so that
  // replicas never hand out the same session id; set it to repeat a run.
  std::uint64_t seed = 0;
  SessionConfig sessions;
  TenantConfig tenants;
};

// True for a listen address on the loopback interface (127.0.0.0/8, ::1,
// localhost) or a Unix socket.
bool IsLoopbackAddress(const std::string& listen_address);

// Documentation of every key: name, type, range, default (for --help).
std::string ConfigHelp();

// yaml_path may be empty (defaults only). overrides are "key=value" strings.
absl::StatusOr<Config> LoadConfig(const std::string& yaml_path,
                                  const std::vector<std::string>& overrides);
// Same, from YAML text (tests).
absl::StatusOr<Config> ParseConfig(const std::string& yaml_text,
                                   const std::vector<std::string>& overrides);

}  // namespace aloft::server
