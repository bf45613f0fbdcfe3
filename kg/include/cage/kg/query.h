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
#pragma once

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

StatusOr<ParsedQuery> ParseQuery(std::string_view text);

// Runs `text`; `limit` (if > 0) caps rows in addition to any LIMIT in the text.
StatusOr<QueryResult> RunQuery(const TripleStore& store, std::string_view text, size_t limit = 0);
StatusOr<QueryResult> RunQuery(const TripleStore& store, const ParsedQuery& query, size_t limit = 0);

}  // namespace cage::kg
