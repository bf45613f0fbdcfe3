// IncrementalExamples::State: what the kept set of IncrementalExamples
// (cage/embeddings/incremental_examples.h) holds between updates, shared by the update's stages:
// incremental_walk.cc (labels and contexts read into the maps, objects and grasps walked into the
// set), incremental_rows.cc (a touched context's rows rebuilt, spliced in or laid out again) and
// incremental_examples.cc (one update: what changed, the stages in order, the summary).
//
// The state mirrors what ExtractExamples computes, keyed by term id: every label node with its
// (context, grasp), every context a label names with its (grasp, candidate label) pairs, every
// object and grasp walked (its slot in set.objects / set.grasps, its facts when kept, the nodes
// those facts name). A pair's row takes the label ExtractExamples would keep: it sorts the labels by
// (value term, label node) — the order its POS scan reads them — and keeps the first of equal
// pairs, so the winner is the smallest (value term id, label id).
//
// Rows are laid out as ExtractExamples lays them out: contexts by IRI, a context's rows by
// (cage:graspIndex, grasp IRI). An update rebuilds the blocks of the contexts it touched and
// splices them in (flat, a few: each splice moves the rows after it once; chunked, any number:
// a splice edits one chunk, ChunkedRows), or lays every row out again in one pass (flat, many).
//
// Memory (why the containers are what they are): at SG14000-R x100 (896,000 rows, 10^6 terms)
// node-based maps cost more than the rows. Labels are a vector indexed by term id (8 bytes a
// term), a context's pairs and an item's users sorted vectors, and the facts (a kg::Statement
// per fact, descriptor vectors included) are dropped after each walk unless asked for
// (KeptFacts::kAll): a kept set then costs about its rows (docs/model.md, "Incremental
// extraction").
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

#include "cage/embeddings/incremental_examples.h"
#include "example_rows_internal.h"
#include "features_internal.h"

namespace cage::embeddings::incremental {

using kg::TermId;

// More touched contexts than this: lay every row out again instead of splicing block by block.
constexpr size_t kSpliceLimit = 8;

// One (label node, value) of a (context, grasp) pair.
struct Candidate {
  TermId value_term = 0;
  TermId label = 0;
  int value = 0;
};
inline bool Before(const Candidate& a, const Candidate& b) {
  return a.value_term != b.value_term ? a.value_term < b.value_term : a.label < b.label;
}

enum ItemKind : uint64_t { kObjectItem = 0, kGraspItem = 1 };

constexpr TermId kNoTerm = UINT32_MAX;

// A sorted vector of ids as a set (a grasp's or an object's users: a few dozen at most).
inline void InsertSorted(std::vector<TermId>& v, TermId x) {
  auto it = std::lower_bound(v.begin(), v.end(), x);
  if (it == v.end() || *it != x) v.insert(it, x);
}
inline void EraseSorted(std::vector<TermId>& v, TermId x) {
  auto it = std::lower_bound(v.begin(), v.end(), x);
  if (it != v.end() && *it == x) v.erase(it);
}

}  // namespace cage::embeddings::incremental

namespace cage::embeddings {

using namespace incremental;

struct IncrementalExamples::State {
  FeatureOptions options;
  bool keep_facts = false;
  // The kept set. Flat (KeptLayout::kFlat): its rows, groups, objects and grasps in `set`.
  // Chunked: in `chunks`, shared by Share() (`set` holds the options and the facts only; the
  // walk of an object or a grasp writes into `walked`, moved into chunks).
  bool chunked = false;
  ExampleSet kept;
  ExampleSet* set = &kept;
  ChunkedRows chunks;
  ExampleSet walked;
  // This update's fact pool: de-duplicates within one update only, since a pool keys a vector
  // literal by subject and predicate and ignores provenance, and both may have changed since.
  // It fills set.facts when the facts are kept, else `scratch` (emptied after the update).
  FactPool* pool = nullptr;
  const std::vector<kg::Statement>* pooled = nullptr;
  std::vector<kg::Statement> scratch;
  std::vector<std::pair<TermId, TermId>> row_pair;  // per row of set.examples: its (context, grasp)
  std::vector<TermId> block_context;  // per set.contexts entry: its context node
  uint64_t version = 0;
  bool broken = true;                 // walk everything at the next Update
  size_t facts_at_full = 0;

  struct Label {
    TermId context = kNoTerm, grasp = kNoTerm;  // kNoTerm: not a (well-formed) label
  };
  std::vector<Label> labels;              // by term id: every well-formed label node
  std::unordered_set<TermId> bad_labels;  // a value without context or grasp, or not -1/0/1
  bool IsLabel(TermId l) const { return l < labels.size() && labels[l].context != kNoTerm; }

  struct Context {
    std::string task, state;
    TermId object = 0;
    bool valid = false;  // has a task and an object
    std::vector<uint32_t> facts;
    std::vector<std::pair<TermId, Candidate>> pairs;  // (grasp, candidate), sorted by grasp
    // The candidates of grasp g: [first, second).
    auto Pair(TermId g) {
      return std::equal_range(pairs.begin(), pairs.end(), std::pair<TermId, Candidate>{g, {}},
                              [](const auto& a, const auto& b) { return a.first < b.first; });
    }
  };
  std::unordered_map<TermId, Context> contexts;  // every context a well-formed label names
  std::unordered_set<TermId> bad_contexts;

  struct Item {
    int index = -1;        // into set.objects / set.grasps
    int grasp_index = -1;  // grasps: cage:graspIndex
    std::vector<uint32_t> facts;  // when kept
    std::vector<TermId> deps;     // sorted: the nodes its facts name (kept, never dropped)
    std::vector<TermId> users;    // sorted: contexts that use it
  };
  std::unordered_map<TermId, Item> objects, grasps;
  std::unordered_map<TermId, std::vector<uint64_t>> dependents;  // node -> kind << 32 | item
  // Objects and grasps some context uses and set holds (compaction's measure), moved by the items
  // an update touches (was_live: their liveness before it), not counted again over every item.
  size_t live_objects = 0, live_grasps = 0;
  std::unordered_map<TermId, bool> was_live_objects, was_live_grasps;
  static bool Live(const Item& item) { return !item.users.empty() && item.index >= 0; }
  // Before an item's users or index change.
  void Touch(std::unordered_map<TermId, bool>& was_live, TermId id, const Item& item) { was_live.try_emplace(id, Live(item)); }
  void AddUser(std::unordered_map<TermId, bool>& was_live, TermId id, Item& item, TermId c) {
    Touch(was_live, id, item);
    InsertSorted(item.users, c);
  }
  void DropUser(std::unordered_map<TermId, bool>& was_live, TermId id, Item& item, TermId c) {
    Touch(was_live, id, item);
    EraseSorted(item.users, c);
  }
  // After an update: the counts moved by what it touched (after a full walk, counted).
  void CountLive(bool full);  // incremental_examples.cc

  // Terms the update needs, looked up once per store.
  struct Ids {
    std::optional<TermId> label_value, context_p, grasp_p, graspof;
    std::vector<TermId> ontology;  // subClassOf, typicalPart, affords, subKindOf
    std::optional<TermId> basic;
  } ids;

  // This update's work.
  std::unordered_set<TermId> dirty_labels, dirty_contexts, dirty_objects, dirty_grasps, blocks;
  ExampleUpdate summary;

  void LookupIds(const kg::TripleStore& store);  // incremental_examples.cc

  const std::string& Text(const kg::TripleStore& store, TermId id) const { return store.term(id).text(); }

  // ---- Labels and contexts (the maps only; set is not touched): incremental_walk.cc -----------
  void DropLabel(TermId l);
  void ReadLabel(const kg::TripleStore& store, TermId l);
  void ReadContext(const kg::TripleStore& store, TermId c);

  // ---- Objects and grasps (written into set): incremental_walk.cc -----------------------------
  // The nodes `facts` (of this update's pool) name (subjects and IRI objects, not predicates),
  // plus `self` and `extra`, registered as dependents of `key`; the facts kept in `item` if asked.
  void Depend(const kg::TripleStore& store, uint64_t key, Item& item, std::vector<uint32_t> facts, TermId self,
              std::optional<TermId> extra);

  Status WalkObjectInto(const kg::TripleStore& store, TermId o);
  Status WalkGraspInto(const kg::TripleStore& store, TermId g);

  // ---- Rows: incremental_rows.cc --------------------------------------------------------------
  // The rows of context `c` as ExtractExamples makes them (empty when no label names it), and
  // per row whether this update changed it.
  void BuildBlock(const kg::TripleStore& store, TermId c, std::vector<Example>* rows, std::vector<std::pair<TermId, TermId>>* row_labels,
                  std::vector<bool>* changed) const;

  ContextGroup Group(size_t first, const std::vector<Example>& rows) const;

  // Where context c's block is in set.contexts (block_context), or would be.
  size_t BlockPosition(const kg::TripleStore& store, TermId c) const;

  // Replaces context c's block by its rows now (few touched contexts).
  void Splice(const kg::TripleStore& store, TermId c, std::unordered_map<TermId, std::vector<bool>>* changed);

  // Lays every row out again: untouched blocks moved, touched ones rebuilt (many touched).
  void LayOut(const kg::TripleStore& store, std::unordered_map<TermId, std::vector<bool>>* changed);

  // ---- One update: incremental_examples.cc ----------------------------------------------------
  void Reset();

  // Which labels, contexts, objects and grasps `changes` touch; false: walk everything (why in
  // summary.reason).
  bool Classify(const kg::GraphChanges& changes);

  Status Apply(const kg::TripleStore& store, bool full);

  size_t Rows() const { return chunked ? chunks.size() : set->size(); }

  StatusOr<ExampleUpdate> Run(const kg::TripleStore& store, bool first);
};

}  // namespace cage::embeddings
