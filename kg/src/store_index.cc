// Why the merge goes from the back: an import adds 10^5 rows to vectors of 10^6; merging in
// place needs no second copy of the index (the memory bound of docs/knowledge-graph.md).
#include "store_index_internal.h"

#include <bit>
#include <cstring>
#include <set>

#include "cage/kg/vocabulary.h"

namespace cage::kg::internal {
namespace {

constexpr uint32_t kEmptySlot = UINT32_MAX;

uint64_t Mix(uint64_t h) {
  h ^= h >> 33;
  h *= 0xff51afd7ed558ccdULL;
  h ^= h >> 33;
  return h;
}

// Merges sorted `add` into sorted `rows` in place, from the back (no second copy of `rows`).
template <typename Row>
void MergeInto(std::vector<Row>& rows, const std::vector<Row>& add) {
  if (add.empty()) return;
  size_t n = rows.size();
  rows.resize(n + add.size());
  size_t i = n, j = add.size(), k = rows.size();
  while (j > 0) {
    if (i > 0 && add[j - 1] < rows[i - 1]) rows[--k] = rows[--i];
    else rows[--k] = add[--j];
  }
}

// POS and OSP of SPO-sorted `spo` (ids < n_terms) by two stable counting sorts, O(rows + terms):
// ordering SPO stably by o gives (o, s, p) = OSP, and that stably by p gives (p, o, s) = POS.
// std::sort of 4.3 M rows was a seventh of loading SG14000-R x100, and n log n (why an import or
// a load grew faster than the graph).
template <typename Row>
void DerivedOrders(const std::vector<Row>& spo, size_t n_terms, std::vector<Row3>* pos, std::vector<Row3>* osp) {
  std::vector<uint32_t> start(n_terms + 1, 0);
  for (const Row& r : spo) ++start[r.c + 1];
  for (size_t i = 1; i <= n_terms; ++i) start[i] += start[i - 1];
  osp->resize(spo.size());
  for (const Row& r : spo) (*osp)[start[r.c]++] = {r.c, r.a, r.b};
  std::fill(start.begin(), start.end(), 0);
  for (const Row3& r : *osp) ++start[r.c + 1];
  for (size_t i = 1; i <= n_terms; ++i) start[i] += start[i - 1];
  pos->resize(spo.size());
  for (const Row3& r : *osp) (*pos)[start[r.c]++] = {r.c, r.a, r.b};
}

// Whether a change of `rows` rows is big enough for DerivedOrders (its cost is O(terms)).
bool CountingPays(size_t rows, size_t n_terms) { return rows >= 4096 && rows * 4 >= n_terms; }

template <typename Row, typename Key>
void EraseSorted(std::vector<Row>& rows, std::vector<Key> remove) {
  if (remove.empty()) return;
  std::sort(remove.begin(), remove.end());
  size_t r = 0;
  auto out = rows.begin();
  for (auto it = rows.begin(); it != rows.end(); ++it) {
    Key k{it->a, it->b, it->c};
    while (r < remove.size() && remove[r] < k) ++r;
    if (r < remove.size() && remove[r] == k) continue;
    *out++ = *it;
  }
  rows.erase(out, rows.end());
}

}  // namespace

uint64_t HashTerm(const Term& t) {
  uint64_t h = static_cast<uint64_t>(t.kind()) * 0x9e3779b97f4a7c15ULL;
  switch (t.kind()) {
    case TermKind::kIri:
    case TermKind::kString: return h ^ std::hash<std::string_view>()(t.text());
    case TermKind::kInteger: return Mix(h ^ static_cast<uint64_t>(t.integer()));
    case TermKind::kDouble: return Mix(h ^ std::bit_cast<uint64_t>(t.real()));
    case TermKind::kFloatVector: {
      std::string_view bytes(reinterpret_cast<const char*>(t.vector().data()), t.vector().size() * sizeof(float));
      return h ^ std::hash<std::string_view>()(bytes);
    }
  }
  return h;
}

bool SameTerm(const Term& a, const Term& b) {
  if (a.kind() != b.kind()) return false;
  switch (a.kind()) {
    case TermKind::kIri:
    case TermKind::kString: return a.text() == b.text();
    case TermKind::kInteger: return a.integer() == b.integer();
    case TermKind::kDouble: return std::bit_cast<uint64_t>(a.real()) == std::bit_cast<uint64_t>(b.real());
    case TermKind::kFloatVector:
      return a.vector().size() == b.vector().size() &&
             (a.vector().empty() ||  // data() may be null for an empty vector: no memcmp then
              std::memcmp(a.vector().data(), b.vector().data(), a.vector().size() * sizeof(float)) == 0);
  }
  return false;
}

// ---- Dictionary -----------------------------------------------------------------------------

std::optional<TermId> StoreIndex::Find(const Term& t, uint64_t hash) const {
  if (slots_.empty()) return std::nullopt;
  size_t mask = slots_.size() - 1;
  for (size_t i = hash & mask;; i = (i + 1) & mask) {
    uint32_t id = slots_[i];
    if (id == kEmptySlot) return std::nullopt;
    if (SameTerm(terms_[id], t)) return id;
  }
}

void StoreIndex::InsertSlot(TermId id) {
  size_t mask = slots_.size() - 1;
  size_t i = HashTerm(terms_[id]) & mask;
  while (slots_[i] != kEmptySlot) i = (i + 1) & mask;
  slots_[i] = id;
}

void StoreIndex::Rehash(size_t want_terms) {
  size_t cap = 16;
  while (cap < want_terms * 2) cap <<= 1;
  if (cap <= slots_.size()) return;
  slots_.assign(cap, kEmptySlot);
  for (TermId id = 0; id < terms_.size(); ++id) InsertSlot(id);
}

void StoreIndex::AppendTerm(Term t) {
  TermId id = static_cast<TermId>(terms_.size());
  terms_.push_back(std::move(t));
  masks_.push_back(0);
  if (slots_.size() < terms_.size() * 2) Rehash(terms_.size() * 2);
  else InsertSlot(id);
}

std::optional<uint32_t> StoreIndex::FindProvenance(const Provenance& p) const {
  auto it = provenance_ids_.find({static_cast<uint8_t>(p.origin), p.source});
  if (it == provenance_ids_.end()) return std::nullopt;
  return it->second;
}

void StoreIndex::AppendProvenance(Provenance p) {
  provenance_ids_[{static_cast<uint8_t>(p.origin), p.source}] = static_cast<uint32_t>(provenances_.size());
  provenances_.push_back(std::move(p));
}

// ---- Indexes --------------------------------------------------------------------------------

const Row4* StoreIndex::FindSpo(TermId s, TermId p, TermId o) const {
  Row4 key{s, p, o, 0};
  auto it = std::lower_bound(spo_.begin(), spo_.end(), key);
  if (it == spo_.end() || it->a != s || it->b != p || it->c != o) return nullptr;
  return &*it;
}

size_t StoreIndex::Count(std::optional<TermId> s, std::optional<TermId> p, std::optional<TermId> o) const {
  if (s && p && o) return FindSpo(*s, *p, *o) ? 1 : 0;
  if (s && o) { auto [lo, hi] = PrefixRange(osp_, *o, *s); return hi - lo; }
  if (s) { auto [lo, hi] = PrefixRange(spo_, *s, p); return hi - lo; }
  if (p) { auto [lo, hi] = PrefixRange(pos_, *p, o); return hi - lo; }
  if (o) { auto [lo, hi] = PrefixRange(osp_, *o, std::nullopt); return hi - lo; }
  return spo_.size();
}

void StoreIndex::Match(std::optional<TermId> s, std::optional<TermId> p, std::optional<TermId> o,
                       const std::function<bool(const EncodedTriple&)>& visit) const {
  if (s && p && o) {
    if (FindSpo(*s, *p, *o)) visit({*s, *p, *o});
    return;
  }
  if (s && o) {  // (s ? o) via OSP prefix (o, s)
    for (auto [lo, hi] = PrefixRange(osp_, *o, *s); lo != hi; ++lo)
      if (!visit({lo->b, lo->c, lo->a})) return;
    return;
  }
  if (s) {
    for (auto [lo, hi] = PrefixRange(spo_, *s, p); lo != hi; ++lo)
      if (!visit({lo->a, lo->b, lo->c})) return;
    return;
  }
  if (p) {
    for (auto [lo, hi] = PrefixRange(pos_, *p, o); lo != hi; ++lo)
      if (!visit({lo->c, lo->a, lo->b})) return;
    return;
  }
  if (o) {
    for (auto [lo, hi] = PrefixRange(osp_, *o, std::nullopt); lo != hi; ++lo)
      if (!visit({lo->b, lo->c, lo->a})) return;
    return;
  }
  for (const Row4& r : spo_)
    if (!visit({r.a, r.b, r.c})) return;
}

// ---- Class masks ----------------------------------------------------------------------------

StoreIndex::PredicateMasks StoreIndex::MasksOfTerm(const Term& t) const {
  PredicateMasks m;
  if (t.is_iri()) {
    if (t.text() == vocab::kRdfType) m.is_type = true;
    else if (const auto* rule = schema_->predicate(t.text())) {
      if (rule->domain) m.domain = schema_->ClassMask(*rule->domain);
      if (rule->range_kind == Schema::PredicateRule::Range::kClass) m.range = schema_->ClassMask(rule->range);
    }
  }
  return m;
}

const StoreIndex::PredicateMasks& StoreIndex::MasksOf(TermId p) const {
  auto it = predicate_masks_.find(p);
  if (it != predicate_masks_.end()) return it->second;
  return predicate_masks_.emplace(p, MasksOfTerm(terms_[p])).first->second;
}

void StoreIndex::AddMasks(TermId s, TermId p, TermId o) {
  const PredicateMasks& m = MasksOf(p);
  masks_[s] |= m.domain;
  masks_[o] |= m.range;
  if (m.is_type) masks_[s] |= TypeMask(terms_[o]);
}

void StoreIndex::RecomputeMask(TermId id) {
  uint64_t mask = 0;
  auto [lo, hi] = PrefixRange(spo_, id, std::nullopt);
  for (auto it = lo; it != hi; ++it) {
    const PredicateMasks& m = MasksOf(it->b);
    mask |= m.domain;
    if (m.is_type) mask |= TypeMask(terms_[it->c]);
  }
  auto [lo2, hi2] = PrefixRange(osp_, id, std::nullopt);
  for (auto it = lo2; it != hi2; ++it) mask |= MasksOf(it->c).range;
  masks_[id] = mask;
}

void StoreIndex::RebuildDerived() {
  pos_.clear();
  osp_.clear();
  pos_.shrink_to_fit();
  osp_.shrink_to_fit();
  DerivedOrders(spo_, terms_.size(), &pos_, &osp_);
  std::fill(masks_.begin(), masks_.end(), 0);
  // POS is grouped by predicate: one mask lookup per predicate run.
  for (size_t i = 0; i < pos_.size();) {
    const PredicateMasks m = MasksOf(pos_[i].a);
    size_t j = i;
    for (; j < pos_.size() && pos_[j].a == pos_[i].a; ++j) {
      masks_[pos_[j].c] |= m.domain;
      masks_[pos_[j].b] |= m.range;
      if (m.is_type) masks_[pos_[j].c] |= TypeMask(terms_[pos_[j].b]);
    }
    i = j;
  }
}

void StoreIndex::FinishLoad() {
  masks_.assign(terms_.size(), 0);
  Rehash(terms_.size() + 1);
  if (!std::is_sorted(spo_.begin(), spo_.end())) std::sort(spo_.begin(), spo_.end());
  RebuildDerived();
}

// ---- Merge ----------------------------------------------------------------------------------

void StoreIndex::Merge(IndexChange change) {
  // The dictionary's table sized once for the new terms, as AppendTerm would size it for the
  // last: grown while they were appended, it was rebuilt (every term hashed again, scattered
  // writes) log2(new / old) times in one import.
  if (const size_t n = terms_.size() + change.new_terms.size(); slots_.size() < n * 2) Rehash(n * 2);
  for (Term& t : change.new_terms) AppendTerm(std::move(t));
  for (Provenance& p : change.new_provenances) AppendProvenance(std::move(p));
  if (!change.removed.empty()) {
    std::vector<Row3> rpos, rosp;
    for (const Row3& r : change.removed) {
      rpos.push_back({r.b, r.c, r.a});
      rosp.push_back({r.c, r.a, r.b});
    }
    EraseSorted(spo_, change.removed);
    EraseSorted(pos_, rpos);
    EraseSorted(osp_, rosp);
    std::set<TermId> affected;
    for (const Row3& r : change.removed) { affected.insert(r.a); affected.insert(r.c); }
    for (TermId id : affected) RecomputeMask(id);
  }
  if (!change.added.empty()) {
    std::vector<Row4>& added = change.added;
    std::vector<Row3> apos, aosp;
    for (const Row4& r : added) AddMasks(r.a, r.b, r.c);
    // In SPO order (a prepared batch's additions already are).
    if (!std::is_sorted(added.begin(), added.end())) std::sort(added.begin(), added.end());
    if (CountingPays(added.size(), terms_.size())) {
      DerivedOrders(added, terms_.size(), &apos, &aosp);
    } else {
      apos.reserve(added.size());
      aosp.reserve(added.size());
      for (const Row4& r : added) {
        apos.push_back({r.b, r.c, r.a});
        aosp.push_back({r.c, r.a, r.b});
      }
      std::sort(apos.begin(), apos.end());
      std::sort(aosp.begin(), aosp.end());
    }
    MergeInto(spo_, added);
    MergeInto(pos_, apos);
    MergeInto(osp_, aosp);
  }
}

}  // namespace cage::kg::internal
