// `cage graph query`: a SPARQL 1.1 SELECT / ASK or the short pattern form, against a local store
// (bounded like a served query unless --unbounded) or a running `cage serve` (--remote).
#include <chrono>
#include <cstdio>
#include <iostream>
#include <sstream>

#include "cage/kg/input.h"
#include "cage/kg/query.h"
#include "cage/kg/sparql.h"
#include "cli/cli_graph_internal.h"
#include "cli/commands.h"
#include "cli/service_common.h"

namespace cage::cli {
namespace {

// The query's error with the text's line and a caret under the column it names ("column 17: ..."
// of the pattern form, "line 2, column 5: ..." of SPARQL).
std::string WithCaret(const Status& status, const std::string& text) {
  const std::string message = status.code() == StatusCode::kInvalidArgument ? status.message() : status.ToString();
  size_t line = 1, column = 0;
  if (std::sscanf(status.message().c_str(), "line %zu, column %zu", &line, &column) != 2 &&
      std::sscanf(status.message().c_str(), "column %zu", &column) != 1)
    return message;
  if (column == 0) return message;
  std::istringstream lines(text);
  std::string l;
  for (size_t i = 0; i < line && std::getline(lines, l); ++i) {}
  return message + "\n  " + l + "\n  " + std::string(column - 1, ' ') + "^";
}

int PrintSparql(const kg::SparqlResult& r, const std::string& format) {
  if (format == "json") std::cout << r.ToJson();
  else if (format == "csv") std::cout << r.ToCsv();
  else if (format == "tsv") std::cout << r.ToTsv();
  else std::cout << r.ToTable();
  return kExitOk;
}

}  // namespace

int RunQueryCommand(QueryArgs args) {
  if (args.json) args.format = "json";
  if (!args.file.empty()) {
    if (!args.text.empty()) return Fail("cage graph query", "give the query as an argument or --file, not both", kExitUsage);
    auto text = kg::ReadInputFile(args.file, kg::InputKind::kRequest);
    if (!text.ok()) return Fail("cage graph query", text.status().ToString(), kExitUsage);
    args.text = *text;
  }
  if (args.text.empty()) return Fail("cage graph query", "no query: give it as an argument or with --file", kExitUsage);
  const bool sparql = kg::LooksLikeSparql(args.text);
  if (!sparql && (args.format == "csv" || args.format == "tsv"))
    return Fail("cage graph query", "--format csv/tsv needs a SPARQL query (the short pattern form prints a table or JSON)", kExitUsage);
  if (args.remote) {
    if (!sparql) {
      return RunRemoteGraphQuery(args.text, args.limit, args.domain, args.timeout_ms, args.config, args.max_participants,
                                 args.security, args.format == "json");
    }
    auto parsed = kg::ParseSparql(args.text);  // the same error here as the server's, before any DDS
    if (!parsed.ok()) return Fail("cage graph query", WithCaret(parsed.status(), args.text), kExitUsage);
    const bool is_ask = parsed->is_ask();
    return RunRemoteGraphQuery(args.text, args.limit, args.domain, args.timeout_ms, args.config, args.max_participants,
                               args.security, args.format == "json",
                               [&](const kg::QueryResult& rows) {
                                 return PrintSparql(kg::SparqlResult::FromQueryResult(rows, is_ask), args.format);
                               });
  }
  if (args.store.empty()) return Fail("cage graph query", "--store FILE|URI is required (or --remote to ask a running `cage serve`)", kExitUsage);
  // The same bounds as a served query (docs/knowledge-graph.md), unless lifted.
  kg::QueryBudget budget = kg::QueryBudget::Unbounded();
  if (!args.unbounded) {
    budget.max_rows_scanned = args.max_rows_scanned;
    budget.deadline_source = "its time budget (--timeout-ms " + std::to_string(args.timeout_ms) + ", or --unbounded)";
  }
  if (sparql) {
    auto parsed = kg::ParseSparql(args.text);
    if (!parsed.ok()) return Fail("cage graph query", WithCaret(parsed.status(), args.text), kExitUsage);
    auto store = LoadStore(args.store);
    if (!store.ok()) return Fail("cage graph query", store.status().ToString());
    if (!args.unbounded) budget.deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(args.timeout_ms);
    auto result = kg::RunSparql(**store, *parsed, args.limit, budget);
    if (!result.ok()) return Fail("cage graph query", result.status().ToString());
    return PrintSparql(*result, args.format);
  }
  auto parsed = kg::ParseQuery(args.text);
  if (!parsed.ok()) return Fail("cage graph query", WithCaret(parsed.status(), args.text), kExitUsage);
  auto store = LoadStore(args.store);
  if (!store.ok()) return Fail("cage graph query", store.status().ToString());
  if (!args.unbounded) budget.deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(args.timeout_ms);
  auto result = kg::RunQuery(**store, *parsed, args.limit, budget);
  if (!result.ok()) return Fail("cage graph query", result.status().ToString());
  std::cout << (args.format == "json" ? result->ToJson() + "\n" : result->ToTable());
  return kExitOk;
}

}  // namespace cage::cli
