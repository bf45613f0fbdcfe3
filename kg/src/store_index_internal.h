// cage::kg::internal::StoreIndex — the in-memory half of a TripleStore: the term dictionary,
// the provenances, the three sorted triple indexes and every node's schema-class mask.
// Internal to cage_kg; TripleStore (triple_store.cc) owns one and answers every read from it.
//
// Memory layout (why): the store must hold ~10^6 triples in less memory than Sord and answer
// any bound pattern with a binary search, so the three indexes are plain sorted vectors of
// packed uint32 triples (SPO carries the provenance id, 16 bytes; POS and OSP 12 bytes each).
// A change is sorted and merged into each vector from the back, in place. The dictionary is a
// vector of Terms plus an open-addressing table of ids (4 bytes a slot). Every node also
// carries a 64-bit mask of the schema classes it belongs to, kept up to date on every write,
// so validation needs no scan.
//
// Who writes it: a backend's Load fills an empty index (terms and provenances in id order,
// `spo` rows, then FinishLoad); afterwards only Merge changes it, with a change that was
// validated (batch_validation_internal.h) and committed by the backend — or committed by
// another process and read back (store_backend_internal.h).
//
// Thread safety: none of its own; TripleStore serialises Merge against readers.
#pragma once

#include <algorithm>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "cage/kg/schema.h"
#include "cage/kg/term.h"
#include "cage/kg/triple_store.h"

namespace cage::kg::internal {

// The dictionary's hash and equality: bit-exact (a double is its bits, a vector its bytes).
uint64_t HashTerm(const Term& t);
bool SameTerm(const Term& a, const Term& b);

struct Row3 {
  uint32_t a, b, c;
  friend bool operator<(const Row3& x, const Row3& y) {
    if (x.a != y.a) return x.a < y.a;
    if (x.b != y.b) return x.b < y.b;
    return x.c < y.c;
  }
  friend bool operator==(const Row3&, const Row3&) = default;
};

// An SPO row with its provenance id (ordered by s, p, o only).
struct Row4 {
  uint32_t a, b, c, prov;
  friend bool operator<(const Row4& x, const Row4& y) {
    if (x.a != y.a) return x.a < y.a;
    if (x.b != y.b) return x.b < y.b;
    return x.c < y.c;
  }
};

// Half-open range of rows whose first one (b unset) or two components equal the prefix.
template <typename Row>
std::pair<typename std::vector<Row>::const_iterator, typename std::vector<Row>::const_iterator> PrefixRange(
    const std::vector<Row>& rows, uint32_t a, std::optional<uint32_t> b) {
  auto lo = std::lower_bound(rows.begin(), rows.end(), a, [&](const Row& r, uint32_t) {
    return r.a < a || (b && r.a == a && r.b < *b);
  });
  auto hi = std::upper_bound(lo, rows.end(), a, [&](uint32_t, const Row& r) {
    return a < r.a || (b && r.a == a && *b < r.b);
  });
  return {lo, hi};
}

// One change to the index, already validated and committed: terms and provenances appended
// with the next dense ids, SPO-sorted additions (absent before) and removals (present before).
struct IndexChange {
  std::vector<Term> new_terms;
  std::vector<Provenance> new_provenances;
  std::vector<Row4> added;
  std::vector<Row3> removed;
  bool empty() const { return new_terms.empty() && new_provenances.empty() && added.empty() && removed.empty(); }
};

class StoreIndex {
 public:
  explicit StoreIndex(const Schema* schema = &Schema::Builtin()) : schema_(schema) {}

  const Schema& schema() const { return *schema_; }

  // ---- Dictionary ---------------------------------------------------------------------------
  std::optional<TermId> Find(const Term& t) const { return Find(t, HashTerm(t)); }
  std::optional<TermId> Find(const Term& t, uint64_t hash) const;  // hash = HashTerm(t)
  const std::vector<Term>& terms() const { return terms_; }
  uint64_t mask(TermId id) const { return masks_[id]; }
  const std::vector<uint64_t>& masks() const { return masks_; }

  const std::vector<Provenance>& provenances() const { return provenances_; }
  std::optional<uint32_t> FindProvenance(const Provenance& p) const;

  // ---- Triples ------------------------------------------------------------------------------
  const std::vector<Row4>& spo() const { return spo_; }
  const std::vector<Row3>& pos() const { return pos_; }  // (p, o, s)
  const std::vector<Row3>& osp() const { return osp_; }  // (o, s, p)
  const Row4* FindSpo(TermId s, TermId p, TermId o) const;
  size_t Count(std::optional<TermId> s, std::optional<TermId> p, std::optional<TermId> o) const;
  void Match(std::optional<TermId> s, std::optional<TermId> p, std::optional<TermId> o,
             const std::function<bool(const EncodedTriple&)>& visit) const;

  // ---- Class masks --------------------------------------------------------------------------
  // Per predicate id: the classes its domain / range imply (cached).
  struct PredicateMasks {
    uint64_t domain = 0, range = 0;
    bool is_type = false;
  };
  const PredicateMasks& MasksOf(TermId p) const;
  // The masks of a predicate term that may not be in the dictionary yet.
  PredicateMasks MasksOfTerm(const Term& p) const;
  uint64_t TypeMask(const Term& cls) const { return cls.is_iri() ? schema_->ClassMask(cls.text()) : 0; }

  // ---- Writing ------------------------------------------------------------------------------
  // Loading (a backend's Load into an empty index): terms and provenances in id order, rows
  // in any order, then FinishLoad (sorts, builds POS/OSP and the masks).
  void ReserveTerms(size_t n) { terms_.reserve(n); }
  void LoadTerm(Term t) { terms_.push_back(std::move(t)); }  // FinishLoad indexes it
  void AppendProvenance(Provenance p);
  std::vector<Row4>& mutable_spo() { return spo_; }
  void FinishLoad();

  // Applies a committed change (see IndexChange).
  void Merge(IndexChange change);

 private:
  void AppendTerm(Term t);
  void InsertSlot(TermId id);
  void Rehash(size_t want_terms);
  void RecomputeMask(TermId id);
  void AddMasks(TermId s, TermId p, TermId o);
  void RebuildDerived();

  const Schema* schema_;
  std::vector<Term> terms_;
  std::vector<uint64_t> masks_;  // per term: schema classes it belongs to
  std::vector<uint32_t> slots_;  // open addressing: term ids (kEmptySlot = free)
  std::vector<Row4> spo_;        // (s, p, o, provenance id)
  std::vector<Row3> pos_, osp_;  // (p, o, s), (o, s, p)
  std::vector<Provenance> provenances_;
  std::map<std::pair<uint8_t, std::string>, uint32_t> provenance_ids_;
  mutable std::unordered_map<TermId, PredicateMasks> predicate_masks_;
};

}  // namespace cage::kg::internal
