// Basic graph pattern queries over a TripleStore.
//
// Text syntax (used by `cage graph query` and the DDS GraphQuery service):
//   pattern  := triple ( '.' triple )* [ '.' ] [ 'LIMIT' integer ]
//   triple   := term term term
//   term     := ?var | prefix:local | <full-iri> | "string" | integer | decimal | 'a' (rdf:type)
//   prefixes := cage: rdf: rdfs: xsd:
// e.g.  ?o cage:hasPart ?p . ?p cage:affordance cage:handle LIMIT 10
//
// Patterns are joined on shared variables (most selective pattern first). Errors give the
// character position: "column 17: expected a term, got '.'".
//
// Every run is bounded (QueryBudget): by the index rows the join visits, by a deadline and by
// a cancel flag, all checked inside the join loop. A query over its budget stops and returns
// an error naming the bound (kOutOfRange for rows, kDeadlineExceeded for time, kUnavailable
// when cancelled) instead of running on: a pattern such as
// '?a ?p ?o . ?b ?p ?o . ?c ?p ?o . ?a ?q ?c' has ~10^12 solutions on SG14000-R.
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
  bool truncated = false;  // the limit cut the result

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
