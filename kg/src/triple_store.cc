// TripleStore: the façade over the in-memory index (store_index_internal.h), batch
// validation (batch_validation_internal.h) and a backend (store_backend_internal.h).
//
// Apply = prepare (resolve + net effect + validate, in memory), then the backend's ONE
// transaction, then (only after it committed) the in-memory merge. Dictionary ids are dense
// and append-only, so a rolled back batch leaves nothing behind.
#include "cage/kg/triple_store.h"

#include <bit>

#include "batch_validation_internal.h"
#include "cage/kg/schema.h"
#include "store_backend_internal.h"
#include "store_index_internal.h"

namespace cage::kg {

using internal::Row4;

class TripleStore::Impl {
 public:
  StoreOptions options;
  internal::StoreIndex index;
  std::unique_ptr<internal::StoreBackend> backend;  // null: in memory only
};

TripleStore::TripleStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
TripleStore::~TripleStore() = default;

StatusOr<std::unique_ptr<TripleStore>> TripleStore::Open(const StoreOptions& options) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  if (!options.path.empty()) {
    CAGE_ASSIGN_OR_RETURN(impl->backend, internal::OpenSqliteBackend(options, impl->index));
  } else if (options.read_only) {
    return InvalidArgumentError("a read-only store needs a path");
  }
  return std::unique_ptr<TripleStore>(new TripleStore(std::move(impl)));
}

std::unique_ptr<TripleStore> TripleStore::InMemory(bool validate) {
  StoreOptions options;
  options.validate = validate;
  return std::move(Open(options)).value();
}

Status TripleStore::Apply(const Batch& batch, ApplySummary* summary) {
  Impl& m = *impl_;
  if (m.options.read_only) return FailedPreconditionError("store " + m.options.path + " is open read-only");
  CAGE_ASSIGN_OR_RETURN(internal::PreparedBatch prepared, internal::PrepareBatch(m.index, batch, m.options.validate));
  if (m.backend && !prepared.empty()) CAGE_RETURN_IF_ERROR(m.backend->Commit(m.index, prepared));
  if (summary) *summary = prepared.summary;
  m.index.Merge(std::move(prepared.change));
  return Status::Ok();
}

// ---- Reads ----------------------------------------------------------------------------------

std::optional<TermId> TripleStore::Lookup(const Term& term) const { return impl_->index.Find(term); }
const Term& TripleStore::term(TermId id) const { return impl_->index.terms().at(id); }
size_t TripleStore::term_count() const { return impl_->index.terms().size(); }
size_t TripleStore::size() const { return impl_->index.spo().size(); }

bool TripleStore::Contains(const Term& s, const Term& p, const Term& o) const {
  auto si = Lookup(s), pi = Lookup(p), oi = Lookup(o);
  return si && pi && oi && impl_->index.FindSpo(*si, *pi, *oi);
}

size_t TripleStore::Count(std::optional<TermId> s, std::optional<TermId> p, std::optional<TermId> o) const {
  return impl_->index.Count(s, p, o);
}

void TripleStore::Match(std::optional<TermId> s, std::optional<TermId> p, std::optional<TermId> o,
                        const std::function<bool(const EncodedTriple&)>& visit) const {
  impl_->index.Match(s, p, o, visit);
}

std::vector<EncodedTriple> TripleStore::Match(std::optional<TermId> s, std::optional<TermId> p,
                                              std::optional<TermId> o) const {
  std::vector<EncodedTriple> out;
  out.reserve(Count(s, p, o));
  Match(s, p, o, [&](const EncodedTriple& t) { out.push_back(t); return true; });
  return out;
}

std::vector<Term> TripleStore::Objects(const Term& s, const Term& p) const {
  std::vector<Term> out;
  auto si = Lookup(s), pi = Lookup(p);
  if (!si || !pi) return out;
  Match(si, pi, std::nullopt, [&](const EncodedTriple& t) { out.push_back(term(t.o)); return true; });
  return out;
}

std::vector<Term> TripleStore::Subjects(const Term& p, const Term& o) const {
  std::vector<Term> out;
  auto pi = Lookup(p), oi = Lookup(o);
  if (!pi || !oi) return out;
  Match(std::nullopt, pi, oi, [&](const EncodedTriple& t) { out.push_back(term(t.s)); return true; });
  return out;
}

std::optional<Term> TripleStore::Object(const Term& s, const Term& p) const {
  std::optional<Term> out;
  auto si = Lookup(s), pi = Lookup(p);
  if (!si || !pi) return out;
  Match(si, pi, std::nullopt, [&](const EncodedTriple& t) { out = term(t.o); return false; });
  return out;
}

std::vector<Statement> TripleStore::StatementsAbout(const Term& s) const {
  std::vector<Statement> out;
  auto si = Lookup(s);
  if (!si) return out;
  Match(si, std::nullopt, std::nullopt, [&](const EncodedTriple& t) { out.push_back(Decode(t)); return true; });
  return out;
}

std::vector<Statement> TripleStore::StatementsMentioning(const Term& o) const {
  std::vector<Statement> out;
  auto oi = Lookup(o);
  if (!oi) return out;
  Match(std::nullopt, std::nullopt, oi, [&](const EncodedTriple& t) { out.push_back(Decode(t)); return true; });
  return out;
}

std::vector<std::string> TripleStore::ClassesOf(const Term& node) const {
  auto id = Lookup(node);
  if (!id) return {};
  return impl_->index.schema().ClassesIn(impl_->index.mask(*id));
}

std::vector<std::pair<std::string, size_t>> TripleStore::ClassCounts() const {
  const auto& classes = impl_->index.schema().classes();
  std::vector<size_t> counts(classes.size(), 0);
  for (uint64_t mask : impl_->index.masks())
    for (; mask; mask &= mask - 1) ++counts[static_cast<size_t>(std::countr_zero(mask))];
  std::vector<std::pair<std::string, size_t>> out;
  for (const auto& c : classes) out.push_back({c.iri, counts[static_cast<size_t>(c.bit)]});
  return out;
}

std::vector<std::pair<Term, size_t>> TripleStore::PredicateCounts() const {
  std::vector<std::pair<Term, size_t>> out;
  const auto& pos = impl_->index.pos();
  for (size_t i = 0; i < pos.size();) {
    size_t j = i;
    while (j < pos.size() && pos[j].a == pos[i].a) ++j;
    out.push_back({impl_->index.terms()[pos[i].a], j - i});
    i = j;
  }
  std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
  return out;
}

Provenance TripleStore::provenance(const EncodedTriple& t) const {
  const Row4* r = impl_->index.FindSpo(t.s, t.p, t.o);
  if (!r) return {};
  return impl_->index.provenances()[r->prov];
}

Statement TripleStore::Decode(const EncodedTriple& t) const {
  return {term(t.s), term(t.p), term(t.o), provenance(t)};
}

const Schema* TripleStore::schema() const { return impl_->options.validate ? &impl_->index.schema() : nullptr; }
const std::string& TripleStore::path() const { return impl_->options.path; }
bool TripleStore::read_only() const { return impl_->options.read_only; }

}  // namespace cage::kg
