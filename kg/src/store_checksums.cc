// Why group sums rather than one hash of the whole store: a batch changes a few groups, so
// keeping the checksums costs the rows it writes, not the store's size; and a mismatch can say
// which ids are damaged. Why XXH3 (libxxhash): fast enough that hashing every row on open is
// small next to SQLite decoding it, and 64 bits, so a changed row escapes with p = 2^-64.
#include "store_checksums_internal.h"

#include <xxhash.h>

#include <algorithm>
#include <bit>
#include <cstring>
#include <memory>

namespace cage::kg::internal {
namespace {

// The seed names the row: its table, kind and id, so the same bytes elsewhere hash differently.
uint64_t Seed(ChecksumTable table, uint32_t kind, uint64_t id) {
  return (static_cast<uint64_t>(table) << 56) ^ (static_cast<uint64_t>(kind) << 40) ^ id;
}

uint64_t Hash(const void* bytes, size_t n, uint64_t seed) { return XXH3_64bits_withSeed(bytes, n, seed); }

uint32_t GroupOf(uint32_t id) { return id / ContentChecksums::kGroupIds; }

std::string Range(ChecksumTable table, uint32_t group) {
  if (table == ChecksumTable::kMeta) return "cage_meta (the store's format and version)";
  const uint64_t lo = static_cast<uint64_t>(group) * ContentChecksums::kGroupIds, hi = lo + ContentChecksums::kGroupIds - 1;
  const std::string ids = std::to_string(lo) + "-" + std::to_string(hi);
  switch (table) {
    case ChecksumTable::kTerms: return "terms " + ids;
    case ChecksumTable::kProvenances: return "provenances " + ids;
    default: return "triples of subjects " + ids;
  }
}

struct StmtDeleter {
  void operator()(sqlite3_stmt* s) const { sqlite3_finalize(s); }
};
using StmtPtr = std::unique_ptr<sqlite3_stmt, StmtDeleter>;

Status Failed(sqlite3* db, int rc, const std::string& path, const std::string& what) {
  if (rc == SQLITE_CORRUPT || rc == SQLITE_NOTADB) {
    const std::string where = DescribeCorruption(db);
    return DataLossError(path + " is corrupt: " + what + ": " + sqlite3_errstr(rc) + (where.empty() ? "" : " (" + where + ")"));
  }
  return IoError(path + ": " + what + ": " + sqlite3_errmsg(db));
}

}  // namespace

const char kCreateChecksumsTable[] =
    "CREATE TABLE cage_checksums(tbl INTEGER NOT NULL, grp INTEGER NOT NULL, rows INTEGER NOT NULL,"
    " sum INTEGER NOT NULL, PRIMARY KEY(tbl, grp)) WITHOUT ROWID";

void ContentChecksums::Add(ChecksumTable table, uint32_t group, uint64_t hash, int sign) {
  auto& v = groups_[static_cast<size_t>(table)];
  if (group >= v.size()) v.resize(static_cast<size_t>(group) + 1);
  GroupSum& g = v[group];
  g.rows += static_cast<uint64_t>(static_cast<int64_t>(sign));
  g.sum += sign > 0 ? hash : (0 - hash);
}

const ContentChecksums::GroupSum& ContentChecksums::Get(ChecksumTable table, uint32_t group) const {
  static const GroupSum kEmpty;
  const auto& v = groups_[static_cast<size_t>(table)];
  return group < v.size() ? v[group] : kEmpty;
}

void ContentChecksums::AddMeta(std::string_view key, std::string_view value, int sign) {
  // Key and value with the key's length in the seed: ("ab", "c") is not ("a", "bc").
  std::string row(key);
  row += value;
  Add(ChecksumTable::kMeta, 0, Hash(row.data(), row.size(), Seed(ChecksumTable::kMeta, 0, key.size())), sign);
}

void ContentChecksums::AddTerm(uint32_t id, const Term& term, int sign) {
  const uint64_t seed = Seed(ChecksumTable::kTerms, static_cast<uint32_t>(term.kind()), id);
  uint64_t h = 0;
  switch (term.kind()) {
    case TermKind::kIri:
    case TermKind::kString: h = Hash(term.text().data(), term.text().size(), seed); break;
    case TermKind::kInteger: {
      const int64_t v = term.integer();
      h = Hash(&v, sizeof v, seed);
      break;
    }
    case TermKind::kDouble: {
      const uint64_t v = std::bit_cast<uint64_t>(term.real());
      h = Hash(&v, sizeof v, seed);
      break;
    }
    case TermKind::kFloatVector: h = Hash(term.vector().data(), term.vector().size() * sizeof(float), seed); break;
  }
  Add(ChecksumTable::kTerms, GroupOf(id), h, sign);
}

void ContentChecksums::AddProvenance(uint32_t id, const Provenance& provenance, int sign) {
  const uint64_t seed = Seed(ChecksumTable::kProvenances, static_cast<uint32_t>(provenance.origin), id);
  Add(ChecksumTable::kProvenances, GroupOf(id), Hash(provenance.source.data(), provenance.source.size(), seed), sign);
}

void ContentChecksums::AddTriple(uint32_t s, uint32_t p, uint32_t o, uint32_t provenance, int sign) {
  const uint32_t row[4] = {s, p, o, provenance};
  Add(ChecksumTable::kTriples, GroupOf(s), Hash(row, sizeof row, Seed(ChecksumTable::kTriples, 0, 0)), sign);
}

std::vector<ContentChecksums::Entry> ContentChecksums::Entries(std::initializer_list<ChecksumTable> tables) const {
  std::vector<Entry> out;
  for (ChecksumTable t : tables) {
    const auto& v = groups_[static_cast<size_t>(t)];
    for (uint32_t g = 0; g < v.size(); ++g)
      if (v[g].rows != 0 || v[g].sum != 0) out.push_back({t, g, v[g]});
  }
  return out;
}

std::vector<ContentChecksums::Entry> ContentChecksums::Updated(const ContentChecksums& delta) const {
  std::vector<Entry> out;
  for (size_t t = 0; t < groups_.size(); ++t) {
    const auto& d = delta.groups_[t];
    for (uint32_t g = 0; g < d.size(); ++g) {
      if (d[g].rows == 0 && d[g].sum == 0) continue;
      GroupSum v = Get(static_cast<ChecksumTable>(t), g);
      v.rows += d[g].rows;
      v.sum += d[g].sum;
      out.push_back({static_cast<ChecksumTable>(t), g, v});
    }
  }
  return out;
}

void ContentChecksums::Set(const std::vector<Entry>& entries) {
  for (const Entry& e : entries) {
    auto& v = groups_[static_cast<size_t>(e.table)];
    if (e.group >= v.size()) v.resize(static_cast<size_t>(e.group) + 1);
    v[e.group] = e.value;
  }
}

Status ContentChecksums::Compare(const ContentChecksums& read, const ContentChecksums& stored, const std::string& path,
                                 std::initializer_list<ChecksumTable> tables) {
  for (ChecksumTable t : tables) {
    const size_t n = std::max(read.groups_[static_cast<size_t>(t)].size(), stored.groups_[static_cast<size_t>(t)].size());
    for (uint32_t g = 0; g < n; ++g) {
      const GroupSum &a = read.Get(t, g), &b = stored.Get(t, g);
      if (a == b) continue;
      std::string detail = a.rows != b.rows ? " (" + std::to_string(a.rows) + " rows read, " + std::to_string(b.rows) + " written)" : "";
      return DataLossError(path + " is corrupt: " + Range(t, g) + " do not match their checksum" + detail +
                           ": the rows read are not the rows written (restore the file or import it again)");
    }
  }
  return Status::Ok();
}

StatusOr<ContentChecksums> ReadStoredChecksums(sqlite3* db, const std::string& path) {
  sqlite3_stmt* raw = nullptr;
  int rc = sqlite3_prepare_v2(db, "SELECT tbl, grp, rows, sum FROM cage_checksums", -1, &raw, nullptr);
  StmtPtr q(raw);
  if (rc != SQLITE_OK) return Failed(db, rc, path, "cannot read the checksums");
  ContentChecksums out;
  std::vector<ContentChecksums::Entry> entries;
  while ((rc = sqlite3_step(q.get())) == SQLITE_ROW) {
    const int64_t t = sqlite3_column_int64(q.get(), 0), g = sqlite3_column_int64(q.get(), 1);
    if (t < 0 || t > 3 || g < 0 || g > UINT32_MAX / ContentChecksums::kGroupIds || (t == 0 && g != 0))
      return DataLossError(path + " is corrupt: cage_checksums holds a row for no group (table " + std::to_string(t) +
                           ", group " + std::to_string(g) + ")");
    entries.push_back({static_cast<ChecksumTable>(t), static_cast<uint32_t>(g),
                       {static_cast<uint64_t>(sqlite3_column_int64(q.get(), 2)), static_cast<uint64_t>(sqlite3_column_int64(q.get(), 3))}});
  }
  if (rc != SQLITE_DONE) return Failed(db, rc, path, "cannot read the checksums");
  out.Set(entries);
  return out;
}

Status WriteChecksums(sqlite3* db, const std::string& path, const std::vector<ContentChecksums::Entry>& entries) {
  sqlite3_stmt* raw = nullptr;
  int rc = sqlite3_prepare_v2(db, "INSERT OR REPLACE INTO cage_checksums(tbl, grp, rows, sum) VALUES(?, ?, ?, ?)", -1, &raw, nullptr);
  StmtPtr ins(raw);
  if (rc != SQLITE_OK) return Failed(db, rc, path, "cannot write the checksums");
  for (const auto& e : entries) {
    sqlite3_bind_int64(ins.get(), 1, static_cast<int64_t>(e.table));
    sqlite3_bind_int64(ins.get(), 2, e.group);
    sqlite3_bind_int64(ins.get(), 3, static_cast<int64_t>(e.value.rows));
    sqlite3_bind_int64(ins.get(), 4, static_cast<int64_t>(e.value.sum));
    if ((rc = sqlite3_step(ins.get())) != SQLITE_DONE) return Failed(db, rc, path, "cannot write the checksums");
    sqlite3_reset(ins.get());
  }
  return Status::Ok();
}

std::string DescribeCorruption(sqlite3* db) {
  sqlite3_stmt* raw = nullptr;
  if (sqlite3_prepare_v2(db, "PRAGMA quick_check(3)", -1, &raw, nullptr) != SQLITE_OK) return "";
  StmtPtr q(raw);
  std::string out;
  while (sqlite3_step(q.get()) == SQLITE_ROW) {
    const auto* line = reinterpret_cast<const char*>(sqlite3_column_text(q.get(), 0));
    if (!line || std::string_view(line) == "ok" || std::string_view(line) == "database disk image is malformed") continue;
    std::string text(line);
    std::replace(text.begin(), text.end(), '\n', ' ');
    out += (out.empty() ? "SQLite's quick_check: " : "; ") + text;
  }
  return out;
}

}  // namespace cage::kg::internal
