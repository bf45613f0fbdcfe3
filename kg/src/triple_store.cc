// In-memory part of the TripleStore: dictionary plus three ordered indexes (SPO, POS, OSP).
//
// This first implementation keeps the indexes in std::set; persistence (SQLite) and schema
// validation plug in at Apply(). See docs/knowledge-graph.md.
#include "cage/kg/triple_store.h"

#include <algorithm>
#include <map>
#include <set>
#include <unordered_map>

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

class TripleStore::Impl {
 public:
  using Key = std::array<TermId, 3>;

  std::vector<Term> terms;
  std::unordered_map<std::string, TermId> ids;
  std::map<Key, uint32_t> spo;  // value: provenance index
  std::set<Key> pos, osp;
  std::vector<Provenance> provenances;
  std::map<std::pair<uint8_t, std::string>, uint32_t> provenance_ids;
  StoreOptions options;

  TermId Intern(const Term& t) {
    auto key = t.Key();
    auto it = ids.find(key);
    if (it != ids.end()) return it->second;
    TermId id = static_cast<TermId>(terms.size());
    terms.push_back(t);
    ids.emplace(std::move(key), id);
    return id;
  }

  uint32_t InternProvenance(const Provenance& p) {
    auto key = std::make_pair(static_cast<uint8_t>(p.origin), p.source);
    auto it = provenance_ids.find(key);
    if (it != provenance_ids.end()) return it->second;
    uint32_t id = static_cast<uint32_t>(provenances.size());
    provenances.push_back(p);
    provenance_ids.emplace(std::move(key), id);
    return id;
  }

  std::optional<TermId> Find(const Term& t) const {
    auto it = ids.find(t.Key());
    if (it == ids.end()) return std::nullopt;
    return it->second;
  }
};

TripleStore::TripleStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
TripleStore::~TripleStore() = default;

StatusOr<std::unique_ptr<TripleStore>> TripleStore::Open(const StoreOptions& options) {
  if (!options.path.empty()) return FailedPreconditionError("SQLite persistence is not built yet");
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  return std::unique_ptr<TripleStore>(new TripleStore(std::move(impl)));
}

std::unique_ptr<TripleStore> TripleStore::InMemory(bool validate) {
  StoreOptions options;
  options.validate = validate;
  return std::move(Open(options)).value();
}

Status TripleStore::Apply(const Batch& batch, ApplySummary* summary) {
  ApplySummary local;
  for (const auto& op : batch.ops()) {
    if (op.kind == Batch::Op::Kind::kAdd) {
      Impl::Key k{impl_->Intern(op.s), impl_->Intern(op.p), impl_->Intern(op.o)};
      auto [it, inserted] = impl_->spo.emplace(k, 0);
      if (!inserted) { ++local.unchanged; continue; }
      it->second = impl_->InternProvenance(op.provenance);
      impl_->pos.insert({k[1], k[2], k[0]});
      impl_->osp.insert({k[2], k[0], k[1]});
      ++local.added;
    } else {
      auto s = impl_->Find(op.s), p = impl_->Find(op.p), o = impl_->Find(op.o);
      if (!s || !p || !o) continue;
      if (impl_->spo.erase({*s, *p, *o})) {
        impl_->pos.erase({*p, *o, *s});
        impl_->osp.erase({*o, *s, *p});
        ++local.removed;
      }
    }
  }
  if (summary) *summary = local;
  return Status::Ok();
}

std::optional<TermId> TripleStore::Lookup(const Term& term) const { return impl_->Find(term); }
const Term& TripleStore::term(TermId id) const { return impl_->terms.at(id); }
size_t TripleStore::term_count() const { return impl_->terms.size(); }
size_t TripleStore::size() const { return impl_->spo.size(); }

bool TripleStore::Contains(const Term& s, const Term& p, const Term& o) const {
  auto si = Lookup(s), pi = Lookup(p), oi = Lookup(o);
  return si && pi && oi && impl_->spo.count({*si, *pi, *oi});
}

namespace {
// Visits keys of `index` with prefix (a) or (a, b).
template <typename Index, typename F>
bool ScanPrefix(const Index& index, TermId a, std::optional<TermId> b, F&& f) {
  std::array<TermId, 3> lo{a, b ? *b : 0, 0};
  for (auto it = index.lower_bound(lo); it != index.end(); ++it) {
    const auto& k = [&]() -> const std::array<TermId, 3>& {
      if constexpr (requires { it->first; }) return it->first; else return *it;
    }();
    if (k[0] != a || (b && k[1] != *b)) break;
    if (!f(k)) return false;
  }
  return true;
}
}  // namespace

void TripleStore::Match(std::optional<TermId> s, std::optional<TermId> p, std::optional<TermId> o,
                        const std::function<bool(const EncodedTriple&)>& visit) const {
  const Impl& m = *impl_;
  if (s && p && o) {
    if (m.spo.count({*s, *p, *o})) visit({*s, *p, *o});
    return;
  }
  if (s) {
    if (o && !p) {  // (s ? o) via OSP prefix (o, s)
      ScanPrefix(m.osp, *o, s, [&](const auto& k) { return visit({k[1], k[2], k[0]}); });
      return;
    }
    ScanPrefix(m.spo, *s, p, [&](const auto& k) { return visit({k[0], k[1], k[2]}); });
    return;
  }
  if (p) {
    ScanPrefix(m.pos, *p, o, [&](const auto& k) { return visit({k[2], k[0], k[1]}); });
    return;
  }
  if (o) {
    ScanPrefix(m.osp, *o, std::nullopt, [&](const auto& k) { return visit({k[1], k[2], k[0]}); });
    return;
  }
  for (const auto& [k, prov] : m.spo)
    if (!visit({k[0], k[1], k[2]})) return;
}

std::vector<EncodedTriple> TripleStore::Match(std::optional<TermId> s, std::optional<TermId> p,
                                              std::optional<TermId> o) const {
  std::vector<EncodedTriple> out;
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

Provenance TripleStore::provenance(const EncodedTriple& t) const {
  auto it = impl_->spo.find({t.s, t.p, t.o});
  if (it == impl_->spo.end()) return {};
  return impl_->provenances[it->second];
}

Statement TripleStore::Decode(const EncodedTriple& t) const {
  return {term(t.s), term(t.p), term(t.o), provenance(t)};
}

const Schema* TripleStore::schema() const { return nullptr; }
const std::string& TripleStore::path() const { return impl_->options.path; }

}  // namespace cage::kg
