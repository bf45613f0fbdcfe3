// IncrementalExamples: after any sequence of changes the kept set equals a full walk
// (ExtractExamples), row for row; a teach re-reads only what it touched.
#include "cage/embeddings/incremental_examples.h"

#include <gtest/gtest.h>

#include <random>
#include <set>
#include <string>
#include <vector>

#include "cage/embeddings/model.h"
#include "cage/embeddings/precedent_walk.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/affordances.h"
#include "cage/kg/vocabulary.h"
#include "example_rows_internal.h"
#include "example_set_compare.h"
#include "toy_graph.h"

namespace cage::embeddings {
namespace {

using testing::BuildToyGraph;
using testing::ExpectSameRows;
using testing::N;
namespace v = kg::vocab;

const kg::Provenance kSrc{kg::Origin::kAsserted, "test"};

// A seeded stream of the changes a fleet makes: teaches (new labels, corrected values, new
// contexts), labels removed, perceived objects with grasps and labels, edits of objects,
// parts and grasps, an import of many labels, a second label for a labelled pair, the
// ontology, and a malformed label fixed again.
class ChangeStream {
 public:
  explicit ChangeStream(kg::TripleStore& store, uint64_t seed) : store_(store), rng_(seed) {}

  // One change; returns what it was.
  std::string Next() {
    kg::Batch b;
    std::string what;
    const int kind = Pick(12);
    auto add = [&](const kg::Term& s, std::string_view p, const kg::Term& o) { b.Add(s, N(std::string(p)), o, kSrc); };
    if (kind <= 2) {  // teach: a new label on a grasp of an object, in an existing or a new context
      const std::string o = Object();
      const std::string ctx = Pick(2) ? ExistingContextOf(o) : NewContext(o, &b);
      const std::string lid = "taught_" + std::to_string(counter_++);
      add(N(lid), v::kContextP, N(ctx));
      add(N(lid), v::kGraspP, N(GraspOf(o)));
      add(N(lid), v::kLabelValue, kg::Term::Integer(Pick(3) - 1));
      what = "teach " + lid + " in " + ctx;
    } else if (kind == 3) {  // correct a label's value
      const kg::Term l = AnyLabel();
      for (const kg::Term& value : store_.Objects(l, N(std::string(v::kLabelValue)))) b.Remove(l, N(std::string(v::kLabelValue)), value);
      add(l, v::kLabelValue, kg::Term::Integer(Pick(3) - 1));
      what = "correct " + l.ToCompact();
    } else if (kind == 4) {  // remove a label
      const kg::Term l = AnyLabel();
      for (const kg::Statement& st : store_.StatementsAbout(l)) b.Remove(st.subject, st.predicate, st.object);
      what = "remove " + l.ToCompact();
    } else if (kind == 5) {  // perceive an object: parts, grasps, a context and some labels
      const std::string o = "perceived_" + std::to_string(counter_++);
      add(N(o), v::kInstanceOf, N(Pick(2) ? "mug" : "bowl"));
      add(N(o), v::kMaterialP, N("ceramic"));
      add(N(o), v::kDescriptor, kg::Term::FloatVector({0.5f, float(Pick(10))}));
      const int parts = Pick(3);  // 0: no parts listed (class defaults for a mug)
      for (int p = 0; p < parts; ++p) {
        add(N(o), v::kHasPart, N(o + "_part_" + std::to_string(p)));
        add(N(o + "_part_" + std::to_string(p)), v::kAffordanceP, N(p == 0 ? "handle" : "contain"));
      }
      const std::string ctx = "ctx_" + o;
      add(N(ctx), v::kTaskP, N("pour"));
      add(N(ctx), v::kObjectP, N(o));
      for (int g = 0; g < 4; ++g) {
        const std::string gid = o + "_grasp_" + std::to_string(g);
        add(N(gid), v::kGraspOf, N(o));
        add(N(gid), v::kGraspIndex, kg::Term::Integer(3 - g));
        if (parts > 0) add(N(gid), v::kOnPart, N(o + "_part_" + std::to_string(g % parts)));
        add(N(gid), v::kDescriptor, kg::Term::FloatVector({float(g), 0.1f, 0.2f}));
        if (g < 3) {
          const std::string lid = "plabel_" + std::to_string(counter_++);
          add(N(lid), v::kContextP, N(ctx));
          add(N(lid), v::kGraspP, N(gid));
          add(N(lid), v::kLabelValue, kg::Term::Integer(g == 0 ? 1 : -1));
        }
      }
      objects_.push_back(o);
      what = "perceive " + o;
    } else if (kind == 6) {  // an object's material, or a part added / removed
      const std::string o = Object();
      if (Pick(2)) {
        for (const kg::Term& m : store_.Objects(N(o), N(std::string(v::kMaterialP)))) b.Remove(N(o), N(std::string(v::kMaterialP)), m);
        add(N(o), v::kMaterialP, N(Pick(2) ? "glass" : "steel"));
        what = "material of " + o;
      } else {
        const auto parts = store_.Objects(N(o), N(std::string(v::kHasPart)));
        if (!parts.empty() && Pick(2)) {
          b.Remove(N(o), N(std::string(v::kHasPart)), parts[Pick(static_cast<int>(parts.size()))]);
          what = "part removed from " + o;
        } else {
          const std::string p = o + "_extra_" + std::to_string(counter_++);
          add(N(o), v::kHasPart, N(p));
          add(N(p), v::kAffordanceP, N("grasp"));
          what = "part added to " + o;
        }
      }
    } else if (kind == 7) {  // a part's material or affordance
      const std::string o = Object();
      const auto parts = store_.Objects(N(o), N(std::string(v::kHasPart)));
      if (parts.empty()) return "nothing (" + o + " lists no parts)";
      const kg::Term& p = parts[Pick(static_cast<int>(parts.size()))];
      if (Pick(2)) add(p, v::kMaterialP, N("rubber"));
      else {
        for (const kg::Term& a : store_.Objects(p, N(std::string(v::kAffordanceP)))) b.Remove(p, N(std::string(v::kAffordanceP)), a);
        add(p, v::kAffordanceP, N(Pick(2) ? "handle" : "blade"));
      }
      what = "part " + p.ToCompact();
    } else if (kind == 8) {  // a grasp: its index, descriptor or part
      const std::string o = Object();
      const std::string g = GraspOf(o);
      const int field = Pick(3);
      const std::string_view p = field == 0 ? v::kGraspIndex : field == 1 ? v::kDescriptor : v::kOnPart;
      for (const kg::Term& old : store_.Objects(N(g), N(std::string(p)))) b.Remove(N(g), N(std::string(p)), old);
      if (field == 0) add(N(g), p, kg::Term::Integer(Pick(40)));
      else if (field == 1) add(N(g), p, kg::Term::FloatVector({float(Pick(5)), 1.0f, 2.0f}));
      else if (auto parts = store_.Objects(N(o), N(std::string(v::kHasPart))); !parts.empty()) add(N(g), p, parts.front());
      what = "grasp " + g + " " + std::string(p);
    } else if (kind == 9) {  // an import: many labels in many contexts at once
      for (int k = 0; k < 12; ++k) {
        const std::string o = Object();
        const std::string ctx = NewContext(o, &b);
        for (int g = 0; g < 2; ++g) {
          const std::string lid = "imported_" + std::to_string(counter_++);
          add(N(lid), v::kContextP, N(ctx));
          add(N(lid), v::kGraspP, N(GraspOf(o)));
          add(N(lid), v::kLabelValue, kg::Term::Integer(Pick(3) - 1));
        }
      }
      what = "import";
    } else if (kind == 10) {  // a second label node for a labelled pair
      const kg::Term l = AnyLabel();
      const auto c = store_.Object(l, N(std::string(v::kContextP)));
      const auto g = store_.Object(l, N(std::string(v::kGraspP)));
      if (!c || !g) return "nothing";
      const std::string lid = "second_" + std::to_string(counter_++);
      add(N(lid), v::kContextP, *c);
      add(N(lid), v::kGraspP, *g);
      add(N(lid), v::kLabelValue, kg::Term::Integer(Pick(3) - 1));
      what = "second label " + lid;
    } else {  // the ontology: class defaults, or a class hierarchy
      if (Pick(2)) add(N("mug"), v::kTypicalPart, N("mug_typical_" + std::to_string(counter_++)));
      else add(N("bowl"), v::kSubClassOf, N("mug"));
      what = "ontology";
    }
    const Status s = store_.Apply(b);
    EXPECT_TRUE(s.ok()) << what << ": " << s.ToString();
    return what;
  }

  int Pick(int n) { return std::uniform_int_distribution<int>(0, n - 1)(rng_); }

 private:
  std::string Object() { return objects_[Pick(static_cast<int>(objects_.size()))]; }
  std::string GraspOf(const std::string& o) {
    const auto grasps = store_.Subjects(N(std::string(v::kGraspOf)), N(o));
    return grasps.empty() ? o + "_grasp_0" : grasps[Pick(static_cast<int>(grasps.size()))].LocalName();
  }
  std::string ExistingContextOf(const std::string& o) {
    const auto ctxs = store_.Subjects(N(std::string(v::kObjectP)), N(o));
    return ctxs.empty() ? "ctx_none" : ctxs[Pick(static_cast<int>(ctxs.size()))].LocalName();
  }
  std::string NewContext(const std::string& o, kg::Batch* b) {
    const std::string ctx = "new_ctx_" + std::to_string(counter_++);
    b->Add(N(ctx), N(std::string(v::kTaskP)), N(Pick(2) ? "handover" : "scoop"), kSrc);
    if (Pick(2)) b->Add(N(ctx), N(std::string(v::kStateP)), N("full"), kSrc);
    b->Add(N(ctx), N(std::string(v::kObjectP)), N(o), kSrc);
    return ctx;
  }
  kg::Term AnyLabel() {
    std::vector<kg::Term> all;
    store_.Match(std::nullopt, store_.Lookup(N(std::string(v::kLabelValue))), std::nullopt, [&](const kg::EncodedTriple& t) {
      all.push_back(store_.term(t.s));
      return true;
    });
    return all[Pick(static_cast<int>(all.size()))];
  }

  kg::TripleStore& store_;
  std::mt19937_64 rng_;
  int counter_ = 0;
  std::vector<std::string> objects_ = {"mug_1", "mug_2", "knife_1", "knife_2", "pan_1", "pan_2"};
};

// Chunks of a few rows for the kept sets a test makes (its chunks split, merge and shift as they
// would at scale), the usual size again after it.
class SmallChunks {
 public:
  explicit SmallChunks(size_t rows) { ChunkedRows::SetChunkRowsForTesting(rows); }
  ~SmallChunks() { ChunkedRows::SetChunkRowsForTesting(0); }
};

// A chunked kept set's snapshot row for row as a full walk, read through its accessors (each
// row's chunk found by the row table) and as one set (Flatten: the context groups too).
void ExpectSameSnapshot(const ExampleRows& got, const ExampleSet& want, const std::string& step) {
  ASSERT_EQ(got.size(), want.size()) << step;
  for (size_t r = 0; r < want.size(); ++r) {
    ASSERT_EQ(got.example(r).context, want.examples[r].context) << step << ", row " << r;
    ASSERT_EQ(got.example(r).label, want.examples[r].label) << step << ", row " << r;
    ASSERT_EQ(got.grasp_of(r).grasp, want.grasp_of(r).grasp) << step << ", row " << r;
    ASSERT_EQ(got.object_of(r).object, want.object_of(r).object) << step << ", row " << r;
  }
  ExpectSameRows(got.Flatten(), want, step, /*facts=*/false);
}

// With the facts kept (seeds 1-3), without (4-6: the rows alike, no facts), and chunked (7-9:
// chunks of 4 rows, each update's snapshot compared).
TEST(IncrementalExamples, EqualsAFullWalkAfterASeededStreamOfChanges) {
  for (uint64_t seed : {1u, 2u, 3u, 4u, 5u, 6u, 7u, 8u, 9u}) {
    const bool facts = seed <= 3, chunked = seed >= 7;
    SmallChunks small(4);
    auto store = kg::TripleStore::InMemory(/*validate=*/false);
    BuildToyGraph(*store, 2);
    kg::Batch ontology;
    kg::AddAffordanceOntology(&ontology);
    ASSERT_TRUE(store->Apply(ontology).ok());
    auto examples = IncrementalExamples::Extract(*store, {}, nullptr, facts ? KeptFacts::kAll : KeptFacts::kNone,
                                                 chunked ? KeptLayout::kChunked : KeptLayout::kFlat);
    ASSERT_TRUE(examples.ok()) << examples.status().ToString();
    std::shared_ptr<const ExampleRows> held;  // chunked: the last snapshot, held across the next update
    auto twin = IncrementalExamples::Extract(*store);  // chunked: a flat one, whose changed rows are the same
    ASSERT_TRUE(twin.ok());
    ChangeStream stream(*store, seed);
    size_t incremental = 0, full = 0;
    for (int step = 0; step < 60; ++step) {
      const std::string what = stream.Next();
      auto update = (*examples)->Update(*store);
      ASSERT_TRUE(update.ok()) << what << ": " << update.status().ToString();
      (update->full ? full : incremental) += 1;
      if (chunked) {
        auto flat = (*twin)->Update(*store);
        ASSERT_TRUE(flat.ok()) << what;
        EXPECT_EQ(update->changed_rows, flat->changed_rows) << what;
        EXPECT_EQ(update->full, flat->full) << what;
      }
      auto want = ExtractExamples(*store);
      ASSERT_TRUE(want.ok()) << want.status().ToString();
      const std::string where = "seed " + std::to_string(seed) + ", step " + std::to_string(step) + " (" + what + ")";
      if (chunked) {
        held = (*examples)->Share();
        ExpectSameSnapshot(*held, *want, where);
        EXPECT_EQ((*examples)->set().size(), 0u) << where;
      } else {
        ExpectSameRows((*examples)->set(), *want, where, facts);
        EXPECT_EQ((*examples)->Share(), nullptr);
      }
      if (::testing::Test::HasFailure()) return;
      for (size_t r : update->changed_rows) ASSERT_LT(r, want->size());
    }
    // Most changes were followed without a full walk (only the ontology's and compaction need one).
    EXPECT_GT(incremental, 3 * full) << "seed " << seed;
  }
}

TEST(IncrementalExamples, ATeachReadsOnlyItsLabelAndNamesItsRow) {
  auto store = kg::TripleStore::InMemory(false);
  BuildToyGraph(*store, 3);
  auto examples = IncrementalExamples::Extract(*store, {}, nullptr, KeptFacts::kAll);
  ASSERT_TRUE(examples.ok());
  const size_t before = (*examples)->set().size();
  // A label in a context new to the graph (as `cage teach` makes one).
  kg::Batch b;
  b.Add(N("taught_ctx"), N(std::string(v::kTaskP)), N("handover"), kSrc);
  b.Add(N("taught_ctx"), N(std::string(v::kObjectP)), N("mug_1"), kSrc);
  b.Add(N("taught_x"), N(std::string(v::kContextP)), N("taught_ctx"), kSrc);
  b.Add(N("taught_x"), N(std::string(v::kGraspP)), N("mug_1_grasp_5"), kSrc);
  b.Add(N("taught_x"), N(std::string(v::kLabelValue)), kg::Term::Integer(-1), kSrc);
  b.Add(N("taught_x"), N(std::string(v::kSource)), kg::Term::String("teach:x"), kSrc);
  ASSERT_TRUE(store->Apply(b).ok());
  auto update = (*examples)->Update(*store);
  ASSERT_TRUE(update.ok());
  EXPECT_FALSE(update->full) << update->reason;
  EXPECT_EQ(update->labels, 1u);
  EXPECT_EQ(update->objects + update->grasps, 0u);  // both walked already
  EXPECT_EQ((*examples)->set().size(), before + 1);
  ASSERT_EQ(update->changed_rows.size(), 1u) << update->ToString();
  size_t row = update->changed_rows.front();
  EXPECT_EQ((*examples)->set().grasp_of(row).grasp, "cage:mug_1_grasp_5");
  EXPECT_EQ(store->term((*examples)->labels_of(row).front()).LocalName(), "taught_x");
  EXPECT_EQ((*examples)->set().examples[row].label, -1);
  auto want = ExtractExamples(*store);
  ASSERT_TRUE(want.ok());
  ExpectSameRows((*examples)->set(), *want, "after the teach");

  // A correction: the label's value replaced.
  kg::Batch fix;
  fix.Remove(N("taught_x"), N(std::string(v::kLabelValue)), kg::Term::Integer(-1));
  fix.Add(N("taught_x"), N(std::string(v::kLabelValue)), kg::Term::Integer(1), kSrc);
  ASSERT_TRUE(store->Apply(fix).ok());
  update = (*examples)->Update(*store);
  ASSERT_TRUE(update.ok());
  ASSERT_EQ(update->changed_rows.size(), 1u) << update->ToString();
  row = update->changed_rows.front();
  EXPECT_EQ((*examples)->set().examples[row].label, 1);
  EXPECT_EQ((*examples)->set().size(), before + 1);
}

// A snapshot (what PrecedentWalk hands its rankers) never changes while the kept set moves on.
TEST(IncrementalExamples, ASnapshotKeepsItsRowsWhileTheSetMovesOn) {
  SmallChunks small(8);
  auto store = kg::TripleStore::InMemory(false);
  BuildToyGraph(*store, 2);
  auto examples = IncrementalExamples::Extract(*store, {}, nullptr, KeptFacts::kNone, KeptLayout::kChunked);
  ASSERT_TRUE(examples.ok());
  auto before = ExtractExamples(*store);
  ASSERT_TRUE(before.ok());
  std::shared_ptr<const ExampleRows> share = (*examples)->Share();
  ChangeStream stream(*store, 5);
  for (int i = 0; i < 10; ++i) {
    const std::string what = stream.Next();
    ASSERT_TRUE((*examples)->Update(*store).ok()) << what;
  }
  ExpectSameSnapshot(*share, *before, "the snapshot after 10 changes");
  auto now = ExtractExamples(*store);
  ASSERT_TRUE(now.ok());
  ExpectSameSnapshot(*(*examples)->Share(), *now, "the set after 10 changes");
}

// The row chunks of `b` that `a` lacks (copied or made by the updates between them), and the
// rows in them.
std::pair<size_t, size_t> NewChunks(const ExampleRows& a, const ExampleRows& b) {
  std::set<const void*> old, fresh;
  for (size_t r = 0; r < a.size(); ++r) old.insert(a.row_chunk(r));
  size_t rows = 0;
  for (size_t r = 0; r < b.size(); ++r)
    if (!old.count(b.row_chunk(r))) {
      fresh.insert(b.row_chunk(r));
      ++rows;
    }
  return {fresh.size(), rows};
}

// The update after one label while a snapshot is held costs O(change): it leaves the snapshot as
// it was and copies only the chunk of rows the label is in (every other chunk of rows, objects
// and grasps the same object in both); a chunk no snapshot holds is edited in place. A new
// context (rows inserted) and an edited grasp copy one chunk each too, the chunks after the
// insertion shared although their rows moved.
TEST(IncrementalExamples, AnUpdateWhileASnapshotIsHeldCopiesOnlyTheChunksItChanges) {
  SmallChunks small(16);
  auto store = kg::TripleStore::InMemory(false);
  BuildToyGraph(*store, 30);  // 6 objects, 22 contexts, 1,770 rows: chunks of 1 to 2 contexts
  auto examples = IncrementalExamples::Extract(*store, {}, nullptr, KeptFacts::kNone, KeptLayout::kChunked);
  ASSERT_TRUE(examples.ok());
  auto s0 = (*examples)->Share();
  ASSERT_GT(s0->size(), 1000u);
  ASSERT_GT(s0->row_chunks(), 10u);
  const ExampleSet f0 = s0->Flatten();

  // One label corrected: the row of its pair changes, nothing moves.
  const kg::Term label = store->Subjects(N(std::string(v::kGraspP)), N("mug_2_grasp_7")).front();
  const kg::Term old_value = store->Objects(label, N(std::string(v::kLabelValue))).front();
  kg::Batch fix;
  fix.Remove(label, N(std::string(v::kLabelValue)), old_value);
  fix.Add(label, N(std::string(v::kLabelValue)), kg::Term::Integer(old_value.integer() == 1 ? -1 : 1), kSrc);
  ASSERT_TRUE(store->Apply(fix).ok());
  auto update = (*examples)->Update(*store);
  ASSERT_TRUE(update.ok());
  ASSERT_FALSE(update->full) << update->reason;
  ASSERT_EQ(update->changed_rows.size(), 1u);
  const size_t row = update->changed_rows.front();
  auto s1 = (*examples)->Share();
  ExpectSameSnapshot(*s0, f0, "the snapshot held across the update");
  ExpectSameSnapshot(*s1, *ExtractExamples(*store), "after the correction");
  EXPECT_NE(s1->example(row).label, s0->example(row).label);
  for (size_t r = 0; r < s1->size(); ++r)  // the same rows in the same chunks, but the label's
    if (s0->row_chunk(r) != s0->row_chunk(row)) ASSERT_EQ(s1->row_chunk(r), s0->row_chunk(r)) << "row " << r;
  EXPECT_NE(s1->row_chunk(row), s0->row_chunk(row)) << "the held chunk is copied, not edited";
  EXPECT_EQ(NewChunks(*s0, *s1).first, 1u) << "one chunk copied";
  EXPECT_LT(NewChunks(*s0, *s1).second, s1->size() / 10) << "one chunk copied";
  for (size_t i = 0; i < s1->object_count(); ++i) EXPECT_EQ(s1->object_chunk(int(i)), s0->object_chunk(int(i)));
  for (size_t i = 0; i < s1->grasp_count(); ++i) EXPECT_EQ(s1->grasp_chunk(int(i)), s0->grasp_chunk(int(i)));

  // The same label corrected back with no snapshot held but s1: s0 released, its copied chunk
  // (held by s1 only) is copied again, the rest is still shared; then, s1 released too, an
  // update edits its chunk in place.
  s0.reset();
  const void* edited = s1->row_chunk(row);
  s1.reset();
  kg::Batch back;
  back.Remove(label, N(std::string(v::kLabelValue)), store->Objects(label, N(std::string(v::kLabelValue))).front());
  back.Add(label, N(std::string(v::kLabelValue)), old_value, kSrc);
  ASSERT_TRUE(store->Apply(back).ok());
  ASSERT_TRUE((*examples)->Update(*store).ok());
  auto s2 = (*examples)->Share();
  EXPECT_EQ(s2->row_chunk(row), edited) << "no snapshot held it: edited in place";
  ExpectSameSnapshot(*s2, f0, "corrected back");

  // A new context before most others (rows inserted) and a grasp's descriptor edited.
  kg::Batch b;
  b.Add(N("a_taught_ctx"), N(std::string(v::kTaskP)), N("handover"), kSrc);
  b.Add(N("a_taught_ctx"), N(std::string(v::kObjectP)), N("mug_1"), kSrc);
  b.Add(N("a_taught_x"), N(std::string(v::kContextP)), N("a_taught_ctx"), kSrc);
  b.Add(N("a_taught_x"), N(std::string(v::kGraspP)), N("mug_1_grasp_5"), kSrc);
  b.Add(N("a_taught_x"), N(std::string(v::kLabelValue)), kg::Term::Integer(1), kSrc);
  ASSERT_TRUE(store->Apply(b).ok());
  update = (*examples)->Update(*store);
  ASSERT_TRUE(update.ok());
  ASSERT_FALSE(update->full) << update->reason;
  auto s3 = (*examples)->Share();
  ExpectSameSnapshot(*s3, *ExtractExamples(*store), "after a new context");
  ExpectSameSnapshot(*s2, f0, "the snapshot held across the insertion");
  EXPECT_EQ(s3->size(), s2->size() + 1);
  // The chunk it joins copied (and split in two when it grew past twice the chunk size).
  EXPECT_LE(NewChunks(*s2, *s3).first, 2u) << "one chunk copied, the ones after it shared though moved";
  EXPECT_LT(NewChunks(*s2, *s3).second, s3->size() / 10);

  const kg::Term grasp = N("pan_1_grasp_3");
  kg::Batch edit;
  for (const kg::Term& d : store->Objects(grasp, N(std::string(v::kDescriptor)))) edit.Remove(grasp, N(std::string(v::kDescriptor)), d);
  edit.Add(grasp, N(std::string(v::kDescriptor)), kg::Term::FloatVector({9.0f, 9.0f, 9.0f}), kSrc);
  ASSERT_TRUE(store->Apply(edit).ok());
  update = (*examples)->Update(*store);
  ASSERT_TRUE(update.ok());
  ASSERT_FALSE(update->full) << update->reason;
  EXPECT_EQ(update->grasps, 1u);
  auto s4 = (*examples)->Share();
  ExpectSameSnapshot(*s4, *ExtractExamples(*store), "after a grasp edit");
  size_t copied = 0;
  for (size_t i = 0; i < s4->grasp_count(); ++i) copied += s4->grasp_chunk(int(i)) != s3->grasp_chunk(int(i));
  EXPECT_EQ(copied, size_t{1} << ExampleRows::kItemBits) << "one chunk of grasps copied";
  for (size_t i = 0; i < s4->object_count(); ++i) EXPECT_EQ(s4->object_chunk(int(i)), s3->object_chunk(int(i)));
}

TEST(IncrementalExamples, AMalformedLabelIsExtractExamplesErrorAndIsFollowedOnceFixed) {
  auto store = kg::TripleStore::InMemory(false);
  BuildToyGraph(*store, 2);
  auto examples = IncrementalExamples::Extract(*store, {}, nullptr, KeptFacts::kAll);
  ASSERT_TRUE(examples.ok());
  kg::Batch b;
  b.Add(N("broken"), N(std::string(v::kContextP)), N("ctx_cut_knife_1"), kSrc);
  b.Add(N("broken"), N(std::string(v::kLabelValue)), kg::Term::Integer(1), kSrc);
  ASSERT_TRUE(store->Apply(b).ok());
  auto update = (*examples)->Update(*store);
  ASSERT_FALSE(update.ok());
  EXPECT_EQ(update.status().message(), ExtractExamples(*store).status().message());
  kg::Batch fix;
  fix.Add(N("broken"), N(std::string(v::kGraspP)), N("knife_1_grasp_0"), kSrc);
  ASSERT_TRUE(store->Apply(fix).ok());
  update = (*examples)->Update(*store);
  ASSERT_TRUE(update.ok()) << update.status().ToString();
  EXPECT_TRUE(update->full);  // after a failed update
  auto want = ExtractExamples(*store);
  ASSERT_TRUE(want.ok());
  ExpectSameRows((*examples)->set(), *want, "fixed");
}

TEST(IncrementalExamples, AModelTrainedOnTheKeptSetEqualsOneTrainedOnAFullWalk) {
  auto store = kg::TripleStore::InMemory(false);
  BuildToyGraph(*store, 2);
  auto examples = IncrementalExamples::Extract(*store);
  ASSERT_TRUE(examples.ok());
  ChangeStream stream(*store, 9);
  for (int i = 0; i < 20; ++i) {
    stream.Next();
    ASSERT_TRUE((*examples)->Update(*store).ok());
  }
  auto want = ExtractExamples(*store);
  ASSERT_TRUE(want.ok());
  ModelOptions options;
  options.epochs = 3;
  options.class_agnostic_head = false;
  auto a = WideDeepModel::Train((*examples)->set(), options);
  auto b = WideDeepModel::Train(*want, options);
  ASSERT_TRUE(a.ok() && b.ok());
  auto pa = (*a)->Predict((*examples)->set(), std::vector<size_t>{0, 1, 2, 3});
  auto pb = (*b)->Predict(*want, std::vector<size_t>{0, 1, 2, 3});
  ASSERT_TRUE(pa.ok() && pb.ok());
  EXPECT_TRUE(*pa == *pb);  // bitwise: the same rows in the same order
}


// A ranker built on a shared PrecedentWalk explains with the same precedents as one that walks
// the store itself; after a teach the next ranker's snapshot is the walk brought up to date (not
// walked again), and an unchanged graph gives the same snapshot.
TEST(PrecedentWalk, RankersShareItAndANewOneReadsOnlyTheChange) {
  auto store = kg::TripleStore::InMemory(false);
  BuildToyGraph(*store, 2);
  auto set = ExtractExamples(*store);
  ASSERT_TRUE(set.ok());
  ModelOptions options;
  options.epochs = 5;
  auto trained = WideDeepModel::Train(*set, options);
  ASSERT_TRUE(trained.ok());
  std::shared_ptr<const WideDeepModel> model = std::move(trained).value();
  auto walk = std::make_shared<PrecedentWalk>(*store);
  RankRequest request;
  request.task = "pour";
  request.state = "hot";
  request.object.id = "mug_1";
  request.explain = true;
  auto explain = [&](const Ranker& r) {
    auto reply = r.Rank(request);
    EXPECT_TRUE(reply.ok()) << reply.status().ToString();
    std::string text;
    for (const RankedGrasp& g : reply->grasps)
      for (const TraceStep& step : g.trace.steps) text += std::string(step.text) + "\n";
    return text;
  };
  auto alone = Ranker::FromModel(*store, model, "v");
  auto shared = Ranker::FromModel(*store, model, "v", walk);
  ASSERT_TRUE(alone.ok() && shared.ok());
  EXPECT_EQ(explain(**shared), explain(**alone));
  ExampleUpdate update;
  auto same = walk->Snapshot(model->features(), &update);
  ASSERT_TRUE(same.ok());
  EXPECT_EQ(update.reason, "unchanged");

  kg::Batch b;
  b.Add(N("taught_ctx"), N(std::string(v::kTaskP)), N("pour"), kSrc);
  b.Add(N("taught_ctx"), N(std::string(v::kObjectP)), N("mug_2"), kSrc);
  b.Add(N("taught_x"), N(std::string(v::kContextP)), N("taught_ctx"), kSrc);
  b.Add(N("taught_x"), N(std::string(v::kGraspP)), N("mug_2_grasp_0"), kSrc);
  b.Add(N("taught_x"), N(std::string(v::kLabelValue)), kg::Term::Integer(1), kSrc);
  ASSERT_TRUE(store->Apply(b).ok());
  auto after = walk->Snapshot(model->features(), &update);
  ASSERT_TRUE(after.ok());
  EXPECT_FALSE(update.full) << update.reason;
  EXPECT_EQ((*after)->size(), (*same)->size() + 1);
  EXPECT_EQ((*same)->size(), set->size()) << "the old snapshot is kept as it was";
  auto want = ExtractExamples(*store);
  ASSERT_TRUE(want.ok());
  ASSERT_EQ((*after)->size(), want->size());
  ExpectSameSnapshot(**after, *want, "the walk's snapshot after the teach");  // no facts
  auto fresh_alone = Ranker::FromModel(*store, model, "v");
  auto fresh_shared = Ranker::FromModel(*store, model, "v", walk);
  ASSERT_TRUE(fresh_alone.ok() && fresh_shared.ok());
  EXPECT_EQ(explain(**fresh_shared), explain(**fresh_alone));
}

}  // namespace
}  // namespace cage::embeddings
