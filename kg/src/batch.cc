// Batch, Provenance and SourceLocation: the values a TripleStore write is made of.
#include "cage/kg/triple_store.h"

namespace cage::kg {

const char* OriginName(Origin origin) { return origin == Origin::kInferred ? "inferred" : "asserted"; }

std::string SourceLocation::ToString() const {
  if (file.empty()) return "<batch>";
  if (line <= 0) return file;
  return file + ":" + std::to_string(line);
}

// Consecutive ops nearly always share the last provenance and file: compared with it first,
// then looked up.
uint32_t Batch::ProvenanceId(const Provenance& provenance) {
  if (!ops_.empty()) {
    const Provenance& last = provenances_[ops_.back().provenance];
    if (last.origin == provenance.origin && last.source == provenance.source) return ops_.back().provenance;
  }
  std::string key(1, static_cast<char>(provenance.origin));
  key += provenance.source;
  auto [it, added] = provenance_ids_.emplace(std::move(key), static_cast<uint32_t>(provenances_.size()));
  if (added) provenances_.push_back(provenance);
  return it->second;
}

uint32_t Batch::FileId(const std::string& file) {
  if (!ops_.empty() && files_[ops_.back().file] == file) return ops_.back().file;
  auto [it, added] = file_ids_.emplace(file, static_cast<uint32_t>(files_.size()));
  if (added) files_.push_back(file);
  return it->second;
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
