// cage::kg::TripleStore — the CAGE knowledge graph: a dictionary-encoded, indexed triple store
// with per-triple provenance, schema validation and persistence in SQLite or PostgreSQL.
//
// Every fact the engine reasons over lives here: objects, their parts, affordances and
// materials, contexts (task, object, state), grasp candidates and labels — and the model files
// trained from them. Writes go through a Batch, which is validated as a whole against the
// schema (kg/vocab/cage.ttl) and applied atomically: on any error the store is unchanged and
// the Status names the offending triple's source location and the reason. With a backend (a
// SQLite file, or a PostgreSQL database named by a libpq URI), a batch is one transaction, so
// a committed batch survives kill -9 and an interrupted one leaves no trace.
//
//   auto store = TripleStore::Open({.path = "grasps.db"});          // or "postgresql://host/db"
//   if (!store.ok()) ...;
//   Batch b;
//   b.Add(vocab::Node("mug_1"), vocab::Node("instanceOf"), vocab::Node("mug"), {Origin::kAsserted, "demo"});
//   Status s = (*store)->Apply(b);
//   for (const Term& part : (*store)->Objects(vocab::Node("mug_1"), vocab::Node("hasPart"))) ...
//
// Several processes on one store (docs/knowledge-graph.md, "Several writers and readers"):
// each holds the whole graph in memory and reads from there. Apply takes the store's writer
// lock, first merges what others committed since (so it validates against the latest graph
// and two writers adding the same triple keep one copy), then commits. Refresh merges what
// others committed, whole batches only; WaitForChange blocks until there is something to
// refresh (PostgreSQL: LISTEN/NOTIFY; SQLite: polling the file).
//
// Thread safety: const methods may run concurrently with each other. Apply, Refresh and the
// model methods may be called from any thread (they serialise among themselves); Apply and
// Refresh change what the const methods return, so a thread that reads while another may
// call them holds LockForReading() for as long as it uses what it read (ids, references).
#pragma once

#include <array>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <shared_mutex>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include "cage/kg/status.h"
#include "cage/kg/term.h"

namespace cage::kg {

class Schema;

using TermId = uint32_t;

// Whether a fact was stated by a source or derived by a rule.
enum class Origin : uint8_t { kAsserted = 0, kInferred = 1 };
const char* OriginName(Origin origin);  // "asserted" / "inferred"

// Where a fact came from: e.g. {kAsserted, "sg14000:objects.csv"}, {kInferred,
// "rule:typicalPart"}, {kInferred, "perception:geometric-segmenter"}.
struct Provenance {
  Origin origin = Origin::kAsserted;
  std::string source;
};

// Where a triple was read from, for error messages ("objects.csv:12").
struct SourceLocation {
  std::string file;
  int line = 0;
  std::string ToString() const;  // "file:line", "file", or "<batch>"
};

struct EncodedTriple {
  TermId s = 0, p = 0, o = 0;
  friend bool operator==(const EncodedTriple&, const EncodedTriple&) = default;
};

// A decoded triple with its provenance.
struct Statement {
  Term subject, predicate, object;
  Provenance provenance;
};

// A set of additions and removals applied atomically by TripleStore::Apply.
//
// A batch keeps each distinct term once, in its term table (terms(), in order of first
// appearance), and an op holds three indices into it: the import of SG14000-R x100 is 4.5 M ops
// naming 1.0 M distinct terms (predicates, subjects and classes repeat in nearly every op), and
// a Term by value is a heap string, a vector and three scalars. Read an op's terms with
// subject(op), predicate(op), object(op) or term(op.s):
//
//   for (const Batch::Op& op : batch.ops())
//     if (op.kind == Batch::Op::Kind::kAdd) Use(batch.subject(op), batch.predicate(op), batch.object(op));
//
// Terms are the same when they are bit-exact the same (as the store's dictionary compares
// them): Double 0.0 and -0.0 are two terms, Integer 1 and Double 1.0 are two terms. Each op
// reads back the terms it was given, whatever other op named them first. Interning changes
// nothing Apply does: ops are replayed in their order, duplicate ops and a removal of a term
// the batch also adds behave as if every op held its own copies.
class Batch {
 public:
  // One addition or removal. Its terms, provenance and source location are kept once per
  // batch: read them with subject(op) / predicate(op) / object(op), provenance(op), where(op).
  struct Op {
    enum class Kind : uint8_t { kAdd, kRemove };
    Kind kind = Kind::kAdd;
    uint32_t provenance = 0;  // index into the batch's provenances
    uint32_t file = 0;        // index into the batch's file names
    int line = 0;
    uint32_t s = 0, p = 0, o = 0;  // indices into terms()
  };

  void Add(Term s, Term p, Term o, const Provenance& provenance = {}, const SourceLocation& where = {});
  void Remove(Term s, Term p, Term o, const SourceLocation& where = {});

  const std::vector<Op>& ops() const { return ops_; }
  const Provenance& provenance(const Op& op) const { return provenances_[op.provenance]; }
  SourceLocation where(const Op& op) const { return {files_[op.file], op.line}; }

  // Every distinct term the ops name (additions and removals), once each, in the order the ops
  // first named them. @pre index < terms().size(); references stay valid until the next Add,
  // Remove or Clear.
  const std::vector<Term>& terms() const { return terms_; }
  const Term& term(uint32_t index) const { return terms_[index]; }
  const Term& subject(const Op& op) const { return terms_[op.s]; }
  const Term& predicate(const Op& op) const { return terms_[op.p]; }
  const Term& object(const Op& op) const { return terms_[op.o]; }
  // The index of `t` in terms(), nullopt when no op names it.
  std::optional<uint32_t> Find(const Term& t) const;
  // The store dictionary's hash of term(index) (kg/src/store_index_internal.h, HashTerm), kept
  // from when it was interned so that Apply looks each distinct term up without hashing it again.
  uint64_t term_hash(uint32_t index) const { return term_hashes_[index]; }

  // Room for `ops` operations, allocated once: a caller that knows roughly how many it adds
  // (an import) spares the vector's doublings, each a copy of every op so far, and the peak of
  // the old and the new array held at once. Pages of room never used are never touched.
  void Reserve(size_t ops) { ops_.reserve(ops); }
  size_t size() const { return ops_.size(); }
  bool empty() const { return ops_.empty(); }
  void Clear();

 private:
  // A slot of the term table's open addressing: the term's index, and 32 bits of its hash so
  // that a probe reads a term only when they match.
  struct TermSlot {
    uint32_t tag = 0, index = UINT32_MAX;  // UINT32_MAX: free
  };
  uint32_t ProvenanceId(const Provenance& provenance);
  uint32_t FileId(const std::string& file);
  // The index of t in terms_, moving it in when new; `last` is the previous op's term in the
  // same position (nullptr for the first op), compared first: consecutive ops mostly share it.
  uint32_t TermIndex(Term&& t, const uint32_t* last);
  uint32_t ProbeTerm(const Term& t, uint64_t hash) const;  // UINT32_MAX: absent
  void PlaceTerm(uint32_t index);
  void Push(Op op, Term&& s, Term&& p, Term&& o);  // op's kind, provenance and location set

  std::vector<Op> ops_;
  std::vector<Term> terms_;
  std::vector<uint64_t> term_hashes_;  // of terms_
  std::vector<TermSlot> term_slots_;   // a power of two, at most half full (empty before the first term)
  std::vector<Provenance> provenances_{Provenance{}};  // [0]: the default (asserted, no source)
  std::vector<std::string> files_{std::string()};     // [0]: none
  std::unordered_map<std::string, uint32_t> provenance_ids_{{std::string(1, '\0'), 0}};  // origin byte + source
  std::unordered_map<std::string, uint32_t> file_ids_{{std::string(), 0}};
};

// True when `location` names a PostgreSQL database ("postgresql://..." or "postgres://...", a
// libpq connection URI) rather than a SQLite file.
bool IsPostgresUri(std::string_view location);

// Removes the store at `location` — a SQLite file (and its -wal, -shm), or a PostgreSQL
// database's CAGE tables (one transaction; the database itself stays) — so that the next Open
// creates it empty. Nothing there: Ok. kFailedPrecondition for tables that are not a CAGE
// store's (nothing dropped); kUnavailable / kIoError as Open. No process may have it open.
Status DropStore(std::string_view location);

struct StoreOptions {
  // Where the store lives: a SQLite database file, or a PostgreSQL database as a libpq
  // connection URI ("postgresql://user@host:5432/db", "postgresql:///db?host=/run/sock"; also
  // "postgres://"). Empty: a purely in-memory store (nothing persisted).
  std::string path;
  // Validate every batch against the built-in CAGE schema.
  bool validate = true;
  // Open an existing file without writing to it (Apply fails with kFailedPrecondition).
  bool read_only = false;
  // Content checksums (docs/knowledge-graph.md, "Corruption"): verified on Open, kept by every
  // Apply. Off only to measure what they cost (`cage bench store`): a store written with them
  // off is reported corrupt by the next Open with them on.
  bool checksums = true;
};

// What one Apply did.
struct ApplySummary {
  size_t added = 0;       // new triples
  size_t unchanged = 0;   // additions already present (idempotent)
  size_t removed = 0;
};

// What one Refresh merged (others' commits since this store last read or wrote).
struct RefreshSummary {
  size_t commits = 0;           // batches and model changes merged
  size_t added = 0, removed = 0;
  bool reloaded = false;        // too far behind for the change log: the whole store was read again
  bool models_changed = false;  // a model version was stored or activated
};

// What the in-memory graph gained and lost since a version (TripleStore::ChangesSince), for
// what caches a walk of the graph and updates only what a change touched. A triple can be in
// both (added, then removed, or its provenance changed); the order within each is merge order.
struct GraphChanges {
  uint64_t to_version = 0;  // graph_version() these changes lead to
  std::vector<EncodedTriple> added, removed;
  size_t size() const { return added.size() + removed.size(); }
};

// What one CopyFrom copied.
struct CopySummary {
  size_t terms = 0, provenances = 0, triples = 0, models = 0;
};

// A model file kept in the store (docs/knowledge-graph.md, "Model versions"), so that every
// process serving the store can load the same model.
struct StoredModel {
  std::string id;               // the content's hash: 16 lower-case hex digits (XXH3-64)
  int64_t created_unix_ms = 0;  // when it was trained (StoredModelInfo)
  std::string description;      // free text (StoredModelInfo)
  uint64_t size_bytes = 0;
  int64_t activated_unix_ms = 0;  // its latest activation, 0 if never
  std::string activated_by;       // who activated it then
  bool active = false;            // the most recently activated version
};

// What PutModel records with a model's content.
struct StoredModelInfo {
  int64_t created_unix_ms = 0;  // 0: now
  std::string description;      // e.g. the training summary, JSON or a sentence
  bool activate = true;         // make it the active version (as ActivateModel)
  std::string by;               // who activates it (a host, a user, "cage serve --retrain")
};

class TripleStore {
 public:
  // Opens (creating if needed) the store described by `options` and loads it into memory.
  // Errors: kNotFound (read-only and no such file or no CAGE store in the database; a database
  // that does not exist), kDataLoss (not a SQLite file, corrupt, or not a CAGE store),
  // kFailedPrecondition (a store format this build does not read; a database whose tables
  // clash with CAGE's), kUnavailable (the PostgreSQL server cannot be reached), kIoError (the
  // OS or the database failed).
  static StatusOr<std::unique_ptr<TripleStore>> Open(const StoreOptions& options);
  // An empty in-memory store.
  static std::unique_ptr<TripleStore> InMemory(bool validate = true);

  ~TripleStore();
  TripleStore(const TripleStore&) = delete;
  TripleStore& operator=(const TripleStore&) = delete;

  // Validates and applies `batch` atomically (see the header comment). Adding a triple that is
  // already present changes nothing (its first provenance is kept); removing an absent triple
  // is not an error. With a backend it first merges what other processes committed (as
  // Refresh), under the store's writer lock, and validates against that.
  // Errors: kSchemaViolation (nothing written), kFailedPrecondition (read-only), kIoError /
  // kUnavailable (the database failed or did not answer; nothing written), kDataLoss.
  Status Apply(const Batch& batch, ApplySummary* summary = nullptr);

  // Copies everything `source` holds into this store, which must be empty (kFailedPrecondition
  // otherwise): every term and provenance with its id, every triple, every model version (the
  // active one active). The same ids make both export the same N-Triples. The graph is one
  // transaction, validated as one batch (kSchemaViolation: nothing written); then each model
  // version is one. `cage graph copy` moves a store between SQLite and PostgreSQL with it.
  Status CopyFrom(const TripleStore& source, CopySummary* summary = nullptr);

  // ---- Several processes on one store --------------------------------------------------
  // Merges what other processes committed since this store last read or wrote: whole batches
  // only, in commit order. In-memory stores: nothing to do. Errors: kIoError / kUnavailable
  // (nothing merged), kDataLoss (what was read does not match its checksums; nothing merged).
  StatusOr<RefreshSummary> Refresh();
  // Blocks until another process may have committed something (then call Refresh) or
  // `timeout` passed (false). PostgreSQL: a LISTEN connection woken by the writer's NOTIFY;
  // SQLite: polls the file's commit counter every 10 ms. In-memory stores: sleeps, false.
  StatusOr<bool> WaitForChange(std::chrono::milliseconds timeout);
  // Held by a reader while another thread may Apply or Refresh (see the header comment).
  [[nodiscard]] std::shared_lock<std::shared_mutex> LockForReading() const;
  // The number of the last commit this store holds (0: none); grows with every Apply and
  // Refresh that changed something.
  uint64_t commit_number() const;

  // ---- What changed (docs/knowledge-graph.md, "The change journal") ----------------------
  // Grows by one with every merge (readable from any thread) into the in-memory graph: an Apply that changed something,
  // a Refresh that merged others' commits (or loaded the store again), a CopyFrom. Unlike
  // commit_number it counts only what this process holds, and in-memory stores have it too.
  uint64_t graph_version() const;
  // The triples added and removed since `version` (a value graph_version() returned), or
  // nullopt when the journal no longer reaches back that far — the store was loaded again
  // (a reader too far behind the change log), a change had more than 2^19 rows (an import),
  // or more than that many rows changed since: then read the graph again. The caller holds
  // LockForReading() if another thread may Apply or Refresh.
  std::optional<GraphChanges> ChangesSince(uint64_t version) const;

  // ---- Model versions (docs/knowledge-graph.md, "Model versions") ----------------------
  // Stores a model file (idempotent: the same bytes are the same version; the first info is
  // kept) and, with info.activate, makes it the active version. One transaction; other
  // processes see it after their Refresh (models_changed). kOutOfRange above 256 MiB
  // (MaxInputBytes(kModel)); kFailedPrecondition read-only.
  StatusOr<StoredModel> PutModel(std::string_view content, const StoredModelInfo& info);
  // The content of a stored version. kNotFound: no such version; kDataLoss: the stored bytes
  // no longer hash to their id.
  StatusOr<std::string> ReadModel(std::string_view id) const;
  // Every stored version, oldest first (by created time, then id), the active one marked.
  StatusOr<std::vector<StoredModel>> ListModels() const;
  // The active version, nullopt when none was activated.
  StatusOr<std::optional<StoredModel>> ActiveModel() const;
  // Makes a stored version the active one (a swap back is activating an older id); `by` is
  // recorded. kNotFound: no such version.
  Status ActivateModel(std::string_view id, std::string_view by = {});

  // ---- Dictionary ----------------------------------------------------------------------
  std::optional<TermId> Lookup(const Term& term) const;
  // @pre id was returned by this store. The reference stays valid until the next Apply.
  const Term& term(TermId id) const;
  size_t term_count() const;

  // ---- Triples -------------------------------------------------------------------------
  size_t size() const;
  bool Contains(const Term& s, const Term& p, const Term& o) const;

  // Visits every triple matching the pattern (nullopt = unbound) until `visit` returns false.
  // Any pattern with at least one bound position is answered from an index (SPO, POS or OSP)
  // without a scan.
  void Match(std::optional<TermId> s, std::optional<TermId> p, std::optional<TermId> o,
             const std::function<bool(const EncodedTriple&)>& visit) const;
  std::vector<EncodedTriple> Match(std::optional<TermId> s, std::optional<TermId> p,
                                   std::optional<TermId> o) const;

  // Term-level conveniences; an unknown term simply matches nothing.
  std::vector<Term> Objects(const Term& s, const Term& p) const;
  std::vector<Term> Subjects(const Term& p, const Term& o) const;
  std::optional<Term> Object(const Term& s, const Term& p) const;  // first match, if any
  std::vector<Statement> StatementsAbout(const Term& s) const;      // all (s, ?, ?)
  std::vector<Statement> StatementsMentioning(const Term& o) const; // all (?, ?, o)

  // Number of triples matching the pattern, from the index range sizes (O(log n), no scan).
  size_t Count(std::optional<TermId> s, std::optional<TermId> p, std::optional<TermId> o) const;

  // ---- Classes (see schema.h: explicit rdf:type plus what domains/ranges imply) ----------
  // The schema classes `node` belongs to, e.g. {cage:Object, cage:MaterialBearer, ...}.
  std::vector<std::string> ClassesOf(const Term& node) const;
  // (class IRI, number of member nodes) for every schema class, in schema order.
  std::vector<std::pair<std::string, size_t>> ClassCounts() const;
  // (predicate, number of triples) for every predicate in use, most frequent first.
  std::vector<std::pair<Term, size_t>> PredicateCounts() const;

  Provenance provenance(const EncodedTriple& t) const;
  Statement Decode(const EncodedTriple& t) const;

  // The schema batches are validated against (nullptr when validation is off).
  const Schema* schema() const;
  // The SQLite path or the PostgreSQL URI as given, empty for in-memory stores.
  const std::string& path() const;
  // The same for messages: a URI's password replaced by "***".
  std::string location() const;
  bool read_only() const;

  class Impl;

 private:
  explicit TripleStore(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace cage::kg
