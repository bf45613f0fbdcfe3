// `cage bench graph`: the CAGE triple store against Sord (the reference C RDF store) on the same
// synthetic, schema-valid workload in the same run.
//
// Workload: objects with classes, materials, names, parts (affordance + material), grasps
// (graspOf, graspIndex, onPart), contexts (task, object, state) and labels, until
// `triples` triples. Phases, each timed for both stores:
//   insert   ours: validated Apply in batches into an in-memory store; Sord: sord_add
//   persist  ours only: the same batches into a SQLite file (one transaction per batch)
//   load     ours: TripleStore::Open of that SQLite file (read-only, into memory);
//            Sord: its own persistent form, the N-Triples export, read by serd into a model
//   lookups  random patterns with one bound position (s??, ??o) and two (sp?, ?po), every
//            match visited; node ids/handles are resolved before timing for both; hub
//            objects (more than 1000 subjects, e.g. a class or a material) are skipped
// Memory: mallinfo2() heap in use after loading minus before (dictionary + indexes), per triple.
// Sord gets the indexes it needs to answer the same patterns without a scan (SPO, POS, OSP).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "cage/kg/status.h"

namespace cage::kg {

struct GraphBenchOptions {
  size_t triples = 1'000'000;  // target store size
  size_t batch_size = 100'000; // triples per Apply
  size_t lookups = 100'000;    // random lookups per pattern kind
  uint64_t seed = 1;
  std::string work_dir;        // where the SQLite / N-Triples files go ("" = a temp dir)
};

struct GraphBenchRow {
  std::string what;            // "insert", "load", "lookup s??", ...
  double ours = 0, sord = 0;   // seconds (or bytes/triple for memory rows)
  std::string unit;            // "s" or "B/triple"
  bool has_sord = true;
  double Ratio() const { return ours > 0 ? sord / ours : 0; }  // > 1: ours is faster / smaller
};

struct GraphBenchSummary {
  size_t triples = 0, terms = 0;
  std::vector<GraphBenchRow> rows;
  // An aligned table: what, ours, sord, sord/ours.
  std::string ToTable() const;
};

StatusOr<GraphBenchSummary> RunGraphBenchmark(const GraphBenchOptions& options);

}  // namespace cage::kg
