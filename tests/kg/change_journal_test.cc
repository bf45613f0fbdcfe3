// TripleStore::graph_version / ChangesSince (kg/src/change_journal_internal.h): what each merge
// added and removed, from any version still kept; nullopt past a reload or a change too big.
#include <gtest/gtest.h>

#include <filesystem>
#include <unistd.h>

#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"

namespace cage::kg {
namespace {

Term N(const std::string& s) { return vocab::Node(s); }

TEST(ChangeJournal, SaysWhatEachApplyAddedAndRemovedSinceAnyVersion) {
  auto store = TripleStore::InMemory(false);
  const uint64_t v0 = store->graph_version();
  Batch a;
  a.Add(N("x"), N("p"), N("y"));
  a.Add(N("x"), N("p"), N("z"));
  ASSERT_TRUE(store->Apply(a).ok());
  const uint64_t v1 = store->graph_version();
  EXPECT_EQ(v1, v0 + 1);
  Batch b;
  b.Remove(N("x"), N("p"), N("y"));
  b.Add(N("w"), N("p"), N("y"));
  ASSERT_TRUE(store->Apply(b).ok());
  Batch same;  // already there: no merge, no version
  same.Add(N("w"), N("p"), N("y"));
  ASSERT_TRUE(store->Apply(same).ok());
  EXPECT_EQ(store->graph_version(), v1 + 1);

  auto all = store->ChangesSince(v0);
  ASSERT_TRUE(all.has_value());
  EXPECT_EQ(all->to_version, v1 + 1);
  EXPECT_EQ(all->added.size(), 3u);
  EXPECT_EQ(all->removed.size(), 1u);
  auto last = store->ChangesSince(v1);
  ASSERT_TRUE(last.has_value());
  ASSERT_EQ(last->added.size(), 1u);
  ASSERT_EQ(last->removed.size(), 1u);
  EXPECT_EQ(store->term(last->added[0].s), N("w"));
  EXPECT_EQ(store->term(last->removed[0].o), N("y"));
  EXPECT_EQ(store->ChangesSince(store->graph_version())->size(), 0u);
  EXPECT_FALSE(store->ChangesSince(store->graph_version() + 1).has_value()) << "a version it never had";
}

TEST(ChangeJournal, AChangeTooBigForTheJournalForgetsWhatCameBefore) {
  auto store = TripleStore::InMemory(false);
  Batch small;
  small.Add(N("a"), N("p"), N("b"));
  ASSERT_TRUE(store->Apply(small).ok());
  const uint64_t before = store->graph_version();
  Batch big;
  for (size_t i = 0; i <= (size_t{1} << 19); ++i) big.Add(N("s" + std::to_string(i)), N("p"), Term::Integer(static_cast<int64_t>(i)));
  ASSERT_TRUE(store->Apply(big).ok());
  EXPECT_FALSE(store->ChangesSince(before).has_value());
  EXPECT_TRUE(store->ChangesSince(store->graph_version()).has_value());
}

TEST(ChangeJournal, OthersCommitsMergedByRefreshAreInIt) {
  const std::string path = (std::filesystem::temp_directory_path() / ("cage_journal_" + std::to_string(getpid()) + ".db")).string();
  ASSERT_TRUE(DropStore(path).ok());
  auto reader = TripleStore::Open({.path = path, .validate = false});
  auto writer = TripleStore::Open({.path = path, .validate = false});
  ASSERT_TRUE(reader.ok() && writer.ok());
  const uint64_t v = (*reader)->graph_version();
  Batch b;
  b.Add(N("x"), N("p"), N("y"));
  ASSERT_TRUE((*writer)->Apply(b).ok());
  ASSERT_TRUE((*reader)->Refresh().ok());
  auto changes = (*reader)->ChangesSince(v);
  ASSERT_TRUE(changes.has_value());
  ASSERT_EQ(changes->added.size(), 1u);
  EXPECT_EQ((*reader)->term(changes->added[0].s), N("x"));
  reader->reset();
  writer->reset();
  ASSERT_TRUE(DropStore(path).ok());
}

}  // namespace
}  // namespace cage::kg
