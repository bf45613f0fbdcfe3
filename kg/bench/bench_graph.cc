// The graph benchmark (see bench_graph.h). The only code that links Sord.
#include "bench_graph.h"

#include <malloc.h>
#include <serd/serd.h>
#include <sord/sord.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <random>
#include <sstream>

#include "cage/kg/timing.h"
#include "cage/kg/rdf_io.h"
#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"

namespace cage::kg {
namespace {

using Clock = std::chrono::steady_clock;
size_t HeapInUse() {
  malloc_trim(0);
  return mallinfo2().uordblks;
}

using vocab::Node;

// The synthetic graph, generated in batches of about `batch_size` triples.
class Workload {
 public:
  Workload(size_t triples, uint64_t seed) : target_(triples), rng_(seed) {}

  // Next batch; empty when the target is reached.
  Batch Next(size_t batch_size) {
    Batch b;
    static const char* kClasses[] = {"bowl", "bottle", "spatula", "pan", "mug", "knife", "spoon", "cup"};
    static const char* kMaterials[] = {"plastic", "metal", "ceramic", "glass", "paper", "stone", "wood"};
    static const char* kAffordances[] = {"contain", "w_grasp", "grasp", "support", "display", "pound", "opening", "body", "handle"};
    static const char* kTasks[] = {"pour", "scoop", "stab", "cut", "lift", "hammer", "handover"};
    static const char* kStates[] = {"filled", "empty", "hot", "lid_on", "lid_off"};
    constexpr size_t kPerObject = 108;  // triples each object brings (below)
    while (b.size() < batch_size && made_ < target_) {
      const size_t before = b.size();
      if (target_ - made_ < kPerObject) {  // top up to the exact size with names
        for (; made_ < target_; ++made_)
          b.Add(Node("bench_pad_" + std::to_string(made_)), Node(vocab::kName), Term::String("pad"), {Origin::kAsserted, "bench"});
        break;
      }
      const std::string o = "bench_obj_" + std::to_string(object_);
      auto add = [&](const std::string& s, std::string_view p, Term obj) {
        b.Add(Node(s), Node(p), std::move(obj), {Origin::kAsserted, "bench"});
      };
      add(o, vocab::kInstanceOf, Node(kClasses[rng_() % 8]));
      add(o, vocab::kMaterialP, Node(kMaterials[rng_() % 7]));
      add(o, vocab::kName, Term::String("synthetic object " + std::to_string(object_)));
      for (int k = 0; k < 3; ++k) {
        const std::string part = o + "_part_" + std::to_string(k);
        add(o, vocab::kHasPart, Node(part));
        add(part, vocab::kAffordanceP, Node(kAffordances[rng_() % 9]));
        add(part, vocab::kMaterialP, Node(kMaterials[rng_() % 7]));
      }
      for (int g = 0; g < 10; ++g) {
        const std::string grasp = o + "_grasp_" + std::to_string(g);
        add(grasp, vocab::kGraspOf, Node(o));
        add(grasp, vocab::kGraspIndex, Term::Integer(g));
        add(grasp, vocab::kOnPart, Node(o + "_part_" + std::to_string(rng_() % 3)));
      }
      for (int c = 0; c < 2; ++c) {
        const std::string ctx = o + "_ctx_" + std::to_string(c);
        add(ctx, vocab::kTaskP, Node(kTasks[rng_() % 7]));
        add(ctx, vocab::kObjectP, Node(o));
        add(ctx, vocab::kStateP, Node(kStates[rng_() % 5]));
        for (int g = 0; g < 10; ++g) {
          const std::string label = ctx + "_label_" + std::to_string(g);
          add(label, vocab::kContextP, Node(ctx));
          add(label, vocab::kGraspP, Node(o + "_grasp_" + std::to_string(g)));
          add(label, vocab::kLabelValue, Term::Integer(static_cast<int>(rng_() % 3) - 1));
        }
      }
      made_ += b.size() - before;
      ++object_;
    }
    return b;
  }
  size_t objects() const { return object_; }

 private:
  size_t target_, made_ = 0, object_ = 0;
  std::mt19937_64 rng_;
};

// Sord nodes for our terms (typed literals with their datatype, like a reader makes them).
SordNode* ToSord(SordWorld* world, const Term& t) {
  if (t.is_iri()) return sord_new_uri(world, reinterpret_cast<const uint8_t*>(t.text().c_str()));
  SordNode* datatype = nullptr;
  if (t.kind() != TermKind::kString) datatype = sord_new_uri(world, reinterpret_cast<const uint8_t*>(t.DatatypeIri().c_str()));
  const std::string lex = t.Lexical();
  SordNode* n = sord_new_literal(world, datatype, reinterpret_cast<const uint8_t*>(lex.c_str()), nullptr);
  if (datatype) sord_node_free(world, datatype);
  return n;
}

constexpr unsigned kSordIndexes = SORD_SPO | SORD_POS | SORD_OSP;

size_t SordCount(SordModel* model, SordNode* s, SordNode* p, SordNode* o) {
  SordQuad pat = {s, p, o, nullptr};
  SordIter* it = sord_find(model, pat);
  size_t n = 0;
  if (!it) return 0;
  for (; !sord_iter_end(it); sord_iter_next(it)) ++n;
  sord_iter_free(it);
  return n;
}

}  // namespace

std::string GraphBenchSummary::ToTable() const {
  std::ostringstream out;
  char line[256];
  std::snprintf(line, sizeof line, "%-28s %14s %14s %12s\n", "phase", "cage", "sord", "sord/cage");
  out << line;
  for (const auto& r : rows) {
    auto fmt = [&](double v) {
      char b[32];
      if (r.unit == "s" && v < 0.1) std::snprintf(b, sizeof b, "%.2f ms", v * 1e3);
      else if (r.unit == "s") std::snprintf(b, sizeof b, "%.3f s", v);
      else std::snprintf(b, sizeof b, "%.1f %s", v, r.unit.c_str());
      return std::string(b);
    };
    char ratio[32] = "-";
    if (r.has_sord) std::snprintf(ratio, sizeof ratio, "%.2fx", r.Ratio());
    std::snprintf(line, sizeof line, "%-28s %14s %14s %12s\n", r.what.c_str(), fmt(r.ours).c_str(),
                  r.has_sord ? fmt(r.sord).c_str() : "-", ratio);
    out << line;
  }
  out << "(" << triples << " triples, " << terms << " terms; sord/cage > 1 means CAGE is faster or smaller)\n";
  return out.str();
}

StatusOr<GraphBenchSummary> RunGraphBenchmark(const GraphBenchOptions& options) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::path dir = options.work_dir.empty() ? fs::temp_directory_path() / ("cage_bench_graph_" + std::to_string(getpid()))
                                          : fs::path(options.work_dir);
  fs::create_directories(dir, ec);
  if (ec) return IoError("cannot create " + dir.string() + ": " + ec.message());
  const std::string db_path = (dir / "bench.db").string();
  const std::string nt_path = (dir / "bench.nt").string();
  for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(db_path + suffix, ec);

  GraphBenchSummary summary;
  // Generate all batches first: generation is not what is measured.
  std::vector<Batch> batches;
  {
    Workload w(options.triples, options.seed);
    for (Batch b = w.Next(options.batch_size); !b.empty(); b = w.Next(options.batch_size)) batches.push_back(std::move(b));
  }

  // ---- Insert: ours (in memory, validated) vs Sord ------------------------------------------
  GraphBenchRow insert{"insert (in memory)", 0, 0, "s"};
  {
    auto store = TripleStore::InMemory(/*validate=*/true);
    auto t0 = Clock::now();
    for (const Batch& b : batches) CAGE_RETURN_IF_ERROR(store->Apply(b));
    insert.ours = SecondsSince(t0);
    summary.triples = store->size();
    summary.terms = store->term_count();
  }
  {
    SordWorld* world = sord_world_new();
    SordModel* model = sord_new(world, kSordIndexes, false);
    auto t0 = Clock::now();
    for (const Batch& b : batches) {
      for (const auto& op : b.ops()) {
        SordNode* n[3] = {ToSord(world, b.subject(op)), ToSord(world, b.predicate(op)), ToSord(world, b.object(op))};
        SordQuad q = {n[0], n[1], n[2], nullptr};
        sord_add(model, q);
        for (SordNode* node : n) sord_node_free(world, node);
      }
    }
    insert.sord = SecondsSince(t0);
    sord_free(model);
    sord_world_free(world);
  }
  summary.rows.push_back(insert);

  // ---- Persist (ours only) and export N-Triples for Sord's load ------------------------------
  {
    GraphBenchRow persist{"insert into SQLite file", 0, 0, "s", false};
    auto store = TripleStore::Open({.path = db_path});
    if (!store.ok()) return store.status();
    auto t0 = Clock::now();
    for (const Batch& b : batches) CAGE_RETURN_IF_ERROR((*store)->Apply(b));
    persist.ours = SecondsSince(t0);
    summary.rows.push_back(persist);
    CAGE_RETURN_IF_ERROR(ExportRdfFile(**store, nt_path, RdfFormat::kNTriples));
  }
  batches.clear();
  batches.shrink_to_fit();

  // ---- Load + memory -------------------------------------------------------------------------
  GraphBenchRow load{"load (SQLite | N-Triples)", 0, 0, "s"};
  GraphBenchRow memory{"memory per triple", 0, 0, "B/triple"};
  size_t heap0 = HeapInUse();
  auto t0 = Clock::now();
  auto loaded = TripleStore::Open({.path = db_path, .read_only = true});
  load.ours = SecondsSince(t0);
  if (!loaded.ok()) return loaded.status();
  const TripleStore& store = **loaded;
  memory.ours = static_cast<double>(HeapInUse() - heap0) / static_cast<double>(store.size());

  heap0 = HeapInUse();
  SordWorld* world = sord_world_new();
  SordModel* model = sord_new(world, kSordIndexes, false);
  t0 = Clock::now();
  {
    SerdEnv* env = serd_env_new(nullptr);
    SerdReader* reader = sord_new_reader(model, env, SERD_NTRIPLES, nullptr);
    FILE* f = std::fopen(nt_path.c_str(), "rb");
    if (!f) return IoError("cannot read " + nt_path);
    SerdStatus st = serd_reader_read_file_handle(reader, f, reinterpret_cast<const uint8_t*>(nt_path.c_str()));
    std::fclose(f);
    serd_reader_free(reader);
    serd_env_free(env);
    if (st) return InternalError("sord could not read " + nt_path);
  }
  load.sord = SecondsSince(t0);
  memory.sord = static_cast<double>(HeapInUse() - heap0) / static_cast<double>(sord_num_quads(model));
  if (sord_num_quads(model) != store.size())
    return InternalError("sord holds " + std::to_string(sord_num_quads(model)) + " triples, cage " + std::to_string(store.size()));
  summary.rows.push_back(load);
  summary.rows.push_back(memory);

  // ---- Lookups -------------------------------------------------------------------------------
  // Random patterns over real nodes: subjects of grasps/labels/objects and IRI objects.
  std::mt19937_64 rng(options.seed + 1);
  std::vector<EncodedTriple> sample;
  store.Match(std::nullopt, std::nullopt, std::nullopt, [&](const EncodedTriple& t) {
    if (sample.size() < 4096 || rng() % 64 == 0) sample.push_back(t);
    return true;
  });
  struct Pattern { const char* name; bool s, p, o; };
  const Pattern patterns[] = {{"lookup s?? (1 bound)", true, false, false},
                              {"lookup ??o (1 bound)", false, false, true},
                              {"lookup sp? (2 bound)", true, true, false},
                              {"lookup ?po (2 bound)", false, true, true}};
  for (const Pattern& pat : patterns) {
    // Resolve the nodes first (both stores), then time only find + iterate.
    std::vector<std::array<std::optional<TermId>, 3>> ours;
    std::vector<std::array<SordNode*, 3>> theirs;
    for (size_t i = 0; i < options.lookups; ++i) {
      const EncodedTriple& t = sample[rng() % sample.size()];
      if (pat.o && store.term(t.o).is_literal() && !pat.p) { --i; continue; }  // ??o on IRIs only
      // Hub objects (a class, a material: ~10^4 subjects each) would turn the lookup benchmark
      // into a scan benchmark; both stores skip the same ones.
      if (pat.o && store.Count(std::nullopt, std::nullopt, t.o) > 1000) { --i; continue; }
      std::array<std::optional<TermId>, 3> q{};
      std::array<SordNode*, 3> sq{nullptr, nullptr, nullptr};
      if (pat.s) { q[0] = t.s; sq[0] = ToSord(world, store.term(t.s)); }
      if (pat.p) { q[1] = t.p; sq[1] = ToSord(world, store.term(t.p)); }
      if (pat.o) { q[2] = t.o; sq[2] = ToSord(world, store.term(t.o)); }
      ours.push_back(q);
      theirs.push_back(sq);
    }
    GraphBenchRow row{pat.name, 0, 0, "s"};
    size_t ours_rows = 0, sord_rows = 0;
    auto start = Clock::now();
    for (const auto& q : ours) store.Match(q[0], q[1], q[2], [&](const EncodedTriple&) { ++ours_rows; return true; });
    row.ours = SecondsSince(start);
    start = Clock::now();
    for (const auto& q : theirs) sord_rows += SordCount(model, q[0], q[1], q[2]);
    row.sord = SecondsSince(start);
    for (const auto& q : theirs)
      for (SordNode* n : q)
        if (n) sord_node_free(world, n);
    if (ours_rows != sord_rows)
      return InternalError(std::string(pat.name) + ": cage found " + std::to_string(ours_rows) + " rows, sord " +
                           std::to_string(sord_rows));
    row.what += " x" + std::to_string(options.lookups);
    summary.rows.push_back(row);
  }
  sord_free(model);
  sord_world_free(world);
  for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(db_path + suffix, ec);
  fs::remove(nt_path, ec);
  if (options.work_dir.empty()) fs::remove(dir, ec);
  return summary;
}

}  // namespace cage::kg
