// SessionStore on Redis, for replicas that share one store: the replica
// that takes over a dead replica's hash restores its sessions from here
// when their calls arrive. Keys, under the prefix P:
//   P:session:<id>  hash: tenant, params, created, owner (the instance that
//                   last created or loaded it)
//   P:seq:<id>      the last record's seq
//   P:records:<id>  hash: seq -> kind byte + payload
// Each operation is one command or one Lua script: atomic on the server.
// One connection, serialized by a mutex, reconnected after an error.
#include <hiredis/hiredis.h>

#include <algorithm>
#include <mutex>

#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "planners/common/status.h"
#include "server/store/session_store.h"

namespace aloft::server {

namespace {

// A reply, freed on scope exit.
struct Reply {
  redisReply* r = nullptr;
  ~Reply() {
    if (r != nullptr) freeReplyObject(r);
  }
  std::string Str() const { return r && r->str ? std::string(r->str, r->len) : std::string(); }
};

// PutSession: a fresh session, no records left from an id used before.
constexpr const char* kPut = R"lua(
redis.call('DEL', KEYS[2], KEYS[3])
redis.call('HSET', KEYS[1], 'tenant', ARGV[1], 'params', ARGV[2], 'created', ARGV[3], 'owner', ARGV[4])
return 1
)lua";
// Append: -1 when the session is not stored.
constexpr const char* kAppend = R"lua(
if redis.call('EXISTS', KEYS[1]) == 0 then return -1 end
local seq = redis.call('INCR', KEYS[2])
redis.call('HSET', KEYS[3], seq, ARGV[1])
return seq
)lua";
constexpr const char* kCompact = R"lua(
local n = 0
for _, f in ipairs(redis.call('HKEYS', KEYS[1])) do
  if tonumber(f) < tonumber(ARGV[1]) then redis.call('HDEL', KEYS[1], f); n = n + 1 end
end
return n
)lua";
// Load: the session, its records, and the claim, in one step.
constexpr const char* kLoad = R"lua(
if redis.call('EXISTS', KEYS[1]) == 0 then return false end
redis.call('HSET', KEYS[1], 'owner', ARGV[1])
return {redis.call('HMGET', KEYS[1], 'tenant', 'params', 'created'), redis.call('HGETALL', KEYS[3])}
)lua";
// Expire: only the owner deletes.
constexpr const char* kExpire = R"lua(
if redis.call('HGET', KEYS[1], 'owner') ~= ARGV[1] then return 0 end
redis.call('DEL', KEYS[1], KEYS[2], KEYS[3])
return 1
)lua";

class RedisStore final : public SessionStore {
 public:
  RedisStore(std::string host, int port, std::string prefix, std::string instance)
      : host_(std::move(host)), port_(port), prefix_(std::move(prefix)), instance_(std::move(instance)) {}
  ~RedisStore() override {
    if (ctx_ != nullptr) redisFree(ctx_);
  }

  absl::Status Connect() {
    std::lock_guard<std::mutex> lock(mu_);
    return ConnectLocked();
  }

  absl::Status PutSession(const StoredSession& s) override {
    return Script(kPut, s.id, {s.tenant, s.params, absl::StrFormat("%.17g", s.created_unix_s), instance_}).status();
  }

  absl::Status DeleteSession(const std::string& id) override {
    return Run({"DEL", Key("session", id), Key("seq", id), Key("records", id)}).status();
  }

  absl::StatusOr<std::int64_t> Append(const std::string& id, RecordKind kind, const std::string& payload) override {
    std::string value(1, static_cast<char>(kind));
    value += payload;
    ALOFT_ASSIGN_OR_RETURN(const std::int64_t seq, Integer(Script(kAppend, id, {value})));
    if (seq < 0) return absl::NotFoundError(absl::StrFormat("session '%s' is no longer stored (deleted meanwhile)", id));
    return seq;
  }

  absl::Status Remove(const std::string& id, std::int64_t seq) override {
    return Run({"HDEL", Key("records", id), absl::StrCat(seq)}).status();
  }

  absl::Status Compact(const std::string& id, std::int64_t seq) override {
    return Script(kCompact, id, {absl::StrCat(seq)}, /*records_only=*/true).status();
  }

  absl::StatusOr<std::vector<StoredSession>> LoadAll() override {
    std::vector<std::string> ids;
    std::string cursor = "0";
    const std::string pattern = prefix_ + ":session:*";
    do {
      ALOFT_ASSIGN_OR_RETURN(std::shared_ptr<Reply> page, Run({"SCAN", cursor, "MATCH", pattern, "COUNT", "1000"}));
      redisReply* r = page->r;
      if (r->type != REDIS_REPLY_ARRAY || r->elements != 2) return Bad("SCAN");
      cursor.assign(r->element[0]->str, r->element[0]->len);
      for (std::size_t i = 0; i < r->element[1]->elements; ++i) {
        const redisReply* key = r->element[1]->element[i];
        ids.emplace_back(key->str + pattern.size() - 1, key->len - (pattern.size() - 1));
      }
    } while (cursor != "0");
    std::vector<StoredSession> out;
    for (const std::string& id : ids) {
      ALOFT_ASSIGN_OR_RETURN(std::optional<StoredSession> s, Load(id));
      if (s) out.push_back(*std::move(s));
    }
    return out;
  }

  absl::StatusOr<std::optional<StoredSession>> Load(const std::string& id) override {
    ALOFT_ASSIGN_OR_RETURN(std::shared_ptr<Reply> reply, Script(kLoad, id, {instance_}));
    const redisReply* r = reply->r;
    if (r->type == REDIS_REPLY_NIL) return std::optional<StoredSession>();
    if (r->type != REDIS_REPLY_ARRAY || r->elements != 2 || r->element[0]->elements != 3) return Bad("load");
    StoredSession s;
    s.id = id;
    const redisReply* fields = r->element[0];
    for (std::size_t i = 0; i < 3; ++i) {
      if (fields->element[i]->type != REDIS_REPLY_STRING) return Bad("load: a session field is missing");
    }
    s.tenant.assign(fields->element[0]->str, fields->element[0]->len);
    s.params.assign(fields->element[1]->str, fields->element[1]->len);
    if (!absl::SimpleAtod(std::string(fields->element[2]->str, fields->element[2]->len), &s.created_unix_s)) {
      return Bad("load: created");
    }
    const redisReply* records = r->element[1];
    for (std::size_t i = 0; i + 1 < records->elements; i += 2) {
      StoredRecord rec;
      const std::string value(records->element[i + 1]->str, records->element[i + 1]->len);
      if (!absl::SimpleAtoi(std::string(records->element[i]->str, records->element[i]->len), &rec.seq) ||
          value.empty()) {
        return Bad("load: a record");
      }
      rec.kind = static_cast<RecordKind>(static_cast<unsigned char>(value[0]));
      rec.payload = value.substr(1);
      s.records.push_back(std::move(rec));
    }
    std::sort(s.records.begin(), s.records.end(),
              [](const StoredRecord& a, const StoredRecord& b) { return a.seq < b.seq; });
    return std::optional<StoredSession>(std::move(s));
  }

  absl::Status Expire(const std::string& id) override { return Script(kExpire, id, {instance_}).status(); }
  bool shared() const override { return true; }
  std::string Describe() const override { return absl::StrFormat("redis %s:%d/%s", host_, port_, prefix_); }

 private:
  std::string Key(const char* what, const std::string& id) const { return absl::StrCat(prefix_, ":", what, ":", id); }

  absl::Status ConnectLocked() {
    if (ctx_ != nullptr) redisFree(ctx_);
    ctx_ = redisConnectWithTimeout(host_.c_str(), port_, timeval{2, 0});
    if (ctx_ == nullptr || ctx_->err) {
      const std::string why = ctx_ ? ctx_->errstr : "out of memory";
      if (ctx_ != nullptr) redisFree(ctx_);
      ctx_ = nullptr;
      return absl::UnavailableError(absl::StrFormat("session store (%s): cannot connect: %s", Describe(), why));
    }
    redisSetTimeout(ctx_, timeval{5, 0});
    return absl::OkStatus();
  }

  // One command; a transport error drops the connection, and the command is
  // tried once more on a new one (each command is idempotent or a script
  // whose effect is all or nothing).
  absl::StatusOr<std::shared_ptr<Reply>> Run(const std::vector<std::string>& args) {
    std::vector<const char*> argv;
    std::vector<std::size_t> lens;
    for (const auto& a : args) {
      argv.push_back(a.data());
      lens.push_back(a.size());
    }
    std::lock_guard<std::mutex> lock(mu_);
    for (int attempt = 0; attempt < 2; ++attempt) {
      if (ctx_ == nullptr) ALOFT_RETURN_IF_ERROR(ConnectLocked());
      auto reply = std::make_shared<Reply>();
      reply->r = static_cast<redisReply*>(
          redisCommandArgv(ctx_, static_cast<int>(argv.size()), argv.data(), lens.data()));
      if (reply->r == nullptr) {
        const std::string why = ctx_->errstr;
        redisFree(ctx_);
        ctx_ = nullptr;
        if (attempt == 1) return absl::UnavailableError(absl::StrFormat("session store (%s): %s", Describe(), why));
        continue;
      }
      if (reply->r->type == REDIS_REPLY_ERROR) {
        return absl::UnavailableError(absl::StrFormat("session store (%s): %s: %s", Describe(), args[0], reply->Str()));
      }
      return reply;
    }
    return absl::UnavailableError("session store: unreachable");
  }

  absl::StatusOr<std::shared_ptr<Reply>> Script(const char* lua, const std::string& id,
                                                const std::vector<std::string>& argv, bool records_only = false) {
    std::vector<std::string> args = {"EVAL", lua};
    if (records_only) {
      args.insert(args.end(), {"1", Key("records", id)});
    } else {
      args.insert(args.end(), {"3", Key("session", id), Key("seq", id), Key("records", id)});
    }
    args.insert(args.end(), argv.begin(), argv.end());
    return Run(args);
  }

  absl::StatusOr<std::int64_t> Integer(absl::StatusOr<std::shared_ptr<Reply>> reply) {
    if (!reply.ok()) return reply.status();
    if ((*reply)->r->type != REDIS_REPLY_INTEGER) return Bad("an integer reply");
    return static_cast<std::int64_t>((*reply)->r->integer);
  }

  absl::Status Bad(const char* what) const {
    return absl::DataLossError(absl::StrFormat("session store (%s): unexpected reply to %s", Describe(), what));
  }

  const std::string host_;
  const int port_;
  const std::string prefix_;
  const std::string instance_;
  std::mutex mu_;
  redisContext* ctx_ = nullptr;  // guarded by mu_
};

}  // namespace

absl::StatusOr<std::unique_ptr<SessionStore>> OpenRedisStore(const std::string& address, const std::string& prefix,
                                                             const std::string& instance) {
  const std::size_t colon = address.rfind(':');
  int port = 0;
  if (colon == std::string::npos || !absl::SimpleAtoi(address.substr(colon + 1), &port) || port <= 0 || port > 65535) {
    return absl::InvalidArgumentError(absl::StrFormat("store.redis_address '%s' is not host:port", address));
  }
  auto store = std::make_unique<RedisStore>(address.substr(0, colon), port, prefix, instance);
  ALOFT_RETURN_IF_ERROR(store->Connect());
  return std::unique_ptr<SessionStore>(std::move(store));
}

}  // namespace aloft::server
