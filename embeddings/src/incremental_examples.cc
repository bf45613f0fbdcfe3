// IncrementalExamples (cage/embeddings/incremental_examples.h): the training walk's rows kept
// per context block, re-read where the store's change journal says a change landed.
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
#include "cage/embeddings/incremental_examples.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <iterator>
#include <unordered_map>
#include <unordered_set>

#include "example_rows_internal.h"
#include "features_internal.h"

namespace cage::embeddings {

namespace {

using kg::TermId;

// More touched contexts than this: lay every row out again instead of splicing block by block.
constexpr size_t kSpliceLimit = 8;

// One (label node, value) of a (context, grasp) pair.
struct Candidate {
  TermId value_term = 0;
  TermId label = 0;
  int value = 0;
};
bool Before(const Candidate& a, const Candidate& b) {
  return a.value_term != b.value_term ? a.value_term < b.value_term : a.label < b.label;
}

enum ItemKind : uint64_t { kObjectItem = 0, kGraspItem = 1 };

constexpr TermId kNoTerm = UINT32_MAX;

// A sorted vector of ids as a set (a grasp's or an object's users: a few dozen at most).
void InsertSorted(std::vector<TermId>& v, TermId x) {
  auto it = std::lower_bound(v.begin(), v.end(), x);
  if (it == v.end() || *it != x) v.insert(it, x);
}
void EraseSorted(std::vector<TermId>& v, TermId x) {
  auto it = std::lower_bound(v.begin(), v.end(), x);
  if (it != v.end() && *it == x) v.erase(it);
}

}  // namespace

std::string ExampleUpdate::ToString() const {
  char buf[320];
  std::snprintf(buf, sizeof buf,
                "%s%s%s: %zu changed triple(s); re-read %zu label(s), %zu context(s), %zu object(s), %zu grasp(s); "
                "%zu -> %zu rows (%zu changed) in %.1f ms",
                full ? "full walk (" : "incremental", full ? reason.c_str() : "", full ? ")" : "", changed_triples, labels,
                contexts, objects, grasps, rows_before, rows_after, changed_rows.size(), seconds * 1e3);
  return buf;
}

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
  void CountLive(bool full) {
    if (full) {
      live_objects = live_grasps = 0;
      for (const auto& [o, item] : objects) live_objects += Live(item);
      for (const auto& [g, item] : grasps) live_grasps += Live(item);
    } else {
      for (const auto& [o, before] : was_live_objects) live_objects += Live(objects.at(o)) - static_cast<size_t>(before);
      for (const auto& [g, before] : was_live_grasps) live_grasps += Live(grasps.at(g)) - static_cast<size_t>(before);
    }
    was_live_objects = {};
    was_live_grasps = {};
  }

  // Terms the update needs, looked up once per store.
  struct Ids {
    std::optional<TermId> label_value, context_p, grasp_p, graspof;
    std::vector<TermId> ontology;  // subClassOf, typicalPart, affords, subKindOf
    std::optional<TermId> basic;
  } ids;

  // This update's work.
  std::unordered_set<TermId> dirty_labels, dirty_contexts, dirty_objects, dirty_grasps, blocks;
  ExampleUpdate summary;

  void LookupIds(const kg::TripleStore& store) {
    ids.label_value = store.Lookup(vocab::Node(vocab::kLabelValue));
    ids.context_p = store.Lookup(vocab::Node(vocab::kContextP));
    ids.grasp_p = store.Lookup(vocab::Node(vocab::kGraspP));
    ids.graspof = store.Lookup(vocab::Node(vocab::kGraspOf));
    ids.ontology.clear();
    for (std::string_view p : {vocab::kSubClassOf, vocab::kTypicalPart, std::string_view("affords"), std::string_view("subKindOf")})
      if (auto id = store.Lookup(vocab::Node(p))) ids.ontology.push_back(*id);
    ids.basic = store.Lookup(vocab::Node("BasicAffordance"));
  }

  const std::string& Text(const kg::TripleStore& store, TermId id) const { return store.term(id).text(); }

  // ---- Labels and contexts (the maps only; set is not touched) ---------------------------
  void DropLabel(TermId l) {
    if (!IsLabel(l)) return;
    const Label label = labels[l];
    labels[l] = Label{};
    auto cit = contexts.find(label.context);
    if (cit == contexts.end()) return;
    auto [lo, hi] = cit->second.Pair(label.grasp);
    if (lo != hi) {
      const auto end = std::remove_if(lo, hi, [&](const auto& c) { return c.second.label == l; });
      const bool emptied = end == lo;
      cit->second.pairs.erase(end, hi);
      if (emptied)
        if (auto git = grasps.find(label.grasp); git != grasps.end()) DropUser(was_live_grasps, label.grasp, git->second, label.context);
    }
    blocks.insert(label.context);
  }

  void ReadLabel(const kg::TripleStore& store, TermId l) {
    DropLabel(l);
    bad_labels.erase(l);
    if (!ids.label_value) return;
    Label label;
    std::vector<std::pair<TermId, int>> values;  // (value term, value)
    bool bad = false;
    store.Match(l, *ids.label_value, std::nullopt, [&](const kg::EncodedTriple& t) {
      const kg::Term& v = store.term(t.o);
      if (v.kind() != kg::TermKind::kInteger || v.integer() < -1 || v.integer() > 1) bad = true;
      else values.emplace_back(t.o, static_cast<int>(v.integer()));
      return true;
    });
    if (values.empty() && !bad) return;  // not a label (no cage:label value)
    const kg::Term& node = store.term(l);
    auto ctx = store.Object(node, vocab::Node(vocab::kContextP));
    auto grasp = store.Object(node, vocab::Node(vocab::kGraspP));
    if (bad || !ctx || !grasp) {
      bad_labels.insert(l);
      return;
    }
    label.context = *store.Lookup(*ctx);
    label.grasp = *store.Lookup(*grasp);
    auto [cit, fresh] = contexts.try_emplace(label.context);
    if (fresh) dirty_contexts.insert(label.context);
    auto& pairs = cit->second.pairs;
    auto at = cit->second.Pair(label.grasp).second;
    for (const auto& [term, value] : values) at = pairs.insert(at, {label.grasp, Candidate{term, l, value}}) + 1;
    auto [git, new_grasp] = grasps.try_emplace(label.grasp);
    if (new_grasp || git->second.users.empty()) dirty_grasps.insert(label.grasp);  // unused ones are not kept current
    AddUser(was_live_grasps, label.grasp, git->second, label.context);
    blocks.insert(label.context);
    if (labels.size() <= l) {
      // A quarter more than the terms now: each teach makes new terms, and growing a vector of
      // every term (8 bytes each) by doubling copied 35 MB at SG14000-R x100 on the first one.
      if (labels.capacity() <= l) labels.reserve(store.term_count() + store.term_count() / 4);
      labels.resize(store.term_count(), Label{});
    }
    labels[l] = label;
  }

  void ReadContext(const kg::TripleStore& store, TermId c) {
    blocks.insert(c);
    auto it = contexts.find(c);
    if (it == contexts.end()) return;
    Context& ctx = it->second;
    if (ctx.pairs.empty()) {  // no label names it any more
      if (auto oit = objects.find(ctx.object); oit != objects.end()) DropUser(was_live_objects, ctx.object, oit->second, c);
      bad_contexts.erase(c);
      contexts.erase(it);
      return;
    }
    const kg::Term& node = store.term(c);
    auto task = FirstStatement(store, node, vocab::Node(vocab::kTaskP));
    auto object = FirstStatement(store, node, vocab::Node(vocab::kObjectP));
    if (auto oit = objects.find(ctx.object); ctx.object && oit != objects.end()) DropUser(was_live_objects, ctx.object, oit->second, c);
    ctx.facts.clear();
    ctx.state.clear();
    ctx.valid = task && object;
    if (!ctx.valid) {
      ctx.object = 0;
      bad_contexts.insert(c);
      return;
    }
    bad_contexts.erase(c);
    ctx.task = LocalOf(task->object);
    if (keep_facts) ctx.facts.push_back(pool->Add(*task));
    if (auto state = FirstStatement(store, node, vocab::Node(vocab::kStateP))) {
      ctx.state = LocalOf(state->object);
      if (keep_facts) ctx.facts.push_back(pool->Add(*state));
    }
    if (keep_facts) ctx.facts.push_back(pool->Add(*object));
    ctx.object = *store.Lookup(object->object);
    auto [oit, fresh] = objects.try_emplace(ctx.object);
    if (fresh || oit->second.users.empty()) dirty_objects.insert(ctx.object);  // unused ones are not kept current
    AddUser(was_live_objects, ctx.object, oit->second, c);
  }

  // ---- Objects and grasps (written into set) ---------------------------------------------
  // The nodes `facts` (of this update's pool) name (subjects and IRI objects, not predicates),
  // plus `self` and `extra`, registered as dependents of `key`; the facts kept in `item` if asked.
  void Depend(const kg::TripleStore& store, uint64_t key, Item& item, std::vector<uint32_t> facts, TermId self,
              std::optional<TermId> extra) {
    std::vector<TermId> deps{self};
    if (extra) deps.push_back(*extra);
    for (uint32_t f : facts) {
      const kg::Statement& st = (*pooled)[f];
      for (const kg::Term* t : {&st.subject, &st.object})
        if (t->kind() == kg::TermKind::kIri)
          if (auto id = store.Lookup(*t)) deps.push_back(*id);
    }
    std::sort(deps.begin(), deps.end());
    deps.erase(std::unique(deps.begin(), deps.end()), deps.end());
    std::vector<TermId> added;
    std::set_difference(deps.begin(), deps.end(), item.deps.begin(), item.deps.end(), std::back_inserter(added));
    for (TermId d : added) dependents[d].push_back(key);
    if (!added.empty()) {
      std::vector<TermId> all;
      std::set_union(deps.begin(), deps.end(), item.deps.begin(), item.deps.end(), std::back_inserter(all));
      item.deps = std::move(all);
    }
    if (keep_facts) item.facts = std::move(facts);
  }

  Status WalkObjectInto(const kg::TripleStore& store, TermId o) {
    Item& item = objects.at(o);
    if (item.users.empty()) return Status::Ok();  // walked when a context uses it again
    CAGE_ASSIGN_OR_RETURN(ObjectEntry entry, WalkObject(store, store.term(o), options, *pool, chunked ? walked : *set));
    Touch(was_live_objects, o, item);
    if (chunked) {
      item.index = chunks.PutObject(item.index, std::move(walked.objects.back()));
      walked.objects.clear();
    } else if (item.index >= 0) {
      set->objects[item.index] = std::move(set->objects.back());
      set->objects.pop_back();
    } else {
      item.index = entry.index;
    }
    Depend(store, kObjectItem << 32 | o, item, std::move(entry.facts), o, std::nullopt);
    ++summary.objects;
    blocks.insert(item.users.begin(), item.users.end());
    return Status::Ok();
  }

  Status WalkGraspInto(const kg::TripleStore& store, TermId g) {
    Item& item = grasps.at(g);
    if (item.users.empty()) return Status::Ok();
    const kg::Term& node = store.term(g);
    CAGE_ASSIGN_OR_RETURN(GraspEntry entry, WalkGrasp(store, node, options, *pool, chunked ? walked : *set));
    Touch(was_live_grasps, g, item);
    if (chunked) {
      item.index = chunks.PutGrasp(item.index, std::move(walked.grasps.back()));
      walked.grasps.clear();
    } else if (item.index >= 0) {
      set->grasps[item.index] = std::move(set->grasps.back());
      set->grasps.pop_back();
    } else {
      item.index = entry.index;
    }
    item.grasp_index = entry.grasp_index;
    std::optional<TermId> of;  // its part may inherit this object's material (kg::GraspPart)
    if (auto o = store.Object(node, vocab::Node(vocab::kGraspOf))) of = store.Lookup(*o);
    Depend(store, kGraspItem << 32 | g, item, std::move(entry.facts), g, of);
    ++summary.grasps;
    blocks.insert(item.users.begin(), item.users.end());
    return Status::Ok();
  }

  // ---- Rows ---------------------------------------------------------------------------------
  // The rows of context `c` as ExtractExamples makes them (empty when no label names it), and
  // per row whether this update changed it.
  void BuildBlock(const kg::TripleStore& store, TermId c, std::vector<Example>* rows, std::vector<std::pair<TermId, TermId>>* row_labels,
                  std::vector<bool>* changed) const {
    rows->clear();
    row_labels->clear();
    changed->clear();
    auto cit = contexts.find(c);
    if (cit == contexts.end() || cit->second.pairs.empty()) return;
    const Context& ctx = cit->second;
    const Item& object = objects.at(ctx.object);
    struct Row {
      TermId grasp;
      const Item* item;
      Candidate winner;
      bool label_changed;  // any label of the pair re-read (its winner's value or another's source)
    };
    std::vector<Row> order;
    for (auto lo = ctx.pairs.begin(); lo != ctx.pairs.end();) {
      const TermId g = lo->first;
      Row row{g, &grasps.at(g), lo->second, false};
      for (; lo != ctx.pairs.end() && lo->first == g; ++lo) {
        if (Before(lo->second, row.winner)) row.winner = lo->second;
        row.label_changed |= dirty_labels.count(lo->second.label) > 0;
      }
      order.push_back(row);
    }
    std::sort(order.begin(), order.end(), [&](const Row& a, const Row& b) {
      if (a.item->grasp_index != b.item->grasp_index) return a.item->grasp_index < b.item->grasp_index;
      return Text(store, a.grasp) < Text(store, b.grasp);
    });
    const std::string context = kg::Term::Iri(Text(store, c)).ToCompact();
    const bool context_changed = dirty_contexts.count(c) || dirty_objects.count(ctx.object);
    for (const Row& r : order) {
      Example e;
      e.context = context;
      e.label = r.winner.value;
      e.task = ctx.task;
      e.state = ctx.state;
      e.object = object.index;
      e.grasp = r.item->index;
      if (keep_facts) {
        e.facts.reserve(ctx.facts.size() + object.facts.size() + r.item->facts.size());
        e.facts = ctx.facts;
        e.facts.insert(e.facts.end(), object.facts.begin(), object.facts.end());
        e.facts.insert(e.facts.end(), r.item->facts.begin(), r.item->facts.end());
      }
      rows->push_back(std::move(e));
      row_labels->push_back({c, r.grasp});
      changed->push_back(context_changed || r.label_changed || dirty_grasps.count(r.grasp));
    }
  }

  ContextGroup Group(size_t first, const std::vector<Example>& rows) const {
    ContextGroup g;
    g.context = rows.front().context;
    g.task = rows.front().task;
    g.state = rows.front().state;
    g.object = rows.front().object;
    g.rows.resize(rows.size());
    for (size_t i = 0; i < rows.size(); ++i) g.rows[i] = first + i;
    return g;
  }

  // Where context c's block is in set.contexts (block_context), or would be.
  size_t BlockPosition(const kg::TripleStore& store, TermId c) const {
    const std::string& text = Text(store, c);
    return static_cast<size_t>(std::lower_bound(block_context.begin(), block_context.end(), text,
                                                [&](TermId a, const std::string& t) { return Text(store, a) < t; }) -
                               block_context.begin());
  }

  // Replaces context c's block by its rows now (few touched contexts).
  void Splice(const kg::TripleStore& store, TermId c, std::unordered_map<TermId, std::vector<bool>>* changed) {
    std::vector<Example> rows;
    std::vector<std::pair<TermId, TermId>> labels_of;
    std::vector<bool> flags;
    BuildBlock(store, c, &rows, &labels_of, &flags);
    const size_t p = BlockPosition(store, c);
    const bool exists = p < block_context.size() && block_context[p] == c;
    if (chunked) {  // the chunk of the block edited, the others untouched
      const bool rows_now = !rows.empty();
      chunks.Splice(p, exists, std::move(rows));
      if (exists && !rows_now) block_context.erase(block_context.begin() + static_cast<ptrdiff_t>(p));
      if (!exists && rows_now) block_context.insert(block_context.begin() + static_cast<ptrdiff_t>(p), c);
      if (rows_now) (*changed)[c] = std::move(flags);
      return;
    }
    const size_t begin = exists ? set->contexts[p].rows.front()
                                : (p < set->contexts.size() ? set->contexts[p].rows.front() : set->examples.size());
    const size_t old_n = exists ? set->contexts[p].rows.size() : 0, new_n = rows.size();
    if (new_n > old_n) {
      set->examples.insert(set->examples.begin() + static_cast<ptrdiff_t>(begin + old_n), new_n - old_n, Example{});
      row_pair.insert(row_pair.begin() + static_cast<ptrdiff_t>(begin + old_n), new_n - old_n, {0, 0});
    } else if (new_n < old_n) {
      set->examples.erase(set->examples.begin() + static_cast<ptrdiff_t>(begin + new_n),
                         set->examples.begin() + static_cast<ptrdiff_t>(begin + old_n));
      row_pair.erase(row_pair.begin() + static_cast<ptrdiff_t>(begin + new_n),
                     row_pair.begin() + static_cast<ptrdiff_t>(begin + old_n));
    }
    for (size_t i = 0; i < new_n; ++i) {
      set->examples[begin + i] = std::move(rows[i]);
      row_pair[begin + i] = labels_of[i];
    }
    size_t next = p;
    if (new_n == 0 && exists) {
      set->contexts.erase(set->contexts.begin() + static_cast<ptrdiff_t>(p));
      block_context.erase(block_context.begin() + static_cast<ptrdiff_t>(p));
    } else if (new_n > 0) {
      ContextGroup g;
      g.context = set->examples[begin].context;
      g.task = set->examples[begin].task;
      g.state = set->examples[begin].state;
      g.object = set->examples[begin].object;
      g.rows.resize(new_n);
      for (size_t i = 0; i < new_n; ++i) g.rows[i] = begin + i;
      if (exists) {
        set->contexts[p] = std::move(g);
      } else {
        set->contexts.insert(set->contexts.begin() + static_cast<ptrdiff_t>(p), std::move(g));
        block_context.insert(block_context.begin() + static_cast<ptrdiff_t>(p), c);
      }
      next = p + 1;
      (*changed)[c] = std::move(flags);
    }
    const ptrdiff_t shift = static_cast<ptrdiff_t>(new_n) - static_cast<ptrdiff_t>(old_n);
    if (shift != 0)
      for (size_t q = next; q < set->contexts.size(); ++q)
        for (size_t& r : set->contexts[q].rows) r = static_cast<size_t>(static_cast<ptrdiff_t>(r) + shift);
  }

  // Lays every row out again: untouched blocks moved, touched ones rebuilt (many touched).
  void LayOut(const kg::TripleStore& store, std::unordered_map<TermId, std::vector<bool>>* changed) {
    std::vector<TermId> touched;
    for (TermId c : blocks)
      if (auto it = contexts.find(c); it != contexts.end() && !it->second.pairs.empty()) touched.push_back(c);
    auto by_text = [&](TermId a, TermId b) { return Text(store, a) < Text(store, b); };
    std::sort(touched.begin(), touched.end(), by_text);
    std::vector<TermId> kept;  // untouched blocks, in order, with their old group
    std::vector<size_t> kept_group;
    for (size_t i = 0; i < block_context.size(); ++i)
      if (!blocks.count(block_context[i])) {
        kept.push_back(block_context[i]);
        kept_group.push_back(i);
      }
    std::vector<Example> examples;
    std::vector<std::pair<TermId, TermId>> labels_out;
    std::vector<ContextGroup> groups;
    std::vector<TermId> order;
    // Exactly the rows there will be: a vector grown by doubling keeps up to half its rows
    // again unused (70 MB at SG14000-R x100).
    size_t rows_after = 0;
    for (size_t g : kept_group) rows_after += set->contexts[g].rows.size();
    for (TermId c : touched) {
      const auto& pairs = contexts.at(c).pairs;
      for (size_t k = 0; k < pairs.size(); ++k) rows_after += k == 0 || pairs[k].first != pairs[k - 1].first;
    }
    examples.reserve(rows_after);
    labels_out.reserve(rows_after);
    groups.reserve(kept.size() + touched.size());
    std::vector<Example> rows;
    std::vector<std::pair<TermId, TermId>> row_labels;
    std::vector<bool> flags;
    size_t i = 0, j = 0;
    while (i < kept.size() || j < touched.size()) {
      const bool take_kept = j == touched.size() || (i < kept.size() && by_text(kept[i], touched[j]));
      const size_t first = examples.size();
      if (take_kept) {
        ContextGroup& old = set->contexts[kept_group[i]];
        for (size_t r : old.rows) {
          examples.push_back(std::move(set->examples[r]));
          labels_out.push_back(row_pair[r]);
        }
        for (size_t k = 0; k < old.rows.size(); ++k) old.rows[k] = first + k;
        groups.push_back(std::move(old));
        order.push_back(kept[i++]);
      } else {
        const TermId c = touched[j++];
        BuildBlock(store, c, &rows, &row_labels, &flags);
        if (rows.empty()) continue;
        groups.push_back(Group(first, rows));
        for (size_t k = 0; k < rows.size(); ++k) {
          examples.push_back(std::move(rows[k]));
          labels_out.push_back(row_labels[k]);
        }
        (*changed)[c] = flags;
        order.push_back(c);
      }
    }
    set->examples = std::move(examples);
    set->contexts = std::move(groups);
    row_pair = std::move(labels_out);
    block_context = std::move(order);
  }

  // ---- One update ---------------------------------------------------------------------------
  void Reset() {
    const FeatureOptions keep = options;
    kept = ExampleSet();
    set->options = keep;
    chunks.Clear();  // a snapshot keeps its chunks
    row_pair.clear();
    block_context.clear();
    labels.clear();
    bad_labels.clear();
    contexts.clear();
    bad_contexts.clear();
    objects.clear();
    grasps.clear();
    dependents.clear();
    was_live_objects.clear();
    was_live_grasps.clear();
  }

  // Which labels, contexts, objects and grasps `changes` touch; false: walk everything (why in
  // summary.reason).
  bool Classify(const kg::GraphChanges& changes) {
    auto touch = [&](const kg::EncodedTriple& t) {
      for (TermId p : ids.ontology)
        if (t.p == p) return false;
      if (ids.basic && t.o == *ids.basic) return false;
      if (t.p == ids.label_value || t.p == ids.context_p || t.p == ids.grasp_p || IsLabel(t.s) || bad_labels.count(t.s))
        dirty_labels.insert(t.s);
      if (contexts.count(t.s)) dirty_contexts.insert(t.s);
      if (auto it = dependents.find(t.s); it != dependents.end())
        for (uint64_t key : it->second) ((key >> 32) == kObjectItem ? dirty_objects : dirty_grasps).insert(static_cast<TermId>(key));
      return true;
    };
    for (const auto* list : {&changes.removed, &changes.added})
      for (const kg::EncodedTriple& t : *list)
        if (!touch(t)) {
          summary.reason = "the class or affordance ontology changed";
          return false;
        }
    return true;
  }

  Status Apply(const kg::TripleStore& store, bool full) {
    if (full) {
      if (ids.label_value)
        store.Match(std::nullopt, *ids.label_value, std::nullopt, [&](const kg::EncodedTriple& t) {
          dirty_labels.insert(t.s);
          return true;
        });
    }
    for (TermId l : dirty_labels) ReadLabel(store, l);
    // Every context a changed label names (or named) read again: one no label names any more
    // is dropped. Rows count as changed only for a context whose own triples changed.
    std::unordered_set<TermId> reread(dirty_contexts.begin(), dirty_contexts.end());
    reread.insert(blocks.begin(), blocks.end());
    for (TermId c : reread) ReadContext(store, c);
    summary.labels = dirty_labels.size();
    summary.contexts = reread.size();
    if (!bad_labels.empty() || !bad_contexts.empty()) {
      broken = true;  // the maps ran ahead of set: start again next time
      auto walked = ExtractExamples(store, options);
      if (!walked.ok()) return walked.status();
      return InternalError("incremental extraction: a malformed label or context that ExtractExamples accepts");
    }
    for (TermId o : dirty_objects)
      if (objects.count(o)) CAGE_RETURN_IF_ERROR(WalkObjectInto(store, o));
    for (TermId g : dirty_grasps)
      if (grasps.count(g)) CAGE_RETURN_IF_ERROR(WalkGraspInto(store, g));
    std::unordered_map<TermId, std::vector<bool>> changed;
    if (!chunked && (full || blocks.size() > kSpliceLimit)) {
      LayOut(store, &changed);
    } else {  // chunked: a splice edits one chunk, in order a full walk appends them
      std::vector<TermId> touched(blocks.begin(), blocks.end());
      if (chunked) std::sort(touched.begin(), touched.end(), [&](TermId a, TermId b) { return Text(store, a) < Text(store, b); });
      for (TermId c : touched) Splice(store, c, &changed);
    }
    if (!full)
      for (const auto& [c, flags] : changed) {
        const size_t q = BlockPosition(store, c);  // there: its block has rows (changed holds no empty one)
        for (size_t k = 0; k < flags.size(); ++k)
          if (flags[k]) summary.changed_rows.push_back(chunked ? chunks.BlockStart(q) + k : set->contexts[q].rows[k]);
      }
    std::sort(summary.changed_rows.begin(), summary.changed_rows.end());
    CountLive(full);
    if (full) facts_at_full = set->facts.size();
    broken = false;
    return Status::Ok();
  }

  size_t Rows() const { return chunked ? chunks.size() : set->size(); }

  StatusOr<ExampleUpdate> Run(const kg::TripleStore& store, bool first) {
    const auto start = std::chrono::steady_clock::now();
    summary = ExampleUpdate{};
    summary.rows_before = Rows();
    dirty_labels.clear();
    dirty_contexts.clear();
    dirty_objects.clear();
    dirty_grasps.clear();
    blocks.clear();
    const uint64_t now = store.graph_version();
    LookupIds(store);
    bool full = first || broken;
    summary.reason = first ? "first walk" : "the last update failed";
    if (!full) {
      std::optional<kg::GraphChanges> changes = store.ChangesSince(version);
      if (!changes) {
        full = true;
        summary.reason = "the store cannot say what changed (reloaded, or a change too big for its journal)";
      } else {
        summary.changed_triples = changes->size();
        full = !Classify(*changes);
      }
    }
    // Compaction: more than half of what is kept no longer used.
    const size_t objects_kept = chunked ? chunks.object_count() : set->objects.size();
    const size_t grasps_kept = chunked ? chunks.grasp_count() : set->grasps.size();
    if (!full && (objects_kept > 2 * live_objects + 64 || grasps_kept > 2 * live_grasps + 256 ||
                  set->facts.size() > 2 * facts_at_full + 4096)) {
      full = true;
      summary.reason = "compaction";
    }
    summary.full = full;
    if (full) Reset();
    pooled = keep_facts ? &set->facts : &scratch;
    FactPool local(keep_facts ? &set->facts : &scratch);
    pool = &local;
    const Status applied = Apply(store, full);
    pool = nullptr;
    // What only this update needed (a full walk's sets hold every label), freed: not `= {}`,
    // which clears and keeps the storage.
    scratch = std::vector<kg::Statement>();
    for (auto* ids : {&dirty_labels, &dirty_contexts, &dirty_objects, &dirty_grasps, &blocks})
      *ids = std::unordered_set<TermId>();
    if (!applied.ok()) {
      broken = true;  // the maps may have run ahead of set: start again next time
      return applied;
    }
    version = now;
    summary.rows_after = Rows();
    summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return summary;
  }
};

IncrementalExamples::IncrementalExamples(std::unique_ptr<State> state) : state_(std::move(state)) {}
IncrementalExamples::~IncrementalExamples() = default;

StatusOr<std::unique_ptr<IncrementalExamples>> IncrementalExamples::Extract(const kg::TripleStore& store,
                                                                            const FeatureOptions& options,
                                                                            ExampleUpdate* summary, KeptFacts facts,
                                                                            KeptLayout layout) {
  if (facts == KeptFacts::kAll && layout == KeptLayout::kChunked)
    return InvalidArgumentError("IncrementalExamples: a chunked kept set keeps no facts (its snapshots hold none)");
  auto state = std::make_unique<State>();
  state->options = options;
  state->keep_facts = facts == KeptFacts::kAll;
  state->chunked = layout == KeptLayout::kChunked;
  state->set->options = options;
  CAGE_ASSIGN_OR_RETURN(ExampleUpdate done, state->Run(store, /*first=*/true));
  if (summary) *summary = std::move(done);
  return std::unique_ptr<IncrementalExamples>(new IncrementalExamples(std::move(state)));
}

StatusOr<ExampleUpdate> IncrementalExamples::Update(const kg::TripleStore& store) { return state_->Run(store, false); }

const ExampleSet& IncrementalExamples::set() const { return *state_->set; }
std::shared_ptr<const ExampleRows> IncrementalExamples::Share() const {
  return state_->chunked ? state_->chunks.Share(state_->options) : nullptr;
}
std::vector<kg::TermId> IncrementalExamples::labels_of(size_t row) const {
  if (state_->chunked) return {};
  const auto [c, g] = state_->row_pair[row];
  auto [lo, hi] = state_->contexts.at(c).Pair(g);
  std::vector<Candidate> cands;
  for (; lo != hi; ++lo) cands.push_back(lo->second);
  std::sort(cands.begin(), cands.end(), Before);
  std::vector<kg::TermId> out;
  for (const Candidate& x : cands)
    if (std::find(out.begin(), out.end(), x.label) == out.end()) out.push_back(x.label);
  return out;
}
uint64_t IncrementalExamples::graph_version() const { return state_->version; }

}  // namespace cage::embeddings
