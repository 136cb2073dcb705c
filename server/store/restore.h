// Restart recovery: every stored session back in the session table with its
// id, tenant and creation time, its map rebuilt by replaying its log.
#pragma once

#include <cstdint>

#include <spdlog/logger.h>

#include "absl/status/statusor.h"
#include "server/session.h"
#include "server/store/session_store.h"

namespace aloft::server {

struct RestoreReport {
  int sessions = 0;          // restored
  int failed = 0;            // whose log did not replay: logged, left in the store
  std::uint64_t records = 0;  // replayed
  std::uint64_t points = 0;   // raw points of the restored sessions
  double seconds = 0.0;
};

// Replays one stored record into `maps` as the live path applied it.
absl::Status ApplyRecord(const SessionParams& params, const StoredRecord& record, SessionMaps& maps);

// One stored session, rebuilt and adopted; ALREADY_EXISTS when the table
// has it already.
absl::StatusOr<std::shared_ptr<Session>> RestoreSession(const StoredSession& stored, SessionManager& sessions);

// UNAVAILABLE when the store cannot be read at all.
absl::StatusOr<RestoreReport> RestoreSessions(SessionStore& store, SessionManager& sessions, spdlog::logger& log);

}  // namespace aloft::server
