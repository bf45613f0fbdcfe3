// cage::kg::internal::StoreBackend — the storage seam: where a TripleStore's content lives
// beyond its process. Internal to cage_kg. TripleStore keeps the whole graph in memory (a
// StoreIndex, which answers every read); a backend is what it loads from, what every
// validated batch is committed to, and how it learns what other processes committed.
//
//   StoreIndex index;
//   CAGE_ASSIGN_OR_RETURN(auto backend, OpenSqliteBackend(options));
//   CAGE_RETURN_IF_ERROR(backend->Load(index));
//   CAGE_RETURN_IF_ERROR(backend->BeginWrite());                        // the writer lock
//   CAGE_ASSIGN_OR_RETURN(StoreChanges theirs, backend->ReadChanges(index));
//   index.Merge(std::move(theirs.change));                             // (or Load again)
//   CAGE_ASSIGN_OR_RETURN(PreparedBatch b, PrepareBatch(index, batch, true));  // validated
//   CAGE_RETURN_IF_ERROR(backend->Commit(index, b));                   // all or nothing
//   index.Merge(std::move(b.change));                                  // only then
//
// The contract every backend keeps:
//  - Commit writes one prepared batch — its new terms (ids from `first_term`), provenances
//    (ids from `first_provenance`), added and removed triples, and its entry in the change log
//    — as ONE transaction: after an error, or a crash at any moment, the backend holds all of
//    it or none of it. It does not touch the index; the caller merges only after Ok.
//  - Writers are serialised: BeginWrite takes a lock that one writer holds at a time, across
//    processes, until Commit or AbortWrite (a writer killed meanwhile releases it: its
//    transaction is rolled back). Under it, ReadChanges returns everything committed so far,
//    so a batch is prepared against the latest graph: dictionary ids never collide and a
//    triple two writers add is stored once.
//  - Dictionary and provenance ids are dense and append-only; a rolled back batch does not
//    consume ids. Every commit has the next commit number (seq); the change log holds the
//    rows of recent commits (kKeptCommits, each up to kMaxLoggedRows) for ReadChanges.
//  - ReadChanges reads one consistent snapshot (whole commits only) after seq(); the caller
//    merges the result (or, when `reload`, loads a fresh index) before its next call.
//  - Errors: kIoError (the OS or the database failed), kUnavailable (the server cannot be
//    reached), kDataLoss (the stored content is damaged or is not a CAGE store),
//    kFailedPrecondition (read-only, or a format this build does not read), kNotFound
//    (read-only and no such store, or no such model).
//
// Thread safety: a backend is used by one thread at a time (TripleStore serialises), except
// WaitForChange, which may run on another thread meanwhile (it uses its own connection).
#pragma once

#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "batch_validation_internal.h"
#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"
#include "store_index_internal.h"

namespace cage::kg::internal {

// The change log keeps this many of the latest commits; a reader further behind loads again.
inline constexpr uint64_t kKeptCommits = 10000;
// A commit with more rows than this is logged without them (its readers load again).
inline constexpr size_t kMaxLoggedRows = size_t{1} << 18;

// One commit's rows, as the change log holds them.
struct LoggedCommit {
  std::vector<Row4> added;    // absent before this commit
  std::vector<Row3> removed;  // present before this commit
};

// The net change of `commits` (in commit order) on `index`, which holds everything before the
// first: a triple added and removed again is no change; one removed and added again with
// another provenance is replaced. Terms and provenances pass through.
IndexChange CombineChanges(const StoreIndex& index, std::vector<Term> new_terms,
                           std::vector<Provenance> new_provenances, const std::vector<LoggedCommit>& commits);

// What other processes committed after a backend's seq(), from one snapshot.
struct StoreChanges {
  uint64_t seq = 0;             // the last commit included
  size_t commits = 0;           // commits read (model changes included)
  bool reload = false;          // the log no longer holds every commit: load the store again
  bool models_changed = false;  // a model version was stored or activated
  IndexChange change;           // to merge (CombineChanges); empty when `reload`
};

// The change log's row encoding (little-endian uint32: s p o prov / s p o), shared by backends.
std::string EncodeRows(const std::vector<Row4>& rows);
std::string EncodeRows(const std::vector<Row3>& rows);
bool DecodeRows(std::string_view bytes, std::vector<Row4>* rows);  // false: not whole rows
bool DecodeRows(std::string_view bytes, std::vector<Row3>* rows);

// A model's id: XXH3-64 of its content, 16 lower-case hex digits.
std::string ModelId(std::string_view content);
int64_t NowUnixMs();

class StoreBackend {
 public:
  virtual ~StoreBackend() = default;

  // The last commit the caller's index holds (moved by Load, ReadChanges and Commit).
  uint64_t seq() const { return seq_.load(); }

  // Everything committed so far into the empty `index`.
  virtual Status Load(StoreIndex& index) = 0;
  // What others committed after seq() (see the contract above); seq() moves to its end.
  virtual StatusOr<StoreChanges> ReadChanges(const StoreIndex& index) = 0;

  // The writer lock, then Commit (which ends the write) or AbortWrite.
  virtual Status BeginWrite() = 0;
  // Writes `batch`, prepared against `index` (not yet merged), in one transaction.
  virtual Status Commit(const StoreIndex& index, const PreparedBatch& batch) = 0;
  virtual void AbortWrite() = 0;

  // True when another process may have committed since the last call (or `timeout` passed:
  // false). May run concurrently with the other methods.
  virtual StatusOr<bool> WaitForChange(std::chrono::milliseconds timeout) = 0;

  // Model versions (TripleStore's contract). PutModel and ActivateModel are commits.
  virtual StatusOr<StoredModel> PutModel(std::string_view content, const StoredModelInfo& info) = 0;
  virtual StatusOr<std::string> ReadModel(std::string_view id) = 0;
  virtual StatusOr<std::vector<StoredModel>> ListModels() = 0;
  virtual Status ActivateModel(std::string_view id, std::string_view by) = 0;

 protected:
  std::atomic<uint64_t> seq_{0};  // read by WaitForChange on its thread
};

// A purely in-memory store's backend (memory_backend.cc): commits go nowhere, models are kept
// in memory, nobody else writes.
std::unique_ptr<StoreBackend> MakeMemoryBackend();

// A SQLite file (sqlite_backend.cc): opens or creates `options.path`; Load verifies its
// content checksums (docs/knowledge-graph.md, "Persistence").
StatusOr<std::unique_ptr<StoreBackend>> OpenSqliteBackend(const StoreOptions& options);

// A PostgreSQL database (postgres_backend.cc), `options.path` a libpq URI; creates the CAGE
// tables unless read-only.
StatusOr<std::unique_ptr<StoreBackend>> OpenPostgresBackend(const StoreOptions& options);

// Drops a PostgreSQL store's tables (DropStore).
Status DropPostgresStore(std::string_view uri);

// The location for messages: a URI's password replaced by "***".
std::string RedactLocation(std::string_view location);

}  // namespace cage::kg::internal
