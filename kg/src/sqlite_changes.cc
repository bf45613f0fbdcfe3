// The SQLite backend's commits: the writer lock (BEGIN IMMEDIATE), one batch as one transaction
// with its change-log row and the checksums of the groups it touches, and the reading of what
// other processes committed (ReadChanges, WaitForChange). See sqlite_backend.cc for the file.

#include <algorithm>
#include <cstring>

#include "sqlite_backend_internal.h"

namespace cage::kg::internal {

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

}  // namespace cage::kg::internal
