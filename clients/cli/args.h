// Small command-line parser for the aloft CLI: --name VALUE, --name=VALUE,
// boolean switches, repeated flags and positionals.
#pragma once

#include <map>
#include <set>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "absl/status/statusor.h"

namespace aloft::cli {

struct Args {
  std::map<std::string, std::vector<std::string>> flags;
  std::vector<std::string> positional;

  bool Has(const std::string& name) const { return flags.count(name) != 0; }
  std::string Get(const std::string& name, const std::string& fallback = "") const;
  absl::StatusOr<double> GetDouble(const std::string& name, double fallback) const;
  absl::StatusOr<std::int64_t> GetInt(const std::string& name, std::int64_t fallback) const;
  absl::StatusOr<Eigen::Vector3d> GetVec3(const std::string& name) const;
};

// `switches` are flags that take no value.
absl::StatusOr<Args> ParseArgs(const std::vector<std::string>& tokens,
                               const std::set<std::string>& switches);

// "x,y,z" -> vector (finite numbers only).
absl::StatusOr<Eigen::Vector3d> ParseVec3(const std::string& text);
// "n1,n2,..." -> exactly `count` finite numbers.
absl::StatusOr<std::vector<double>> ParseNumbers(const std::string& text, std::size_t count);

}  // namespace aloft::cli
