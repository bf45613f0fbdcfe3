// The SQLite backend: one file in WAL mode (docs/knowledge-graph.md, "Persistence guarantees
// (SQLite)", "Corruption" and "Several writers and readers"). Tables: cage_meta, terms,
// provenances, triples (WITHOUT ROWID, keyed by (s, p, o)), cage_checksums, and since format
// version 3 the change log cage_commits and the model versions cage_models and
// cage_model_activations.
//
// Why a write is one BEGIN IMMEDIATE ... COMMIT with the checksums of the groups it touches:
// a committed batch survives kill -9 and an interrupted one leaves no trace, and the file's
// sums always describe its rows (store_checksums_internal.h). BEGIN IMMEDIATE is also the
// writer lock: SQLite lets one connection hold it; the others wait (busy timeout).
// Why what others committed is checked against the checksums too: the change log is not
// summed itself; the state it leads to is, so a damaged log row is kDataLoss, not merged.
#include <sqlite3.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <functional>
#include <optional>
#include <thread>

#include "cage/kg/input.h"
#include "store_backend_internal.h"
#include "store_checksums_internal.h"

namespace cage::kg::internal {
namespace {

// 3: with the change log and model versions; 2: content checksums (cage_checksums); 1: neither.
// Older stores are upgraded when opened for writing.
constexpr int kFormatVersion = 3;
constexpr int kFormatWithChecksums = 2;
constexpr int kFormatWithoutChecksums = 1;
// How long a writer waits for another's transaction (4 robots teaching at once queue here).
constexpr int kBusyTimeoutMs = 30000;
// Change-log kinds.
constexpr int kTriplesCommit = 0, kModelsCommit = 1;

const char kCreateLogTables[] =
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

Status SqliteError(sqlite3* db, int rc, const std::string& path, const std::string& what) {
  std::string msg = path + ": " + what + ": " + (db ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
  if (rc == SQLITE_NOTADB)
    return DataLossError(path + " is not a readable CAGE store (" + sqlite3_errstr(rc) +
                         "): the file is corrupt or not a SQLite database");
  if (rc == SQLITE_BUSY)
    return UnavailableError(path + ": " + what + ": the store stayed locked by another writer for " +
                            std::to_string(kBusyTimeoutMs / 1000) + " s");
  if (rc == SQLITE_CORRUPT) {  // what was being read, and the page when SQLite can tell
    const std::string where = db ? DescribeCorruption(db) : "";
    return DataLossError(path + " is corrupt: " + what + ": " + sqlite3_errstr(rc) + (where.empty() ? "" : " (" + where + ")"));
  }
  return IoError(msg);
}

std::string ColumnText(sqlite3_stmt* st, int col) {
  const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(st, col));
  return std::string(p ? p : "", static_cast<size_t>(sqlite3_column_bytes(st, col)));
}

std::string_view ColumnBlob(sqlite3_stmt* st, int col) {
  const void* p = sqlite3_column_blob(st, col);
  return p ? std::string_view(static_cast<const char*>(p), static_cast<size_t>(sqlite3_column_bytes(st, col)))
           : std::string_view();
}

}  // namespace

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

Status SqliteBackend::Open() {
  const std::string& path = options_.path;
  std::error_code ec;
  const bool exists = std::filesystem::exists(path, ec);
  if (options_.read_only && !exists)
    return NotFoundError("store file " + path + " does not exist (create it with `cage graph import --store " + path + " ...`)");
  // Only a regular file below the bound (a directory, FIFO or device is refused, naming it).
  if (exists) CAGE_RETURN_IF_ERROR(CheckInputFile(path, InputKind::kStore));
  int flags = options_.read_only ? SQLITE_OPEN_READONLY : (SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  int rc = sqlite3_open_v2(path.c_str(), &db_, flags | SQLITE_OPEN_NOMUTEX, nullptr);
  if (rc != SQLITE_OK) return SqliteError(db_, rc, path, "cannot open");
  sqlite3_busy_timeout(db_, kBusyTimeoutMs);

  // The first read tells a SQLite file from anything else.
  int tables = 0;
  bool cage_meta = false, cage_checksums = false;
  {
    Stmt q(db_, "SELECT name FROM sqlite_master WHERE type='table'");
    if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot read the schema");
    while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
      ++tables;
      const std::string_view name(reinterpret_cast<const char*>(sqlite3_column_text(q.get(), 0)));
      cage_meta |= name == "cage_meta";
      cage_checksums |= name == "cage_checksums";
    }
    if (rc != SQLITE_DONE) return SqliteError(db_, rc, path, "cannot read the schema");
  }
  if (tables > 0 && !cage_meta)
    return DataLossError(path + " is a SQLite database but not a CAGE store (no cage_meta table)");
  if (!cage_meta) {
    // An empty SQLite file is what a creation interrupted before its first commit leaves: an
    // empty store (read-only: nothing to load).
    if (options_.read_only) return Status::Ok();
    CAGE_RETURN_IF_ERROR(EnableWal());
    CAGE_RETURN_IF_ERROR(Exec("PRAGMA synchronous=NORMAL", "cannot set synchronous"));
    CAGE_ASSIGN_OR_RETURN(const bool created, CreateTables());
    if (created) return Status::Ok();
    // Another process created it meanwhile: open it again, as the store it now is (once: the
    // tables exist from now on).
    sqlite3_close(db_);
    db_ = nullptr;
    return Open();
  }
  // cage_meta first, checked against its checksum before its version is believed: a flipped
  // bit in "3" is damage, not a store from another build.
  ContentChecksums meta;
  std::string version_text;
  {
    Stmt q(db_, "SELECT key, value FROM cage_meta");
    if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot read cage_meta");
    while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
      const std::string key = ColumnText(q.get(), 0), value = ColumnText(q.get(), 1);
      meta.AddMeta(key, value);
      if (key == "version") version_text = value;
    }
    if (rc != SQLITE_DONE) return SqliteError(db_, rc, path, "cannot read cage_meta");
  }
  if (cage_checksums && options_.checksums) {
    CAGE_ASSIGN_OR_RETURN(ContentChecksums stored, ReadStoredChecksums(db_, path));
    CAGE_RETURN_IF_ERROR(ContentChecksums::Compare(meta, stored, path, {ChecksumTable::kMeta}));
  }
  if (version_text.empty()) return DataLossError(path + ": cage_meta has no version: not a CAGE store");
  const int version = std::atoi(version_text.c_str());
  if (version != kFormatVersion && version != kFormatWithChecksums && version != kFormatWithoutChecksums)
    return FailedPreconditionError(path + ": store format version " + version_text + ", this build reads versions 1 to " +
                                   std::to_string(kFormatVersion));
  if ((version >= kFormatWithChecksums) != cage_checksums)
    return DataLossError(path + " is corrupt: cage_meta says format version " + version_text + " but the table of checksums is " +
                         (cage_checksums ? "there" : "missing"));
  if (version == kFormatWithoutChecksums && options_.read_only)
    return FailedPreconditionError(path + " was written without content checksums (store format version 1): open it once for "
                                   "writing (e.g. any `cage graph import --store " + path + " ...`) to add them");
  has_tables_ = true;
  has_log_ = version == kFormatVersion;
  if (options_.read_only) return Status::Ok();
  CAGE_RETURN_IF_ERROR(EnableWal());
  // NORMAL in WAL mode: a committed transaction survives a process crash (kill -9); only an
  // OS crash / power loss may lose the last commits (never corrupt the file).
  CAGE_RETURN_IF_ERROR(Exec("PRAGMA synchronous=NORMAL", "cannot set synchronous"));
  if (version == kFormatWithoutChecksums) upgrade_v1_ = true;  // Load reads it, then sums it
  if (version == kFormatWithChecksums) return UpgradeToLog();
  return Status::Ok();
}

StatusOr<bool> SqliteBackend::CreateTables() {
  // Under the writer lock, and only if nobody created the tables since Open looked: processes
  // creating one new store at once would otherwise all run CREATE TABLE, and all but the first
  // fail ("table cage_meta already exists").
  CAGE_RETURN_IF_ERROR(Exec("BEGIN IMMEDIATE", "cannot create the store (the writer lock)"));
  bool exists = false;
  {
    Stmt q(db_, "SELECT 1 FROM sqlite_master WHERE type='table' AND name='cage_meta'");
    if (!q.ok()) {
      Rollback();
      return SqliteError(db_, q.rc(), options_.path, "cannot read the schema");
    }
    const int rc = sqlite3_step(q.get());
    if (rc != SQLITE_ROW && rc != SQLITE_DONE) {
      Rollback();
      return SqliteError(db_, rc, options_.path, "cannot read the schema");
    }
    exists = rc == SQLITE_ROW;
  }
  if (exists) {
    Rollback();
    return false;
  }
  const std::string version = std::to_string(kFormatVersion);
  Status s = Exec(
      ("CREATE TABLE cage_meta(key TEXT PRIMARY KEY, value TEXT NOT NULL) WITHOUT ROWID;"
       "INSERT INTO cage_meta VALUES('format', 'cage-kg'), ('version', '" + version + "');"
       "CREATE TABLE terms(id INTEGER PRIMARY KEY, kind INTEGER NOT NULL, value);"
       "CREATE TABLE provenances(id INTEGER PRIMARY KEY, origin INTEGER NOT NULL, source TEXT NOT NULL);"
       "CREATE TABLE triples(s INTEGER NOT NULL, p INTEGER NOT NULL, o INTEGER NOT NULL,"
       " prov INTEGER NOT NULL, PRIMARY KEY(s, p, o)) WITHOUT ROWID;" +
       std::string(kCreateChecksumsTable) + ";" + kCreateLogTables + ";").c_str(),
      "cannot create the store tables");
  checksums_ = {};
  checksums_.AddMeta("format", "cage-kg");
  checksums_.AddMeta("version", version);
  if (s.ok()) s = WriteChecksums(db_, options_.path, checksums_.Entries({ChecksumTable::kMeta}));
  if (s.ok()) s = Exec("COMMIT", "cannot create the store tables");
  if (!s.ok()) {
    Rollback();
    return s;
  }
  has_tables_ = has_log_ = true;
  return true;
}

// A version-2 store opened for writing: the change log and model tables, and version 3 (the
// version row is in cage_meta's checksum group: its sum moves with it).
Status SqliteBackend::UpgradeToLog() {
  return InWriteTransaction([&]() -> Status {
    std::string version_text;
    {
      Stmt q(db_, "SELECT value FROM cage_meta WHERE key = 'version'");
      if (q.ok() && sqlite3_step(q.get()) == SQLITE_ROW) version_text = ColumnText(q.get(), 0);
    }
    if (version_text == std::to_string(kFormatVersion)) {  // another writer upgraded it meanwhile
      has_log_ = true;
      return Status::Ok();
    }
    CAGE_RETURN_IF_ERROR(Exec((std::string(kCreateLogTables) + ";UPDATE cage_meta SET value = '" +
                               std::to_string(kFormatVersion) + "' WHERE key = 'version'").c_str(),
                              "cannot add the change log"));
    CAGE_ASSIGN_OR_RETURN(ContentChecksums stored, ReadStoredChecksums(db_, options_.path));
    ContentChecksums delta;
    delta.AddMeta("version", version_text, -1);
    delta.AddMeta("version", std::to_string(kFormatVersion));
    CAGE_RETURN_IF_ERROR(WriteChecksums(db_, options_.path, stored.Updated(delta)));
    has_log_ = true;
    return Status::Ok();
  });
}

// A version-1 store, inside Load's write transaction: the checksums of what LoadAll read
// (`checksums_`), the change log, and version 3.
Status SqliteBackend::AddChecksums() {
  const std::string version = std::to_string(kFormatVersion);
  CAGE_RETURN_IF_ERROR(Exec((std::string(kCreateChecksumsTable) + ";" + kCreateLogTables +
                             ";UPDATE cage_meta SET value = '" + version + "' WHERE key = 'version';").c_str(),
                            "cannot add checksums"));
  ContentChecksums all = checksums_;
  {
    Stmt q(db_, "SELECT key, value FROM cage_meta");
    while (q.ok() && sqlite3_step(q.get()) == SQLITE_ROW) all.AddMeta(ColumnText(q.get(), 0), ColumnText(q.get(), 1));
  }
  CAGE_RETURN_IF_ERROR(WriteChecksums(db_, options_.path, all.Entries({ChecksumTable::kMeta, ChecksumTable::kTerms,
                                                                        ChecksumTable::kProvenances, ChecksumTable::kTriples})));
  checksums_ = std::move(all);
  has_log_ = true;
  return Status::Ok();
}

Status SqliteBackend::InWriteTransaction(const std::function<Status()>& body) {
  CAGE_RETURN_IF_ERROR(Exec("BEGIN IMMEDIATE", "cannot begin a transaction"));
  Status s = body();
  if (s.ok()) s = Exec("COMMIT", "cannot commit");
  if (!s.ok()) Rollback();
  return s;
}

Status SqliteBackend::Load(StoreIndex& index) {
  const std::string& path = options_.path;
  if (!has_tables_ && options_.read_only) {
    // An empty file; someone may have created the store since (a Refresh loads again).
    Stmt q(db_, "SELECT count(*) FROM sqlite_master WHERE type='table' AND name='cage_meta'");
    if (q.ok() && sqlite3_step(q.get()) == SQLITE_ROW && sqlite3_column_int(q.get(), 0) > 0) {
      sqlite3_close(db_);
      db_ = nullptr;
      CAGE_RETURN_IF_ERROR(Open());
    }
  }
  if (!has_tables_) {
    Stmt q(db_, "PRAGMA data_version");
    if (q.ok() && sqlite3_step(q.get()) == SQLITE_ROW) data_version_ = sqlite3_column_int64(q.get(), 0);
    index.FinishLoad();
    return Status::Ok();
  }
  // One snapshot: a write transaction for a version-1 upgrade, else a read transaction (so a
  // writer committing meanwhile cannot make the terms and the triples disagree).
  const bool own_transaction = !in_write_;  // a reload under BeginWrite reads in the write's snapshot
  if (own_transaction) CAGE_RETURN_IF_ERROR(Exec(upgrade_v1_ ? "BEGIN IMMEDIATE" : "BEGIN", "cannot begin a transaction"));
  Status s = [&]() -> Status {
    if (upgrade_v1_) {  // read as it is, then checksum what was read
      CAGE_RETURN_IF_ERROR(LoadAll(index, nullptr));
      return AddChecksums();
    }
    std::optional<ContentChecksums> stored;
    if (options_.checksums) {
      CAGE_ASSIGN_OR_RETURN(stored, ReadStoredChecksums(db_, path));
    }
    CAGE_RETURN_IF_ERROR(LoadAll(index, stored ? &*stored : nullptr));
    if (has_log_) {
      CAGE_ASSIGN_OR_RETURN(seq_, LastCommit(db_));
    } else {
      Stmt q(db_, "PRAGMA data_version");
      if (q.ok() && sqlite3_step(q.get()) == SQLITE_ROW) data_version_ = sqlite3_column_int64(q.get(), 0);
    }
    return Status::Ok();
  }();
  if (own_transaction) {
    if (s.ok()) s = Exec("COMMIT", "cannot end the read");
    if (!s.ok()) Rollback();
  }
  if (!s.ok()) return s;
  upgrade_v1_ = false;
  return Status::Ok();
}

Status SqliteBackend::ReadTerms(uint32_t from, std::vector<Term>* out, ContentChecksums* sums) {
  const std::string& path = options_.path;
  Stmt q(db_, "SELECT id, kind, value FROM terms WHERE id >= ? ORDER BY id");
  if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot read terms");
  sqlite3_stmt* st = q.get();
  sqlite3_bind_int64(st, 1, from);
  int rc;
  while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
    const int64_t id = sqlite3_column_int64(st, 0);
    const int64_t expected = static_cast<int64_t>(from) + static_cast<int64_t>(out->size());
    if (id != expected)
      return DataLossError(path + " is corrupt: term " + std::to_string(expected) + " is missing (term ids are not dense)");
    const int kind = sqlite3_column_int(st, 1);
    switch (static_cast<TermKind>(kind)) {
      case TermKind::kIri: out->push_back(Term::Iri(ColumnText(st, 2))); break;
      case TermKind::kString: out->push_back(Term::String(ColumnText(st, 2))); break;
      case TermKind::kInteger: out->push_back(Term::Integer(sqlite3_column_int64(st, 2))); break;
      case TermKind::kDouble: out->push_back(Term::Double(sqlite3_column_double(st, 2))); break;
      case TermKind::kFloatVector: {
        const std::string_view bytes = ColumnBlob(st, 2);
        if (bytes.size() % sizeof(float))
          return DataLossError(path + " is corrupt: float vector term " + std::to_string(id) + " is truncated");
        std::vector<float> v(bytes.size() / sizeof(float));
        if (!bytes.empty()) std::memcpy(v.data(), bytes.data(), bytes.size());
        out->push_back(Term::FloatVector(std::move(v)));
        break;
      }
      default: return DataLossError(path + " is corrupt: term " + std::to_string(id) + " has unknown kind " + std::to_string(kind));
    }
    if (sums) sums->AddTerm(static_cast<uint32_t>(id), out->back());
  }
  if (rc != SQLITE_DONE) return SqliteError(db_, rc, path, "cannot read terms");
  return Status::Ok();
}

Status SqliteBackend::ReadProvenances(uint32_t from, std::vector<Provenance>* out, ContentChecksums* sums) {
  const std::string& path = options_.path;
  Stmt q(db_, "SELECT id, origin, source FROM provenances WHERE id >= ? ORDER BY id");
  if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot read provenances");
  sqlite3_bind_int64(q.get(), 1, from);
  int rc;
  while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
    const int64_t expected = static_cast<int64_t>(from) + static_cast<int64_t>(out->size());
    if (sqlite3_column_int64(q.get(), 0) != expected)
      return DataLossError(path + " is corrupt: provenance " + std::to_string(expected) + " is missing (provenance ids are not dense)");
    Provenance p{sqlite3_column_int(q.get(), 1) ? Origin::kInferred : Origin::kAsserted, ColumnText(q.get(), 2)};
    if (sums) sums->AddProvenance(static_cast<uint32_t>(expected), p);
    out->push_back(std::move(p));
  }
  if (rc != SQLITE_DONE) return SqliteError(db_, rc, path, "cannot read provenances");
  return Status::Ok();
}

Status SqliteBackend::LoadAll(StoreIndex& index, const ContentChecksums* verify_against) {
  const std::string& path = options_.path;
  ContentChecksums read;
  ContentChecksums* sums = options_.checksums ? &read : nullptr;
  int rc;
  size_t n_terms = 0, n_triples = 0;
  {
    Stmt q(db_, "SELECT (SELECT count(*) FROM terms), (SELECT count(*) FROM triples)");
    if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot count the terms and triples");
    if ((rc = sqlite3_step(q.get())) != SQLITE_ROW) return SqliteError(db_, rc, path, "cannot count the terms and triples");
    n_terms = static_cast<size_t>(sqlite3_column_int64(q.get(), 0));
    n_triples = static_cast<size_t>(sqlite3_column_int64(q.get(), 1));
  }
  {
    std::vector<Term> terms;
    terms.reserve(n_terms);
    CAGE_RETURN_IF_ERROR(ReadTerms(0, &terms, sums));
    index.ReserveTerms(terms.size());
    for (Term& t : terms) index.LoadTerm(std::move(t));
  }
  {
    std::vector<Provenance> provenances;
    CAGE_RETURN_IF_ERROR(ReadProvenances(0, &provenances, sums));
    for (Provenance& p : provenances) index.AppendProvenance(std::move(p));
  }
  std::vector<Row4>& spo = index.mutable_spo();
  spo.reserve(n_triples);
  {
    // WITHOUT ROWID: rows come in primary-key (s, p, o) order, i.e. already SPO-sorted.
    Stmt q(db_, "SELECT s, p, o, prov FROM triples");
    if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot read triples");
    sqlite3_stmt* st = q.get();
    const int64_t nt = static_cast<int64_t>(index.terms().size()), np = static_cast<int64_t>(index.provenances().size());
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
      int64_t s = sqlite3_column_int64(st, 0), p = sqlite3_column_int64(st, 1), o = sqlite3_column_int64(st, 2),
              pr = sqlite3_column_int64(st, 3);
      if (s < 0 || p < 0 || o < 0 || s >= nt || p >= nt || o >= nt || pr < 0 || pr >= np)
        return DataLossError(path + " is corrupt: the triple (" + std::to_string(s) + ", " + std::to_string(p) + ", " +
                             std::to_string(o) + ") with provenance " + std::to_string(pr) + " refers to no term or provenance (" +
                             std::to_string(nt) + " terms, " + std::to_string(np) + " provenances)");
      Row4 r{static_cast<uint32_t>(s), static_cast<uint32_t>(p), static_cast<uint32_t>(o), static_cast<uint32_t>(pr)};
      spo.push_back(r);
      if (sums) read.AddTriple(r.a, r.b, r.c, r.prov);
    }
    if (rc != SQLITE_DONE) return SqliteError(db_, rc, path, "cannot read triples");
  }
  if (verify_against) {
    CAGE_RETURN_IF_ERROR(ContentChecksums::Compare(
        read, *verify_against, path, {ChecksumTable::kTerms, ChecksumTable::kProvenances, ChecksumTable::kTriples}));
    checksums_ = *verify_against;
  } else {
    checksums_ = {};
    checksums_.Set(read.Entries({ChecksumTable::kTerms, ChecksumTable::kProvenances, ChecksumTable::kTriples}));
  }
  index.FinishLoad();
  return Status::Ok();
}

StatusOr<uint64_t> SqliteBackend::LastCommit(sqlite3* db) {
  Stmt q(db, "SELECT coalesce(max(seq), 0) FROM cage_commits");
  if (!q.ok()) return SqliteError(db, q.rc(), options_.path, "cannot read the change log");
  const int rc = sqlite3_step(q.get());
  if (rc != SQLITE_ROW) return SqliteError(db, rc, options_.path, "cannot read the change log");
  return static_cast<uint64_t>(sqlite3_column_int64(q.get(), 0));
}

StatusOr<StoreChanges> SqliteBackend::ReadChanges(const StoreIndex& index) {
  const std::string& path = options_.path;
  StoreChanges out;
  out.seq = seq_;
  if (!has_log_) {  // an empty read-only file or a version-2 store: any change means load again
    Stmt q(db_, "PRAGMA data_version");
    if (!q.ok() || sqlite3_step(q.get()) != SQLITE_ROW) return SqliteError(db_, q.rc(), path, "cannot read the data version");
    if (sqlite3_column_int64(q.get(), 0) != data_version_) out.reload = true;
    return out;
  }
  const bool own_read = !in_write_;  // under BeginWrite the write transaction is the snapshot
  if (own_read) CAGE_RETURN_IF_ERROR(Exec("BEGIN", "cannot begin a transaction"));
  Status s = [&]() -> Status {
    CAGE_ASSIGN_OR_RETURN(const uint64_t last, LastCommit(db_));
    if (last == seq_) return Status::Ok();
    std::vector<LoggedCommit> commits;
    {
      Stmt q(db_, "SELECT seq, kind, added, removed FROM cage_commits WHERE seq > ? ORDER BY seq");
      if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot read the change log");
      sqlite3_bind_int64(q.get(), 1, static_cast<int64_t>(seq_));
      uint64_t expect = seq_ + 1;
      int rc;
      while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
        const uint64_t seq = static_cast<uint64_t>(sqlite3_column_int64(q.get(), 0));
        if (seq != expect) {  // pruned, or never logged: this reader is too far behind
          out.reload = true;
          break;
        }
        ++expect;
        ++out.commits;
        if (sqlite3_column_int(q.get(), 1) == kModelsCommit) {
          out.models_changed = true;
          continue;
        }
        if (sqlite3_column_type(q.get(), 2) == SQLITE_NULL) {  // too large to log
          out.reload = true;
          break;
        }
        LoggedCommit c;
        if (!DecodeRows(ColumnBlob(q.get(), 2), &c.added) || !DecodeRows(ColumnBlob(q.get(), 3), &c.removed))
          return DataLossError(path + " is corrupt: change log entry " + std::to_string(seq) + " is not whole rows");
        commits.push_back(std::move(c));
      }
      if (rc != SQLITE_DONE && rc != SQLITE_ROW) return SqliteError(db_, rc, path, "cannot read the change log");
      if (!out.reload && expect != last + 1) out.reload = true;
    }
    out.seq = last;
    if (out.reload) return Status::Ok();
    std::vector<Term> terms;
    std::vector<Provenance> provenances;
    ContentChecksums delta;
    ContentChecksums* sums = options_.checksums ? &delta : nullptr;
    CAGE_RETURN_IF_ERROR(ReadTerms(static_cast<uint32_t>(index.terms().size()), &terms, sums));
    CAGE_RETURN_IF_ERROR(ReadProvenances(static_cast<uint32_t>(index.provenances().size()), &provenances, sums));
    out.change = CombineChanges(index, std::move(terms), std::move(provenances), commits);
    const uint32_t n_terms = static_cast<uint32_t>(index.terms().size() + out.change.new_terms.size());
    const uint32_t n_provs = static_cast<uint32_t>(index.provenances().size() + out.change.new_provenances.size());
    for (const Row4& r : out.change.added)
      if (r.a >= n_terms || r.b >= n_terms || r.c >= n_terms || r.prov >= n_provs)
        return DataLossError(path + " is corrupt: the change log adds a triple that refers to no term or provenance");
    if (sums) {  // the state the log leads to must be the state the checksums describe
      for (const Row4& r : out.change.added) delta.AddTriple(r.a, r.b, r.c, r.prov);
      for (const Row3& r : out.change.removed)
        if (const Row4* old = index.FindSpo(r.a, r.b, r.c)) delta.AddTriple(r.a, r.b, r.c, old->prov, -1);
      ContentChecksums next = checksums_;
      next.Set(checksums_.Updated(delta));
      CAGE_ASSIGN_OR_RETURN(ContentChecksums stored, ReadStoredChecksums(db_, path));
      CAGE_RETURN_IF_ERROR(ContentChecksums::Compare(
          next, stored, path, {ChecksumTable::kTerms, ChecksumTable::kProvenances, ChecksumTable::kTriples}));
      checksums_ = std::move(next);
    }
    return Status::Ok();
  }();
  if (own_read) {
    if (s.ok()) s = Exec("COMMIT", "cannot end the read");
    if (!s.ok()) Rollback();
  }
  if (!s.ok()) return s;
  if (!out.reload) {
    seq_ = out.seq;
    }
  return out;
}

Status SqliteBackend::BeginWrite() {
  CAGE_RETURN_IF_ERROR(Exec("BEGIN IMMEDIATE", "cannot begin a transaction"));
  in_write_ = true;
  return Status::Ok();
}

void SqliteBackend::AbortWrite() {
  if (!in_write_) return;
  Rollback();
  in_write_ = false;
}

StatusOr<uint64_t> SqliteBackend::LogCommit(int kind, const IndexChange* change) {
  CAGE_ASSIGN_OR_RETURN(const uint64_t last, LastCommit(db_));
  const uint64_t seq = last + 1;
  Stmt ins(db_, "INSERT INTO cage_commits(seq, kind, added, removed) VALUES(?, ?, ?, ?)");
  if (!ins.ok()) return SqliteError(db_, ins.rc(), options_.path, "cannot log the commit");
  sqlite3_bind_int64(ins.get(), 1, static_cast<int64_t>(seq));
  sqlite3_bind_int(ins.get(), 2, kind);
  std::string added, removed;
  if (change && change->added.size() + change->removed.size() <= kMaxLoggedRows) {
    added = EncodeRows(change->added);
    removed = EncodeRows(change->removed);
    // A zero-length blob, not NULL (NULL means "not logged").
    sqlite3_bind_blob(ins.get(), 3, added.data(), static_cast<int>(added.size()), SQLITE_STATIC);
    sqlite3_bind_blob(ins.get(), 4, removed.data(), static_cast<int>(removed.size()), SQLITE_STATIC);
    if (added.empty()) sqlite3_bind_zeroblob(ins.get(), 3, 0);
    if (removed.empty()) sqlite3_bind_zeroblob(ins.get(), 4, 0);
  }
  int rc = sqlite3_step(ins.get());
  if (rc != SQLITE_DONE) return SqliteError(db_, rc, options_.path, "cannot log the commit");
  if (seq > kKeptCommits) {
    Stmt del(db_, "DELETE FROM cage_commits WHERE seq <= ?");
    if (!del.ok()) return SqliteError(db_, del.rc(), options_.path, "cannot prune the change log");
    sqlite3_bind_int64(del.get(), 1, static_cast<int64_t>(seq - kKeptCommits));
    rc = sqlite3_step(del.get());
    if (rc != SQLITE_DONE) return SqliteError(db_, rc, options_.path, "cannot prune the change log");
  }
  return seq;
}

Status SqliteBackend::Commit(const StoreIndex& index, const PreparedBatch& batch) {
  const std::vector<Term>& new_terms = batch.change.new_terms;
  const std::vector<Provenance>& new_provs = batch.change.new_provenances;
  const std::vector<Row4>& added = batch.change.added;
  const std::vector<Row3>& removed = batch.change.removed;
  const std::string& path = options_.path;
  if (!in_write_) return InternalError(path + ": Commit without BeginWrite");
  auto abort = [&](Status s) {
    AbortWrite();
    return s;
  };
  auto fail = [&](int rc, const char* what) { return abort(SqliteError(db_, rc, path, what)); };
  {
    Stmt ins(db_, "INSERT INTO terms(id, kind, value) VALUES(?, ?, ?)");
    if (!ins.ok()) return fail(ins.rc(), "cannot prepare");
    TermId id = batch.first_term;
    for (const Term& t : new_terms) {
      sqlite3_stmt* st = ins.get();
      sqlite3_bind_int64(st, 1, id++);
      sqlite3_bind_int(st, 2, static_cast<int>(t.kind()));
      switch (t.kind()) {
        case TermKind::kIri:
        case TermKind::kString: sqlite3_bind_text(st, 3, t.text().data(), static_cast<int>(t.text().size()), SQLITE_STATIC); break;
        case TermKind::kInteger: sqlite3_bind_int64(st, 3, t.integer()); break;
        case TermKind::kDouble: sqlite3_bind_double(st, 3, t.real()); break;
        case TermKind::kFloatVector:
          sqlite3_bind_blob(st, 3, t.vector().data(), static_cast<int>(t.vector().size() * sizeof(float)), SQLITE_STATIC);
          break;
      }
      int rc = sqlite3_step(st);
      if (rc != SQLITE_DONE) return fail(rc, "cannot write a term");
      sqlite3_reset(st);
    }
  }
  {
    Stmt ins(db_, "INSERT INTO provenances(id, origin, source) VALUES(?, ?, ?)");
    if (!ins.ok()) return fail(ins.rc(), "cannot prepare");
    uint32_t id = batch.first_provenance;
    for (const Provenance& p : new_provs) {
      sqlite3_bind_int64(ins.get(), 1, id++);
      sqlite3_bind_int(ins.get(), 2, static_cast<int>(p.origin));
      sqlite3_bind_text(ins.get(), 3, p.source.data(), static_cast<int>(p.source.size()), SQLITE_STATIC);
      int rc = sqlite3_step(ins.get());
      if (rc != SQLITE_DONE) return fail(rc, "cannot write a provenance");
      sqlite3_reset(ins.get());
    }
  }
  {
    Stmt ins(db_, "INSERT INTO triples(s, p, o, prov) VALUES(?, ?, ?, ?)");
    if (!ins.ok()) return fail(ins.rc(), "cannot prepare");
    for (const Row4& r : added) {
      sqlite3_bind_int64(ins.get(), 1, r.a);
      sqlite3_bind_int64(ins.get(), 2, r.b);
      sqlite3_bind_int64(ins.get(), 3, r.c);
      sqlite3_bind_int64(ins.get(), 4, r.prov);
      int rc = sqlite3_step(ins.get());
      if (rc != SQLITE_DONE) return fail(rc, "cannot write a triple");
      sqlite3_reset(ins.get());
    }
  }
  std::vector<ContentChecksums::Entry> sums;
  if (options_.checksums) {  // the groups this batch touches, in the same transaction
    ContentChecksums delta;
    TermId id = batch.first_term;
    for (const Term& t : new_terms) delta.AddTerm(id++, t);
    uint32_t pid = batch.first_provenance;
    for (const Provenance& p : new_provs) delta.AddProvenance(pid++, p);
    for (const Row4& r : added) delta.AddTriple(r.a, r.b, r.c, r.prov);
    for (const Row3& r : removed)
      if (const Row4* old = index.FindSpo(r.a, r.b, r.c)) delta.AddTriple(r.a, r.b, r.c, old->prov, -1);
    sums = checksums_.Updated(delta);
    if (Status s = WriteChecksums(db_, path, sums); !s.ok()) return abort(s);
  }
  if (!removed.empty()) {
    Stmt del(db_, "DELETE FROM triples WHERE s = ? AND p = ? AND o = ?");
    if (!del.ok()) return fail(del.rc(), "cannot prepare");
    for (const Row3& r : removed) {
      sqlite3_bind_int64(del.get(), 1, r.a);
      sqlite3_bind_int64(del.get(), 2, r.b);
      sqlite3_bind_int64(del.get(), 3, r.c);
      int rc = sqlite3_step(del.get());
      if (rc != SQLITE_DONE) return fail(rc, "cannot delete a triple");
      sqlite3_reset(del.get());
    }
  }
  auto seq = LogCommit(kTriplesCommit, &batch.change);
  if (!seq.ok()) return abort(seq.status());
  if (*seq != seq_ + 1)  // the façade reads what others committed under the lock, always
    return abort(InternalError(path + ": a batch prepared at commit " + std::to_string(seq_) + " would be commit " +
                               std::to_string(*seq)));
  int rc = sqlite3_exec(db_, "COMMIT", nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) return fail(rc, "cannot commit");
  in_write_ = false;
  seq_ = *seq;
  checksums_.Set(sums);
  return Status::Ok();
}

StatusOr<bool> SqliteBackend::WaitForChange(std::chrono::milliseconds timeout) {
  const std::string& path = options_.path;
  if (!poll_db_) {
    const int rc = sqlite3_open_v2(path.c_str(), &poll_db_, SQLITE_OPEN_READONLY | SQLITE_OPEN_NOMUTEX, nullptr);
    if (rc != SQLITE_OK) return SqliteError(poll_db_, rc, path, "cannot open a connection to watch the store");
    sqlite3_busy_timeout(poll_db_, kBusyTimeoutMs);
  }
  // With a change log: is there a commit this store does not hold? Without one (a version-2
  // or an empty read-only file): did the file change since Load?
  const bool logged = has_log_;
  int64_t first_version = -1;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    if (logged) {
      auto last = LastCommit(poll_db_);
      if (last.ok() && *last > seq_.load()) return true;
    } else {
      Stmt q(poll_db_, "PRAGMA data_version");
      if (q.ok() && sqlite3_step(q.get()) == SQLITE_ROW) {
        const int64_t v = sqlite3_column_int64(q.get(), 0);
        if (first_version < 0) first_version = v;
        else if (v != first_version) return true;
      }
    }
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

StatusOr<std::optional<StoredModel>> SqliteBackend::FindModel(std::string_view id) {
  CAGE_ASSIGN_OR_RETURN(std::vector<StoredModel> all, ListModels());
  for (StoredModel& v : all)
    if (v.id == id) return std::optional<StoredModel>(std::move(v));
  return std::optional<StoredModel>();
}

StatusOr<StoredModel> SqliteBackend::PutModel(std::string_view content, const StoredModelInfo& info) {
  const std::string id = ModelId(content);
  CAGE_RETURN_IF_ERROR(InWriteTransaction([&]() -> Status {
    Stmt ins(db_, "INSERT OR IGNORE INTO cage_models(id, created_ms, description, size, content) VALUES(?, ?, ?, ?, ?)");
    if (!ins.ok()) return SqliteError(db_, ins.rc(), options_.path, "cannot store the model");
    sqlite3_bind_text(ins.get(), 1, id.data(), static_cast<int>(id.size()), SQLITE_STATIC);
    sqlite3_bind_int64(ins.get(), 2, info.created_unix_ms ? info.created_unix_ms : NowUnixMs());
    sqlite3_bind_text(ins.get(), 3, info.description.data(), static_cast<int>(info.description.size()), SQLITE_STATIC);
    sqlite3_bind_int64(ins.get(), 4, static_cast<int64_t>(content.size()));
    sqlite3_bind_blob64(ins.get(), 5, content.data(), content.size(), SQLITE_STATIC);
    int rc = sqlite3_step(ins.get());
    if (rc != SQLITE_DONE) return SqliteError(db_, rc, options_.path, "cannot store the model");
    if (info.activate) {
      Stmt act(db_, "INSERT INTO cage_model_activations(id, at_ms, activated_by) VALUES(?, ?, ?)");
      if (!act.ok()) return SqliteError(db_, act.rc(), options_.path, "cannot activate the model");
      sqlite3_bind_text(act.get(), 1, id.data(), static_cast<int>(id.size()), SQLITE_STATIC);
      sqlite3_bind_int64(act.get(), 2, NowUnixMs());
      sqlite3_bind_text(act.get(), 3, info.by.data(), static_cast<int>(info.by.size()), SQLITE_STATIC);
      rc = sqlite3_step(act.get());
      if (rc != SQLITE_DONE) return SqliteError(db_, rc, options_.path, "cannot activate the model");
    }
    return LogCommit(kModelsCommit, nullptr).status();
  }));
  CAGE_ASSIGN_OR_RETURN(std::optional<StoredModel> stored, FindModel(id));
  if (!stored) return InternalError(options_.path + ": model " + id + " was stored but is not listed");
  return std::move(*stored);
}

StatusOr<std::string> SqliteBackend::ReadModel(std::string_view id) {
  const std::string& path = options_.path;
  if (!has_log_) return NotFoundError("no model version " + std::string(id) + " in " + path + " (it holds no models)");
  Stmt q(db_, "SELECT content FROM cage_models WHERE id = ?");
  if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot read the model");
  sqlite3_bind_text(q.get(), 1, id.data(), static_cast<int>(id.size()), SQLITE_STATIC);
  const int rc = sqlite3_step(q.get());
  if (rc == SQLITE_DONE) return NotFoundError("no model version " + std::string(id) + " in " + path + " (see `cage models`)");
  if (rc != SQLITE_ROW) return SqliteError(db_, rc, path, "cannot read the model");
  std::string content(ColumnBlob(q.get(), 0));
  if (ModelId(content) != id)
    return DataLossError(path + " is corrupt: model " + std::string(id) + " no longer hashes to its id");
  return content;
}

StatusOr<std::vector<StoredModel>> SqliteBackend::ListModels() {
  std::vector<StoredModel> out;
  if (!has_log_) return out;
  const std::string& path = options_.path;
  Stmt q(db_,
         "SELECT m.id, m.created_ms, m.description, m.size, a.at_ms, a.activated_by,"
         " a.seq = (SELECT max(seq) FROM cage_model_activations)"
         " FROM cage_models m"
         " LEFT JOIN (SELECT id, max(seq) AS seq FROM cage_model_activations GROUP BY id) last ON last.id = m.id"
         " LEFT JOIN cage_model_activations a ON a.seq = last.seq"
         " ORDER BY m.created_ms, m.id");
  if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot list the models");
  int rc;
  while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
    StoredModel v;
    v.id = ColumnText(q.get(), 0);
    v.created_unix_ms = sqlite3_column_int64(q.get(), 1);
    v.description = ColumnText(q.get(), 2);
    v.size_bytes = static_cast<uint64_t>(sqlite3_column_int64(q.get(), 3));
    v.activated_unix_ms = sqlite3_column_int64(q.get(), 4);
    v.activated_by = ColumnText(q.get(), 5);
    v.active = sqlite3_column_int(q.get(), 6) == 1;
    out.push_back(std::move(v));
  }
  if (rc != SQLITE_DONE) return SqliteError(db_, rc, path, "cannot list the models");
  return out;
}

Status SqliteBackend::ActivateModel(std::string_view id, std::string_view by) {
  return InWriteTransaction([&]() -> Status {
    {
      Stmt q(db_, "SELECT 1 FROM cage_models WHERE id = ?");
      if (!q.ok()) return SqliteError(db_, q.rc(), options_.path, "cannot activate the model");
      sqlite3_bind_text(q.get(), 1, id.data(), static_cast<int>(id.size()), SQLITE_STATIC);
      if (sqlite3_step(q.get()) != SQLITE_ROW)
        return NotFoundError("no model version " + std::string(id) + " in " + options_.path + " (see `cage models`)");
    }
    Stmt act(db_, "INSERT INTO cage_model_activations(id, at_ms, activated_by) VALUES(?, ?, ?)");
    if (!act.ok()) return SqliteError(db_, act.rc(), options_.path, "cannot activate the model");
    sqlite3_bind_text(act.get(), 1, id.data(), static_cast<int>(id.size()), SQLITE_STATIC);
    sqlite3_bind_int64(act.get(), 2, NowUnixMs());
    sqlite3_bind_text(act.get(), 3, by.data(), static_cast<int>(by.size()), SQLITE_STATIC);
    const int rc = sqlite3_step(act.get());
    if (rc != SQLITE_DONE) return SqliteError(db_, rc, options_.path, "cannot activate the model");
    return LogCommit(kModelsCommit, nullptr).status();
  });
}

StatusOr<std::unique_ptr<StoreBackend>> OpenSqliteBackend(const StoreOptions& options) {
  auto backend = std::make_unique<SqliteBackend>(options);
  CAGE_RETURN_IF_ERROR(backend->Open());
  return std::unique_ptr<StoreBackend>(std::move(backend));
}

}  // namespace cage::kg::internal
