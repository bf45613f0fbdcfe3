// Content checksums of a SQLite store (kg/src/store_checksums_internal.h, docs/
// knowledge-graph.md "Corruption"): one bit flipped anywhere past the first page of a store
// is kDataLoss naming where, or the store opens and serves exactly what was written (the same
// on the real SG14000-R store: tests/datasets/store_corruption_test.cc). A row
// changed behind the store's back is named by its group; a damaged version is damage, not
// another format; a version-1 store gets its checksums when opened for writing.
#include <gtest/gtest.h>
#include <sqlite3.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <random>

#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"
#include "store_flips.h"

namespace cage::kg {
namespace {

using vocab::Node;
namespace fs = std::filesystem;

struct TempDir {
  fs::path path = fs::temp_directory_path() / ("cage_flip_test_" + std::to_string(::getpid()));
  TempDir() { fs::create_directories(path); }
  ~TempDir() { fs::remove_all(path); }
  std::string File(const std::string& name) const {
    for (const char* suffix : {"", "-wal", "-shm"}) fs::remove((path / name).string() + suffix);
    return (path / name).string();
  }
};

// A store with every term kind, several provenances, a few hundred KB over many pages, and
// free space left by removals.
void BuildStore(const std::string& path) {
  auto store = TripleStore::Open({.path = path});
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  for (int chunk = 0; chunk < 6; ++chunk) {
    Batch b;
    const Provenance prov{chunk % 2 ? Origin::kInferred : Origin::kAsserted, "test:chunk" + std::to_string(chunk)};
    for (int i = chunk * 500; i < (chunk + 1) * 500; ++i) {
      const Term object = Node("object_" + std::to_string(i));
      b.Add(object, Node("instanceOf"), Node(i % 3 ? "mug" : "pan"), prov);
      b.Add(object, Node("name"), Term::String("object number " + std::to_string(i) + " with a longer name"), prov);
      b.Add(object, Term::Iri("http://example.org/weight"), Term::Double(0.001 * i), prov);
      const Term grasp = Node("object_" + std::to_string(i) + "_grasp_0");
      b.Add(grasp, Node("graspOf"), object, prov);
      b.Add(grasp, Node("graspIndex"), Term::Integer(i), prov);
      if (i % 25 == 0) {
        std::vector<float> esf(640);
        for (size_t k = 0; k < esf.size(); ++k) esf[k] = static_cast<float>(i + k) * 1e-4f;
        b.Add(object, Node("esf"), Term::FloatVector(std::move(esf)), prov);
      }
    }
    ASSERT_TRUE((*store)->Apply(b).ok());
  }
  Batch r;  // removals leave free space in pages
  for (int i = 0; i < 3000; i += 7) r.Remove(Node("object_" + std::to_string(i)), Node("name"), Term::String("object number " + std::to_string(i) + " with a longer name"));
  ASSERT_TRUE((*store)->Apply(r).ok());
}

void Sql(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* err = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err);
  const std::string message = err ? err : "";
  sqlite3_free(err);
  sqlite3_close(db);
  ASSERT_EQ(rc, SQLITE_OK) << message;
}

TEST(StoreChecksums, EveryBitFlippedPastPageOneIsDataLossOrChangesNothing) {
  TempDir dir;
  const std::string original = dir.File("original.db");
  BuildStore(original);
  testing::FlipOutcome outcome;
  testing::FlipBitsAndOpen(original, dir.File("flipped.db"), 400, 20261215, &outcome);
  std::printf("%s\n", outcome.ToString().c_str());
  EXPECT_GT(outcome.detected, 100) << "most flips land in rows";
  EXPECT_GE(outcome.where["terms "] + outcome.where["triples of subjects "], 1) << "checksum mismatches are among them";
  EXPECT_GT(outcome.changed_without_checksums, 20) << "the flips do change what a store without checksums serves";
}

TEST(StoreChecksums, ARowChangedBehindTheStoresBackIsNamedByItsGroup) {
  TempDir dir;
  const std::string path = dir.File("changed.db");
  BuildStore(path);
  Sql(path, "UPDATE terms SET value = 'object number 5 with a longer nam3' WHERE value = 'object number 5 with a longer name'");
  auto store = TripleStore::Open({.path = path, .read_only = true});
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(store.status().message().find("is corrupt: terms 0-4095 do not match their checksum"), std::string::npos)
      << store.status().message();

  const std::string triples = dir.File("triples.db");
  BuildStore(triples);
  Sql(triples, "DELETE FROM triples WHERE s = (SELECT max(s) FROM triples)");
  auto t = TripleStore::Open({.path = triples, .read_only = true});
  ASSERT_FALSE(t.ok());
  EXPECT_NE(t.status().message().find("triples of subjects "), std::string::npos) << t.status().message();
  EXPECT_NE(t.status().message().find("rows read"), std::string::npos) << t.status().message();
}

TEST(StoreChecksums, ADamagedVersionIsDataLossNotAnotherFormat) {
  TempDir dir;
  const std::string path = dir.File("version.db");
  BuildStore(path);
  Sql(path, "UPDATE cage_meta SET value = '4' WHERE key = 'version'");
  auto store = TripleStore::Open({.path = path, .read_only = true});
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code(), StatusCode::kDataLoss) << store.status().ToString();
  EXPECT_NE(store.status().message().find("cage_meta (the store's format and version) do not match"), std::string::npos)
      << store.status().message();
}

TEST(StoreChecksums, AVersionOneStoreGetsChecksumsWhenOpenedForWriting) {
  TempDir dir;
  const std::string path = dir.File("v1.db");
  BuildStore(path);
  std::vector<std::string> expected;
  {
    auto store = TripleStore::Open({.path = path, .read_only = true});
    ASSERT_TRUE(store.ok());
    expected = testing::Dump(**store);
  }
  Sql(path, "DROP TABLE cage_checksums; UPDATE cage_meta SET value = '1' WHERE key = 'version'");
  auto read_only = TripleStore::Open({.path = path, .read_only = true});
  ASSERT_FALSE(read_only.ok());
  EXPECT_EQ(read_only.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(read_only.status().message().find("written without content checksums"), std::string::npos) << read_only.status().message();
  {
    auto writable = TripleStore::Open({.path = path});
    ASSERT_TRUE(writable.ok()) << writable.status().ToString();
    Batch b;
    b.Add(Node("object_9999"), Node("name"), Term::String("added after the upgrade"));
    ASSERT_TRUE((*writable)->Apply(b).ok());
  }
  auto upgraded = TripleStore::Open({.path = path, .read_only = true});
  ASSERT_TRUE(upgraded.ok()) << upgraded.status().ToString();
  std::vector<std::string> now = testing::Dump(**upgraded);
  EXPECT_EQ(now.size(), expected.size() + 1);
  // And the upgraded store's checksums guard it like a new one's.
  Sql(path, "UPDATE provenances SET source = 'test:chunkX' WHERE source = 'test:chunk3'");
  auto damaged = TripleStore::Open({.path = path, .read_only = true});
  ASSERT_FALSE(damaged.ok());
  EXPECT_NE(damaged.status().message().find("provenances 0-4095 do not match"), std::string::npos) << damaged.status().message();
}

}  // namespace
}  // namespace cage::kg
