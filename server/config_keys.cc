#include "server/config_keys.h"

#include <fstream>
#include <sstream>

#include <yaml-cpp/yaml.h>

namespace aloft::config {

namespace {

absl::Status Flatten(const YAML::Node& node, const std::string& prefix,
                     std::vector<std::pair<std::string, std::string>>* out) {
  if (!node.IsMap()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("config: '%s' must be a mapping of keys", prefix.empty() ? "<top level>" : prefix));
  }
  for (const auto& kv : node) {
    const std::string key = prefix.empty() ? kv.first.as<std::string>() : prefix + "." + kv.first.as<std::string>();
    if (kv.second.IsMap()) {
      if (absl::Status s = Flatten(kv.second, key, out); !s.ok()) return s;
    } else if (kv.second.IsScalar()) {
      out->emplace_back(key, kv.second.Scalar());
    } else if (kv.second.IsNull()) {
      out->emplace_back(key, "");
    } else {
      return absl::InvalidArgumentError(absl::StrFormat("config key '%s': lists are not accepted", key));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::vector<std::pair<std::string, std::string>>> FlattenYaml(const std::string& yaml_text) {
  std::vector<std::pair<std::string, std::string>> flat;
  if (yaml_text.empty()) return flat;
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("config: invalid YAML: ", e.what()));
  }
  if (root.IsNull()) return flat;
  if (absl::Status s = Flatten(root, "", &flat); !s.ok()) return s;
  return flat;
}

absl::StatusOr<CommandLine> ParseCommandLine(int argc, const char* const* argv) {
  CommandLine out;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      out.help = true;
    } else if (arg == "--config") {
      if (i + 1 >= argc) return absl::InvalidArgumentError("--config needs a file");
      out.config_path = argv[++i];
    } else if (arg.rfind("--config=", 0) == 0) {
      out.config_path = arg.substr(9);
    } else if (arg.rfind("--", 0) == 0 && arg.find('=') != std::string::npos) {
      out.overrides.push_back(arg.substr(2));
    } else if (arg.rfind("--", 0) == 0 && i + 1 < argc) {
      out.overrides.push_back(arg.substr(2) + "=" + argv[++i]);
    } else {
      return absl::InvalidArgumentError(absl::StrFormat("unexpected argument '%s'", arg));
    }
  }
  return out;
}

absl::StatusOr<std::string> ReadConfigFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrFormat("config file '%s' cannot be read", path));
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace aloft::config
