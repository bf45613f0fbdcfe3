// `cage bench graph` — the CAGE triple store against Sord on the same synthetic graph
// (kg/bench/bench_graph.h), in the same run.
#include <iostream>

#include "bench_graph.h"
#include "cli/commands.h"

namespace cage::cli {
namespace {

int RunBench(const kg::GraphBenchOptions& options) {
  std::cerr << "cage bench graph: " << options.triples << " triples, batches of " << options.batch_size << ", "
            << options.lookups << " lookups per pattern (seed " << options.seed << ")\n";
  auto summary = kg::RunGraphBenchmark(options);
  if (!summary.ok()) {
    std::cerr << "cage bench graph: " << summary.status().ToString() << "\n";
    return kExitError;
  }
  std::cout << summary->ToTable();
  return kExitOk;
}

}  // namespace

void RegisterGraphBench(CommandGroups& groups) {
  auto bench = std::make_shared<kg::GraphBenchOptions>();
  CLI::App* b = groups.bench->add_subcommand(
      "graph", "Triple store vs Sord on the same synthetic graph: insert, load, memory per triple, 1- and 2-bound lookups");
  b->add_option("--triples", bench->triples, "Store size")->capture_default_str();
  b->add_option("--batch", bench->batch_size, "Triples per batch")->capture_default_str();
  b->add_option("--lookups", bench->lookups, "Random lookups per pattern kind")->capture_default_str();
  b->add_option("--seed", bench->seed, "Random seed")->capture_default_str();
  b->add_option("--dir", bench->work_dir, "Folder for the temporary SQLite and N-Triples files (default: a temp dir)");
  b->callback([bench] { ExitWith(RunBench(*bench)); });
}

}  // namespace cage::cli
