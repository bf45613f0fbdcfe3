// cage::kg::TripleStore — the CAGE knowledge graph: a dictionary-encoded, indexed triple store
// with per-triple provenance, schema validation and (optionally) SQLite persistence.
//
// Every fact the engine reasons over lives here: objects, their parts, affordances and
// materials, contexts (task, object, state), grasp candidates and labels. Writes go through a
// Batch, which is validated as a whole against the schema (kg/vocab/cage.ttl) and applied
// atomically: on any error the store is unchanged and the Status names the offending triple's
// source location and the reason. With a SQLite path, a batch is one transaction (WAL), so a
// committed batch survives kill -9 and an interrupted one leaves no trace.
//
//   auto store = TripleStore::Open({.path = "grasps.db"});
//   if (!store.ok()) ...;
//   Batch b;
//   b.Add(vocab::Node("mug_1"), vocab::Node("instanceOf"), vocab::Node("mug"), {Origin::kAsserted, "demo"});
//   Status s = (*store)->Apply(b);
//   for (const Term& part : (*store)->Objects(vocab::Node("mug_1"), vocab::Node("hasPart"))) ...
//
// Thread safety: const methods may run concurrently with each other; Apply must not run
// concurrently with anything else on the same store.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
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
class Batch {
 public:
  struct Op {
    enum class Kind : uint8_t { kAdd, kRemove };
    Kind kind = Kind::kAdd;
    Term s, p, o;
    Provenance provenance;
    SourceLocation where;
  };

  void Add(Term s, Term p, Term o, Provenance provenance = {}, SourceLocation where = {});
  void Remove(Term s, Term p, Term o, SourceLocation where = {});

  const std::vector<Op>& ops() const { return ops_; }
  size_t size() const { return ops_.size(); }
  bool empty() const { return ops_.empty(); }
  void Clear() { ops_.clear(); }

 private:
  std::vector<Op> ops_;
};

struct StoreOptions {
  // SQLite database file. Empty: a purely in-memory store (nothing persisted).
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

class TripleStore {
 public:
  // Opens (creating if needed) the store described by `options` and loads it into memory.
  // Errors: kNotFound (read-only and no such file), kDataLoss (not a SQLite file, corrupt, or a
  // SQLite file that is not a CAGE store), kIoError (the OS / SQLite failed).
  static StatusOr<std::unique_ptr<TripleStore>> Open(const StoreOptions& options);
  // An empty in-memory store.
  static std::unique_ptr<TripleStore> InMemory(bool validate = true);

  ~TripleStore();
  TripleStore(const TripleStore&) = delete;
  TripleStore& operator=(const TripleStore&) = delete;

  // Validates and applies `batch` atomically (see the header comment). Adding a triple that is
  // already present changes nothing (its first provenance is kept); removing an absent triple
  // is not an error.
  Status Apply(const Batch& batch, ApplySummary* summary = nullptr);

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
  // The SQLite path, empty for in-memory stores.
  const std::string& path() const;
  bool read_only() const;

  class Impl;

 private:
  explicit TripleStore(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace cage::kg
