// TripleStore: the façade over the in-memory index (store_index_internal.h), batch
// validation (batch_validation_internal.h) and a backend (store_backend_internal.h).
//
// Apply = prepare (resolve + net effect + validate, in memory), then under the backend's
// writer lock: merge what others committed meanwhile (and prepare again if they did), the
// backend's ONE transaction, then (only after it committed) the in-memory merge. Dictionary
// ids are dense and append-only, so a rolled back batch leaves nothing behind.
//
// Why two locks: `write_mutex` serialises everything that uses the backend (it is used by one
// thread at a time) and is held across the database's transaction; `read_mutex` is taken
// exclusively only for the in-memory merge, so readers (LockForReading) wait for a merge,
// never for the database. Preparing a batch reads the index without `read_mutex`: only the
// thread holding `write_mutex` changes the index.
#include "cage/kg/triple_store.h"

#include <bit>
#include <filesystem>
#include <fstream>
#include <mutex>

#include "batch_validation_internal.h"
#include "change_journal_internal.h"
#include "cage/kg/input.h"
#include "cage/kg/schema.h"
#include "store_backend_internal.h"
#include "store_index_internal.h"

namespace cage::kg {

using internal::Row4;

class TripleStore::Impl {
 public:
  StoreOptions options;
  internal::StoreIndex index;
  std::unique_ptr<internal::StoreBackend> backend;  // memory_backend for in-memory stores
  mutable std::mutex write_mutex;
  mutable std::shared_mutex read_mutex;
  internal::ChangeJournal journal;  // changed with the index, under read_mutex

  // Every merge into the index goes through here, so the journal holds it. @pre read_mutex
  // held exclusively.
  void MergeIndex(internal::IndexChange change) {
    journal.Record(change);
    index.Merge(std::move(change));
  }

  // Merges what ReadChanges returned (loading the store again when it says so).
  Status MergeTheirs(internal::StoreChanges theirs, RefreshSummary* summary) {
    summary->commits = theirs.commits;
    summary->models_changed = theirs.models_changed;
    if (theirs.reload) {
      internal::StoreIndex fresh(&index.schema());
      CAGE_RETURN_IF_ERROR(backend->Load(fresh));
      std::unique_lock lock(read_mutex);
      index = std::move(fresh);
      journal.Forget();
      summary->reloaded = true;
      return Status::Ok();
    }
    summary->added = theirs.change.added.size();
    summary->removed = theirs.change.removed.size();
    if (theirs.change.empty()) return Status::Ok();
    std::unique_lock lock(read_mutex);
    MergeIndex(std::move(theirs.change));
    return Status::Ok();
  }
};

TripleStore::TripleStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
TripleStore::~TripleStore() = default;

StatusOr<std::unique_ptr<TripleStore>> TripleStore::Open(const StoreOptions& options) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  if (options.path.empty()) {
    if (options.read_only) return InvalidArgumentError("a read-only store needs a path");
    impl->backend = internal::MakeMemoryBackend();
  } else if (IsPostgresUri(options.path)) {
    CAGE_ASSIGN_OR_RETURN(impl->backend, internal::OpenPostgresBackend(options));
  } else {
    CAGE_ASSIGN_OR_RETURN(impl->backend, internal::OpenSqliteBackend(options));
  }
  CAGE_RETURN_IF_ERROR(impl->backend->Load(impl->index));
  return std::unique_ptr<TripleStore>(new TripleStore(std::move(impl)));
}

Status DropStore(std::string_view location) {
  if (location.empty()) return InvalidArgumentError("DropStore: no location");
  if (IsPostgresUri(location)) return internal::DropPostgresStore(location);
  const std::string path(location);
  if (std::filesystem::exists(path)) {  // never a file that is not a SQLite database
    char head[16] = {};
    std::ifstream(path, std::ios::binary).read(head, sizeof head);
    if (std::string_view(head, sizeof head) != std::string_view("SQLite format 3\0", 16))
      return FailedPreconditionError(path + " is not a SQLite database; nothing removed");
  }
  for (const char* suffix : {"", "-wal", "-shm"}) {
    std::error_code ec;
    std::filesystem::remove(std::string(location) + suffix, ec);
    if (ec) return IoError("cannot remove " + std::string(location) + suffix + ": " + ec.message());
  }
  return Status::Ok();
}

std::unique_ptr<TripleStore> TripleStore::InMemory(bool validate) {
  StoreOptions options;
  options.validate = validate;
  return std::move(Open(options)).value();
}

Status TripleStore::Apply(const Batch& batch, ApplySummary* summary) {
  Impl& m = *impl_;
  if (m.options.read_only) return FailedPreconditionError("store " + location() + " is open read-only");
  std::lock_guard writer(m.write_mutex);
  // Prepared before the lock is taken (validating an import takes a while); again below if
  // others committed meanwhile.
  CAGE_ASSIGN_OR_RETURN(internal::PreparedBatch prepared, internal::PrepareBatch(m.index, batch, m.options.validate));
  CAGE_RETURN_IF_ERROR(m.backend->BeginWrite());
  Status s = [&]() -> Status {
    CAGE_ASSIGN_OR_RETURN(internal::StoreChanges theirs, m.backend->ReadChanges(m.index));
    if (theirs.reload || theirs.commits > 0) {
      RefreshSummary merged;
      CAGE_RETURN_IF_ERROR(m.MergeTheirs(std::move(theirs), &merged));
      CAGE_ASSIGN_OR_RETURN(prepared, internal::PrepareBatch(m.index, batch, m.options.validate));
    }
    return Status::Ok();
  }();
  if (!s.ok() || prepared.empty()) {
    m.backend->AbortWrite();
    if (s.ok() && summary) *summary = prepared.summary;
    return s;
  }
  CAGE_RETURN_IF_ERROR(m.backend->Commit(m.index, prepared));
  if (summary) *summary = prepared.summary;
  std::unique_lock lock(m.read_mutex);
  m.MergeIndex(std::move(prepared.change));
  return Status::Ok();
}

Status TripleStore::CopyFrom(const TripleStore& source, CopySummary* summary) {
  Impl& m = *impl_;
  if (m.options.read_only) return FailedPreconditionError("store " + location() + " is open read-only");
  if (&source == this) return InvalidArgumentError("a store cannot be copied into itself");
  CopySummary local;
  {
    auto reading = source.LockForReading();
    const internal::StoreIndex& from = source.impl_->index;
    if (m.options.validate) {  // the same content as one batch on an empty graph
      Batch all;
      for (const Row4& r : from.spo())
        all.Add(from.terms()[r.a], from.terms()[r.b], from.terms()[r.c], from.provenances()[r.prov]);
      internal::StoreIndex empty(&m.index.schema());
      CAGE_RETURN_IF_ERROR(internal::PrepareBatch(empty, all, true).status());
    }
    std::lock_guard writer(m.write_mutex);
    CAGE_RETURN_IF_ERROR(m.backend->BeginWrite());
    internal::PreparedBatch copy;
    Status s = [&]() -> Status {
      CAGE_ASSIGN_OR_RETURN(internal::StoreChanges theirs, m.backend->ReadChanges(m.index));
      RefreshSummary merged;
      CAGE_RETURN_IF_ERROR(m.MergeTheirs(std::move(theirs), &merged));
      if (m.index.terms().size() > 0)
        return FailedPreconditionError("cannot copy into " + location() + ": it is not empty (" + std::to_string(m.index.spo().size()) +
                                       " triples, " + std::to_string(m.index.terms().size()) + " terms)");
      copy.change.new_terms = from.terms();
      copy.change.new_provenances = from.provenances();
      copy.change.added = from.spo();
      copy.summary.added = from.spo().size();
      return Status::Ok();
    }();
    if (!s.ok()) {
      m.backend->AbortWrite();
      return s;
    }
    local = {.terms = copy.change.new_terms.size(), .provenances = copy.change.new_provenances.size(), .triples = copy.change.added.size()};
    CAGE_RETURN_IF_ERROR(m.backend->Commit(m.index, copy));
    std::unique_lock lock(m.read_mutex);
    m.MergeIndex(std::move(copy.change));
  }
  // Model versions, oldest first, then the active one activated.
  CAGE_ASSIGN_OR_RETURN(std::vector<StoredModel> models, source.ListModels());
  for (const StoredModel& v : models) {
    CAGE_ASSIGN_OR_RETURN(std::string content, source.ReadModel(v.id));
    CAGE_RETURN_IF_ERROR(
        PutModel(content, {.created_unix_ms = v.created_unix_ms, .description = v.description, .activate = false, .by = {}}).status());
    ++local.models;
  }
  for (const StoredModel& v : models)
    if (v.active) CAGE_RETURN_IF_ERROR(ActivateModel(v.id, v.activated_by.empty() ? "cage graph copy" : v.activated_by));
  if (summary) *summary = local;
  return Status::Ok();
}

StatusOr<RefreshSummary> TripleStore::Refresh() {
  Impl& m = *impl_;
  std::lock_guard writer(m.write_mutex);
  CAGE_ASSIGN_OR_RETURN(internal::StoreChanges theirs, m.backend->ReadChanges(m.index));
  RefreshSummary summary;
  CAGE_RETURN_IF_ERROR(m.MergeTheirs(std::move(theirs), &summary));
  return summary;
}

StatusOr<bool> TripleStore::WaitForChange(std::chrono::milliseconds timeout) {
  return impl_->backend->WaitForChange(timeout);
}

std::shared_lock<std::shared_mutex> TripleStore::LockForReading() const {
  return std::shared_lock<std::shared_mutex>(impl_->read_mutex);
}

uint64_t TripleStore::commit_number() const { return impl_->backend->seq(); }

uint64_t TripleStore::graph_version() const { return impl_->journal.version(); }

std::optional<GraphChanges> TripleStore::ChangesSince(uint64_t version) const { return impl_->journal.Since(version); }

// ---- Model versions -------------------------------------------------------------------------

StatusOr<StoredModel> TripleStore::PutModel(std::string_view content, const StoredModelInfo& info) {
  Impl& m = *impl_;
  if (m.options.read_only) return FailedPreconditionError("store " + location() + " is open read-only");
  if (content.size() > MaxInputBytes(InputKind::kModel))
    return OutOfRangeError("a model of " + std::to_string(content.size()) + " bytes is larger than a store keeps (" +
                           std::to_string(MaxInputBytes(InputKind::kModel)) + ", the bound on model files)");
  std::lock_guard writer(m.write_mutex);
  return m.backend->PutModel(content, info);
}

StatusOr<std::string> TripleStore::ReadModel(std::string_view id) const {
  std::lock_guard writer(impl_->write_mutex);
  return impl_->backend->ReadModel(id);
}

StatusOr<std::vector<StoredModel>> TripleStore::ListModels() const {
  std::lock_guard writer(impl_->write_mutex);
  return impl_->backend->ListModels();
}

StatusOr<std::optional<StoredModel>> TripleStore::ActiveModel() const {
  CAGE_ASSIGN_OR_RETURN(std::vector<StoredModel> all, ListModels());
  for (StoredModel& v : all)
    if (v.active) return std::optional<StoredModel>(std::move(v));
  return std::optional<StoredModel>();
}

Status TripleStore::ActivateModel(std::string_view id, std::string_view by) {
  Impl& m = *impl_;
  if (m.options.read_only) return FailedPreconditionError("store " + location() + " is open read-only");
  std::lock_guard writer(m.write_mutex);
  return m.backend->ActivateModel(id, by);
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
std::string TripleStore::location() const { return internal::RedactLocation(impl_->options.path); }
bool TripleStore::read_only() const { return impl_->options.read_only; }

}  // namespace cage::kg
