// Basic graph pattern queries over a TripleStore.
//
// Text syntax (used by `cage graph query` and the DDS GraphQuery service):
//   pattern  := triple ( '.' triple )* [ '.' ] [ 'LIMIT' integer ]
//   triple   := term term term
//   term     := ?var | prefix:local | <full-iri> | "string" | integer | decimal | 'a' (rdf:type)
//   prefixes := cage: rdf: rdfs: xsd:
// e.g.  ?o cage:hasPart ?p . ?p cage:affordance cage:handle LIMIT 10
//
//   auto result = RunQuery(store, "?o cage:hasPart ?p . ?p cage:affordance cage:handle");
//   if (!result.ok()) return result.status();     // see "Errors"
//   for (const auto& row : result->rows) Use(row[0], row[1]);   // ?o, ?p
//
// Patterns are joined on shared variables (most selective pattern first).
//
// Errors (every one a value; nothing throws):
//   kInvalidArgument  the text does not parse — empty, a missing or malformed term, an unknown
//                     prefix, a literal predicate, LIMIT 0, text that is not UTF-8 or holds a
//                     NUL — with the 1-based character column: "column 17: expected an object
//                     term, got '.'"; RunQuery(ParsedQuery) without patterns or with an
//                     undeclared variable.
//   kOutOfRange / kDeadlineExceeded / kUnavailable  the run went over its QueryBudget (rows
//                     scanned / deadline / cancelled); the message names the bound.
// A constant the store does not hold is not an error: the result has no rows.
//
// Result (QueryResult): `variables` in order of first appearance in the text; one row per
// solution, one term per variable in that order. Row order is the join's: deterministic for
// the same store contents and text (the index order of the pattern run first, then of the
// next), not sorted by value. With a limit (the text's LIMIT or RunQuery's `limit`, the smaller)
// the first rows in that order are kept and `truncated` says that more existed.
//
// Every run is bounded (QueryBudget): by the index rows the join visits, by a deadline and by
// a cancel flag, all checked inside the join loop. A query over its budget stops and returns
// an error naming the bound (kOutOfRange for rows, kDeadlineExceeded for time, kUnavailable
// when cancelled) instead of running on: a pattern such as
// '?a ?p ?o . ?b ?p ?o . ?c ?p ?o . ?a ?q ?c' has ~10^12 solutions on SG14000-R.
//
// Thread safety: ParseQuery is pure; RunQuery only reads the store, so runs may overlap as long
// as the store is not modified meanwhile.
#pragma once

#include <atomic>
#include <chrono>
#include <string>
#include <string_view>
#include <vector>

#include "cage/kg/status.h"
#include "cage/kg/term.h"
#include "cage/kg/triple_store.h"

namespace cage::kg {

// Bounds of a query on the DDS service (the IDL's MAX_QUERY_ROWS and MAX_QUERY_TEXT equal them:
// static_assert in api/src/wire.cc). Local runs are bounded by their QueryBudget only.
struct QueryLimits {
  static constexpr size_t kMaxRows = 10000;  // rows one reply carries; the server caps `limit` here
  static constexpr size_t kMaxText = 4096;   // bytes of query text a request carries
};

struct QueryTerm {
  bool is_variable = false;
  std::string variable;  // without '?'
  Term term;             // when !is_variable
};

struct QueryPattern {
  QueryTerm s, p, o;
};

struct ParsedQuery {
  std::vector<QueryPattern> patterns;
  size_t limit = 0;  // 0 = no limit
  std::vector<std::string> variables;  // in order of first appearance
};

struct QueryResult {
  std::vector<std::string> variables;
  std::vector<std::vector<Term>> rows;
  bool truncated = false;  // a limit cut the result: more rows existed

  // An aligned text table with compact terms (cage:x).
  std::string ToTable() const;
  // {"variables": [...], "rows": [{"var": "cage:x", ...}], "truncated": false}
  std::string ToJson() const;
};

// How much work one query may do. Each triple the join visits in an index counts as one row
// scanned (every result row costs at least one, so the bound also caps the result and the
// join's intermediate bindings). The clock and the cancel flag are read every
// kQueryCheckInterval rows, so a query stops within microseconds of its deadline or of
// `cancel` becoming true.
struct QueryBudget {
  // Default bound on rows scanned: about a second of join work on the development machine,
  // far above what any selective pattern needs (SG14000-R's largest index range is ~10^5).
  static constexpr size_t kDefaultMaxRowsScanned = 10'000'000;

  size_t max_rows_scanned = kDefaultMaxRowsScanned;  // 0 = unbounded
  std::chrono::steady_clock::time_point deadline = std::chrono::steady_clock::time_point::max();
  // What the deadline is, for the error message ("the request's 2000 ms deadline").
  std::string deadline_source = "the query's deadline";
  const std::atomic<bool>* cancel = nullptr;  // true: stop now (e.g. the server is stopping)

  // No bound at all (`cage graph query --unbounded`).
  static QueryBudget Unbounded() { return QueryBudget{.max_rows_scanned = 0}; }
};
inline constexpr size_t kQueryCheckInterval = 4096;

// What a run cost (filled on success and on a budget error).
struct QueryCost {
  size_t rows_scanned = 0;
};

StatusOr<ParsedQuery> ParseQuery(std::string_view text);

// Runs `text`; `limit` (if > 0) caps rows in addition to any LIMIT in the text. Errors: the
// parse errors above; kOutOfRange (rows scanned over budget.max_rows_scanned),
// kDeadlineExceeded (budget.deadline passed), kUnavailable (budget.cancel set) — each message
// names the bound.
StatusOr<QueryResult> RunQuery(const TripleStore& store, std::string_view text, size_t limit = 0,
                               const QueryBudget& budget = {}, QueryCost* cost = nullptr);
StatusOr<QueryResult> RunQuery(const TripleStore& store, const ParsedQuery& query, size_t limit = 0,
                               const QueryBudget& budget = {}, QueryCost* cost = nullptr);

}  // namespace cage::kg
