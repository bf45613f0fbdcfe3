// `cage bench backends` — the PostgreSQL store beside the SQLite one, in the same run
// (docs/knowledge-graph.md, "Measured: SQLite and PostgreSQL"): SG14000-R imported into an empty
// store, opened (loaded into memory), 1-bound lookups, the feature walk of a 50-grasp rank
// request, several processes teaching labels at once, and how long a fact committed by one
// connection takes to be visible to a follower (kg::StoreFollower, what `cage serve` runs).
// Every figure is printed for both backends with the ratio PostgreSQL / SQLite.
//
// The PostgreSQL database is given (--postgres URI) and is the bench's to wipe: its CAGE tables
// are dropped before every import and at the end (kg::DropStore).
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <random>
#include <set>
#include <thread>

#include "cage/kg/timing.h"
#include "cage/datasets/sg14000.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/rank_request.h"
#include "cage/kg/store_follower.h"
#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"
#include "cli/bench_stats.h"
#include "cli/commands.h"

namespace cage::cli {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using kg::vocab::Node;

struct BackendBenchOptions {
  std::string sg14000_dir, postgres, work_dir;
  int repeats = 3;
  size_t lookups = 200000;
  int walks = 200;
  int writers = 4;
  int labels = 1000;  // per writer
  int live_trials = 50;
  uint64_t seed = 13;
};

int Failed(const char* what, const Status& s) { return Fail(std::string("cage bench backends: ") + what, s); }

void Row(const char* what, const char* unit, double sqlite, double postgres) {
  std::printf("%-52s %11.3f %11.3f %8.2fx  %s\n", what, sqlite, postgres, sqlite > 0 ? postgres / sqlite : 0.0, unit);
}

// N random 1-bound lookups (s??, ?p?, ??o in turn) over the ids of `store`, seeded: the same
// ids on both backends (the same import gives the same dictionary). Returns ns per lookup and
// the rows visited (the same on both, or the stores differ).
std::pair<double, size_t> Lookups(const kg::TripleStore& store, size_t n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  const auto terms = static_cast<kg::TermId>(store.term_count());
  size_t rows = 0;
  const auto t0 = Clock::now();
  for (size_t i = 0; i < n; ++i) {
    const kg::TermId id = static_cast<kg::TermId>(rng() % terms);
    std::optional<kg::TermId> s, p, o;
    (i % 3 == 0 ? s : i % 3 == 1 ? p : o) = id;
    store.Match(s, p, o, [&](const kg::EncodedTriple&) {
      ++rows;
      return true;
    });
  }
  return {SecondsSince(t0) * 1e9 / static_cast<double>(n), rows};
}

// The rank request of the walk: the SG14000-R object with the most stored grasps, its grasps
// written out (part, descriptor), copied under new ids up to 50 candidates.
StatusOr<embeddings::RankRequest> FiftyGraspRequest(const kg::TripleStore& store) {
  const kg::Term grasp_of = Node("graspOf");
  std::map<std::string, size_t> grasps;
  store.Match(std::nullopt, store.Lookup(grasp_of), std::nullopt, [&](const kg::EncodedTriple& t) {
    ++grasps[store.term(t.o).ToNTriples()];
    return true;
  });
  if (grasps.empty()) return NotFoundError("the store holds no grasps");
  std::string object;
  size_t most = 0;
  for (const auto& [node, n] : grasps)
    if (n > most) object = node, most = n;
  object = object.substr(1, object.size() - 2);  // <iri>
  CAGE_ASSIGN_OR_RETURN(embeddings::RankRequest request, embeddings::InlineRankRequest(store, object, false));
  request.task = "cage:pour";
  const size_t stored = request.grasps.size();
  for (size_t i = 0; request.grasps.size() < 50; ++i) {
    embeddings::GraspCandidate copy = request.grasps[i % stored];
    copy.id = "bench_grasp_" + std::to_string(i);
    request.grasps.push_back(std::move(copy));
  }
  CAGE_RETURN_IF_ERROR(embeddings::ValidateRankRequest(request));
  return request;
}

// Writer `w` of the teach phase: `labels` batches of one new label each (context and grasp of
// SG14000-R's first label), on its own connection. Exit 0: every Apply was ok.
[[noreturn]] void Teacher(const std::string& location, int w, int labels, const kg::Term& context,
                          const kg::Term& grasp) {
  auto store = kg::TripleStore::Open({.path = location});
  if (!store.ok()) {
    std::fprintf(stderr, "teacher %d: %s\n", w, store.status().ToString().c_str());
    _exit(3);
  }
  for (int i = 0; i < labels; ++i) {
    kg::Batch b;
    const kg::Term label = Node("bench_label_w" + std::to_string(w) + "_" + std::to_string(i));
    const kg::Provenance prov{kg::Origin::kAsserted, "teach:bench" + std::to_string(w)};
    b.Add(label, Node("context"), context, prov);
    b.Add(label, Node("grasp"), grasp, prov);
    b.Add(label, Node("label"), kg::Term::Integer(i % 2 ? 1 : -1), prov);
    Status s = (*store)->Apply(b);
    if (!s.ok()) {
      std::fprintf(stderr, "teacher %d label %d: %s\n", w, i, s.ToString().c_str());
      _exit(4);
    }
  }
  _exit(0);
}

struct TeachResult {
  double seconds = 0;
  size_t present = 0, failed_writers = 0, distinct_terms_missing = 0;
};

StatusOr<TeachResult> Teach(const std::string& location, const BackendBenchOptions& o) {
  kg::Term context, grasp;
  {
    CAGE_ASSIGN_OR_RETURN(auto store, kg::TripleStore::Open({.path = location, .read_only = true}));
    auto first = store->Match(std::nullopt, store->Lookup(Node("context")), std::nullopt);
    if (first.empty()) return NotFoundError("the store holds no labels");
    context = store->term(first.front().o);
    auto g = store->Object(store->term(first.front().s), Node("grasp"));
    if (!g) return NotFoundError("the first label has no grasp");
    grasp = *g;
  }
  std::fflush(nullptr);
  TeachResult r;
  const auto t0 = Clock::now();
  std::vector<pid_t> pids;
  for (int w = 0; w < o.writers; ++w) {
    const pid_t pid = fork();
    if (pid < 0) return IoError("fork failed");
    if (pid == 0) Teacher(location, w, o.labels, context, grasp);
    pids.push_back(pid);
  }
  for (pid_t pid : pids) {
    int status = 0;
    waitpid(pid, &status, 0);
    r.failed_writers += !(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  }
  r.seconds = SecondsSince(t0);
  CAGE_ASSIGN_OR_RETURN(auto store, kg::TripleStore::Open({.path = location, .read_only = true}));
  for (int w = 0; w < o.writers; ++w)
    for (int i = 0; i < o.labels; ++i)
      r.present += store->Contains(Node("bench_label_w" + std::to_string(w) + "_" + std::to_string(i)), Node("label"),
                                   kg::Term::Integer(i % 2 ? 1 : -1));
  return r;
}

// One fact per trial committed on one connection; the time from the writer's Apply call (and
// from its return: the commit done) until a second, read-only connection followed by a
// StoreFollower holds it (polled every 0.1 ms under its read lock). The pause between trials
// is random (seeded), so the trials do not fall in step with SQLite's 10 ms polling.
struct LiveDelays {
  std::vector<double> from_apply, from_commit;  // ms
};

StatusOr<LiveDelays> MeasureLiveDelays(const std::string& location, int trials, uint64_t seed) {
  CAGE_ASSIGN_OR_RETURN(auto writer, kg::TripleStore::Open({.path = location}));
  CAGE_ASSIGN_OR_RETURN(auto served, kg::TripleStore::Open({.path = location, .read_only = true}));
  kg::StoreFollower follower(*served);
  std::mt19937_64 rng(seed);
  LiveDelays delays;
  for (int i = 0; i < trials; ++i) {
    const kg::Term node = Node("bench_live_" + std::to_string(i));
    kg::Batch b;
    b.Add(node, Node("name"), kg::Term::String("live fact " + std::to_string(i)));
    const auto t0 = Clock::now();
    CAGE_RETURN_IF_ERROR(writer->Apply(b));
    const auto committed = Clock::now();
    for (bool seen = false; !seen;) {
      {
        const auto reading = served->LockForReading();
        seen = served->Contains(node, Node("name"), kg::Term::String("live fact " + std::to_string(i)));
      }
      if (!seen) {
        if (SecondsSince(t0) > 10) return DeadlineExceededError("fact " + std::to_string(i) + " not visible after 10 s");
        std::this_thread::sleep_for(std::chrono::microseconds(100));
      }
    }
    delays.from_apply.push_back(SecondsSince(t0) * 1e3);
    delays.from_commit.push_back(SecondsSince(committed) * 1e3);
    std::this_thread::sleep_for(std::chrono::microseconds(5000 + rng() % 20000));  // a fleet's pace, not a burst
  }
  follower.Stop();
  return delays;
}

int RunBench(const BackendBenchOptions& o) {
  const fs::path dir = o.work_dir.empty() ? fs::temp_directory_path() / ("cage_bench_backends_" + std::to_string(::getpid()))
                                          : fs::path(o.work_dir);
  fs::create_directories(dir);
  const std::string where[2] = {(dir / "bench.db").string(), o.postgres};
  const char* names[2] = {"SQLite", "PostgreSQL"};
  std::vector<double> import_s[2], open_s[2];
  size_t triples[2] = {0, 0};
  double lookup_ns[2] = {0, 0}, walk_us[2] = {0, 0};
  size_t lookup_rows[2] = {0, 0}, walk_examples[2] = {0, 0};
  for (int r = 0; r < o.repeats; ++r) {
    for (int b = 0; b < 2; ++b) {
      if (Status s = kg::DropStore(where[b]); !s.ok()) return Failed("dropping the previous store", s);
      const auto t0 = Clock::now();
      {
        auto store = kg::TripleStore::Open({.path = where[b]});
        if (!store.ok()) return Failed(names[b], store.status());
        auto summary = datasets::ImportSg14000(**store, {.dir = o.sg14000_dir, .assign_grasp_parts = true});
        if (!summary.ok()) return Failed(names[b], summary.status());
      }
      import_s[b].push_back(SecondsSince(t0));
      const auto t1 = Clock::now();
      auto loaded = kg::TripleStore::Open({.path = where[b], .read_only = true});
      if (!loaded.ok()) return Failed(names[b], loaded.status());
      open_s[b].push_back(SecondsSince(t1));
      triples[b] = (*loaded)->size();
      if (r + 1 == o.repeats) {  // reads on the last round's store
        std::tie(lookup_ns[b], lookup_rows[b]) = Lookups(**loaded, o.lookups, o.seed);
        auto request = FiftyGraspRequest(**loaded);
        if (!request.ok()) return Failed("the 50-grasp request", request.status());
        const auto t2 = Clock::now();
        for (int k = 0; k < o.walks; ++k) {
          auto set = embeddings::ExamplesFromRequest(**loaded, *request);
          if (!set.ok()) return Failed("the feature walk", set.status());
          walk_examples[b] = set->size();
        }
        walk_us[b] = SecondsSince(t2) * 1e6 / o.walks;
      }
    }
  }
  if (triples[0] != triples[1] || lookup_rows[0] != lookup_rows[1]) {
    std::fprintf(stderr, "cage bench backends: the stores differ: %zu / %zu triples, %zu / %zu lookup rows\n", triples[0],
                 triples[1], lookup_rows[0], lookup_rows[1]);
    return kExitError;
  }
  TeachResult teach[2];
  LiveDelays live[2];
  for (int b = 0; b < 2; ++b) {
    auto t = Teach(where[b], o);
    if (!t.ok()) return Failed("teach", t.status());
    teach[b] = *t;
    auto d = MeasureLiveDelays(where[b], o.live_trials, o.seed);
    if (!d.ok()) return Failed("live updates", d.status());
    live[b] = *d;
  }
  for (const std::string& w : where) (void)kg::DropStore(w);
  if (o.work_dir.empty()) fs::remove_all(dir);

  std::printf("SG14000-R: %zu triples; %d rounds of import + open, SQLite and PostgreSQL alternating; wall times\n",
              triples[0], o.repeats);
  std::printf("%-52s %11s %11s %9s\n", "", names[0], names[1], "PG/SQLite");
  Row("import into an empty store (median)", "s", Median(import_s[0]), Median(import_s[1]));
  Row("import into an empty store (fastest)", "s", *std::min_element(import_s[0].begin(), import_s[0].end()),
      *std::min_element(import_s[1].begin(), import_s[1].end()));
  Row("open read-only, load into memory (median)", "s", Median(open_s[0]), Median(open_s[1]));
  char what[128];
  std::snprintf(what, sizeof what, "1-bound lookup (%zu, s?? ?p? ??o, %zu rows)", o.lookups, lookup_rows[0]);
  Row(what, "ns", lookup_ns[0], lookup_ns[1]);
  std::snprintf(what, sizeof what, "feature walk, 50-grasp rank request (%zu ex., x%d)", walk_examples[0], o.walks);
  Row(what, "us", walk_us[0], walk_us[1]);
  std::snprintf(what, sizeof what, "teach: %d processes x %d labels at once", o.writers, o.labels);
  Row(what, "s", teach[0].seconds, teach[1].seconds);
  for (int b = 0; b < 2; ++b)
    std::printf("  %-10s %zu of %d labels present afterwards, %zu writer(s) failed\n", names[b], teach[b].present,
                o.writers * o.labels, teach[b].failed_writers);
  auto live_rows = [&](const char* from, std::vector<double> LiveDelays::*v) {
    std::snprintf(what, sizeof what, "live update, %s -> follower holds it: median", from);
    Row(what, "ms", Median(live[0].*v), Median(live[1].*v));
    Row("  90th percentile", "ms", Percentile(live[0].*v, 0.9), Percentile(live[1].*v, 0.9));
    Row("  slowest", "ms", *std::max_element((live[0].*v).begin(), (live[0].*v).end()),
        *std::max_element((live[1].*v).begin(), (live[1].*v).end()));
  };
  std::printf("live updates: %d facts, one commit each, a fact every 5-25 ms\n", o.live_trials);
  live_rows("Apply called", &LiveDelays::from_apply);
  live_rows("commit done", &LiveDelays::from_commit);
  const bool complete = teach[0].present == size_t(o.writers * o.labels) && teach[1].present == size_t(o.writers * o.labels) &&
                        teach[0].failed_writers + teach[1].failed_writers == 0;
  return complete ? kExitOk : kExitError;
}

}  // namespace

void RegisterBackendsBench(CommandGroups& groups) {
  auto o = std::make_shared<BackendBenchOptions>();
  CLI::App* b = groups.bench->add_subcommand(
      "backends", "SQLite and PostgreSQL stores side by side: import, open, lookups, feature walk, teachers at once, live-update delay");
  b->add_option("--sg14000", o->sg14000_dir, "SG14000-R folder (objects.csv, grasps.csv, labels.csv)")->required();
  b->add_option("--postgres", o->postgres, "A PostgreSQL database (libpq URI) the bench may wipe: its CAGE tables are dropped")
      ->required();
  b->add_option("--repeats", o->repeats, "Rounds of import + open (median)")->capture_default_str()->check(CLI::Range(1, 100));
  b->add_option("--lookups", o->lookups, "Random 1-bound lookups")->capture_default_str();
  b->add_option("--walks", o->walks, "Feature walks of the 50-grasp request")->capture_default_str()->check(CLI::Range(1, 100000));
  b->add_option("--writers", o->writers, "Teaching processes at once")->capture_default_str()->check(CLI::Range(1, 64));
  b->add_option("--labels", o->labels, "Labels each teacher writes, one batch each")->capture_default_str()->check(CLI::Range(1, 100000));
  b->add_option("--live-trials", o->live_trials, "Facts timed from commit to a follower holding them")
      ->capture_default_str()
      ->check(CLI::Range(1, 10000));
  b->add_option("--seed", o->seed, "Seed of the lookups")->capture_default_str();
  b->add_option("--dir", o->work_dir, "Folder for the SQLite store (default: a temp dir, removed after)");
  b->callback([o] {
    if (!kg::IsPostgresUri(o->postgres)) {
      std::fprintf(stderr, "cage bench backends: --postgres must be a postgresql:// URI\n");
      ExitWith(kExitUsage);
    }
    ExitWith(RunBench(*o));
  });
}

}  // namespace cage::cli
