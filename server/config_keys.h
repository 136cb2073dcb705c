// Configuration by named keys, shared by aloftd, aloft-bridge and
// aloft-sim: built-in defaults, then a YAML file (nested mappings become
// dotted keys), then command-line overrides "key=value". Every value is
// parsed and range-checked as it is set; an unknown key is refused with the
// list of known ones.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"

namespace aloft::config {

// One key of a configuration struct C: how to parse, check and store it.
template <typename C>
struct Key {
  std::string name;
  std::string help;
  std::function<absl::Status(const std::string& text, C*)> set;
  std::function<std::string(C)> get;  // by value: reads through the same accessor
};

inline absl::Status OutOfRange(const std::string& key, const std::string& text, const std::string& range) {
  return absl::InvalidArgumentError(absl::StrFormat("config key '%s': value '%s' is out of range %s", key, text, range));
}

template <typename C, typename T>
Key<C> IntKey(std::string name, std::string help, T lo, T hi, std::function<T&(C&)> field) {
  Key<C> k;
  k.name = name;
  k.help = absl::StrFormat("%s (integer in [%d, %d])", help, lo, hi);
  k.set = [name, lo, hi, field](const std::string& text, C* c) -> absl::Status {
    std::int64_t v = 0;
    if (!absl::SimpleAtoi(text, &v)) {
      return absl::InvalidArgumentError(absl::StrFormat("config key '%s': '%s' is not an integer", name, text));
    }
    if (v < static_cast<std::int64_t>(lo) || v > static_cast<std::int64_t>(hi)) {
      return OutOfRange(name, text, absl::StrFormat("[%d, %d]", lo, hi));
    }
    field(*c) = static_cast<T>(v);
    return absl::OkStatus();
  };
  k.get = [field](C c) { return absl::StrCat(field(c)); };
  return k;
}

template <typename C>
Key<C> DoubleKey(std::string name, std::string help, double lo, double hi, std::function<double&(C&)> field) {
  Key<C> k;
  k.name = name;
  k.help = absl::StrFormat("%s (number in [%g, %g])", help, lo, hi);
  k.set = [name, lo, hi, field](const std::string& text, C* c) -> absl::Status {
    double v = 0;
    if (!absl::SimpleAtod(text, &v) || !std::isfinite(v)) {
      return absl::InvalidArgumentError(absl::StrFormat("config key '%s': '%s' is not a finite number", name, text));
    }
    if (v < lo || v > hi) return OutOfRange(name, text, absl::StrFormat("[%g, %g]", lo, hi));
    field(*c) = v;
    return absl::OkStatus();
  };
  k.get = [field](C c) { return absl::StrCat(field(c)); };
  return k;
}

template <typename C>
Key<C> BoolKey(std::string name, std::string help, std::function<bool&(C&)> field) {
  Key<C> k;
  k.name = name;
  k.help = absl::StrFormat("%s (true or false)", help);
  k.set = [name, field](const std::string& text, C* c) -> absl::Status {
    if (text != "true" && text != "false") {
      return absl::InvalidArgumentError(absl::StrFormat("config key '%s': '%s' is not true or false", name, text));
    }
    field(*c) = text == "true";
    return absl::OkStatus();
  };
  k.get = [field](C c) { return std::string(field(c) ? "true" : "false"); };
  return k;
}

template <typename C>
Key<C> StringKey(std::string name, std::string help, std::vector<std::string> allowed,
                 std::function<std::string&(C&)> field) {
  Key<C> k;
  k.name = name;
  k.help = allowed.empty() ? help : absl::StrFormat("%s (one of: %s)", help, absl::StrJoin(allowed, ", "));
  k.set = [name, allowed, field](const std::string& text, C* c) -> absl::Status {
    if (!allowed.empty() && std::find(allowed.begin(), allowed.end(), text) == allowed.end()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("config key '%s': '%s' is not one of: %s", name, text, absl::StrJoin(allowed, ", ")));
    }
    field(*c) = text;
    return absl::OkStatus();
  };
  k.get = [field](C c) { return field(c); };
  return k;
}

// Three comma-separated finite numbers, e.g. "1.5,2,0".
template <typename C>
Key<C> Vec3Key(std::string name, std::string help, std::function<std::array<double, 3>&(C&)> field) {
  Key<C> k;
  k.name = name;
  k.help = absl::StrFormat("%s (x,y,z)", help);
  k.set = [name, field](const std::string& text, C* c) -> absl::Status {
    std::array<double, 3> v{};
    std::vector<std::string> parts = absl::StrSplit(text, ',');
    bool ok = parts.size() == 3;
    for (std::size_t i = 0; ok && i < 3; ++i) ok = absl::SimpleAtod(parts[i], &v[i]) && std::isfinite(v[i]);
    if (!ok) return absl::InvalidArgumentError(absl::StrFormat("config key '%s': '%s' is not x,y,z", name, text));
    field(*c) = v;
    return absl::OkStatus();
  };
  k.get = [field](C c) {
    const auto& v = field(c);
    return absl::StrFormat("%g,%g,%g", v[0], v[1], v[2]);
  };
  return k;
}

// The command line of aloftd, aloft-bridge and aloft-sim: --config FILE
// (or --config=FILE), --help, and overrides --KEY=VALUE or --KEY VALUE.
struct CommandLine {
  std::string config_path;
  std::vector<std::string> overrides;
  bool help = false;
};
// INVALID_ARGUMENT naming the argument that is none of those.
absl::StatusOr<CommandLine> ParseCommandLine(int argc, const char* const* argv);

// A YAML document flattened to (dotted key, scalar) pairs; INVALID_ARGUMENT
// for invalid YAML, a top level that is not a mapping, or a list.
absl::StatusOr<std::vector<std::pair<std::string, std::string>>> FlattenYaml(const std::string& yaml_text);
// A file's contents; NOT_FOUND naming it when it cannot be read.
absl::StatusOr<std::string> ReadConfigFile(const std::string& path);

template <typename C>
absl::Status Apply(const std::vector<Key<C>>& keys, const std::string& name, const std::string& value, C* config) {
  for (const auto& k : keys) {
    if (k.name == name) return k.set(value, config);
  }
  std::vector<std::string> names;
  for (const auto& k : keys) names.push_back(k.name);
  return absl::InvalidArgumentError(
      absl::StrFormat("unknown config key '%s' (known keys: %s)", name, absl::StrJoin(names, ", ")));
}

// Defaults (C{}), then the YAML text, then the overrides.
template <typename C>
absl::StatusOr<C> Parse(const std::vector<Key<C>>& keys, const std::string& yaml_text,
                        const std::vector<std::string>& overrides, C config = C{}) {
  absl::StatusOr<std::vector<std::pair<std::string, std::string>>> flat = FlattenYaml(yaml_text);
  if (!flat.ok()) return flat.status();
  for (const auto& [name, value] : *flat) {
    if (absl::Status s = Apply(keys, name, value, &config); !s.ok()) return s;
  }
  for (const auto& o : overrides) {
    const auto eq = o.find('=');
    if (eq == std::string::npos) {
      return absl::InvalidArgumentError(absl::StrFormat("override '%s' must have the form key=value", o));
    }
    if (absl::Status s = Apply(keys, o.substr(0, eq), o.substr(eq + 1), &config); !s.ok()) return s;
  }
  return config;
}

// Every key with its help and default, for --help.
template <typename C>
std::string Help(const std::vector<Key<C>>& keys, const C& defaults = C{}) {
  std::string out;
  for (const auto& k : keys) absl::StrAppendFormat(&out, "  --%s=VALUE\n      %s; default '%s'\n", k.name, k.help, k.get(defaults));
  return out;
}

}  // namespace aloft::config
