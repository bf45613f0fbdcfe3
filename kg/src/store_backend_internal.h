// cage::kg::internal::StoreBackend — the storage seam: where a TripleStore's content lives
// beyond its process. Internal to cage_kg. TripleStore keeps the whole graph in memory (a
// StoreIndex, which answers every read); a backend is what it loads from and what every
// validated batch is committed to.
//
//   StoreIndex index;
//   CAGE_ASSIGN_OR_RETURN(auto backend, OpenSqliteBackend(options, index));  // opened and loaded
//   CAGE_ASSIGN_OR_RETURN(PreparedBatch b, PrepareBatch(index, batch, true));  // validated
//   CAGE_RETURN_IF_ERROR(backend->Commit(index, b));                            // all or nothing
//   index.Merge(std::move(b.change));                                           // only then
//
// The contract every backend keeps:
//  - Commit writes one prepared batch — its new terms (ids from `first_term`), provenances
//    (ids from `first_provenance`), added and removed triples — as ONE transaction: after an
//    error, or a crash at any moment, the backend holds all of it or none of it. It does not
//    touch the index; the caller merges only after Commit returned Ok.
//  - Dictionary and provenance ids are dense and append-only; a rolled back batch does not
//    consume ids.
//  - Errors: kIoError (the OS or the database failed), kDataLoss (the stored content is damaged
//    or is not a CAGE store), kFailedPrecondition (read-only, or a format this build does not
//    read), kNotFound (read-only and no such store).
//
// Thread safety: a backend is used by one thread at a time (TripleStore serialises).
#pragma once

#include <memory>
#include <string>

#include "batch_validation_internal.h"
#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"
#include "store_index_internal.h"

namespace cage::kg::internal {

class StoreBackend {
 public:
  virtual ~StoreBackend() = default;

  // Writes `batch`, prepared against `index` (not yet merged), in one transaction.
  virtual Status Commit(const StoreIndex& index, const PreparedBatch& batch) = 0;
};

// A SQLite file (sqlite_backend.cc): opens or creates `options.path` and loads it into the
// empty `index`, verifying its content checksums (docs/knowledge-graph.md, "Persistence").
StatusOr<std::unique_ptr<StoreBackend>> OpenSqliteBackend(const StoreOptions& options, StoreIndex& index);

}  // namespace cage::kg::internal
