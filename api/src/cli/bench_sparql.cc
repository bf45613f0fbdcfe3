// `cage bench sparql` — our SPARQL engine against Oxigraph (npm `oxigraph` in the build tree,
// scripts/node/oxigraph_runner.cjs) on SG14000-R, query by query, in the same run: both answer
// every query file (tests/kg/sparql/*.rq by default) over the same graph (Oxigraph loads our
// N-Triples export); each is timed after a warm-up as the median of --repeat runs, from the
// query text to every solution in memory (parse, plan, evaluate; no serialisation). Prints the
// rows each returned, both medians, the speed-up (Oxigraph's time / ours) and its geometric mean.
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>

#include "bench_stats.h"
#include "cage/datasets/sg14000.h"
#include "cage/kg/format.h"
#include "cage/kg/input.h"
#include "cage/kg/rdf_io.h"
#include "cage/kg/sparql.h"
#include "cli/commands.h"

namespace cage::cli {
namespace {

namespace fs = std::filesystem;

struct SparqlBenchArgs {
  std::string sg14000 = std::string(CAGE_SHARED_DIR) + "/datasets/sg14000";
  std::string queries = std::string(CAGE_SOURCE_DIR) + "/tests/kg/sparql";
  std::string node_modules = std::string(CAGE_NODE_DIR) + "/node_modules";
  int repeat = 20;
};

struct Timing {
  double median_ms = 0;
  size_t rows = 0;
};

int RunSparqlBench(const SparqlBenchArgs& args) {
  auto fail = [](const std::string& m) {
    std::cerr << "cage bench sparql: " << m << "\n";
    return kExitError;
  };
  if (args.repeat < 1) return fail("--repeat must be at least 1");
  if (!fs::exists(fs::path(args.node_modules) / "oxigraph"))
    return fail("Oxigraph is not installed in " + args.node_modules + " (the build's cage_node_deps target installs it)");
  std::vector<fs::path> files;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(args.queries, ec))
    if (e.path().extension() == ".rq") files.push_back(e.path());
  if (ec || files.empty()) return fail("no .rq query files in " + args.queries);
  std::sort(files.begin(), files.end());

  auto store = kg::TripleStore::InMemory();
  auto imported = datasets::ImportSg14000(*store, {.dir = args.sg14000, .assign_grasp_parts = true});
  if (!imported.ok()) return fail(imported.status().ToString());
  const fs::path work = fs::temp_directory_path() / ("cage_bench_sparql_" + std::to_string(getpid()));
  fs::create_directories(work);
  const fs::path nt = work / "sg14000.nt";
  Status exported = kg::ExportRdfFile(*store, nt.string(), kg::RdfFormat::kNTriples);
  if (!exported.ok()) return fail(exported.ToString());
  std::cerr << "cage bench sparql: SG14000-R, " << store->size() << " triples; " << files.size() << " queries, median of "
            << args.repeat << " runs each (after a warm-up)\n";

  // Ours.
  std::map<std::string, Timing> ours;
  for (const fs::path& f : files) {
    auto text = kg::ReadInputFile(f.string(), kg::InputKind::kRequest);
    if (!text.ok()) return fail(text.status().ToString());
    auto first = kg::RunSparql(*store, *text);
    if (!first.ok()) return fail(f.filename().string() + ": " + first.status().ToString());
    std::vector<double> ms;
    for (int i = 0; i < args.repeat; ++i) {
      const auto t0 = std::chrono::steady_clock::now();
      auto r = kg::RunSparql(*store, *text);
      ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
      if (!r.ok()) return fail(f.filename().string() + ": " + r.status().ToString());
    }
    ours[f.stem().string()] = {Percentile(ms, 0.5), first->is_ask ? 1 : first->rows.size()};
  }

  // Oxigraph, in one node process (its load time is not part of any query's).
  std::string command = "node " + std::string(CAGE_SOURCE_DIR) + "/scripts/node/oxigraph_runner.cjs " + args.node_modules +
                        " " + nt.string() + " " + (work / "oxigraph").string() + " " + std::to_string(args.repeat);
  for (const fs::path& f : files) command += " " + f.string();
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (!pipe) return fail("cannot run node");
  std::string output;
  char buf[4096];
  while (size_t n = fread(buf, 1, sizeof buf, pipe)) output.append(buf, n);
  const int rc = pclose(pipe);
  fs::remove_all(work);
  if (rc != 0) return fail("the Oxigraph runner failed:\n" + output);
  std::map<std::string, Timing> theirs;
  std::istringstream lines(output);
  std::string line;
  double load_ms = 0;
  while (std::getline(lines, line)) {
    std::istringstream in(line);
    std::string kind, name;
    in >> kind;
    if (kind == "load") in >> load_ms;
    if (kind != "query") continue;
    Timing t;
    double best = 0;
    in >> name >> t.median_ms >> best >> t.rows;
    theirs[name] = t;
  }

  std::printf("%-30s %8s %8s %12s %12s %9s\n", "query", "rows", "oxi rows", "ours ms", "oxigraph ms", "speed-up");
  double log_sum = 0;
  size_t slower = 0, n = 0;
  double worst = INFINITY;
  for (const auto& [name, mine] : ours) {
    auto it = theirs.find(name);
    if (it == theirs.end()) return fail("Oxigraph gave no timing for " + name + ":\n" + output);
    // Under the clock's resolution a ratio means nothing: count at least a microsecond.
    const double speedup = std::max(it->second.median_ms, 1e-3) / std::max(mine.median_ms, 1e-3);
    log_sum += std::log(speedup);
    ++n;
    if (speedup < 1) ++slower;
    worst = std::min(worst, speedup);
    std::printf("%-30s %8zu %8zu %12s %12s %8sx%s\n", name.c_str(), mine.rows, it->second.rows,
                Fixed(mine.median_ms, 4).c_str(), Fixed(it->second.median_ms, 4).c_str(), Fixed(speedup, 1).c_str(),
                mine.rows != it->second.rows ? "  ROWS DIFFER" : "");
  }
  const double geomean = std::exp(log_sum / static_cast<double>(n));
  std::printf("\ngeometric mean speed-up over %zu queries: %sx (target >= 2x); slowest ratio %sx; %zu slower than "
              "Oxigraph (target 0)\n",
              n, Fixed(geomean, 2).c_str(), Fixed(worst, 2).c_str(), slower);
  std::printf("Oxigraph loaded the N-Triples export in %s ms\n", Fixed(load_ms, 1).c_str());
  return kExitOk;
}

}  // namespace

void RegisterSparqlBench(CommandGroups& groups) {
  auto args = std::make_shared<SparqlBenchArgs>();
  CLI::App* b = groups.bench->add_subcommand(
      "sparql", "SPARQL: our engine vs Oxigraph (npm, in the build tree) on SG14000-R, per query, with the speed-up and "
                "its geometric mean");
  b->add_option("--sg14000", args->sg14000, "SG14000-R folder")->capture_default_str();
  b->add_option("--queries", args->queries, "Folder of .rq query files")->capture_default_str();
  b->add_option("--node-modules", args->node_modules, "Where the npm packages are installed")->capture_default_str();
  b->add_option("--repeat", args->repeat, "Timed runs per query and engine (the median is reported)")->capture_default_str();
  b->callback([args] { ExitWith(RunSparqlBench(*args)); });
}

}  // namespace cage::cli
