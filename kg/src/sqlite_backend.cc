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
//
// This file: opening, creating, upgrading and loading a store (the class and what the stages
// share: sqlite_backend_internal.h; commits and the change log: sqlite_changes.cc; model
// versions: sqlite_models.cc).

#include <algorithm>
#include <cstring>
#include <filesystem>

#include "cage/kg/input.h"
#include "sqlite_backend_internal.h"

namespace cage::kg::internal {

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

StatusOr<std::unique_ptr<StoreBackend>> OpenSqliteBackend(const StoreOptions& options) {
  auto backend = std::make_unique<SqliteBackend>(options);
  CAGE_RETURN_IF_ERROR(backend->Open());
  return std::unique_ptr<StoreBackend>(std::move(backend));
}

}  // namespace cage::kg::internal
