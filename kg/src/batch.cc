// Batch, Provenance and SourceLocation: the values a TripleStore write is made of.
#include "cage/kg/triple_store.h"

namespace cage::kg {

const char* OriginName(Origin origin) { return origin == Origin::kInferred ? "inferred" : "asserted"; }

std::string SourceLocation::ToString() const {
  if (file.empty()) return "<batch>";
  if (line <= 0) return file;
  return file + ":" + std::to_string(line);
}

void Batch::Add(Term s, Term p, Term o, Provenance provenance, SourceLocation where) {
  ops_.push_back({Op::Kind::kAdd, std::move(s), std::move(p), std::move(o), std::move(provenance), std::move(where)});
}

void Batch::Remove(Term s, Term p, Term o, SourceLocation where) {
  ops_.push_back({Op::Kind::kRemove, std::move(s), std::move(p), std::move(o), {}, std::move(where)});
}

}  // namespace cage::kg
