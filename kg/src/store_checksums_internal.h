// Content checksums of a SQLite store: what turns a flipped bit in the file into kDataLoss
// instead of changed data (docs/knowledge-graph.md, "Corruption"). Internal to cage_kg.
//
// Every row of cage_meta, terms, provenances and triples has a 64-bit hash: XXH3 of the row's
// value, seeded by its table, id and kind. Rows fall into groups — terms and provenances by
// id / 4096, triples by subject id / 4096, cage_meta one group — and each group's (rows, sum of
// hashes mod 2^64) is a row of the table cage_checksums, written in the same transaction as
// the rows it covers. A sum is updated by adding and subtracting rows, so a batch rewrites
// only the groups it touches. TripleStore::Open reads every row anyway (the store lives in
// memory): it sums them as it reads and compares every group with its stored sum; a difference
// is kDataLoss naming the table and the id range. A bit flipped where no row lives (free space
// in a page, a free page) changes no row: the open succeeds and serves what was written (a
// changed row escapes with probability 2^-64).
//
//   ContentChecksums read;
//   read.AddTerm(id, term);                                   // for every row read
//   CAGE_RETURN_IF_ERROR(ContentChecksums::Compare(read, stored, path, kAllTables));
//
// Thread safety: a ContentChecksums is a value; the SQLite functions use the caller's handle.
#pragma once

#include <sqlite3.h>

#include <array>
#include <cstdint>
#include <initializer_list>
#include <string>
#include <string_view>
#include <vector>

#include "cage/kg/status.h"
#include "cage/kg/term.h"
#include "cage/kg/triple_store.h"

namespace cage::kg::internal {

enum class ChecksumTable : uint8_t { kMeta = 0, kTerms = 1, kProvenances = 2, kTriples = 3 };

class ContentChecksums {
 public:
  static constexpr uint32_t kGroupIds = 4096;  // ids (triples: subject ids) per group

  struct GroupSum {
    uint64_t rows = 0, sum = 0;
    friend bool operator==(const GroupSum&, const GroupSum&) = default;
  };
  struct Entry {
    ChecksumTable table;
    uint32_t group;
    GroupSum value;
  };

  // One row, added (sign +1) or removed (-1).
  void AddMeta(std::string_view key, std::string_view value, int sign = 1);
  void AddTerm(uint32_t id, const Term& term, int sign = 1);
  void AddProvenance(uint32_t id, const Provenance& provenance, int sign = 1);
  void AddTriple(uint32_t s, uint32_t p, uint32_t o, uint32_t provenance, int sign = 1);

  // Every group of `tables` that holds rows.
  std::vector<Entry> Entries(std::initializer_list<ChecksumTable> tables) const;
  // This state plus `delta`, for the groups `delta` touches: what a transaction writes.
  std::vector<Entry> Updated(const ContentChecksums& delta) const;
  void Set(const std::vector<Entry>& entries);

  // Ok when `read` and `stored` agree on every group of `tables`; else kDataLoss naming the
  // first group that differs: "<path> is corrupt: terms 4096-8191 do not match their checksum".
  static Status Compare(const ContentChecksums& read, const ContentChecksums& stored, const std::string& path,
                        std::initializer_list<ChecksumTable> tables);

 private:
  void Add(ChecksumTable table, uint32_t group, uint64_t hash, int sign);
  const GroupSum& Get(ChecksumTable table, uint32_t group) const;
  std::array<std::vector<GroupSum>, 4> groups_;
};

// The table of group sums, created with every store (format version 2).
extern const char kCreateChecksumsTable[];

// The stored group sums (table cage_checksums). kDataLoss on a row that cannot be one.
StatusOr<ContentChecksums> ReadStoredChecksums(sqlite3* db, const std::string& path);
// Writes (replaces) the given groups, inside the caller's transaction.
Status WriteChecksums(sqlite3* db, const std::string& path, const std::vector<ContentChecksums::Entry>& entries);
// Where SQLite itself sees damage (the first lines of PRAGMA quick_check, which name the
// page), or "" when it sees none. For the message of a SQLITE_CORRUPT error.
std::string DescribeCorruption(sqlite3* db);

}  // namespace cage::kg::internal
