#include "server/config.h"

#include <limits>

#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_split.h"
#include "server/config_keys.h"

namespace aloft::server {

namespace {

using Key = config::Key<Config>;

std::vector<Key> Keys() {
  using config::DoubleKey;
  using config::IntKey;
  using config::StringKey;
  return {
      StringKey<Config>("listen_address", "host:port to listen on (port 0 picks a free port)", {},
                [](Config& c) -> std::string& { return c.listen_address; }),
      StringKey<Config>("tls.cert_file", "PEM certificate chain of the server (with tls.key_file: TLS)", {},
                [](Config& c) -> std::string& { return c.tls.cert_file; }),
      StringKey<Config>("tls.key_file", "PEM private key of the server", {},
                [](Config& c) -> std::string& { return c.tls.key_file; }),
      StringKey<Config>("tls.client_ca_file", "PEM CA that must sign client certificates (empty: no mutual TLS)", {},
                [](Config& c) -> std::string& { return c.tls.client_ca_file; }),
      StringKey<Config>("plaintext", "without TLS, serve plaintext on a loopback address only, on any, or never",
                {"loopback", "any", "never"}, [](Config& c) -> std::string& { return c.plaintext; }),
      StringKey<Config>("store.sqlite_path", "SQLite file that keeps sessions across restarts (empty: memory only)", {},
                [](Config& c) -> std::string& { return c.store_path; }),
      StringKey<Config>("store.redis_address", "Redis host:port of a session store shared by replicas (empty: none)", {},
                [](Config& c) -> std::string& { return c.redis_address; }),
      StringKey<Config>("store.redis_prefix", "prefix of the session store's Redis keys", {},
                [](Config& c) -> std::string& { return c.redis_prefix; }),
      StringKey<Config>("auth.tokens_file", "YAML file of the bearer tokens' SHA-256 per tenant (empty: no auth)", {},
                [](Config& c) -> std::string& { return c.tokens_file; }),
      IntKey<Config, int>("worker_threads", "threads that run planning work", 1,
                  256, [](Config& c) -> int& { return c.worker_threads; }),
      IntKey<Config, int>("queue_capacity", "requests waiting for a worker before RESOURCE_EXHAUSTED", 1, 100000,
                  [](Config& c) -> int& { return c.queue_capacity; }),
      IntKey<Config, std::int64_t>("max_receive_message_bytes", "largest message the server accepts", 1024, 1LL << 30,
                           [](Config& c) -> std::int64_t& { return c.max_receive_message_bytes; }),
      DoubleKey<Config>("shutdown_grace_s", "seconds in-flight calls get to finish on SIGTERM", 0, 600,
                [](Config& c) -> double& { return c.shutdown_grace_s; }),
      StringKey<Config>("log_level", "log verbosity", {"trace", "debug", "info", "warn", "error", "off"},
                [](Config& c) -> std::string& { return c.log_level; }),
      StringKey<Config>("port_file", "file to write the bound port to (empty: none)", {},
                [](Config& c) -> std::string& { return c.port_file; }),
      StringKey<Config>("metrics_address", "host:port of the Prometheus /metrics listener (empty: none; port 0 picks one)",
                {}, [](Config& c) -> std::string& { return c.metrics_address; }),
      StringKey<Config>("metrics_port_file", "file to write the metrics' bound port to (empty: none)", {},
                [](Config& c) -> std::string& { return c.metrics_port_file; }),
      StringKey<Config>("call_log", "file to append one JSON line per finished call to (empty: none)", {},
                [](Config& c) -> std::string& { return c.call_log; }),
      IntKey<Config, std::uint64_t>("seed", "seed of session ids and planner randomness (0: from entropy at start-up)", 0,
                                    std::numeric_limits<std::int64_t>::max(),
                                    [](Config& c) -> std::uint64_t& { return c.seed; }),
      IntKey<Config, int>("sessions.max_sessions", "sessions alive at once", 1,
                  100000, [](Config& c) -> int& { return c.sessions.max_sessions; }),
      DoubleKey<Config>("sessions.idle_ttl_s", "idle seconds after which a session is deleted", 1, 1e7,
                [](Config& c) -> double& { return c.sessions.idle_ttl_s; }),
      IntKey<Config, std::int64_t>("sessions.max_points", "raw points one session may hold", 1, 2'000'000'000,
                           [](Config& c) -> std::int64_t& { return c.sessions.max_points; }),
      IntKey<Config, std::int64_t>("sessions.max_esdf_voxels", "voxels of one session's ESDF layer", 1,
                           2'000'000'000, [](Config& c) -> std::int64_t& { return c.sessions.max_esdf_voxels; }),
      IntKey<Config, int>("sessions.max_queued_requests", "requests one session may queue", 1, 10000,
                  [](Config& c) -> int& { return c.sessions.max_queued_requests; }),
      IntKey<Config, int>("tenants.max_sessions", "sessions one tenant may hold", 1, 100000,
                  [](Config& c) -> int& { return c.tenants.max_sessions; }),
      IntKey<Config, std::int64_t>("tenants.max_points", "raw points over all of one tenant's sessions", 1,
                           std::numeric_limits<std::int64_t>::max(),
                           [](Config& c) -> std::int64_t& { return c.tenants.max_points; }),
      IntKey<Config, int>("tenants.max_queued_requests", "requests queued over all of one tenant's sessions", 1, 100000,
                  [](Config& c) -> int& { return c.tenants.max_queued_requests; }),
  };
}

}  // namespace

std::string ConfigHelp() { return config::Help(Keys()); }

absl::StatusOr<Config> ParseConfig(const std::string& yaml_text, const std::vector<std::string>& overrides) {
  absl::StatusOr<Config> config = config::Parse(Keys(), yaml_text, overrides);
  if (!config.ok()) return config;
  if (config->listen_address.empty()) {
    return absl::InvalidArgumentError("config key 'listen_address' must not be empty");
  }
  if (!config->store_path.empty() && !config->redis_address.empty()) {
    return absl::InvalidArgumentError("config keys 'store.sqlite_path' and 'store.redis_address': set one store");
  }
  if (config->tls.cert_file.empty() != config->tls.key_file.empty()) {
    return absl::InvalidArgumentError("config keys 'tls.cert_file' and 'tls.key_file' go together: set both or neither");
  }
  if (!config->tls.client_ca_file.empty() && !config->tls.enabled()) {
    return absl::InvalidArgumentError("config key 'tls.client_ca_file' needs TLS: set tls.cert_file and tls.key_file");
  }
  if (!config->tls.enabled()) {
    if (config->plaintext == "never") {
      return absl::InvalidArgumentError(
          "plaintext is 'never' and no TLS is configured: set tls.cert_file and tls.key_file");
    }
    if (config->plaintext == "loopback" && !IsLoopbackAddress(config->listen_address)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "listen_address '%s' is not a loopback address, and aloftd serves plaintext only on loopback: set "
          "tls.cert_file and tls.key_file, or plaintext: any (a private network behind a TLS proxy)",
          config->listen_address));
    }
  }
  return config;
}

bool IsLoopbackAddress(const std::string& address) {
  if (absl::StartsWith(address, "unix:")) return true;
  std::string host;
  if (absl::StartsWith(address, "[")) {
    host = address.substr(1, address.find(']') == std::string::npos ? std::string::npos : address.find(']') - 1);
  } else {
    const std::size_t colon = address.rfind(':');
    host = address.substr(0, colon);
  }
  if (host == "localhost" || host == "::1") return true;
  // 127.0.0.0/8, as four decimal octets.
  const std::vector<std::string> octets = absl::StrSplit(host, '.');
  if (octets.size() != 4 || octets[0] != "127") return false;
  for (const std::string& o : octets) {
    int v = 0;
    if (o.empty() || !absl::SimpleAtoi(o, &v) || v < 0 || v > 255) return false;
  }
  return true;
}

absl::StatusOr<Config> LoadConfig(const std::string& yaml_path, const std::vector<std::string>& overrides) {
  std::string text;
  if (!yaml_path.empty()) {
    absl::StatusOr<std::string> read = config::ReadConfigFile(yaml_path);
    if (!read.ok()) return read.status();
    text = *std::move(read);
  }
  return ParseConfig(text, overrides);
}

}  // namespace aloft::server
