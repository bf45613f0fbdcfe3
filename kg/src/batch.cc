// Batch, Provenance and SourceLocation: the values a TripleStore write is made of.
#include "cage/kg/triple_store.h"

#include <functional>
#include <string>
#include <unordered_map>
#include <vector>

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

void Batch::Add(Term s, Term p, Term o, const Provenance& provenance, const SourceLocation& where) {
  const uint32_t prov = ProvenanceId(provenance), file = FileId(where.file);
  ops_.push_back({Op::Kind::kAdd, prov, file, where.line, std::move(s), std::move(p), std::move(o)});
}

void Batch::Remove(Term s, Term p, Term o, const SourceLocation& where) {
  const uint32_t file = FileId(where.file);
  ops_.push_back({Op::Kind::kRemove, 0, file, where.line, std::move(s), std::move(p), std::move(o)});
}

void Batch::Clear() { *this = Batch(); }

}  // namespace cage::kg
