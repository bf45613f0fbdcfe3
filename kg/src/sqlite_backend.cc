// The SQLite backend: one file in WAL mode, tables cage_meta, terms, provenances, triples
// (WITHOUT ROWID, keyed by (s, p, o)) and cage_checksums (docs/knowledge-graph.md,
// "Persistence guarantees (SQLite)" and "Corruption").
//
// Why Commit is one BEGIN IMMEDIATE ... COMMIT with the checksums of the groups it touches:
// a committed batch survives kill -9 and an interrupted one leaves no trace, and the file's
// sums always describe its rows (store_checksums_internal.h).
#include <sqlite3.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <optional>

#include "cage/kg/input.h"
#include "store_backend_internal.h"
#include "store_checksums_internal.h"

namespace cage::kg::internal {
namespace {

// 2: with content checksums (cage_checksums). A version-1 store gets them when opened for writing.
constexpr int kFormatVersion = 2;
constexpr int kFormatWithoutChecksums = 1;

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
  if (rc == SQLITE_CORRUPT) {  // what was being read, and the page when SQLite can tell
    const std::string where = db ? DescribeCorruption(db) : "";
    return DataLossError(path + " is corrupt: " + what + ": " + sqlite3_errstr(rc) + (where.empty() ? "" : " (" + where + ")"));
  }
  return IoError(msg);
}
}  // namespace

class SqliteBackend : public StoreBackend {
 public:
  explicit SqliteBackend(const StoreOptions& options) : options_(options) {}
  ~SqliteBackend() override {
    if (db_) sqlite3_close(db_);
  }

  Status OpenAndLoad(StoreIndex& index);
  Status Commit(const StoreIndex& index, const PreparedBatch& batch) override;

 private:
  Status Exec(const char* sql, const std::string& what) {
    char* err = nullptr;
    int rc = sqlite3_exec(db_, sql, nullptr, nullptr, &err);
    if (err) sqlite3_free(err);
    if (rc != SQLITE_OK) return SqliteError(db_, rc, options_.path, what);
    return Status::Ok();
  }
  Status CreateTables();
  Status AddChecksums();
  Status LoadAll(StoreIndex& index, const ContentChecksums* verify_against);

  StoreOptions options_;
  sqlite3* db_ = nullptr;
  // The stored group checksums, kept equal to the file's.
  ContentChecksums checksums_;
};

Status SqliteBackend::OpenAndLoad(StoreIndex& index) {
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
  sqlite3_busy_timeout(db_, 5000);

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
    CAGE_RETURN_IF_ERROR(Exec("PRAGMA journal_mode=WAL", "cannot enable WAL"));
    CAGE_RETURN_IF_ERROR(CreateTables());
    if (!options_.read_only) CAGE_RETURN_IF_ERROR(Exec("PRAGMA synchronous=NORMAL", "cannot set synchronous"));
    return LoadAll(index, nullptr);
  }
  // cage_meta first, checked against its checksum before its version is believed: a flipped
  // bit in "2" is damage, not a store from another build.
  ContentChecksums meta;
  std::string version_text;
  {
    Stmt q(db_, "SELECT key, value FROM cage_meta");
    if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot read cage_meta");
    while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
      auto text = [&](int col) {
        const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(q.get(), col));
        return std::string(p ? p : "", static_cast<size_t>(sqlite3_column_bytes(q.get(), col)));
      };
      const std::string key = text(0), value = text(1);
      meta.AddMeta(key, value);
      if (key == "version") version_text = value;
    }
    if (rc != SQLITE_DONE) return SqliteError(db_, rc, path, "cannot read cage_meta");
  }
  std::optional<ContentChecksums> stored;
  if (cage_checksums) {
    CAGE_ASSIGN_OR_RETURN(stored, ReadStoredChecksums(db_, path));
    if (options_.checksums)
      CAGE_RETURN_IF_ERROR(ContentChecksums::Compare(meta, *stored, path, {ChecksumTable::kMeta}));
  }
  if (version_text.empty()) return DataLossError(path + ": cage_meta has no version: not a CAGE store");
  const int version = std::atoi(version_text.c_str());
  if (version != kFormatVersion && version != kFormatWithoutChecksums)
    return FailedPreconditionError(path + ": store format version " + version_text + ", this build reads version " +
                                   std::to_string(kFormatVersion));
  if ((version == kFormatVersion) != cage_checksums)
    return DataLossError(path + " is corrupt: cage_meta says format version " + version_text + " but the table of checksums is " +
                         (cage_checksums ? "there" : "missing"));
  if (version == kFormatWithoutChecksums && options_.read_only)
    return FailedPreconditionError(path + " was written without content checksums (store format version 1): open it once for "
                                   "writing (e.g. any `cage graph import --store " + path + " ...`) to add them");
  if (!options_.read_only) CAGE_RETURN_IF_ERROR(Exec("PRAGMA journal_mode=WAL", "cannot enable WAL"));
  // NORMAL in WAL mode: a committed transaction survives a process crash (kill -9); only an
  // OS crash / power loss may lose the last commits (never corrupt the file).
  if (!options_.read_only) CAGE_RETURN_IF_ERROR(Exec("PRAGMA synchronous=NORMAL", "cannot set synchronous"));
  if (!stored) {  // version 1: read as it is, then checksum what was read
    CAGE_RETURN_IF_ERROR(LoadAll(index, nullptr));
    return AddChecksums();
  }
  return LoadAll(index, options_.checksums ? &*stored : nullptr);
}

Status SqliteBackend::CreateTables() {
  const std::string version = std::to_string(kFormatVersion);
  CAGE_RETURN_IF_ERROR(Exec(
      ("BEGIN IMMEDIATE;"
       "CREATE TABLE cage_meta(key TEXT PRIMARY KEY, value TEXT NOT NULL) WITHOUT ROWID;"
       "INSERT INTO cage_meta VALUES('format', 'cage-kg'), ('version', '" + version + "');"
       "CREATE TABLE terms(id INTEGER PRIMARY KEY, kind INTEGER NOT NULL, value);"
       "CREATE TABLE provenances(id INTEGER PRIMARY KEY, origin INTEGER NOT NULL, source TEXT NOT NULL);"
       "CREATE TABLE triples(s INTEGER NOT NULL, p INTEGER NOT NULL, o INTEGER NOT NULL,"
       " prov INTEGER NOT NULL, PRIMARY KEY(s, p, o)) WITHOUT ROWID;" +
       std::string(kCreateChecksumsTable) + ";").c_str(),
      "cannot create the store tables"));
  checksums_ = {};
  checksums_.AddMeta("format", "cage-kg");
  checksums_.AddMeta("version", version);
  Status s = WriteChecksums(db_, options_.path, checksums_.Entries({ChecksumTable::kMeta}));
  if (s.ok()) s = Exec("COMMIT", "cannot create the store tables");
  if (!s.ok()) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  return s;
}

// A version-1 store: the checksums of what LoadAll read (`checksums_`), and version 2.
Status SqliteBackend::AddChecksums() {
  const std::string version = std::to_string(kFormatVersion);
  CAGE_RETURN_IF_ERROR(Exec(("BEGIN IMMEDIATE;" + std::string(kCreateChecksumsTable) +
                             ";UPDATE cage_meta SET value = '" + version + "' WHERE key = 'version';").c_str(),
                            "cannot add checksums"));
  ContentChecksums all = checksums_;
  {
    Stmt q(db_, "SELECT key, value FROM cage_meta");
    int rc;
    while (q.ok() && (rc = sqlite3_step(q.get())) == SQLITE_ROW)
      all.AddMeta(reinterpret_cast<const char*>(sqlite3_column_text(q.get(), 0)),
                  reinterpret_cast<const char*>(sqlite3_column_text(q.get(), 1)));
  }
  Status s = WriteChecksums(db_, options_.path, all.Entries({ChecksumTable::kMeta, ChecksumTable::kTerms,
                                                                     ChecksumTable::kProvenances,
                                                                     ChecksumTable::kTriples}));
  if (s.ok()) s = Exec("COMMIT", "cannot add checksums");
  if (!s.ok()) {
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    return s;
  }
  checksums_ = std::move(all);
  return Status::Ok();
}

// Reads every row into memory, summing them by group as they come (options_.checksums); with
// `verify_against`, every group must match it (kDataLoss naming the first that does not).
Status SqliteBackend::LoadAll(StoreIndex& index, const ContentChecksums* verify_against) {
  const std::string& path = options_.path;
  const bool sum = options_.checksums;
  ContentChecksums read;
  int rc;
  size_t n_terms = 0, n_triples = 0;
  {
    Stmt q(db_, "SELECT (SELECT count(*) FROM terms), (SELECT count(*) FROM triples)");
    if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot count the terms and triples");
    if ((rc = sqlite3_step(q.get())) != SQLITE_ROW) return SqliteError(db_, rc, path, "cannot count the terms and triples");
    n_terms = static_cast<size_t>(sqlite3_column_int64(q.get(), 0));
    n_triples = static_cast<size_t>(sqlite3_column_int64(q.get(), 1));
  }
  index.ReserveTerms(n_terms);
  const std::vector<Term>& terms = index.terms();
  {
    Stmt q(db_, "SELECT id, kind, value FROM terms ORDER BY id");
    if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot read terms");
    sqlite3_stmt* st = q.get();
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
      const int64_t id = sqlite3_column_int64(st, 0);
      if (id != static_cast<int64_t>(terms.size()))
        return DataLossError(path + " is corrupt: term " + std::to_string(terms.size()) + " is missing (term ids are not dense)");
      const int kind = sqlite3_column_int(st, 1);
      auto text = [&] {
        const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(st, 2));
        return std::string(p ? p : "", static_cast<size_t>(sqlite3_column_bytes(st, 2)));
      };
      switch (static_cast<TermKind>(kind)) {
        case TermKind::kIri: index.LoadTerm(Term::Iri(text())); break;
        case TermKind::kString: index.LoadTerm(Term::String(text())); break;
        case TermKind::kInteger: index.LoadTerm(Term::Integer(sqlite3_column_int64(st, 2))); break;
        case TermKind::kDouble: index.LoadTerm(Term::Double(sqlite3_column_double(st, 2))); break;
        case TermKind::kFloatVector: {
          const void* blob = sqlite3_column_blob(st, 2);
          const size_t bytes = static_cast<size_t>(sqlite3_column_bytes(st, 2));
          if (bytes % sizeof(float)) return DataLossError(path + " is corrupt: float vector term " + std::to_string(id) + " is truncated");
          std::vector<float> v(bytes / sizeof(float));
          if (bytes) std::memcpy(v.data(), blob, bytes);
          index.LoadTerm(Term::FloatVector(std::move(v)));
          break;
        }
        default: return DataLossError(path + " is corrupt: term " + std::to_string(id) + " has unknown kind " + std::to_string(kind));
      }
      if (sum) read.AddTerm(static_cast<uint32_t>(id), terms.back());
    }
    if (rc != SQLITE_DONE) return SqliteError(db_, rc, path, "cannot read terms");
  }
  const std::vector<Provenance>& provenances = index.provenances();
  {
    Stmt q(db_, "SELECT id, origin, source FROM provenances ORDER BY id");
    if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot read provenances");
    while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
      if (sqlite3_column_int64(q.get(), 0) != static_cast<int64_t>(provenances.size()))
        return DataLossError(path + " is corrupt: provenance " + std::to_string(provenances.size()) + " is missing (provenance ids are not dense)");
      const auto* src = reinterpret_cast<const char*>(sqlite3_column_text(q.get(), 2));
      Provenance p{sqlite3_column_int(q.get(), 1) ? Origin::kInferred : Origin::kAsserted, src ? src : ""};
      if (sum) read.AddProvenance(static_cast<uint32_t>(provenances.size()), p);
      index.AppendProvenance(std::move(p));
    }
    if (rc != SQLITE_DONE) return SqliteError(db_, rc, path, "cannot read provenances");
  }
  std::vector<Row4>& spo = index.mutable_spo();
  spo.reserve(n_triples);
  {
    // WITHOUT ROWID: rows come in primary-key (s, p, o) order, i.e. already SPO-sorted.
    Stmt q(db_, "SELECT s, p, o, prov FROM triples");
    if (!q.ok()) return SqliteError(db_, q.rc(), path, "cannot read triples");
    sqlite3_stmt* st = q.get();
    const int64_t nt = static_cast<int64_t>(terms.size()), np = static_cast<int64_t>(provenances.size());
    bool sorted = true;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
      int64_t s = sqlite3_column_int64(st, 0), p = sqlite3_column_int64(st, 1), o = sqlite3_column_int64(st, 2),
              pr = sqlite3_column_int64(st, 3);
      if (s < 0 || p < 0 || o < 0 || s >= nt || p >= nt || o >= nt || pr < 0 || pr >= np)
        return DataLossError(path + " is corrupt: the triple (" + std::to_string(s) + ", " + std::to_string(p) + ", " +
                             std::to_string(o) + ") with provenance " + std::to_string(pr) + " refers to no term or provenance (" +
                             std::to_string(nt) + " terms, " + std::to_string(np) + " provenances)");
      Row4 r{static_cast<uint32_t>(s), static_cast<uint32_t>(p), static_cast<uint32_t>(o), static_cast<uint32_t>(pr)};
      if (!spo.empty() && !(spo.back() < r)) sorted = false;
      spo.push_back(r);
      if (sum) read.AddTriple(r.a, r.b, r.c, r.prov);
    }
    if (rc != SQLITE_DONE) return SqliteError(db_, rc, path, "cannot read triples");
    if (!sorted) std::sort(spo.begin(), spo.end());
  }
  if (verify_against) {
    CAGE_RETURN_IF_ERROR(ContentChecksums::Compare(
        read, *verify_against, path, {ChecksumTable::kTerms, ChecksumTable::kProvenances, ChecksumTable::kTriples}));
    checksums_ = *verify_against;
  } else {
    checksums_.Set(read.Entries({ChecksumTable::kTerms, ChecksumTable::kProvenances, ChecksumTable::kTriples}));
  }
  index.FinishLoad();
  return Status::Ok();
}

Status SqliteBackend::Commit(const StoreIndex& index, const PreparedBatch& batch) {
  const std::vector<Term>& new_terms = batch.change.new_terms;
  const std::vector<Provenance>& new_provs = batch.change.new_provenances;
  const std::vector<Row4>& added = batch.change.added;
  const std::vector<Row3>& removed = batch.change.removed;
  const std::string& path = options_.path;
  CAGE_RETURN_IF_ERROR(Exec("BEGIN IMMEDIATE", "cannot begin a transaction"));
  auto fail = [&](int rc, const char* what) {
    Status s = SqliteError(db_, rc, path, what);
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    return s;
  };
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
    if (Status s = WriteChecksums(db_, path, sums); !s.ok()) {
      sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
      return s;
    }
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
  int rc = sqlite3_exec(db_, "COMMIT", nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) return fail(rc, "cannot commit");
  checksums_.Set(sums);
  return Status::Ok();
}


StatusOr<std::unique_ptr<StoreBackend>> OpenSqliteBackend(const StoreOptions& options, StoreIndex& index) {
  auto backend = std::make_unique<SqliteBackend>(options);
  CAGE_RETURN_IF_ERROR(backend->OpenAndLoad(index));
  return std::unique_ptr<StoreBackend>(std::move(backend));
}

}  // namespace cage::kg::internal
