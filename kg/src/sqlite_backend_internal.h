// The SQLite backend's pieces shared by its stages, internal to cage_kg: the class, its
// constants, statement RAII and error wording. sqlite_backend.cc opens, creates, upgrades and
// loads a store; sqlite_changes.cc writes commits and reads what others committed (the change
// log, the writer lock, WaitForChange); sqlite_models.cc keeps the model versions. See the
// file comment of sqlite_backend.cc for why the writes are shaped as they are.
#pragma once

#include <sqlite3.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <thread>

#include "store_backend_internal.h"
#include "store_checksums_internal.h"

namespace cage::kg::internal {

// 3: with the change log and model versions; 2: content checksums (cage_checksums); 1: neither.
// Older stores are upgraded when opened for writing.
inline constexpr int kFormatVersion = 3;
inline constexpr int kFormatWithChecksums = 2;
inline constexpr int kFormatWithoutChecksums = 1;
// How long a writer waits for another's transaction (4 robots teaching at once queue here).
inline constexpr int kBusyTimeoutMs = 30000;
// Change-log kinds.
inline constexpr int kTriplesCommit = 0, kModelsCommit = 1;

inline constexpr char kCreateLogTables[] =
    "CREATE TABLE IF NOT EXISTS cage_commits(seq INTEGER PRIMARY KEY, kind INTEGER NOT NULL, added BLOB,"
    " removed BLOB);"
    "CREATE TABLE IF NOT EXISTS cage_models(id TEXT PRIMARY KEY, created_ms INTEGER NOT NULL,"
    " description TEXT NOT NULL, size INTEGER NOT NULL, content BLOB NOT NULL);"
    "CREATE TABLE IF NOT EXISTS cage_model_activations(seq INTEGER PRIMARY KEY, id TEXT NOT NULL,"
    " at_ms INTEGER NOT NULL, activated_by TEXT NOT NULL)";

// RAII for sqlite3_stmt.
class Stmt {
 public:
  Stmt(sqlite3* db, const char* sql) { rc_ = sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr); }
  ~Stmt() { sqlite3_finalize(stmt_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  bool ok() const { return rc_ == SQLITE_OK; }
  int rc() const { return rc_; }
  sqlite3_stmt* get() const { return stmt_; }

 private:
  sqlite3_stmt* stmt_ = nullptr;
  int rc_ = SQLITE_OK;
};

// The backend's error for a failed SQLite call: kDataLoss for a file that is not a database or
// is corrupt (naming the page when SQLite can tell), kUnavailable when the writer lock stayed
// taken for the busy timeout, else kIoError.
Status SqliteError(sqlite3* db, int rc, const std::string& path, const std::string& what);
// A column as text / as bytes (empty for NULL); the view lives until the next step.
std::string ColumnText(sqlite3_stmt* st, int col);
std::string_view ColumnBlob(sqlite3_stmt* st, int col);

// The backend (OpenSqliteBackend, store_backend_internal.h). Its members are defined by stage:
// sqlite_backend.cc, sqlite_changes.cc, sqlite_models.cc.
class SqliteBackend : public StoreBackend {
 public:
  explicit SqliteBackend(const StoreOptions& options) : options_(options) {}
  ~SqliteBackend() override {
    if (in_write_) AbortWrite();
    if (poll_db_) sqlite3_close(poll_db_);
    if (db_) sqlite3_close(db_);
  }

  Status Open();
  Status Load(StoreIndex& index) override;
  StatusOr<StoreChanges> ReadChanges(const StoreIndex& index) override;
  Status BeginWrite() override;
  Status Commit(const StoreIndex& index, const PreparedBatch& batch) override;
  void AbortWrite() override;
  StatusOr<bool> WaitForChange(std::chrono::milliseconds timeout) override;
  StatusOr<StoredModel> PutModel(std::string_view content, const StoredModelInfo& info) override;
  StatusOr<std::string> ReadModel(std::string_view id) override;
  StatusOr<std::vector<StoredModel>> ListModels() override;
  Status ActivateModel(std::string_view id, std::string_view by) override;

 private:
  Status Exec(const char* sql, const std::string& what) {
    char* err = nullptr;
    int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &err);
    if (err) sqlite3_free(err);
    if (rc != SQLITE_OK) return SqliteError(db_, rc, options_.path, what);
    return Status::Ok();
  }
  void Rollback() { sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr); }
  // Switching a new file to WAL needs it for a moment alone, and SQLite answers SQLITE_BUSY at
  // once (no busy handler) while another process is creating the same store: retried within
  // the busy timeout.
  Status EnableWal() {
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(kBusyTimeoutMs);
    while (true) {
      const int rc = sqlite3_exec(db_, "PRAGMA journal_mode=WAL", nullptr, nullptr, nullptr);
      if (rc == SQLITE_OK) return Status::Ok();
      if (rc != SQLITE_BUSY || std::chrono::steady_clock::now() >= end) return SqliteError(db_, rc, options_.path, "cannot enable WAL");
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  }
  // False when another connection created the store between Open's look and our lock.
  StatusOr<bool> CreateTables();
  Status UpgradeToLog();
  Status AddChecksums();
  // Reads every row into `index`, summing them by group as they come (options_.checksums);
  // with `verify_against`, every group must match it (kDataLoss naming the first that does not).
  Status LoadAll(StoreIndex& index, const ContentChecksums* verify_against);
  // Terms / provenances with ids from `from` on (dense), summed into `sums` when given.
  Status ReadTerms(uint32_t from, std::vector<Term>* out, ContentChecksums* sums);
  Status ReadProvenances(uint32_t from, std::vector<Provenance>* out, ContentChecksums* sums);
  StatusOr<uint64_t> LastCommit(sqlite3* db);
  // Appends a change-log row with the next number (inside the caller's transaction) and drops
  // the rows older than kKeptCommits.
  StatusOr<uint64_t> LogCommit(int kind, const IndexChange* change);
  // Runs `body` in a BEGIN IMMEDIATE transaction: COMMIT when it returned Ok, else ROLLBACK.
  Status InWriteTransaction(const std::function<Status()>& body);
  StatusOr<std::optional<StoredModel>> FindModel(std::string_view id);

  StoreOptions options_;
  sqlite3* db_ = nullptr;
  sqlite3* poll_db_ = nullptr;  // WaitForChange's own connection
  bool has_tables_ = false;     // cage_meta is there (a read-only empty file has none)
  std::atomic<bool> has_log_{false};  // format 3: cage_commits, cage_models (WaitForChange reads it)
  bool upgrade_v1_ = false;     // format 1 opened for writing: Load adds checksums and the log
  bool in_write_ = false;
  int64_t data_version_ = -1;   // stores without a log: PRAGMA data_version at Load
  // The stored group checksums, kept equal to the file's as of seq_.
  ContentChecksums checksums_;
};

}  // namespace cage::kg::internal
