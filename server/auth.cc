#include "server/auth.h"

#include <fstream>
#include <sstream>

#include <openssl/crypto.h>
#include <openssl/evp.h>
#include <yaml-cpp/yaml.h>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_format.h"

namespace aloft::server {

std::string Sha256Hex(std::string_view text) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  EVP_Digest(text.data(), text.size(), digest, &length, EVP_sha256(), nullptr);
  std::string hex;
  hex.reserve(2 * length);
  for (unsigned int i = 0; i < length; ++i) absl::StrAppendFormat(&hex, "%02x", digest[i]);
  return hex;
}

namespace {

bool IsName(const std::string& s) {
  if (s.empty() || s.size() > 64) return false;
  for (char c : s) {
    if (!absl::ascii_isalnum(static_cast<unsigned char>(c)) && c != '-' && c != '_' && c != '.') return false;
  }
  return true;
}

bool IsSha256Hex(const std::string& s) {
  if (s.size() != 64) return false;
  for (char c : s) {
    if (!absl::ascii_isxdigit(static_cast<unsigned char>(c)) || absl::ascii_isupper(static_cast<unsigned char>(c))) {
      return false;
    }
  }
  return true;
}

}  // namespace

absl::StatusOr<TokenTable> TokenTable::Parse(const std::string& yaml_text) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrFormat("tokens file: %s", e.what()));
  }
  if (!root.IsMap() || !root["tokens"] || !root["tokens"].IsSequence() || root.size() != 1) {
    return absl::InvalidArgumentError("tokens file: expected one key, 'tokens', holding a list of entries");
  }
  TokenTable table;
  int index = 0;
  for (const YAML::Node& node : root["tokens"]) {
    const auto bad = [index](const std::string& why) {
      return absl::InvalidArgumentError(absl::StrFormat("tokens file: entry %d: %s", index, why));
    };
    if (!node.IsMap()) return bad("not a mapping");
    Entry entry;
    std::string sha256;
    try {
      for (const auto& field : node) {
        const std::string key = field.first.as<std::string>();
        if (key == "tenant") {
          entry.caller.tenant = field.second.as<std::string>();
        } else if (key == "vehicle") {
          entry.caller.vehicle = field.second.as<std::string>();
        } else if (key == "sha256") {
          sha256 = field.second.as<std::string>();
        } else if (key == "expires_unix_s") {
          entry.expires_unix_s = field.second.as<double>();
        } else {
          return bad(absl::StrFormat("unknown key '%s' (known: tenant, sha256, vehicle, expires_unix_s)", key));
        }
      }
    } catch (const YAML::Exception& e) {
      return bad(e.what());
    }
    if (!IsName(entry.caller.tenant)) return bad("tenant must be 1-64 characters of [A-Za-z0-9._-]");
    if (node["vehicle"] && !IsName(entry.caller.vehicle)) return bad("vehicle must be 1-64 characters of [A-Za-z0-9._-]");
    if (!IsSha256Hex(sha256)) return bad("sha256 must be 64 lowercase hex digits (the token's SHA-256)");
    if (!(entry.expires_unix_s >= 0)) return bad("expires_unix_s must be >= 0 (0: never)");
    if (!table.entries_.emplace(sha256, entry).second) return bad("the same token appears twice");
    ++index;
  }
  return table;
}

absl::StatusOr<TokenTable> TokenTable::Load(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrFormat("cannot read the tokens file '%s'", path));
  std::stringstream text;
  text << in.rdbuf();
  absl::StatusOr<TokenTable> table = Parse(text.str());
  if (!table.ok()) return absl::Status(table.status().code(), absl::StrCat(path, ": ", table.status().message()));
  return table;
}

absl::StatusOr<Caller> TokenTable::Authenticate(const std::string* authorization, double now_unix_s) const {
  if (authorization == nullptr) {
    return absl::UnauthenticatedError("this server requires a bearer token: send the metadata 'authorization: Bearer <token>'");
  }
  constexpr absl::string_view kScheme = "Bearer ";
  if (!absl::StartsWithIgnoreCase(*authorization, kScheme) || authorization->size() == kScheme.size()) {
    return absl::UnauthenticatedError("the authorization metadata must be 'Bearer <token>'");
  }
  // The table is keyed by hash: what a lookup's time depends on is the
  // presented token's hash, which tells nothing of a stored token.
  const auto it = entries_.find(Sha256Hex(std::string_view(*authorization).substr(kScheme.size())));
  if (it == entries_.end()) return absl::UnauthenticatedError("the bearer token is not valid");
  if (it->second.expires_unix_s > 0 && now_unix_s >= it->second.expires_unix_s) {
    return absl::UnauthenticatedError("the bearer token has expired");
  }
  return it->second.caller;
}

absl::StatusOr<std::unique_ptr<Authenticator>> Authenticator::Create(const std::string& tokens_file) {
  std::unique_ptr<Authenticator> auth(new Authenticator(tokens_file));
  if (tokens_file.empty()) return auth;
  absl::StatusOr<std::size_t> loaded = auth->Reload();
  if (!loaded.ok()) return loaded.status();
  return auth;
}

absl::StatusOr<Caller> Authenticator::Authenticate(const std::string* authorization, double now_unix_s) const {
  if (!enabled()) return Caller{};
  std::shared_ptr<const TokenTable> table;
  {
    std::lock_guard<std::mutex> lock(mu_);
    table = table_;
  }
  return table->Authenticate(authorization, now_unix_s);
}

absl::StatusOr<std::size_t> Authenticator::Reload() {
  if (!enabled()) return 0;
  absl::StatusOr<TokenTable> table = TokenTable::Load(path_);
  if (!table.ok()) return table.status();
  const std::size_t count = table->size();
  auto fresh = std::make_shared<const TokenTable>(*std::move(table));
  std::lock_guard<std::mutex> lock(mu_);
  table_ = std::move(fresh);
  return count;
}

}  // namespace aloft::server
