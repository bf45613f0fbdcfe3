// TripleStore internals.
//
// Memory layout (why): the store must hold ~10^6 triples in less memory than Sord and answer
// any bound pattern with a binary search, so the three indexes are plain sorted vectors of
// packed uint32 triples (SPO carries the provenance id, 16 bytes; POS and OSP 12 bytes each).
// A batch is sorted and merged into each vector from the back, in place. The dictionary is a
// vector of Terms plus an open-addressing table of ids (4 bytes a slot). Every node also
// carries a 64-bit mask of the schema classes it belongs to, kept up to date on every write,
// so validation needs no scan.
//
// Persistence: SQLite (WAL). Apply = validate in memory, then ONE SQLite transaction with the
// new terms, provenances, inserted and deleted triples and the checksums of the row groups they
// touch (store_checksums_internal.h), then (only after COMMIT succeeded) the in-memory merge.
// Dictionary ids are dense and append-only, so a rolled back batch leaves nothing behind.
#include "cage/kg/triple_store.h"

#include <sqlite3.h>

#include <algorithm>
#include <bit>
#include <cstring>
#include <filesystem>
#include <map>
#include <set>
#include <unordered_map>
#include <unordered_set>

#include "cage/kg/input.h"
#include "cage/kg/schema.h"
#include "cage/kg/vocabulary.h"
#include "store_checksums_internal.h"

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

namespace {

constexpr uint32_t kEmptySlot = UINT32_MAX;
// 2: with content checksums (cage_checksums). A version-1 store gets them when opened for writing.
constexpr int kFormatVersion = 2;
constexpr int kFormatWithoutChecksums = 1;

uint64_t Mix(uint64_t h) {
  h ^= h >> 33;
  h *= 0xff51afd7ed558ccdULL;
  h ^= h >> 33;
  return h;
}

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

struct Row3 {
  uint32_t a, b, c;
  friend bool operator<(const Row3& x, const Row3& y) {
    if (x.a != y.a) return x.a < y.a;
    if (x.b != y.b) return x.b < y.b;
    return x.c < y.c;
  }
  friend bool operator==(const Row3&, const Row3&) = default;
};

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

// RAII for sqlite3_stmt.
class Stmt {
 public:
  Stmt(sqlite3* db, const char* sql) { rc_ = sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr); }
  ~Stmt() { sqlite3_finalize(stmt_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  bool ok() const { return rc_ == SQLITE_OK; }
  int rc() const { return rc_; }
  sqlite3_stmt* get() const { return stmt_; }

 private:
  sqlite3_stmt* stmt_ = nullptr;
  int rc_ = SQLITE_OK;
};

Status SqliteError(sqlite3* db, int rc, const std::string& path, const std::string& what) {
  std::string msg = path + ": " + what + ": " + (db ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
  if (rc == SQLITE_NOTADB)
    return DataLossError(path + " is not a readable CAGE store (" + sqlite3_errstr(rc) +
                         "): the file is corrupt or not a SQLite database");
  if (rc == SQLITE_CORRUPT) {  // what was being read, and the page when SQLite can tell
    const std::string where = db ? internal::DescribeCorruption(db) : "";
    return DataLossError(path + " is corrupt: " + what + ": " + sqlite3_errstr(rc) + (where.empty() ? "" : " (" + where + ")"));
  }
  return IoError(msg);
}

std::string Compact(const Term& t) { return t.ToCompact(); }

}  // namespace

class TripleStore::Impl {
 public:
  StoreOptions options;
  const Schema* schema = &Schema::Builtin();  // always used for class masks
  sqlite3* db = nullptr;

  std::vector<Term> terms;
  std::vector<uint64_t> masks;  // per term: schema classes it belongs to
  std::vector<uint32_t> slots;  // open addressing: term ids (kEmptySlot = free)
  std::vector<Row4> spo;        // (s, p, o, provenance id)
  std::vector<Row3> pos, osp;   // (p, o, s), (o, s, p)
  std::vector<Provenance> provenances;
  std::map<std::pair<uint8_t, std::string>, uint32_t> provenance_ids;
  // The stored group checksums, kept equal to the file's (SQLite stores only).
  internal::ContentChecksums checksums;

  // Per predicate id: the classes its domain / range imply (cached).
  struct PredicateMasks { uint64_t domain = 0, range = 0; bool is_type = false; };
  mutable std::unordered_map<TermId, PredicateMasks> predicate_masks;

  ~Impl() {
    if (db) sqlite3_close(db);
  }

  // ---- Dictionary -------------------------------------------------------------------------
  std::optional<TermId> Find(const Term& t) const {
    if (slots.empty()) return std::nullopt;
    size_t mask = slots.size() - 1;
    for (size_t i = HashTerm(t) & mask;; i = (i + 1) & mask) {
      uint32_t id = slots[i];
      if (id == kEmptySlot) return std::nullopt;
      if (SameTerm(terms[id], t)) return id;
    }
  }

  void InsertSlot(TermId id) {
    size_t mask = slots.size() - 1;
    size_t i = HashTerm(terms[id]) & mask;
    while (slots[i] != kEmptySlot) i = (i + 1) & mask;
    slots[i] = id;
  }

  void Rehash(size_t want_terms) {
    size_t cap = 16;
    while (cap < want_terms * 2) cap <<= 1;
    if (cap <= slots.size()) return;
    slots.assign(cap, kEmptySlot);
    for (TermId id = 0; id < terms.size(); ++id) InsertSlot(id);
  }

  // Appends a term known to be absent.
  TermId Append(Term t) {
    TermId id = static_cast<TermId>(terms.size());
    terms.push_back(std::move(t));
    masks.push_back(0);
    if (slots.size() < terms.size() * 2) Rehash(terms.size() * 2);
    else InsertSlot(id);
    return id;
  }

  std::optional<uint32_t> FindProvenance(const Provenance& p) const {
    auto it = provenance_ids.find({static_cast<uint8_t>(p.origin), p.source});
    if (it == provenance_ids.end()) return std::nullopt;
    return it->second;
  }

  // ---- Indexes ----------------------------------------------------------------------------
  const Row4* FindSpo(TermId s, TermId p, TermId o) const {
    Row4 key{s, p, o, 0};
    auto it = std::lower_bound(spo.begin(), spo.end(), key);
    if (it == spo.end() || it->a != s || it->b != p || it->c != o) return nullptr;
    return &*it;
  }

  size_t Count(std::optional<TermId> s, std::optional<TermId> p, std::optional<TermId> o) const {
    if (s && p && o) return FindSpo(*s, *p, *o) ? 1 : 0;
    if (s && o) { auto [lo, hi] = PrefixRange(osp, *o, *s); return hi - lo; }
    if (s) { auto [lo, hi] = PrefixRange(spo, *s, p); return hi - lo; }
    if (p) { auto [lo, hi] = PrefixRange(pos, *p, o); return hi - lo; }
    if (o) { auto [lo, hi] = PrefixRange(osp, *o, std::nullopt); return hi - lo; }
    return spo.size();
  }

  // ---- Class masks ------------------------------------------------------------------------
  const PredicateMasks& MasksOf(TermId p) const {
    auto it = predicate_masks.find(p);
    if (it != predicate_masks.end()) return it->second;
    PredicateMasks m;
    const Term& t = terms[p];
    if (t.is_iri()) {
      if (t.text() == vocab::kRdfType) m.is_type = true;
      else if (const auto* rule = schema->predicate(t.text())) {
        if (rule->domain) m.domain = schema->ClassMask(*rule->domain);
        if (rule->range_kind == Schema::PredicateRule::Range::kClass) m.range = schema->ClassMask(rule->range);
      }
    }
    return predicate_masks.emplace(p, m).first->second;
  }

  uint64_t TypeMask(const Term& cls) const { return cls.is_iri() ? schema->ClassMask(cls.text()) : 0; }

  void AddMasks(TermId s, TermId p, TermId o) {
    const PredicateMasks& m = MasksOf(p);
    masks[s] |= m.domain;
    masks[o] |= m.range;
    if (m.is_type) masks[s] |= TypeMask(terms[o]);
  }

  void RecomputeMask(TermId id) {
    uint64_t mask = 0;
    auto [lo, hi] = PrefixRange(spo, id, std::nullopt);
    for (auto it = lo; it != hi; ++it) {
      const PredicateMasks& m = MasksOf(it->b);
      mask |= m.domain;
      if (m.is_type) mask |= TypeMask(terms[it->c]);
    }
    auto [lo2, hi2] = PrefixRange(osp, id, std::nullopt);
    for (auto it = lo2; it != hi2; ++it) mask |= MasksOf(it->c).range;
    masks[id] = mask;
  }

  void RebuildDerived() {
    pos.clear();
    osp.clear();
    pos.reserve(spo.size());
    osp.reserve(spo.size());
    for (const Row4& r : spo) {
      pos.push_back({r.b, r.c, r.a});
      osp.push_back({r.c, r.a, r.b});
    }
    std::sort(pos.begin(), pos.end());
    std::sort(osp.begin(), osp.end());
    std::fill(masks.begin(), masks.end(), 0);
    // POS is grouped by predicate: one mask lookup per predicate run.
    for (size_t i = 0; i < pos.size();) {
      const PredicateMasks m = MasksOf(pos[i].a);
      size_t j = i;
      for (; j < pos.size() && pos[j].a == pos[i].a; ++j) {
        masks[pos[j].c] |= m.domain;
        masks[pos[j].b] |= m.range;
        if (m.is_type) masks[pos[j].c] |= TypeMask(terms[pos[j].b]);
      }
      i = j;
    }
  }

  // ---- SQLite -----------------------------------------------------------------------------
  Status Exec(const char* sql, const std::string& what) {
    char* err = nullptr;
    int rc = sqlite3_exec(db, sql, nullptr, nullptr, &err);
    if (err) sqlite3_free(err);
    if (rc != SQLITE_OK) return SqliteError(db, rc, options.path, what);
    return Status::Ok();
  }

  Status OpenDatabase();
  Status CreateTables();
  Status AddChecksums();
  Status LoadAll(const internal::ContentChecksums* verify_against);
  Status Persist(const std::vector<Term>& new_terms, const std::vector<Provenance>& new_provs,
                 const std::vector<Row4>& added, const std::vector<Row3>& removed);
};

Status TripleStore::Impl::OpenDatabase() {
  const std::string& path = options.path;
  std::error_code ec;
  const bool exists = std::filesystem::exists(path, ec);
  if (options.read_only && !exists)
    return NotFoundError("store file " + path + " does not exist (create it with `cage graph import --store " + path + " ...`)");
  // Only a regular file below the bound (a directory, FIFO or device is refused, naming it).
  if (exists) CAGE_RETURN_IF_ERROR(CheckInputFile(path, InputKind::kStore));
  int flags = options.read_only ? SQLITE_OPEN_READONLY : (SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  int rc = sqlite3_open_v2(path.c_str(), &db, flags | SQLITE_OPEN_NOMUTEX, nullptr);
  if (rc != SQLITE_OK) return SqliteError(db, rc, path, "cannot open");
  sqlite3_busy_timeout(db, 5000);

  // The first read tells a SQLite file from anything else.
  int tables = 0;
  bool cage_meta = false, cage_checksums = false;
  {
    Stmt q(db, "SELECT name FROM sqlite_master WHERE type='table'");
    if (!q.ok()) return SqliteError(db, q.rc(), path, "cannot read the schema");
    while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
      ++tables;
      const std::string_view name(reinterpret_cast<const char*>(sqlite3_column_text(q.get(), 0)));
      cage_meta |= name == "cage_meta";
      cage_checksums |= name == "cage_checksums";
    }
    if (rc != SQLITE_DONE) return SqliteError(db, rc, path, "cannot read the schema");
  }
  if (tables > 0 && !cage_meta)
    return DataLossError(path + " is a SQLite database but not a CAGE store (no cage_meta table)");
  if (!cage_meta) {
    // An empty SQLite file is what a creation interrupted before its first commit leaves: an
    // empty store (read-only: nothing to load).
    if (options.read_only) return Status::Ok();
    CAGE_RETURN_IF_ERROR(Exec("PRAGMA journal_mode=WAL", "cannot enable WAL"));
    CAGE_RETURN_IF_ERROR(CreateTables());
    if (!options.read_only) CAGE_RETURN_IF_ERROR(Exec("PRAGMA synchronous=NORMAL", "cannot set synchronous"));
    return LoadAll(nullptr);
  }
  // cage_meta first, checked against its checksum before its version is believed: a flipped
  // bit in "2" is damage, not a store from another build.
  internal::ContentChecksums meta;
  std::string version_text;
  {
    Stmt q(db, "SELECT key, value FROM cage_meta");
    if (!q.ok()) return SqliteError(db, q.rc(), path, "cannot read cage_meta");
    while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
      auto text = [&](int col) {
        const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(q.get(), col));
        return std::string(p ? p : "", static_cast<size_t>(sqlite3_column_bytes(q.get(), col)));
      };
      const std::string key = text(0), value = text(1);
      meta.AddMeta(key, value);
      if (key == "version") version_text = value;
    }
    if (rc != SQLITE_DONE) return SqliteError(db, rc, path, "cannot read cage_meta");
  }
  std::optional<internal::ContentChecksums> stored;
  if (cage_checksums) {
    CAGE_ASSIGN_OR_RETURN(stored, internal::ReadStoredChecksums(db, path));
    if (options.checksums)
      CAGE_RETURN_IF_ERROR(internal::ContentChecksums::Compare(meta, *stored, path, {internal::ChecksumTable::kMeta}));
  }
  if (version_text.empty()) return DataLossError(path + ": cage_meta has no version: not a CAGE store");
  const int version = std::atoi(version_text.c_str());
  if (version != kFormatVersion && version != kFormatWithoutChecksums)
    return FailedPreconditionError(path + ": store format version " + version_text + ", this build reads version " +
                                   std::to_string(kFormatVersion));
  if ((version == kFormatVersion) != cage_checksums)
    return DataLossError(path + " is corrupt: cage_meta says format version " + version_text + " but the table of checksums is " +
                         (cage_checksums ? "there" : "missing"));
  if (version == kFormatWithoutChecksums && options.read_only)
    return FailedPreconditionError(path + " was written without content checksums (store format version 1): open it once for "
                                   "writing (e.g. any `cage graph import --store " + path + " ...`) to add them");
  if (!options.read_only) CAGE_RETURN_IF_ERROR(Exec("PRAGMA journal_mode=WAL", "cannot enable WAL"));
  // NORMAL in WAL mode: a committed transaction survives a process crash (kill -9); only an
  // OS crash / power loss may lose the last commits (never corrupt the file).
  if (!options.read_only) CAGE_RETURN_IF_ERROR(Exec("PRAGMA synchronous=NORMAL", "cannot set synchronous"));
  if (!stored) {  // version 1: read as it is, then checksum what was read
    CAGE_RETURN_IF_ERROR(LoadAll(nullptr));
    return AddChecksums();
  }
  return LoadAll(options.checksums ? &*stored : nullptr);
}

Status TripleStore::Impl::CreateTables() {
  const std::string version = std::to_string(kFormatVersion);
  CAGE_RETURN_IF_ERROR(Exec(
      ("BEGIN IMMEDIATE;"
       "CREATE TABLE cage_meta(key TEXT PRIMARY KEY, value TEXT NOT NULL) WITHOUT ROWID;"
       "INSERT INTO cage_meta VALUES('format', 'cage-kg'), ('version', '" + version + "');"
       "CREATE TABLE terms(id INTEGER PRIMARY KEY, kind INTEGER NOT NULL, value);"
       "CREATE TABLE provenances(id INTEGER PRIMARY KEY, origin INTEGER NOT NULL, source TEXT NOT NULL);"
       "CREATE TABLE triples(s INTEGER NOT NULL, p INTEGER NOT NULL, o INTEGER NOT NULL,"
       " prov INTEGER NOT NULL, PRIMARY KEY(s, p, o)) WITHOUT ROWID;" +
       std::string(internal::kCreateChecksumsTable) + ";").c_str(),
      "cannot create the store tables"));
  checksums = {};
  checksums.AddMeta("format", "cage-kg");
  checksums.AddMeta("version", version);
  Status s = internal::WriteChecksums(db, options.path, checksums.Entries({internal::ChecksumTable::kMeta}));
  if (s.ok()) s = Exec("COMMIT", "cannot create the store tables");
  if (!s.ok()) sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr);
  return s;
}

// A version-1 store: the checksums of what LoadAll read (`checksums`), and version 2.
Status TripleStore::Impl::AddChecksums() {
  const std::string version = std::to_string(kFormatVersion);
  CAGE_RETURN_IF_ERROR(Exec(("BEGIN IMMEDIATE;" + std::string(internal::kCreateChecksumsTable) +
                             ";UPDATE cage_meta SET value = '" + version + "' WHERE key = 'version';").c_str(),
                            "cannot add checksums"));
  internal::ContentChecksums all = checksums;
  {
    Stmt q(db, "SELECT key, value FROM cage_meta");
    int rc;
    while (q.ok() && (rc = sqlite3_step(q.get())) == SQLITE_ROW)
      all.AddMeta(reinterpret_cast<const char*>(sqlite3_column_text(q.get(), 0)),
                  reinterpret_cast<const char*>(sqlite3_column_text(q.get(), 1)));
  }
  Status s = internal::WriteChecksums(db, options.path, all.Entries({internal::ChecksumTable::kMeta, internal::ChecksumTable::kTerms,
                                                                     internal::ChecksumTable::kProvenances,
                                                                     internal::ChecksumTable::kTriples}));
  if (s.ok()) s = Exec("COMMIT", "cannot add checksums");
  if (!s.ok()) {
    sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr);
    return s;
  }
  checksums = std::move(all);
  return Status::Ok();
}

// Reads every row into memory, summing them by group as they come (options.checksums); with
// `verify_against`, every group must match it (kDataLoss naming the first that does not).
Status TripleStore::Impl::LoadAll(const internal::ContentChecksums* verify_against) {
  const std::string& path = options.path;
  const bool sum = options.checksums;
  internal::ContentChecksums read;
  int rc;
  size_t n_terms = 0, n_triples = 0;
  {
    Stmt q(db, "SELECT (SELECT count(*) FROM terms), (SELECT count(*) FROM triples)");
    if (!q.ok()) return SqliteError(db, q.rc(), path, "cannot count the terms and triples");
    if ((rc = sqlite3_step(q.get())) != SQLITE_ROW) return SqliteError(db, rc, path, "cannot count the terms and triples");
    n_terms = static_cast<size_t>(sqlite3_column_int64(q.get(), 0));
    n_triples = static_cast<size_t>(sqlite3_column_int64(q.get(), 1));
  }
  terms.reserve(n_terms);
  masks.reserve(n_terms);
  {
    Stmt q(db, "SELECT id, kind, value FROM terms ORDER BY id");
    if (!q.ok()) return SqliteError(db, q.rc(), path, "cannot read terms");
    sqlite3_stmt* st = q.get();
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
      const int64_t id = sqlite3_column_int64(st, 0);
      if (id != static_cast<int64_t>(terms.size()))
        return DataLossError(path + " is corrupt: term " + std::to_string(terms.size()) + " is missing (term ids are not dense)");
      const int kind = sqlite3_column_int(st, 1);
      auto text = [&] {
        const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(st, 2));
        return std::string(p ? p : "", static_cast<size_t>(sqlite3_column_bytes(st, 2)));
      };
      switch (static_cast<TermKind>(kind)) {
        case TermKind::kIri: terms.push_back(Term::Iri(text())); break;
        case TermKind::kString: terms.push_back(Term::String(text())); break;
        case TermKind::kInteger: terms.push_back(Term::Integer(sqlite3_column_int64(st, 2))); break;
        case TermKind::kDouble: terms.push_back(Term::Double(sqlite3_column_double(st, 2))); break;
        case TermKind::kFloatVector: {
          const void* blob = sqlite3_column_blob(st, 2);
          const size_t bytes = static_cast<size_t>(sqlite3_column_bytes(st, 2));
          if (bytes % sizeof(float)) return DataLossError(path + " is corrupt: float vector term " + std::to_string(id) + " is truncated");
          std::vector<float> v(bytes / sizeof(float));
          if (bytes) std::memcpy(v.data(), blob, bytes);
          terms.push_back(Term::FloatVector(std::move(v)));
          break;
        }
        default: return DataLossError(path + " is corrupt: term " + std::to_string(id) + " has unknown kind " + std::to_string(kind));
      }
      if (sum) read.AddTerm(static_cast<uint32_t>(id), terms.back());
    }
    if (rc != SQLITE_DONE) return SqliteError(db, rc, path, "cannot read terms");
  }
  masks.assign(terms.size(), 0);
  Rehash(terms.size() + 1);
  {
    Stmt q(db, "SELECT id, origin, source FROM provenances ORDER BY id");
    if (!q.ok()) return SqliteError(db, q.rc(), path, "cannot read provenances");
    while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
      if (sqlite3_column_int64(q.get(), 0) != static_cast<int64_t>(provenances.size()))
        return DataLossError(path + " is corrupt: provenance " + std::to_string(provenances.size()) + " is missing (provenance ids are not dense)");
      const auto* src = reinterpret_cast<const char*>(sqlite3_column_text(q.get(), 2));
      Provenance p{sqlite3_column_int(q.get(), 1) ? Origin::kInferred : Origin::kAsserted, src ? src : ""};
      if (sum) read.AddProvenance(static_cast<uint32_t>(provenances.size()), p);
      provenance_ids[{static_cast<uint8_t>(p.origin), p.source}] = static_cast<uint32_t>(provenances.size());
      provenances.push_back(std::move(p));
    }
    if (rc != SQLITE_DONE) return SqliteError(db, rc, path, "cannot read provenances");
  }
  spo.reserve(n_triples);
  {
    // WITHOUT ROWID: rows come in primary-key (s, p, o) order, i.e. already SPO-sorted.
    Stmt q(db, "SELECT s, p, o, prov FROM triples");
    if (!q.ok()) return SqliteError(db, q.rc(), path, "cannot read triples");
    sqlite3_stmt* st = q.get();
    const int64_t nt = static_cast<int64_t>(terms.size()), np = static_cast<int64_t>(provenances.size());
    bool sorted = true;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
      int64_t s = sqlite3_column_int64(st, 0), p = sqlite3_column_int64(st, 1), o = sqlite3_column_int64(st, 2),
              pr = sqlite3_column_int64(st, 3);
      if (s < 0 || p < 0 || o < 0 || s >= nt || p >= nt || o >= nt || pr < 0 || pr >= np)
        return DataLossError(path + " is corrupt: the triple (" + std::to_string(s) + ", " + std::to_string(p) + ", " +
                             std::to_string(o) + ") with provenance " + std::to_string(pr) + " refers to no term or provenance (" +
                             std::to_string(nt) + " terms, " + std::to_string(np) + " provenances)");
      Row4 r{static_cast<uint32_t>(s), static_cast<uint32_t>(p), static_cast<uint32_t>(o), static_cast<uint32_t>(pr)};
      if (!spo.empty() && !(spo.back() < r)) sorted = false;
      spo.push_back(r);
      if (sum) read.AddTriple(r.a, r.b, r.c, r.prov);
    }
    if (rc != SQLITE_DONE) return SqliteError(db, rc, path, "cannot read triples");
    if (!sorted) std::sort(spo.begin(), spo.end());
  }
  using internal::ChecksumTable;
  if (verify_against) {
    CAGE_RETURN_IF_ERROR(internal::ContentChecksums::Compare(
        read, *verify_against, path, {ChecksumTable::kTerms, ChecksumTable::kProvenances, ChecksumTable::kTriples}));
    checksums = *verify_against;
  } else {
    checksums.Set(read.Entries({ChecksumTable::kTerms, ChecksumTable::kProvenances, ChecksumTable::kTriples}));
  }
  RebuildDerived();
  return Status::Ok();
}

Status TripleStore::Impl::Persist(const std::vector<Term>& new_terms, const std::vector<Provenance>& new_provs,
                                  const std::vector<Row4>& added, const std::vector<Row3>& removed) {
  const std::string& path = options.path;
  CAGE_RETURN_IF_ERROR(Exec("BEGIN IMMEDIATE", "cannot begin a transaction"));
  auto fail = [&](int rc, const char* what) {
    Status s = SqliteError(db, rc, path, what);
    sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr);
    return s;
  };
  {
    Stmt ins(db, "INSERT INTO terms(id, kind, value) VALUES(?, ?, ?)");
    if (!ins.ok()) return fail(ins.rc(), "cannot prepare");
    TermId id = static_cast<TermId>(terms.size());
    for (const Term& t : new_terms) {
      sqlite3_stmt* st = ins.get();
      sqlite3_bind_int64(st, 1, id++);
      sqlite3_bind_int(st, 2, static_cast<int>(t.kind()));
      switch (t.kind()) {
        case TermKind::kIri:
        case TermKind::kString: sqlite3_bind_text(st, 3, t.text().data(), static_cast<int>(t.text().size()), SQLITE_STATIC); break;
        case TermKind::kInteger: sqlite3_bind_int64(st, 3, t.integer()); break;
        case TermKind::kDouble: sqlite3_bind_double(st, 3, t.real()); break;
        case TermKind::kFloatVector:
          sqlite3_bind_blob(st, 3, t.vector().data(), static_cast<int>(t.vector().size() * sizeof(float)), SQLITE_STATIC);
          break;
      }
      int rc = sqlite3_step(st);
      if (rc != SQLITE_DONE) return fail(rc, "cannot write a term");
      sqlite3_reset(st);
    }
  }
  {
    Stmt ins(db, "INSERT INTO provenances(id, origin, source) VALUES(?, ?, ?)");
    if (!ins.ok()) return fail(ins.rc(), "cannot prepare");
    uint32_t id = static_cast<uint32_t>(provenances.size());
    for (const Provenance& p : new_provs) {
      sqlite3_bind_int64(ins.get(), 1, id++);
      sqlite3_bind_int(ins.get(), 2, static_cast<int>(p.origin));
      sqlite3_bind_text(ins.get(), 3, p.source.data(), static_cast<int>(p.source.size()), SQLITE_STATIC);
      int rc = sqlite3_step(ins.get());
      if (rc != SQLITE_DONE) return fail(rc, "cannot write a provenance");
      sqlite3_reset(ins.get());
    }
  }
  {
    Stmt ins(db, "INSERT INTO triples(s, p, o, prov) VALUES(?, ?, ?, ?)");
    if (!ins.ok()) return fail(ins.rc(), "cannot prepare");
    for (const Row4& r : added) {
      sqlite3_bind_int64(ins.get(), 1, r.a);
      sqlite3_bind_int64(ins.get(), 2, r.b);
      sqlite3_bind_int64(ins.get(), 3, r.c);
      sqlite3_bind_int64(ins.get(), 4, r.prov);
      int rc = sqlite3_step(ins.get());
      if (rc != SQLITE_DONE) return fail(rc, "cannot write a triple");
      sqlite3_reset(ins.get());
    }
  }
  std::vector<internal::ContentChecksums::Entry> sums;
  if (options.checksums) {  // the groups this batch touches, in the same transaction
    internal::ContentChecksums delta;
    TermId id = static_cast<TermId>(terms.size());
    for (const Term& t : new_terms) delta.AddTerm(id++, t);
    uint32_t pid = static_cast<uint32_t>(provenances.size());
    for (const Provenance& p : new_provs) delta.AddProvenance(pid++, p);
    for (const Row4& r : added) delta.AddTriple(r.a, r.b, r.c, r.prov);
    for (const Row3& r : removed)
      if (const Row4* old = FindSpo(r.a, r.b, r.c)) delta.AddTriple(r.a, r.b, r.c, old->prov, -1);
    sums = checksums.Updated(delta);
    if (Status s = internal::WriteChecksums(db, path, sums); !s.ok()) {
      sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr);
      return s;
    }
  }
  if (!removed.empty()) {
    Stmt del(db, "DELETE FROM triples WHERE s = ? AND p = ? AND o = ?");
    if (!del.ok()) return fail(del.rc(), "cannot prepare");
    for (const Row3& r : removed) {
      sqlite3_bind_int64(del.get(), 1, r.a);
      sqlite3_bind_int64(del.get(), 2, r.b);
      sqlite3_bind_int64(del.get(), 3, r.c);
      int rc = sqlite3_step(del.get());
      if (rc != SQLITE_DONE) return fail(rc, "cannot delete a triple");
      sqlite3_reset(del.get());
    }
  }
  int rc = sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) return fail(rc, "cannot commit");
  checksums.Set(sums);
  return Status::Ok();
}

TripleStore::TripleStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
TripleStore::~TripleStore() = default;

StatusOr<std::unique_ptr<TripleStore>> TripleStore::Open(const StoreOptions& options) {
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  if (!options.path.empty()) {
    CAGE_RETURN_IF_ERROR(impl->OpenDatabase());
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

// ---- Apply: resolve, net effect, validate, persist, merge ----------------------------------

namespace {

struct TermPtrHash {
  size_t operator()(const Term* t) const { return HashTerm(*t); }
};
struct TermPtrEq {
  bool operator()(const Term* a, const Term* b) const { return SameTerm(*a, *b); }
};

struct TripleKey {
  uint32_t s, p, o;
  friend bool operator==(const TripleKey&, const TripleKey&) = default;
};

struct Delta {
  bool added = false;  // else removed
  size_t op = 0;       // the op that caused it
};

}  // namespace

Status TripleStore::Apply(const Batch& batch, ApplySummary* summary) {
  Impl& m = *impl_;
  if (m.options.read_only) return FailedPreconditionError("store " + m.options.path + " is open read-only");
  const auto& ops = batch.ops();
  const bool validate = m.options.validate;
  const Schema& schema = *m.schema;

  // 1. Resolve terms: existing ids, or provisional ids after the current dictionary.
  std::unordered_map<const Term*, TermId, TermPtrHash, TermPtrEq> fresh;
  std::vector<const Term*> fresh_order;
  const TermId base = static_cast<TermId>(m.terms.size());
  auto resolve = [&](const Term& t) -> TermId {
    if (auto id = m.Find(t)) return *id;
    auto [it, inserted] = fresh.emplace(&t, base + static_cast<TermId>(fresh_order.size()));
    if (inserted) fresh_order.push_back(&t);
    return it->second;
  };
  auto term_of = [&](TermId id) -> const Term& { return id < base ? m.terms[id] : *fresh_order[id - base]; };
  std::vector<TripleKey> enc(ops.size());
  for (size_t i = 0; i < ops.size(); ++i) {
    const auto& op = ops[i];
    if (op.kind == Batch::Op::Kind::kRemove) {  // removals never create terms
      auto s = m.Find(op.s), p = m.Find(op.p), o = m.Find(op.o);
      enc[i] = (s && p && o) ? TripleKey{*s, *p, *o} : TripleKey{UINT32_MAX, UINT32_MAX, UINT32_MAX};
      continue;
    }
    enc[i] = {resolve(op.s), resolve(op.p), resolve(op.o)};
  }
  auto in_store = [&](const TripleKey& k) { return k.s < base && k.p < base && k.o < base && m.FindSpo(k.s, k.p, k.o); };

  // 2. Net effect: group the ops by triple with one sort (no hashing), replay each group in
  //    op order, keep the triples whose presence changes. `net` is in SPO order; `delta_order`
  //    lists it in the order of the ops that caused each change (for messages).
  ApplySummary local;
  struct OpRef { TripleKey k; uint32_t op; };
  std::vector<OpRef> refs;
  refs.reserve(ops.size());
  for (size_t i = 0; i < ops.size(); ++i)
    if (enc[i].s != UINT32_MAX) refs.push_back({enc[i], static_cast<uint32_t>(i)});
  std::sort(refs.begin(), refs.end(), [](const OpRef& a, const OpRef& b) {
    if (a.k.s != b.k.s) return a.k.s < b.k.s;
    if (a.k.p != b.k.p) return a.k.p < b.k.p;
    if (a.k.o != b.k.o) return a.k.o < b.k.o;
    return a.op < b.op;
  });
  std::vector<std::pair<TripleKey, Delta>> net;
  for (size_t g = 0; g < refs.size();) {
    const TripleKey k = refs[g].k;
    const bool stored = in_store(k);
    bool present = stored;
    size_t cause = 0;
    for (; g < refs.size() && refs[g].k == k; ++g) {
      const size_t i = refs[g].op;
      if (ops[i].kind == Batch::Op::Kind::kAdd) {
        if (present || stored) ++local.unchanged;  // already there (or removed and re-added)
        if (!present) { present = true; cause = i; }
      } else if (present) {
        present = false;
        cause = i;
      }
    }
    if (present != stored) net.push_back({k, Delta{present, cause}});
  }
  refs = {};
  std::vector<uint32_t> delta_order(net.size());
  for (uint32_t i = 0; i < net.size(); ++i) delta_order[i] = i;
  std::sort(delta_order.begin(), delta_order.end(), [&](uint32_t a, uint32_t b) { return net[a].second.op < net[b].second.op; });

  // 3. Validation.
  if (validate) {
    auto fail = [&](size_t i, const std::string& reason) {
      return SchemaViolationError(ops[i].where.ToString() + ": " + reason);
    };
    auto class_list = [&](uint64_t mask) {
      std::string out;
      for (const auto& c : schema.ClassesIn(mask)) out += (out.empty() ? "" : ", ") + Term::Iri(c).ToCompact();
      return out;
    };
    auto suggestion = [&](const std::string& iri) {
      auto s = schema.Suggest(iri);
      return s ? " (did you mean " + Term::Iri(*s).ToCompact() + "?)" : std::string();
    };
    // Predicate rules by id (the schema lookup compares long IRIs; do it once per predicate).
    std::unordered_map<TermId, const Schema::PredicateRule*> rules;
    auto rule_of = [&](TermId p) -> const Schema::PredicateRule* {
      auto it = rules.find(p);
      if (it != rules.end()) return it->second;
      const Term& t = term_of(p);
      return rules.emplace(p, t.is_iri() ? schema.predicate(t.text()) : nullptr).first->second;
    };
    // Static rules of each added statement.
    for (size_t i = 0; i < ops.size(); ++i) {
      const auto& op = ops[i];
      if (op.kind != Batch::Op::Kind::kAdd) continue;
      if (!op.s.is_iri()) return fail(i, "subject must be an IRI, got the literal " + Compact(op.s));
      if (op.s.text().empty() || !op.p.is_iri() || op.p.text().empty())
        return fail(i, "subject and predicate must be non-empty IRIs");
      const std::string& p = op.p.text();
      if (p == vocab::kRdfType) {
        if (!op.o.is_iri()) return fail(i, "rdf:type needs a class IRI, got the literal " + Compact(op.o));
        if (op.o.text().rfind(vocab::kNamespace, 0) == 0 && !schema.class_rule(op.o.text()))
          return fail(i, "unknown class " + Compact(op.o) + suggestion(op.o.text()));
        continue;
      }
      if (p.rfind(vocab::kNamespace, 0) != 0) continue;  // other vocabularies: open world
      const auto* rule = rule_of(enc[i].p);
      if (!rule) {
        if (schema.IsAnnotation(p)) return fail(i, Compact(op.p) + " is a schema annotation, not a data predicate");
        return fail(i, "unknown predicate " + Compact(op.p) + suggestion(p));
      }
      using Range = Schema::PredicateRule::Range;
      if (rule->range_kind == Range::kClass && !op.o.is_iri())
        return fail(i, Compact(op.p) + " needs an IRI object (a " + Term::Iri(rule->range).ToCompact() +
                           "), got the literal " + Compact(op.o));
      if (rule->range_kind == Range::kLiteral) {
        if (op.o.kind() != rule->literal_kind)
          return fail(i, Compact(op.p) + " needs a " + Term::Iri(rule->range).ToCompact() + " literal, got " +
                             (op.o.is_iri() ? "the IRI " : std::string("the ") + TermKindName(op.o.kind()) + " ") +
                             Compact(op.o));
        if ((op.o.kind() == TermKind::kInteger || op.o.kind() == TermKind::kDouble) &&
            ((rule->min_value && op.o.real() < *rule->min_value) || (rule->max_value && op.o.real() > *rule->max_value))) {
          std::string range = "[" + (rule->min_value ? Term::Double(*rule->min_value).Lexical() : "-inf") + ", " +
                              (rule->max_value ? Term::Double(*rule->max_value).Lexical() : "inf") + "]";
          return fail(i, Compact(op.p) + " value " + op.o.Lexical() + " is outside " + range);
        }
        if (op.o.kind() == TermKind::kFloatVector && rule->vector_length && op.o.vector().size() != *rule->vector_length)
          return fail(i, Compact(op.p) + " needs " + std::to_string(*rule->vector_length) + " elements, got " +
                             std::to_string(op.o.vector().size()));
      }
    }

    // Class membership: exclusive classes, in op order so the message names the culprit.
    const uint64_t exclusive = schema.exclusive_mask();
    std::unordered_map<TermId, uint64_t> node_mask;
    std::unordered_map<TermId, size_t> first_op;  // node -> first op touching it
    auto mask_of = [&](TermId id) -> uint64_t& {
      auto it = node_mask.find(id);
      if (it != node_mask.end()) return it->second;
      return node_mask.emplace(id, id < base ? m.masks[id] : 0).first->second;
    };
    auto pred_masks = [&](TermId p) -> Impl::PredicateMasks {
      if (p < base) return m.MasksOf(p);
      Impl::PredicateMasks pm;
      const Term& t = term_of(p);
      if (t.text() == vocab::kRdfType) pm.is_type = true;
      else if (const auto* rule = schema.predicate(t.text())) {
        if (rule->domain) pm.domain = schema.ClassMask(*rule->domain);
        if (rule->range_kind == Schema::PredicateRule::Range::kClass) pm.range = schema.ClassMask(rule->range);
      }
      return pm;
    };
    // `why`: 0 subject (domain), 1 object (range), 2 rdf:type. The message is built only on failure.
    auto add_class = [&](size_t i, TermId node, uint64_t add, int why, TermId p) -> Status {
      uint64_t& mask = mask_of(node);
      uint64_t next = mask | add;
      if (std::popcount(next & exclusive) > 1) {
        const std::string pc = Compact(term_of(p));
        const std::string because = why == 0 ? "subject of " + pc + ", rdfs:domain"
                                  : why == 1 ? "object of " + pc + ", rdfs:range" : std::string("rdf:type");
        return fail(i, Compact(term_of(node)) + " would be a " + class_list(add & exclusive) + " (" + because +
                           ") but it is already a " + class_list(mask & exclusive) +
                           "; these classes are exclusive (cage:exclusive)");
      }
      mask = next;
      return Status::Ok();
    };
    node_mask.reserve(net.size());
    first_op.reserve(net.size());
    for (uint32_t ni : delta_order) {
      const TripleKey& k = net[ni].first;
      const Delta& d = net[ni].second;
      size_t i = d.op;
      first_op.emplace(k.s, i);
      if (!d.added) continue;
      first_op.emplace(k.o, i);
      const auto pm = pred_masks(k.p);
      if (pm.domain) CAGE_RETURN_IF_ERROR(add_class(i, k.s, pm.domain, 0, k.p));
      if (pm.range) CAGE_RETURN_IF_ERROR(add_class(i, k.o, pm.range, 1, k.p));
      if (pm.is_type && term_of(k.o).is_iri())
        CAGE_RETURN_IF_ERROR(add_class(i, k.s, schema.ClassMask(term_of(k.o).text()), 2, k.p));
    }

    // Cardinalities over the final state.
    // `net` is SPO-sorted, so each (s, p) is one run: its change is +added -removed.
    struct SpChange { TermId s, p; long n; };
    std::vector<SpChange> change;
    for (const auto& [k, d] : net) {
      if (change.empty() || change.back().s != k.s || change.back().p != k.p) change.push_back({k.s, k.p, 0});
      change.back().n += d.added ? 1 : -1;
    }
    auto final_count = [&](TermId s, TermId p) -> long {
      long n = (s < base && p < base) ? static_cast<long>(m.Count(s, p, std::nullopt)) : 0;
      auto it = std::lower_bound(change.begin(), change.end(), std::make_pair(s, p), [](const SpChange& c, const auto& key) {
        return c.s < key.first || (c.s == key.first && c.p < key.second);
      });
      return n + ((it != change.end() && it->s == s && it->p == p) ? it->n : 0);
    };
    for (const SpChange& c : change) {
      const std::pair<TermId, TermId> sp{c.s, c.p};
      if (c.n <= 0) continue;
      const Term& p = term_of(sp.second);
      const auto* rule = rule_of(sp.second);
      if (!rule || !rule->max_cardinality) continue;
      long n = final_count(sp.first, sp.second);
      if (n > *rule->max_cardinality) {
        // Name the values: the stored ones and the batch's.
        std::vector<std::string> values;
        if (sp.first < base && sp.second < base)
          for (auto [lo, hi] = PrefixRange(m.spo, sp.first, sp.second); lo != hi && values.size() < 4; ++lo)
            values.push_back(Compact(m.terms[lo->c]));
        size_t culprit = 0;
        for (const auto& [k, d] : net) {
          if (!d.added || k.s != sp.first || k.p != sp.second) continue;
          if (values.size() < 4) values.push_back(Compact(term_of(k.o)));
          culprit = std::max(culprit, d.op);
        }
        std::string list;
        for (const auto& v : values) list += (list.empty() ? "" : ", ") + v;
        return fail(culprit, Compact(term_of(sp.first)) + " would have " + std::to_string(n) + " values of " +
                                 Compact(p) + " (" + list + "); at most " + std::to_string(*rule->max_cardinality) +
                                 " allowed (cage:maxCardinality)");
      }
    }
    // Minimum cardinalities for every touched node whose classes require them.
    struct MinRule { const Schema::PredicateRule* rule; uint64_t domain_mask; TermId pid; };
    std::vector<MinRule> min_rules;
    for (const auto& rule : schema.predicates()) {
      if (!rule.min_cardinality || *rule.min_cardinality <= 0) continue;
      const Term pt = Term::Iri(rule.iri);
      TermId pid = UINT32_MAX;
      if (auto id = m.Find(pt)) pid = *id;
      else if (auto f = fresh.find(&pt); f != fresh.end()) pid = f->second;
      min_rules.push_back({&rule, schema.ClassMask(*rule.domain), pid});
    }
    if (!min_rules.empty()) {
      std::vector<std::pair<size_t, TermId>> touched;
      for (const auto& [node, i] : first_op) touched.push_back({i, node});
      std::sort(touched.begin(), touched.end());
      for (const auto& [i, node] : touched) {
        const uint64_t mask = mask_of(node);
        for (const MinRule& mr : min_rules) {
          if (!(mask & mr.domain_mask)) continue;
          long n = mr.pid == UINT32_MAX ? 0 : final_count(node, mr.pid);
          if (n < *mr.rule->min_cardinality)
            return fail(i, Compact(term_of(node)) + " is a " + Term::Iri(*mr.rule->domain).ToCompact() + " but has " +
                               std::to_string(n) + " values of " + Term::Iri(mr.rule->iri).ToCompact() + "; at least " +
                               std::to_string(*mr.rule->min_cardinality) + " required (cage:minCardinality)");
        }
      }
    }
  }

  // 4. Persist, then 5. merge into memory.
  std::vector<Provenance> new_provs;
  std::map<std::pair<uint8_t, std::string>, uint32_t> new_prov_ids;
  std::vector<Row4> added;
  std::vector<Row3> removed;
  added.reserve(net.size());
  const Provenance* last_provenance = nullptr;  // batches usually share one provenance
  uint32_t last_prov = 0;
  for (const auto& [k, d] : net) {  // SPO order: `added` and `removed` come out sorted
    if (!d.added) {
      removed.push_back({k.s, k.p, k.o});
      continue;
    }
    const Provenance& p = ops[d.op].provenance;
    uint32_t prov;
    if (last_provenance && last_provenance->origin == p.origin && last_provenance->source == p.source) {
      prov = last_prov;
    } else if (auto id = m.FindProvenance(p)) {
      prov = *id;
    } else {
      auto key = std::make_pair(static_cast<uint8_t>(p.origin), p.source);
      auto it = new_prov_ids.find(key);
      if (it == new_prov_ids.end()) {
        it = new_prov_ids.emplace(key, static_cast<uint32_t>(m.provenances.size() + new_provs.size())).first;
        new_provs.push_back(p);
      }
      prov = it->second;
    }
    last_provenance = &p;
    last_prov = prov;
    added.push_back({k.s, k.p, k.o, prov});
  }
  // Only terms used by a surviving addition are kept (ids stay dense: renumber the fresh ones).
  std::vector<TermId> renumber(fresh_order.size(), UINT32_MAX);
  std::vector<Term> new_terms;
  auto keep = [&](uint32_t& id) {
    if (id < base) return;
    uint32_t& r = renumber[id - base];
    if (r == UINT32_MAX) {
      r = base + static_cast<TermId>(new_terms.size());
      new_terms.push_back(*fresh_order[id - base]);
    }
    id = r;
  };
  for (Row4& r : added) { keep(r.a); keep(r.b); keep(r.c); }

  if (m.db && (!added.empty() || !removed.empty()))
    CAGE_RETURN_IF_ERROR(m.Persist(new_terms, new_provs, added, removed));

  for (Term& t : new_terms) m.Append(std::move(t));
  for (Provenance& p : new_provs) {
    m.provenance_ids[{static_cast<uint8_t>(p.origin), p.source}] = static_cast<uint32_t>(m.provenances.size());
    m.provenances.push_back(std::move(p));
  }
  if (!removed.empty()) {
    std::vector<Row3> rpos, rosp;
    for (const Row3& r : removed) {
      rpos.push_back({r.b, r.c, r.a});
      rosp.push_back({r.c, r.a, r.b});
    }
    EraseSorted(m.spo, removed);
    EraseSorted(m.pos, rpos);
    EraseSorted(m.osp, rosp);
    std::set<TermId> affected;
    for (const Row3& r : removed) { affected.insert(r.a); affected.insert(r.c); }
    for (TermId id : affected) m.RecomputeMask(id);
  }
  if (!added.empty()) {
    std::vector<Row3> apos, aosp;
    apos.reserve(added.size());
    aosp.reserve(added.size());
    for (const Row4& r : added) {
      apos.push_back({r.b, r.c, r.a});
      aosp.push_back({r.c, r.a, r.b});
      m.AddMasks(r.a, r.b, r.c);
    }
    std::sort(added.begin(), added.end());
    std::sort(apos.begin(), apos.end());
    std::sort(aosp.begin(), aosp.end());
    MergeInto(m.spo, added);
    MergeInto(m.pos, apos);
    MergeInto(m.osp, aosp);
  }
  local.added = added.size();
  local.removed = removed.size();
  if (summary) *summary = local;
  return Status::Ok();
}

// ---- Reads ----------------------------------------------------------------------------------

std::optional<TermId> TripleStore::Lookup(const Term& term) const { return impl_->Find(term); }
const Term& TripleStore::term(TermId id) const { return impl_->terms.at(id); }
size_t TripleStore::term_count() const { return impl_->terms.size(); }
size_t TripleStore::size() const { return impl_->spo.size(); }

bool TripleStore::Contains(const Term& s, const Term& p, const Term& o) const {
  auto si = Lookup(s), pi = Lookup(p), oi = Lookup(o);
  return si && pi && oi && impl_->FindSpo(*si, *pi, *oi);
}

size_t TripleStore::Count(std::optional<TermId> s, std::optional<TermId> p, std::optional<TermId> o) const {
  return impl_->Count(s, p, o);
}

void TripleStore::Match(std::optional<TermId> s, std::optional<TermId> p, std::optional<TermId> o,
                        const std::function<bool(const EncodedTriple&)>& visit) const {
  const Impl& m = *impl_;
  if (s && p && o) {
    if (m.FindSpo(*s, *p, *o)) visit({*s, *p, *o});
    return;
  }
  if (s && o) {  // (s ? o) via OSP prefix (o, s)
    for (auto [lo, hi] = PrefixRange(m.osp, *o, *s); lo != hi; ++lo)
      if (!visit({lo->b, lo->c, lo->a})) return;
    return;
  }
  if (s) {
    for (auto [lo, hi] = PrefixRange(m.spo, *s, p); lo != hi; ++lo)
      if (!visit({lo->a, lo->b, lo->c})) return;
    return;
  }
  if (p) {
    for (auto [lo, hi] = PrefixRange(m.pos, *p, o); lo != hi; ++lo)
      if (!visit({lo->c, lo->a, lo->b})) return;
    return;
  }
  if (o) {
    for (auto [lo, hi] = PrefixRange(m.osp, *o, std::nullopt); lo != hi; ++lo)
      if (!visit({lo->b, lo->c, lo->a})) return;
    return;
  }
  for (const Row4& r : m.spo)
    if (!visit({r.a, r.b, r.c})) return;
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
  return impl_->schema->ClassesIn(impl_->masks[*id]);
}

std::vector<std::pair<std::string, size_t>> TripleStore::ClassCounts() const {
  const auto& classes = impl_->schema->classes();
  std::vector<size_t> counts(classes.size(), 0);
  for (uint64_t mask : impl_->masks)
    for (; mask; mask &= mask - 1) ++counts[static_cast<size_t>(std::countr_zero(mask))];
  std::vector<std::pair<std::string, size_t>> out;
  for (const auto& c : classes) out.push_back({c.iri, counts[static_cast<size_t>(c.bit)]});
  return out;
}

std::vector<std::pair<Term, size_t>> TripleStore::PredicateCounts() const {
  std::vector<std::pair<Term, size_t>> out;
  const auto& pos = impl_->pos;
  for (size_t i = 0; i < pos.size();) {
    size_t j = i;
    while (j < pos.size() && pos[j].a == pos[i].a) ++j;
    out.push_back({impl_->terms[pos[i].a], j - i});
    i = j;
  }
  std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.second > b.second; });
  return out;
}

Provenance TripleStore::provenance(const EncodedTriple& t) const {
  const Row4* r = impl_->FindSpo(t.s, t.p, t.o);
  if (!r) return {};
  return impl_->provenances[r->prov];
}

Statement TripleStore::Decode(const EncodedTriple& t) const {
  return {term(t.s), term(t.p), term(t.o), provenance(t)};
}

const Schema* TripleStore::schema() const { return impl_->options.validate ? impl_->schema : nullptr; }
const std::string& TripleStore::path() const { return impl_->options.path; }
bool TripleStore::read_only() const { return impl_->options.read_only; }

}  // namespace cage::kg
