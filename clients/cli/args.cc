#include "clients/cli/args.h"

#include <cmath>

#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"

namespace aloft::cli {

std::string Args::Get(const std::string& name, const std::string& fallback) const {
  const auto it = flags.find(name);
  return it == flags.end() || it->second.empty() ? fallback : it->second.back();
}

absl::StatusOr<double> Args::GetDouble(const std::string& name, double fallback) const {
  if (!Has(name)) return fallback;
  double v = 0;
  if (!absl::SimpleAtod(Get(name), &v) || !std::isfinite(v)) {
    return absl::InvalidArgumentError(absl::StrFormat("--%s: '%s' is not a finite number", name, Get(name)));
  }
  return v;
}

absl::StatusOr<std::int64_t> Args::GetInt(const std::string& name, std::int64_t fallback) const {
  if (!Has(name)) return fallback;
  std::int64_t v = 0;
  if (!absl::SimpleAtoi(Get(name), &v)) {
    return absl::InvalidArgumentError(absl::StrFormat("--%s: '%s' is not an integer", name, Get(name)));
  }
  return v;
}

absl::StatusOr<Eigen::Vector3d> Args::GetVec3(const std::string& name) const {
  if (!Has(name)) return absl::InvalidArgumentError(absl::StrFormat("--%s X,Y,Z is required", name));
  auto v = ParseVec3(Get(name));
  if (!v.ok()) return absl::InvalidArgumentError(absl::StrFormat("--%s: %s", name, v.status().message()));
  return v;
}

absl::StatusOr<std::vector<double>> ParseNumbers(const std::string& text, std::size_t count) {
  std::vector<std::string> parts = absl::StrSplit(text, ',');
  if (parts.size() != count) {
    return absl::InvalidArgumentError(
        absl::StrFormat("'%s' must be %d comma-separated numbers", text, count));
  }
  std::vector<double> out;
  for (const auto& p : parts) {
    double v = 0;
    if (!absl::SimpleAtod(p, &v) || !std::isfinite(v)) {
      return absl::InvalidArgumentError(absl::StrFormat("'%s' is not a finite number", p));
    }
    out.push_back(v);
  }
  return out;
}

absl::StatusOr<Eigen::Vector3d> ParseVec3(const std::string& text) {
  auto n = ParseNumbers(text, 3);
  if (!n.ok()) return n.status();
  return Eigen::Vector3d((*n)[0], (*n)[1], (*n)[2]);
}

absl::StatusOr<Args> ParseArgs(const std::vector<std::string>& tokens,
                               const std::set<std::string>& switches) {
  Args args;
  for (std::size_t i = 0; i < tokens.size(); ++i) {
    const std::string& t = tokens[i];
    if (t.rfind("--", 0) != 0 || t.size() == 2) {
      args.positional.push_back(t);
      continue;
    }
    std::string name = t.substr(2);
    if (const auto eq = name.find('='); eq != std::string::npos) {
      args.flags[name.substr(0, eq)].push_back(name.substr(eq + 1));
    } else if (switches.count(name) != 0) {
      args.flags[name].push_back("true");
    } else if (i + 1 < tokens.size()) {
      args.flags[name].push_back(tokens[++i]);
    } else {
      return absl::InvalidArgumentError(absl::StrFormat("--%s needs a value", name));
    }
  }
  return args;
}

}  // namespace aloft::cli
