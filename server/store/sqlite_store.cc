// SessionStore on SQLite: one file, WAL journal, synchronous=FULL (a commit
// is on disk when it returns), foreign keys on. One connection, serialized
// by a mutex: sessions write from many strands, each write is one short
// transaction.
#include <sqlite3.h>

#include <mutex>

#include "absl/strings/str_format.h"
#include "planners/common/status.h"
#include "server/store/session_store.h"

namespace aloft::server {

namespace {

constexpr const char* kSchema = R"sql(
CREATE TABLE IF NOT EXISTS sessions (
  id TEXT PRIMARY KEY,
  tenant TEXT NOT NULL,
  params BLOB NOT NULL,
  created_unix_s REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS records (
  session_id TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
  seq INTEGER NOT NULL,
  kind INTEGER NOT NULL,
  payload BLOB NOT NULL,
  PRIMARY KEY (session_id, seq)
);
)sql";

// A prepared statement, finalized on scope exit.
class Statement {
 public:
  Statement(sqlite3* db, const char* sql) : db_(db) { rc_ = sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr); }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  bool ok() const { return rc_ == SQLITE_OK; }
  sqlite3_stmt* get() { return stmt_; }
  void Text(int i, const std::string& s) { sqlite3_bind_text(stmt_, i, s.data(), static_cast<int>(s.size()), SQLITE_TRANSIENT); }
  void Blob(int i, const std::string& s) { sqlite3_bind_blob(stmt_, i, s.data(), static_cast<int>(s.size()), SQLITE_TRANSIENT); }
  void Int(int i, std::int64_t v) { sqlite3_bind_int64(stmt_, i, v); }
  void Real(int i, double v) { sqlite3_bind_double(stmt_, i, v); }
  int Step() { return sqlite3_step(stmt_); }
  std::string ColumnBytes(int i) {
    const void* p = sqlite3_column_blob(stmt_, i);
    return p == nullptr ? std::string() : std::string(static_cast<const char*>(p), sqlite3_column_bytes(stmt_, i));
  }

 private:
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
  int rc_;
};

class SqliteStore final : public SessionStore {
 public:
  SqliteStore(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  ~SqliteStore() override { sqlite3_close(db_); }

  absl::Status PutSession(const StoredSession& s) override {
    std::lock_guard<std::mutex> lock(mu_);
    Statement st(db_, "INSERT INTO sessions (id, tenant, params, created_unix_s) VALUES (?, ?, ?, ?)");
    if (!st.ok()) return Error("prepare insert session");
    st.Text(1, s.id);
    st.Text(2, s.tenant);
    st.Blob(3, s.params);
    st.Real(4, s.created_unix_s);
    if (st.Step() != SQLITE_DONE) return Error("insert session");
    return absl::OkStatus();
  }

  absl::Status DeleteSession(const std::string& id) override {
    std::lock_guard<std::mutex> lock(mu_);
    Statement st(db_, "DELETE FROM sessions WHERE id = ?");  // its records by ON DELETE CASCADE
    if (!st.ok()) return Error("prepare delete session");
    st.Text(1, id);
    if (st.Step() != SQLITE_DONE) return Error("delete session");
    return absl::OkStatus();
  }

  absl::StatusOr<std::int64_t> Append(const std::string& id, RecordKind kind, const std::string& payload) override {
    std::lock_guard<std::mutex> lock(mu_);
    // The next seq and the insert in one statement: one transaction.
    Statement st(db_,
                 "INSERT INTO records (session_id, seq, kind, payload) SELECT ?1, "
                 "COALESCE((SELECT MAX(seq) FROM records WHERE session_id = ?1), 0) + 1, ?2, ?3 "
                 "WHERE EXISTS (SELECT 1 FROM sessions WHERE id = ?1) RETURNING seq");
    if (!st.ok()) return Error("prepare append");
    st.Text(1, id);
    st.Int(2, static_cast<int>(kind));
    st.Blob(3, payload);
    const int rc = st.Step();
    if (rc == SQLITE_DONE) {
      return absl::NotFoundError(absl::StrFormat("session '%s' is no longer stored (deleted meanwhile)", id));
    }
    if (rc != SQLITE_ROW) return Error("append record");
    const std::int64_t seq = sqlite3_column_int64(st.get(), 0);
    if (st.Step() != SQLITE_DONE) return Error("append record");
    return seq;
  }

  absl::Status Remove(const std::string& id, std::int64_t seq) override {
    std::lock_guard<std::mutex> lock(mu_);
    Statement st(db_, "DELETE FROM records WHERE session_id = ? AND seq = ?");
    if (!st.ok()) return Error("prepare remove");
    st.Text(1, id);
    st.Int(2, seq);
    if (st.Step() != SQLITE_DONE) return Error("remove record");
    return absl::OkStatus();
  }

  absl::Status Compact(const std::string& id, std::int64_t seq) override {
    std::lock_guard<std::mutex> lock(mu_);
    Statement st(db_, "DELETE FROM records WHERE session_id = ? AND seq < ?");
    if (!st.ok()) return Error("prepare compact");
    st.Text(1, id);
    st.Int(2, seq);
    if (st.Step() != SQLITE_DONE) return Error("compact records");
    return absl::OkStatus();
  }

  absl::StatusOr<std::vector<StoredSession>> LoadAll() override { return LoadWhere(std::nullopt); }

  absl::StatusOr<std::optional<StoredSession>> Load(const std::string& id) override {
    ALOFT_ASSIGN_OR_RETURN(std::vector<StoredSession> all, LoadWhere(id));
    if (all.empty()) return std::optional<StoredSession>();
    return std::optional<StoredSession>(std::move(all.front()));
  }

  absl::Status Expire(const std::string& id) override { return DeleteSession(id); }
  bool shared() const override { return false; }

  std::string Describe() const override { return "sqlite " + path_; }

 private:
  // Every session, or the one named.
  absl::StatusOr<std::vector<StoredSession>> LoadWhere(const std::optional<std::string>& id) {
    std::lock_guard<std::mutex> lock(mu_);
    std::vector<StoredSession> out;
    {
      Statement st(db_, id ? "SELECT id, tenant, params, created_unix_s FROM sessions WHERE id = ?"
                           : "SELECT id, tenant, params, created_unix_s FROM sessions ORDER BY created_unix_s, id");
      if (!st.ok()) return Error("prepare load sessions");
      if (id) st.Text(1, *id);
      int rc;
      while ((rc = st.Step()) == SQLITE_ROW) {
        StoredSession s;
        s.id = st.ColumnBytes(0);
        s.tenant = st.ColumnBytes(1);
        s.params = st.ColumnBytes(2);
        s.created_unix_s = sqlite3_column_double(st.get(), 3);
        out.push_back(std::move(s));
      }
      if (rc != SQLITE_DONE) return Error("load sessions");
    }
    for (StoredSession& s : out) {
      Statement st(db_, "SELECT seq, kind, payload FROM records WHERE session_id = ? ORDER BY seq");
      if (!st.ok()) return Error("prepare load records");
      st.Text(1, s.id);
      int rc;
      while ((rc = st.Step()) == SQLITE_ROW) {
        StoredRecord r;
        r.seq = sqlite3_column_int64(st.get(), 0);
        r.kind = static_cast<RecordKind>(sqlite3_column_int(st.get(), 1));
        r.payload = st.ColumnBytes(2);
        s.records.push_back(std::move(r));
      }
      if (rc != SQLITE_DONE) return Error("load records");
    }
    return out;
  }

  absl::Status Error(const char* what) const {
    return absl::UnavailableError(absl::StrFormat("session store (%s): %s failed: %s", path_, what, sqlite3_errmsg(db_)));
  }

  std::mutex mu_;
  sqlite3* db_;
  const std::string path_;
};

}  // namespace

absl::StatusOr<std::unique_ptr<SessionStore>> OpenSqliteStore(const std::string& path) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX,
                      nullptr) != SQLITE_OK) {
    const std::string why = db ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    return absl::UnavailableError(absl::StrFormat("cannot open the session store '%s': %s", path, why));
  }
  auto store = std::make_unique<SqliteStore>(db, path);
  // WAL: readers never block the writer, and a crash leaves the last
  // committed transaction; FULL: each commit is synced before it returns.
  for (const char* pragma : {"PRAGMA journal_mode=WAL", "PRAGMA synchronous=FULL", "PRAGMA foreign_keys=ON",
                             "PRAGMA busy_timeout=5000"}) {
    char* error = nullptr;
    if (sqlite3_exec(db, pragma, nullptr, nullptr, &error) != SQLITE_OK) {
      const std::string why = error ? error : "?";
      sqlite3_free(error);
      return absl::UnavailableError(absl::StrFormat("session store '%s': %s: %s", path, pragma, why));
    }
  }
  char* error = nullptr;
  if (sqlite3_exec(db, kSchema, nullptr, nullptr, &error) != SQLITE_OK) {
    const std::string why = error ? error : "?";
    sqlite3_free(error);
    return absl::UnavailableError(absl::StrFormat("session store '%s': schema: %s", path, why));
  }
  return std::unique_ptr<SessionStore>(std::move(store));
}

}  // namespace aloft::server
