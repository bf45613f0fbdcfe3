// cage::kg::internal::PrepareBatch — turns a Batch into the change it makes to a StoreIndex,
// checked against the schema. Internal to cage_kg; the first half of TripleStore::Apply
// (the second: a backend commits the change, then StoreIndex::Merge applies it).
//
//   CAGE_ASSIGN_OR_RETURN(PreparedBatch prepared, PrepareBatch(index, batch, /*validate=*/true));
//   CAGE_RETURN_IF_ERROR(backend.Commit(index, prepared));   // one transaction
//   index.Merge(std::move(prepared.change));
//
// What it does: resolves every term (existing ids, or new ids after the dictionary), replays
// the ops per triple in op order to find the net effect (a triple added and removed in the
// same batch is no change), and — when `validate` — checks the schema rules of
// docs/knowledge-graph.md ("Schema rules") on the index and the batch together. Only terms
// used by a surviving addition become new terms (ids stay dense); provenances likewise.
//
// Errors: kSchemaViolation "file:line: reason" naming the first offending op (its
// SourceLocation). It never changes the index: a failed batch leaves no trace.
//
// The result is valid for the index as it was when prepared (`first_term`, `first_provenance`
// record its size): after another change is merged it must be prepared again.
//
// Thread safety: reads `index` only (its predicate-mask cache is filled; see StoreIndex).
#pragma once

#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"
#include "store_index_internal.h"

namespace cage::kg::internal {

struct PreparedBatch {
  IndexChange change;      // new terms/provenances (ids from first_*), SPO-sorted rows
  TermId first_term = 0;   // the index's term count when prepared
  uint32_t first_provenance = 0;
  ApplySummary summary;    // added / unchanged / removed
  bool empty() const { return change.added.empty() && change.removed.empty(); }
};

StatusOr<PreparedBatch> PrepareBatch(const StoreIndex& index, const Batch& batch, bool validate);

}  // namespace cage::kg::internal
