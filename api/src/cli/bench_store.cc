// `cage bench store` — what the store's content checksums cost (docs/knowledge-graph.md,
// "Corruption"): SG14000-R imported into a new SQLite store, and that store opened read-only,
// each with the checksums on and off (StoreOptions::checksums), alternating, in the same run.
// Prints, for each, the fastest run's process CPU time and the median wall time, and the
// ratios on/off (on a machine shared with other work, the CPU-time minimum is the steadier one).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <iostream>
#include <unistd.h>

#include "cage/kg/timing.h"
#include "cage/datasets/sg14000.h"
#include "cage/kg/triple_store.h"
#include "cli/bench_stats.h"
#include "cli/commands.h"

namespace cage::cli {
namespace {

namespace fs = std::filesystem;

struct StoreBenchOptions {
  std::string sg14000_dir;
  bool assign_grasp_parts = true;
  int repeats = 15;
  std::string work_dir;
};

double CpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

void RemoveStore(const std::string& path) {
  for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(path + suffix);
}

int RunBench(const StoreBenchOptions& o) {
  const fs::path dir = o.work_dir.empty() ? fs::temp_directory_path() / ("cage_bench_store_" + std::to_string(::getpid()))
                                          : fs::path(o.work_dir);
  fs::create_directories(dir);
  using Clock = std::chrono::steady_clock;
  std::vector<double> import_s[2], open_s[2], import_cpu[2], open_cpu[2];  // [0] checksums on, [1] off
  size_t triples = 0, terms = 0, bytes = 0;
  for (int r = 0; r < o.repeats; ++r) {
    for (int off = 0; off < 2; ++off) {
      const std::string path = (dir / (off ? "without.db" : "with.db")).string();
      RemoveStore(path);
      const auto t0 = Clock::now();
      const double c0 = CpuSeconds();
      {
        auto store = kg::TripleStore::Open({.path = path, .checksums = !off});
        if (!store.ok()) {
          std::cerr << "cage bench store: " << store.status().ToString() << "\n";
          return kExitError;
        }
        auto summary = datasets::ImportSg14000(**store, {.dir = o.sg14000_dir, .assign_grasp_parts = o.assign_grasp_parts});
        if (!summary.ok()) {
          std::cerr << "cage bench store: " << summary.status().ToString() << "\n";
          return kExitError;
        }
      }  // closed: the WAL is checkpointed into the file, as after `cage graph import`
      import_s[off].push_back(SecondsSince(t0));
      import_cpu[off].push_back(CpuSeconds() - c0);
      const auto t1 = Clock::now();
      const double c1 = CpuSeconds();
      auto loaded = kg::TripleStore::Open({.path = (dir / "with.db").string(), .read_only = true, .checksums = !off});
      if (!loaded.ok()) {
        std::cerr << "cage bench store: " << loaded.status().ToString() << "\n";
        return kExitError;
      }
      open_s[off].push_back(SecondsSince(t1));
      open_cpu[off].push_back(CpuSeconds() - c1);
      triples = (*loaded)->size();
      terms = (*loaded)->term_count();
      bytes = static_cast<size_t>(fs::file_size(dir / "with.db"));
    }
  }
  if (o.work_dir.empty()) fs::remove_all(dir);
  std::printf("SG14000-R store: %zu triples, %zu terms, %zu bytes; %d runs of each, checksums on / off alternating\n",
              triples, terms, bytes, o.repeats);
  std::printf("%-36s %25s %25s\n", "", "CPU time, fastest run", "wall time, median");
  std::printf("%-36s %9s %9s %6s %9s %9s %6s\n", "phase", "checksums", "without", "on/off", "checksums", "without", "on/off");
  const struct {
    const char* what;
    const std::vector<double>*cpu, *wall;
  } rows[] = {{"import (new store, SG14000-R, close)", import_cpu, import_s}, {"open (read-only, load into memory)", open_cpu, open_s}};
  for (const auto& row : rows) {
    const double con = *std::min_element(row.cpu[0].begin(), row.cpu[0].end()),
                 coff = *std::min_element(row.cpu[1].begin(), row.cpu[1].end());
    const double won = Median(row.wall[0]), woff = Median(row.wall[1]);
    std::printf("%-36s %6.1f ms %6.1f ms %5.3fx %6.1f ms %6.1f ms %5.3fx\n", row.what, con * 1e3, coff * 1e3, con / coff,
                won * 1e3, woff * 1e3, won / woff);
  }
  return kExitOk;
}

}  // namespace

void RegisterStoreBench(CommandGroups& groups) {
  auto o = std::make_shared<StoreBenchOptions>();
  CLI::App* b = groups.bench->add_subcommand(
      "store", "What the store's content checksums cost: SG14000-R import and open, checksums on vs off, same run");
  b->add_option("--sg14000", o->sg14000_dir, "SG14000-R folder (objects.csv, grasps.csv, labels.csv)")->required();
  b->add_option("--repeats", o->repeats, "Runs of each (median)")->capture_default_str()->check(CLI::Range(1, 1000));
  b->add_flag("!--no-grasp-parts", o->assign_grasp_parts, "Import without the inferred onPart facts");
  b->add_option("--dir", o->work_dir, "Folder for the store files (default: a temp dir, removed after)");
  b->callback([o] { ExitWith(RunBench(*o)); });
}

}  // namespace cage::cli
