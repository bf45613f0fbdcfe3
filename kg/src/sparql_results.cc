// SPARQL results in the W3C formats: "SPARQL 1.1 Query Results JSON Format" and "SPARQL 1.1
// Query Results CSV and TSV Formats". A string literal (xsd:string) is written as a simple
// literal (no datatype), as RDF 1.1 makes them the same term.
#include <sstream>

#include "cage/kg/sparql.h"
#include "result_format_internal.h"

namespace cage::kg {
namespace {

constexpr std::string_view kXsdBoolean = "http://www.w3.org/2001/XMLSchema#boolean";

std::string Lexical(const SparqlValue& v) { return v.is_boolean ? (v.boolean ? "true" : "false") : v.term.Lexical(); }

void JsonValue(std::ostringstream& out, const SparqlValue& v) {
  if (!v.is_boolean && v.term.is_iri()) {
    out << "{\"type\": \"uri\", \"value\": \"" << JsonEscape(v.term.text()) << "\"}";
    return;
  }
  out << "{\"type\": \"literal\", \"value\": \"" << JsonEscape(Lexical(v)) << "\"";
  if (v.is_boolean) out << ", \"datatype\": \"" << kXsdBoolean << "\"";
  else if (v.term.kind() != TermKind::kString) out << ", \"datatype\": \"" << JsonEscape(v.term.DatatypeIri()) << "\"";
  out << "}";
}

std::string CsvField(const std::string& s) {
  if (s.find_first_of(",\"\r\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

}  // namespace

std::string SparqlResult::ToJson() const {
  std::ostringstream out;
  if (is_ask) {
    out << "{\"head\": {}, \"boolean\": " << (ask ? "true" : "false") << "}\n";
    return out.str();
  }
  out << "{\"head\": {\"vars\": [";
  for (size_t i = 0; i < variables.size(); ++i) out << (i ? ", " : "") << '"' << JsonEscape(variables[i]) << '"';
  out << "]}, \"results\": {\"bindings\": [";
  for (size_t r = 0; r < rows.size(); ++r) {
    out << (r ? ",\n  " : "\n  ") << "{";
    bool first = true;
    for (size_t i = 0; i < variables.size(); ++i) {
      if (!rows[r][i]) continue;
      out << (first ? "" : ", ") << '"' << JsonEscape(variables[i]) << "\": ";
      JsonValue(out, *rows[r][i]);
      first = false;
    }
    out << "}";
  }
  out << (rows.empty() ? "" : "\n") << "]}";
  if (truncated) out << ", \"truncated\": true";
  out << "}\n";
  return out.str();
}

std::string SparqlResult::ToCsv() const {
  std::ostringstream out;
  if (is_ask) {
    out << "_askResult\r\n" << (ask ? "true" : "false") << "\r\n";
    return out.str();
  }
  for (size_t i = 0; i < variables.size(); ++i) out << (i ? "," : "") << CsvField(variables[i]);
  out << "\r\n";
  for (const auto& row : rows) {
    for (size_t i = 0; i < row.size(); ++i) {
      if (i) out << ',';
      if (row[i]) out << CsvField(row[i]->is_boolean ? Lexical(*row[i]) : row[i]->term.Lexical());
    }
    out << "\r\n";
  }
  return out.str();
}

std::string SparqlResult::ToTsv() const {
  std::ostringstream out;
  if (is_ask) {
    out << "?_askResult\n" << (ask ? "true" : "false") << "\n";
    return out.str();
  }
  for (size_t i = 0; i < variables.size(); ++i) out << (i ? "\t" : "") << '?' << variables[i];
  out << "\n";
  for (const auto& row : rows) {
    for (size_t i = 0; i < row.size(); ++i) {
      if (i) out << '\t';
      if (!row[i]) continue;
      if (row[i]->is_boolean) out << Lexical(*row[i]);
      else out << row[i]->term.ToNTriples();  // N-Triples escapes tabs and newlines in strings
    }
    out << "\n";
  }
  return out.str();
}

std::string SparqlResult::ToTable() const {
  if (is_ask) return std::string(ask ? "yes" : "no") + "\n";
  std::vector<std::vector<std::string>> cells;
  for (const auto& row : rows) {
    std::vector<std::string> line;
    for (const auto& v : row) line.push_back(!v ? "" : v->is_boolean ? Lexical(*v) : v->term.ToCompact());
    cells.push_back(std::move(line));
  }
  return FormatResultTable(variables, cells, truncated);
}

QueryResult SparqlResult::ToQueryResult() const {
  QueryResult out;
  out.truncated = truncated;
  if (is_ask) {
    if (ask) out.rows.emplace_back();
    return out;
  }
  out.variables = variables;
  for (const auto& row : rows) {
    std::vector<Term> terms;
    terms.reserve(row.size());
    for (const auto& v : row) terms.push_back(!v ? Term() : v->is_boolean ? Term::String(Lexical(*v)) : v->term);
    out.rows.push_back(std::move(terms));
  }
  return out;
}

SparqlResult SparqlResult::FromQueryResult(const QueryResult& rows, bool is_ask) {
  SparqlResult out;
  out.truncated = rows.truncated;
  if (is_ask) {
    out.is_ask = true;
    out.ask = !rows.rows.empty();
    return out;
  }
  out.variables = rows.variables;
  for (const auto& row : rows.rows) {
    std::vector<std::optional<SparqlValue>> values;
    for (const Term& t : row) {
      if (t.is_iri() && t.text().empty()) values.emplace_back();
      else values.push_back(SparqlValue{t});
    }
    out.rows.push_back(std::move(values));
  }
  return out;
}

StatusOr<QueryResult> RunPatternOrSparql(const TripleStore& store, std::string_view text, size_t limit,
                                         const QueryBudget& budget, QueryCost* cost) {
  if (!LooksLikeSparql(text)) return RunQuery(store, text, limit, budget, cost);
  CAGE_ASSIGN_OR_RETURN(SparqlResult r, RunSparql(store, text, limit, budget, cost));
  return r.ToQueryResult();
}

}  // namespace cage::kg
