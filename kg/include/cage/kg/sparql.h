// SPARQL 1.1 SELECT and ASK queries over a TripleStore (docs/knowledge-graph.md, "SPARQL").
//
//   auto result = RunSparql(store, R"(
//       PREFIX cage: <https://w3id.org/cage/ns#>
//       SELECT ?o (COUNT(?p) AS ?parts) WHERE { ?o cage:hasPart ?p } GROUP BY ?o
//       ORDER BY DESC(?parts) LIMIT 5)");
//   if (!result.ok()) return result.status();      // see "Errors"
//   std::cout << result->ToJson();                   // W3C SPARQL 1.1 Query Results JSON
//
// What is understood (the rest of SPARQL 1.1 is kUnimplemented naming its position):
//   PREFIX and BASE (cage: rdf: rdfs: xsd: are predeclared; a PREFIX may redefine them);
//   SELECT [DISTINCT|REDUCED] (* | ?v | (aggregate AS ?v))+ and ASK; WHERE groups of triple
//   patterns (with ';' ',' and 'a'), FILTER, OPTIONAL, UNION, MINUS, BIND and VALUES;
//   expressions: || && ! = != < > <= >= IN, NOT IN, + - * /, BOUND, REGEX (flags i, s, m, x),
//   LANG, LANGMATCHES, DATATYPE, STR, IRI/URI, ISIRI, ISURI, ISLITERAL, ISBLANK, ISNUMERIC,
//   SAMETERM, STRLEN, CONTAINS, STRSTARTS, STRENDS, UCASE, LCASE, COALESCE, IF; GROUP BY
//   variables, HAVING, aggregates COUNT([DISTINCT] * | expr), SUM, MIN, MAX, SAMPLE; ORDER BY
//   [ASC|DESC] expressions; LIMIT and OFFSET.
// The graph has no blank nodes, no language tags and no booleans (term.h): LANG is always "",
// and a boolean may be computed by an expression but never matches a stored triple.
//
// Evaluation (kg/src/sparql_eval.cc): each group's elements run left to right over the solutions
// so far, substituting what is bound (an index nested-loop join, most selective triple pattern
// first, as RunQuery); a FILTER runs as soon as all its variables are certainly bound. Results
// agree with SPARQL's algebra for every pattern in which a variable a FILTER or OPTIONAL group
// mentions is bound outside it only where the algebra also sees it — the "well-designed"
// patterns, which the test against Oxigraph covers (tests/kg/sparql/).
//
// Errors (values, nothing throws; nothing is ever written):
//   kInvalidArgument   the text is not SPARQL: "line 3, column 17: expected '}' ..." — the
//                      1-based line and column of the offending token; text not UTF-8 or with a
//                      NUL; an unknown prefix; a variable projected with GROUP BY that is not
//                      grouped.
//   kUnimplemented     SPARQL this engine does not evaluate (CONSTRUCT, property paths, named
//                      graphs, subqueries, ...), with the position.
//   kOutOfRange / kDeadlineExceeded / kUnavailable   the run went over its QueryBudget (index rows
//                      scanned, or solutions held — the same bound —, the deadline, cancelled);
//                      the message names the bound.
// Every run is bounded by a QueryBudget (query.h), checked inside every loop.
//
// Thread safety: ParseSparql is pure; RunSparql only reads the store (hold LockForReading while
// another thread may write).
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "cage/kg/query.h"
#include "cage/kg/status.h"
#include "cage/kg/term.h"
#include "cage/kg/triple_store.h"

namespace cage::kg {

struct SparqlQuery;  // parsed query (kg/src/sparql_ast_internal.h)

// A parsed query, reusable for several runs.
class ParsedSparql {
 public:
  ParsedSparql(ParsedSparql&&) noexcept;
  ParsedSparql& operator=(ParsedSparql&&) noexcept;
  ~ParsedSparql();
  const SparqlQuery& query() const { return *query_; }
  bool is_ask() const;

 private:
  friend StatusOr<ParsedSparql> ParseSparql(std::string_view text);
  explicit ParsedSparql(std::unique_ptr<SparqlQuery> query);
  std::unique_ptr<SparqlQuery> query_;
};

// A value a SELECT binds: a stored term, or a computed boolean (an expression's result).
struct SparqlValue {
  Term term;
  bool is_boolean = false;  // then term is unused and `boolean` holds the value
  bool boolean = false;
  friend bool operator==(const SparqlValue&, const SparqlValue&) = default;
};

struct SparqlResult {
  bool is_ask = false;
  bool ask = false;                    // ASK: the answer
  std::vector<std::string> variables;  // SELECT: the projection, without '?'
  std::vector<std::vector<std::optional<SparqlValue>>> rows;  // nullopt: unbound
  bool truncated = false;  // RunSparql's row cap (not the query's LIMIT) cut the result

  // W3C "SPARQL 1.1 Query Results JSON Format" (application/sparql-results+json).
  std::string ToJson() const;
  // W3C "SPARQL 1.1 Query Results CSV and TSV Formats" (text/csv, text/tab-separated-values).
  std::string ToCsv() const;
  std::string ToTsv() const;
  // An aligned text table with compact terms (cage:x), as QueryResult::ToTable.
  std::string ToTable() const;

  // As rows of terms, the shape the DDS GraphQuery reply carries (QueryResult): an unbound
  // value is the empty IRI (Term(), never a stored term); a computed boolean the string
  // "true"/"false"; ASK no variables and one empty row for true, none for false (what the
  // algebra's projection onto no variable gives). FromQueryResult undoes it (booleans stay
  // strings).
  QueryResult ToQueryResult() const;
  static SparqlResult FromQueryResult(const QueryResult& rows, bool is_ask);
};

// True when `text` reads as SPARQL rather than RunQuery's short pattern form: its first word
// (after comments) is PREFIX, BASE, SELECT, ASK, CONSTRUCT or DESCRIBE — or a verb of SPARQL
// Update (INSERT, DELETE, LOAD, CLEAR, DROP, CREATE, WITH), which ParseSparql refuses.
bool LooksLikeSparql(std::string_view text);

StatusOr<ParsedSparql> ParseSparql(std::string_view text);

// Runs a query. `max_rows` (> 0) caps the rows returned after LIMIT/OFFSET (then `truncated`
// says more existed). Errors: the parse errors above, and the budget's (see the header comment).
StatusOr<SparqlResult> RunSparql(const TripleStore& store, std::string_view text, size_t max_rows = 0,
                                 const QueryBudget& budget = {}, QueryCost* cost = nullptr);
StatusOr<SparqlResult> RunSparql(const TripleStore& store, const ParsedSparql& query, size_t max_rows = 0,
                                 const QueryBudget& budget = {}, QueryCost* cost = nullptr);

// For callers that speak QueryResult (the DDS GraphQuery service, `cage graph query --remote`):
// `text` runs as SPARQL when LooksLikeSparql(text) (the answer as SparqlResult::ToQueryResult,
// `limit` as RunSparql's max_rows), else as RunQuery's short pattern form.
StatusOr<QueryResult> RunPatternOrSparql(const TripleStore& store, std::string_view text, size_t limit,
                                         const QueryBudget& budget = {}, QueryCost* cost = nullptr);

}  // namespace cage::kg
