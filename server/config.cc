#include "server/config.h"

#include <cmath>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>

#include <yaml-cpp/yaml.h>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace aloft::server {

namespace {

// One configuration key: how to parse, check and store it.
struct Key {
  std::string name;
  std::string help;
  std::function<absl::Status(const std::string& text, Config*)> set;
  std::function<std::string(Config)> get;  // by value: reads through the same accessor
};

absl::Status OutOfRange(const std::string& key, const std::string& text, const std::string& range) {
  return absl::InvalidArgumentError(
      absl::StrFormat("config key '%s': value '%s' is out of range %s", key, text, range));
}

template <typename T>
Key IntKey(std::string name, std::string help, T lo, T hi,
           std::function<T&(Config&)> field) {
  Key k;
  k.name = name;
  k.help = absl::StrFormat("%s (integer in [%d, %d])", help, lo, hi);
  k.set = [name, lo, hi, field](const std::string& text, Config* c) -> absl::Status {
    std::int64_t v = 0;
    if (!absl::SimpleAtoi(text, &v)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("config key '%s': '%s' is not an integer", name, text));
    }
    if (v < static_cast<std::int64_t>(lo) || v > static_cast<std::int64_t>(hi)) {
      return OutOfRange(name, text, absl::StrFormat("[%d, %d]", lo, hi));
    }
    field(*c) = static_cast<T>(v);
    return absl::OkStatus();
  };
  k.get = [field](Config c) { return absl::StrCat(field(c)); };
  return k;
}

Key DoubleKey(std::string name, std::string help, double lo, double hi,
              std::function<double&(Config&)> field) {
  Key k;
  k.name = name;
  k.help = absl::StrFormat("%s (number in [%g, %g])", help, lo, hi);
  k.set = [name, lo, hi, field](const std::string& text, Config* c) -> absl::Status {
    double v = 0;
    if (!absl::SimpleAtod(text, &v) || !std::isfinite(v)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("config key '%s': '%s' is not a finite number", name, text));
    }
    if (v < lo || v > hi) return OutOfRange(name, text, absl::StrFormat("[%g, %g]", lo, hi));
    field(*c) = v;
    return absl::OkStatus();
  };
  k.get = [field](Config c) { return absl::StrCat(field(c)); };
  return k;
}

Key StringKey(std::string name, std::string help, std::vector<std::string> allowed,
              std::function<std::string&(Config&)> field) {
  Key k;
  k.name = name;
  k.help = allowed.empty() ? help
                           : absl::StrFormat("%s (one of: %s)", help, absl::StrJoin(allowed, ", "));
  k.set = [name, allowed, field](const std::string& text, Config* c) -> absl::Status {
    if (!allowed.empty() && std::find(allowed.begin(), allowed.end(), text) == allowed.end()) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "config key '%s': '%s' is not one of: %s", name, text, absl::StrJoin(allowed, ", ")));
    }
    field(*c) = text;
    return absl::OkStatus();
  };
  k.get = [field](Config c) { return field(c); };
  return k;
}

std::vector<Key> Keys() {
  return {
      StringKey("listen_address", "host:port to listen on (port 0 picks a free port)", {},
                [](Config& c) -> std::string& { return c.listen_address; }),
      IntKey<int>("worker_threads", "threads that run planning work", 1,
                  256, [](Config& c) -> int& { return c.worker_threads; }),
      IntKey<int>("queue_capacity", "requests waiting for a worker before RESOURCE_EXHAUSTED", 1, 100000,
                  [](Config& c) -> int& { return c.queue_capacity; }),
      IntKey<std::int64_t>("max_receive_message_bytes", "largest message the server accepts", 1024, 1LL << 30,
                           [](Config& c) -> std::int64_t& { return c.max_receive_message_bytes; }),
      DoubleKey("shutdown_grace_s", "seconds in-flight calls get to finish on SIGTERM", 0, 600,
                [](Config& c) -> double& { return c.shutdown_grace_s; }),
      StringKey("log_level", "log verbosity", {"trace", "debug", "info", "warn", "error", "off"},
                [](Config& c) -> std::string& { return c.log_level; }),
      StringKey("port_file", "file to write the bound port to (empty: none)", {},
                [](Config& c) -> std::string& { return c.port_file; }),
      IntKey<int>("sessions.max_sessions", "sessions alive at once", 1,
                  100000, [](Config& c) -> int& { return c.sessions.max_sessions; }),
      DoubleKey("sessions.idle_ttl_s", "idle seconds after which a session is deleted", 1, 1e7,
                [](Config& c) -> double& { return c.sessions.idle_ttl_s; }),
      IntKey<std::int64_t>("sessions.max_points", "raw points one session may hold", 1, 2'000'000'000,
                           [](Config& c) -> std::int64_t& { return c.sessions.max_points; }),
      IntKey<std::int64_t>("sessions.max_esdf_voxels", "voxels of one session's ESDF layer", 1,
                           2'000'000'000, [](Config& c) -> std::int64_t& { return c.sessions.max_esdf_voxels; }),
      IntKey<int>("sessions.max_queued_requests", "requests one session may queue", 1, 10000,
                  [](Config& c) -> int& { return c.sessions.max_queued_requests; }),
  };
}

// Flattens a YAML mapping to dotted keys with scalar values.
absl::Status Flatten(const YAML::Node& node, const std::string& prefix,
                     std::vector<std::pair<std::string, std::string>>* out) {
  if (!node.IsMap()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "config: '%s' must be a mapping of keys", prefix.empty() ? "<top level>" : prefix));
  }
  for (const auto& kv : node) {
    const std::string key = prefix.empty() ? kv.first.as<std::string>()
                                           : prefix + "." + kv.first.as<std::string>();
    if (kv.second.IsMap()) {
      if (absl::Status s = Flatten(kv.second, key, out); !s.ok()) return s;
    } else if (kv.second.IsScalar()) {
      out->emplace_back(key, kv.second.Scalar());
    } else if (kv.second.IsNull()) {
      out->emplace_back(key, "");
    } else {
      return absl::InvalidArgumentError(
          absl::StrFormat("config key '%s': lists are not accepted", key));
    }
  }
  return absl::OkStatus();
}

absl::Status Apply(const std::vector<Key>& keys, const std::string& name, const std::string& value,
                   Config* config) {
  for (const auto& k : keys) {
    if (k.name == name) return k.set(value, config);
  }
  std::vector<std::string> names;
  for (const auto& k : keys) names.push_back(k.name);
  return absl::InvalidArgumentError(absl::StrFormat("unknown config key '%s' (known keys: %s)",
                                                    name, absl::StrJoin(names, ", ")));
}

}  // namespace

std::string ConfigHelp() {
  const Config defaults;
  std::string out;
  for (const auto& k : Keys()) {
    absl::StrAppendFormat(&out, "  --%s=VALUE\n      %s; default '%s'\n", k.name, k.help,
                          k.get(defaults));
  }
  return out;
}

absl::StatusOr<Config> ParseConfig(const std::string& yaml_text,
                                   const std::vector<std::string>& overrides) {
  const std::vector<Key> keys = Keys();
  Config config;
  if (!yaml_text.empty()) {
    YAML::Node root;
    try {
      root = YAML::Load(yaml_text);
    } catch (const YAML::Exception& e) {
      return absl::InvalidArgumentError(absl::StrCat("config: invalid YAML: ", e.what()));
    }
    if (!root.IsNull()) {
      std::vector<std::pair<std::string, std::string>> flat;
      if (absl::Status s = Flatten(root, "", &flat); !s.ok()) return s;
      for (const auto& [name, value] : flat) {
        if (absl::Status s = Apply(keys, name, value, &config); !s.ok()) return s;
      }
    }
  }
  for (const auto& o : overrides) {
    const auto eq = o.find('=');
    if (eq == std::string::npos) {
      return absl::InvalidArgumentError(
          absl::StrFormat("override '%s' must have the form key=value", o));
    }
    if (absl::Status s = Apply(keys, o.substr(0, eq), o.substr(eq + 1), &config); !s.ok()) return s;
  }
  if (config.listen_address.empty()) {
    return absl::InvalidArgumentError("config key 'listen_address' must not be empty");
  }
  return config;
}

absl::StatusOr<Config> LoadConfig(const std::string& yaml_path,
                                  const std::vector<std::string>& overrides) {
  std::string text;
  if (!yaml_path.empty()) {
    std::ifstream in(yaml_path);
    if (!in) return absl::NotFoundError(absl::StrFormat("config file '%s' cannot be read", yaml_path));
    std::stringstream ss;
    ss << in.rdbuf();
    text = ss.str();
  }
  return ParseConfig(text, overrides);
}

}  // namespace aloft::server
