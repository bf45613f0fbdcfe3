// What the files of `cage graph` share (internal to the `cage` binary): one file a stage.
//   cli_graph.cc      the subcommands' registration; import, stats, show, copy, models
//   graph_query.cc    `graph query`: SPARQL or the short pattern form, local or --remote
//   graph_drawing.cc  `graph export --format dot` and `graph draw`: DOT and graphviz
//   node_text.cc      a node named on the command line, with "did you mean" (node_text.h)
#pragma once

#include <string>
#include <string_view>

#include "cage/kg/query.h"
#include "cage/kg/term.h"
#include "cage/kg/triple_store.h"
#include "cli/service_common.h"

namespace cage::cli {

// Whether `node` is a member of the cage: class `local` (asserted or implied).
bool HasClass(const kg::TripleStore& store, const kg::Term& node, std::string_view local);

// `cage graph query`'s options (graph_query.cc).
struct QueryArgs {
  std::string store, text, file, config, format = "table";
  size_t limit = 0;
  size_t max_rows_scanned = kg::QueryBudget::kDefaultMaxRowsScanned;
  bool json = false, remote = false, unbounded = false;
  int domain = 0, timeout_ms = 5000, max_participants = 0;
  SecurityArgs security;  // --remote
};
int RunQueryCommand(QueryArgs args);

// `cage graph export` (nt, ttl or dot) and `cage graph draw` (graph_drawing.cc).
int RunExport(const std::string& path, std::string format, const std::string& out_path);
int RunDraw(const std::string& path, const std::string& node_text, const std::string& out_path, bool grasps);

}  // namespace cage::cli
