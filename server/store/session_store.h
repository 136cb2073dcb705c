// Where sessions outlive the process: a SessionStore keeps each session's
// parameters and tenant, and the ordered log of what changed its state (the
// uploads, compressed, the loaded OctoMaps, Teach chunks, the repeat
// trajectory and the receding-horizon mission). Derived layers (kd-tree,
// point map, occupancy from scans, ESDF) are not stored: replaying the log
// into fresh layers rebuilds them (SessionManager::Restore). Navigate's
// scans are not stored either: they are the sensor's stream, which a
// vehicle's bridge re-sends into a restored or re-created session.
//
// Every write is durable when the call returns OK (the SQLite backend
// commits with synchronous=FULL in WAL mode). Implementations are
// thread-safe.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace aloft::server {

enum class RecordKind : int {
  kPoints = 1,   // a committed point batch (EncodePointBatch)
  kOctomap = 2,  // a loaded OctoMap, .bt bytes (EncodeOctomap)
  kTeach = 3,    // one Teach chunk's poses (EncodeTeach)
  kRepeat = 4,   // a verified PlanRepeat trajectory (EncodeTrajectory)
  kMission = 5,  // a receding-horizon mission as it began (EncodeMission)
};

struct StoredRecord {
  std::int64_t seq = 0;  // increasing within a session: replay order
  RecordKind kind = RecordKind::kPoints;
  std::string payload;
};

struct StoredSession {
  std::string id;
  std::string tenant;
  std::string params;  // v1::SessionParams, serialized
  double created_unix_s = 0.0;
  std::vector<StoredRecord> records;  // in seq order
};

class SessionStore {
 public:
  virtual ~SessionStore() = default;

  // A new session, without records.
  virtual absl::Status PutSession(const StoredSession& session) = 0;
  // The session and its records; OK when there was none.
  virtual absl::Status DeleteSession(const std::string& id) = 0;
  // Appends a record to the session's log and returns its seq. NOT_FOUND
  // when the session is not stored (deleted meanwhile).
  virtual absl::StatusOr<std::int64_t> Append(const std::string& id, RecordKind kind, const std::string& payload) = 0;
  // Takes back one record: an upload whose answer did not reach its client.
  virtual absl::Status Remove(const std::string& id, std::int64_t seq) = 0;
  // Drops the records before `seq`, which a replacing batch made moot (its
  // replay clears every layer first). Only compaction: a crash before it
  // replays the old records and then the batch, to the same map.
  virtual absl::Status Compact(const std::string& id, std::int64_t seq) = 0;
  // Every stored session with its records.
  virtual absl::StatusOr<std::vector<StoredSession>> LoadAll() = 0;
  // One stored session with its records; nullopt when it is not stored.
  // Loading claims it for this server: see Expire.
  virtual absl::StatusOr<std::optional<StoredSession>> Load(const std::string& id) = 0;
  // The idle expiry of this server's copy. A store of one server deletes
  // the session; a shared store deletes it only while this server is the
  // one that last created or loaded it (a replica that stood in for a dead
  // one keeps a stale copy that must not delete the live owner's).
  virtual absl::Status Expire(const std::string& id) = 0;
  // True for a store shared by replicas: a server restores its sessions
  // from it when it is asked for them (the proxy sends a session's calls to
  // the replica that owns its hash), not all of them at start-up.
  virtual bool shared() const = 0;
  // A human-readable name for logs ("sqlite /var/lib/aloft/sessions.db").
  virtual std::string Describe() const = 0;
};

// SQLite in WAL mode at `path` (created if missing), synchronous=FULL.
absl::StatusOr<std::unique_ptr<SessionStore>> OpenSqliteStore(const std::string& path);

// Redis at host:port, keys under `prefix`, shared by replicas; `instance`
// names this server (the owner of what it creates or loads). Durable as
// the Redis server is configured: appendonly yes, appendfsync always for
// the SQLite store's guarantee.
absl::StatusOr<std::unique_ptr<SessionStore>> OpenRedisStore(const std::string& address, const std::string& prefix,
                                                             const std::string& instance);

}  // namespace aloft::server
