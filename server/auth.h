// Bearer tokens per tenant or per vehicle. A call carries
// "authorization: Bearer <token>"; the server keeps only each token's
// SHA-256, in a YAML file named by the config (auth.tokens_file):
//
//   tokens:
//     - tenant: acme            # the token's tenant: its sessions are its own
//       sha256: 3f1c...         # 64 hex digits: printf %s "$TOKEN" | sha256sum
//       vehicle: drone-7        # optional: the token acts for this vehicle only
//       expires_unix_s: 1798761600  # optional
//
// The file is read at start-up and again on SIGHUP; a file that does not
// parse leaves the tokens in force as they were. Without a tokens file
// every call is the one anonymous tenant's ("").
#pragma once

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace aloft::server {

// Who a call acts for.
struct Caller {
  std::string tenant;   // "" without authentication
  std::string vehicle;  // "": any vehicle of the tenant
};

// Lowercase hex SHA-256 of `text`.
std::string Sha256Hex(std::string_view text);

class TokenTable {
 public:
  // INVALID_ARGUMENT naming the entry and field at fault.
  static absl::StatusOr<TokenTable> Parse(const std::string& yaml_text);
  static absl::StatusOr<TokenTable> Load(const std::string& path);

  // The caller of a call whose "authorization" metadata is `authorization`
  // (nullptr: none sent), at `now_unix_s`. UNAUTHENTICATED otherwise, with
  // a message that names neither the token nor any tenant.
  absl::StatusOr<Caller> Authenticate(const std::string* authorization, double now_unix_s) const;

  std::size_t size() const { return entries_.size(); }

 private:
  struct Entry {
    Caller caller;
    double expires_unix_s = 0.0;  // 0: never
  };
  std::map<std::string, Entry> entries_;  // by the token's SHA-256 (hex)
};

// The tokens in force, swapped whole on reload; thread-safe.
class Authenticator {
 public:
  // Without a path, authentication is off: every call is Caller{}.
  static absl::StatusOr<std::unique_ptr<Authenticator>> Create(const std::string& tokens_file);

  bool enabled() const { return !path_.empty(); }
  absl::StatusOr<Caller> Authenticate(const std::string* authorization, double now_unix_s) const;
  // Reads the file again; on error the tokens in force stay. The count of
  // tokens now in force.
  absl::StatusOr<std::size_t> Reload();

 private:
  explicit Authenticator(std::string path) : path_(std::move(path)) {}

  const std::string path_;
  mutable std::mutex mu_;
  std::shared_ptr<const TokenTable> table_;  // guarded by mu_
};

}  // namespace aloft::server
