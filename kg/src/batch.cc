// Batch, Provenance and SourceLocation: the values a TripleStore write is made of.
#include "cage/kg/triple_store.h"

#include <algorithm>
#include <functional>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "store_index_internal.h"

namespace cage::kg {

const char* OriginName(Origin origin) { return origin == Origin::kInferred ? "inferred" : "asserted"; }

std::string SourceLocation::ToString() const {
  if (file.empty()) return "<batch>";
  if (line <= 0) return file;
  return file + ":" + std::to_string(line);
}

namespace {

// The index of `value` in `values`, interned through `ids` under `key_of(value)`. Consecutive
// ops nearly always share the last op's value (`last`, nullptr for the first op): compared with
// it first, the key made and looked up only when it differs.
template <typename T, typename Same, typename KeyOf>
uint32_t Intern(const T& value, const uint32_t* last, std::vector<T>& values,
                std::unordered_map<std::string, uint32_t>& ids, Same same, KeyOf key_of) {
  if (last != nullptr && same(values[*last], value)) return *last;
  auto [it, added] = ids.emplace(key_of(value), static_cast<uint32_t>(values.size()));
  if (added) values.push_back(value);
  return it->second;
}

}  // namespace

uint32_t Batch::ProvenanceId(const Provenance& provenance) {
  return Intern(
      provenance, ops_.empty() ? nullptr : &ops_.back().provenance, provenances_, provenance_ids_,
      [](const Provenance& a, const Provenance& b) { return a.origin == b.origin && a.source == b.source; },
      [](const Provenance& p) {
        std::string key(1, static_cast<char>(p.origin));  // origin byte + source
        key += p.source;
        return key;
      });
}

uint32_t Batch::FileId(const std::string& file) {
  return Intern(file, ops_.empty() ? nullptr : &ops_.back().file, files_, file_ids_, std::equal_to<>(),
                [](const std::string& f) { return f; });
}

// The term table hashes with the dictionary's HashTerm and compares with its SameTerm, so
// that two terms are one batch term exactly when they would be one store term: interning can
// neither merge terms the store keeps apart nor split one it merges, and the hash kept with
// each term is the one StoreIndex::Find takes.
uint32_t Batch::ProbeTerm(const Term& t, uint64_t hash) const {
  if (term_slots_.empty()) return UINT32_MAX;
  const uint32_t tag = static_cast<uint32_t>(hash >> 32);
  const size_t mask = term_slots_.size() - 1;
  for (size_t i = hash & mask;; i = (i + 1) & mask) {
    const TermSlot& slot = term_slots_[i];
    if (slot.index == UINT32_MAX || (slot.tag == tag && internal::SameTerm(terms_[slot.index], t))) return slot.index;
  }
}

void Batch::PlaceTerm(uint32_t index) {
  const uint64_t hash = term_hashes_[index];
  const size_t mask = term_slots_.size() - 1;
  size_t i = hash & mask;
  while (term_slots_[i].index != UINT32_MAX) i = (i + 1) & mask;
  term_slots_[i] = {static_cast<uint32_t>(hash >> 32), index};
}

std::optional<uint32_t> Batch::Find(const Term& t) const {
  const uint32_t found = ProbeTerm(t, internal::HashTerm(t));
  return found != UINT32_MAX ? std::optional<uint32_t>(found) : std::nullopt;
}

uint32_t Batch::TermIndex(Term&& t, const uint32_t* last) {
  if (last != nullptr && internal::SameTerm(terms_[*last], t)) return *last;
  const uint64_t hash = internal::HashTerm(t);
  if (const uint32_t found = ProbeTerm(t, hash); found != UINT32_MAX) return found;
  const uint32_t index = static_cast<uint32_t>(terms_.size());
  terms_.push_back(std::move(t));
  term_hashes_.push_back(hash);
  if (terms_.size() * 2 > term_slots_.size()) {  // at most half full; rebuilt from the kept hashes
    term_slots_.assign(std::max<size_t>(16, term_slots_.size() * 2), TermSlot{});
    for (uint32_t k = 0; k < terms_.size(); ++k) PlaceTerm(k);
  } else {
    PlaceTerm(index);
  }
  return index;
}

void Batch::Push(Op op, Term&& s, Term&& p, Term&& o) {
  const Op* last = ops_.empty() ? nullptr : &ops_.back();
  op.s = TermIndex(std::move(s), last ? &last->s : nullptr);
  op.p = TermIndex(std::move(p), last ? &last->p : nullptr);
  op.o = TermIndex(std::move(o), last ? &last->o : nullptr);
  ops_.push_back(op);
}

void Batch::Add(Term s, Term p, Term o, const Provenance& provenance, const SourceLocation& where) {
  Push({Op::Kind::kAdd, ProvenanceId(provenance), FileId(where.file), where.line}, std::move(s), std::move(p),
       std::move(o));
}

void Batch::Remove(Term s, Term p, Term o, const SourceLocation& where) {
  Push({Op::Kind::kRemove, 0, FileId(where.file), where.line}, std::move(s), std::move(p), std::move(o));
}

void Batch::Clear() { *this = Batch(); }

}  // namespace cage::kg
