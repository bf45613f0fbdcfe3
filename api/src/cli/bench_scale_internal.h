// What the two modes of `cage bench scale` share (bench_scale.cc: options, the graph N times
// SG14000-R, import and training, the in-process mode, the report; bench_scale_serve.cc: the
// mode over DDS, a real `cage serve` under a rank load of client threads).
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "cage/api/teach.h"
#include "cage/embeddings/model.h"
#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"

namespace cage::cli::scale {

struct ScaleOptions {
  std::string data;
  std::vector<int> factors = {1, 10};
  std::vector<std::string> stores = {"sqlite", "postgres"};
  std::string mode = "serve";  // serve (cage serve over DDS) | in-process
  int epochs = 10;
  int teaches = 5;
  int clients = 4;
  int think_us = 500;  // each ranking thread's pause between requests
  std::string retrain = "bounded";  // bounded | full
  std::string postgres;    // a database the bench may wipe; "" = a temporary cluster of its own
  int domain = 200;        // serve mode: DDS domain of the first run (each run the next one)
  std::string serve_args;  // serve mode: more `cage serve` options
  std::string dir;
  // Sweeps of every (factor, store), one after another: the growth ratios' medians over them
  // are the linearity verdict (one sweep's ratio moves with the machine's speed).
  int repeats = 1;
  bool keep_files = true;  // false: each run's folder removed after it (--dir not given)
};

inline constexpr int kMaxTeaches = 100;

// What one (store, factor) measured (a plain struct: the child writes it to the parent through a pipe).
struct FactorResult {
  int factor = 0;
  int ok = 0;
  char store[16] = {};
  size_t triples = 0, labels = 0;
  double import_s = 0, import_rss_mb = 0, walk_s = 0, incremental_walk_s = 0, train_s = 0;
  double import_cpu_s = 0, train_cpu_s = 0;       // CPU time of the import and of the training (the process's)
  double train_network_s = 0, train_head_s = 0;  // of train_s: the network's epochs, the head's fit
  int import_runs = 1, train_runs = 1;            // imports and trainings timed (the medians are kept)
  double update_ms = 0;  // extraction after one label, median
  double update_min_ms = 0, update_max_ms = 0;  // and its spread
  int updates = 0;       // extractions timed
  double teach_ms[kMaxTeaches] = {};  // commit (in process) or send (DDS) -> new model serving, each teach
  int swapped = 0;
  double rank_p50_us = 0, rank_p99_us = 0;
  size_t ranks = 0, rank_failures = 0;
  double rss_mb = 0, hwm_mb = 0;  // of the process serving: this one in process, `cage serve` over DDS
  char error[256] = {};
};

// A store imported and a model trained on every label, stored and active (steps 1-3, both modes).
struct Prepared {
  std::unique_ptr<kg::TripleStore> store;
  embeddings::ModelOptions options;
  kg::StoredModel base;
};
StatusOr<Prepared> Prepare(const ScaleOptions& o, int factor, const std::string& location, const std::filesystem::path& dir,
                           FactorResult* r);

// The k-th label both modes teach: object 0's grasps in turn under pour / filled, alternately
// not suitable and suitable.
api::TeachRequest ScaleTeach(int k, std::string teach_id);

// The extractions after one label timed (ms): their median, fastest, slowest and count into `r`.
void SetUpdates(const std::vector<double>& ms, FactorResult* r);

// VmRSS: / VmHWM: of /proc/<pid>/status (pid 0: this process), MB; 0 if unreadable.
double StatusMb(const char* key, int pid = 0);

// The DDS mode's part after Prepare: `cage serve` on `location`, clients, teaches.
Status RunServed(const ScaleOptions& o, int factor, const std::string& location, int domain,
                 const std::filesystem::path& dir, FactorResult* r);

}  // namespace cage::cli::scale
