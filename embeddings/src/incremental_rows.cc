// IncrementalExamples' rows (incremental_examples_internal.h): a touched context's block built
// as ExtractExamples builds it, then spliced into the kept rows (flat, a few; chunked, any
// number) or every row laid out again in one pass (flat, many).
#include <algorithm>

#include "incremental_examples_internal.h"

namespace cage::embeddings {


void IncrementalExamples::State::BuildBlock(const kg::TripleStore& store, TermId c, std::vector<Example>* rows,
                                            std::vector<std::pair<TermId, TermId>>* row_labels,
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

ContextGroup IncrementalExamples::State::Group(size_t first, const std::vector<Example>& rows) const {
  ContextGroup g;
  g.context = rows.front().context;
  g.task = rows.front().task;
  g.state = rows.front().state;
  g.object = rows.front().object;
  g.rows.resize(rows.size());
  for (size_t i = 0; i < rows.size(); ++i) g.rows[i] = first + i;
  return g;
}

size_t IncrementalExamples::State::BlockPosition(const kg::TripleStore& store, TermId c) const {
  const std::string& text = Text(store, c);
  return static_cast<size_t>(std::lower_bound(block_context.begin(), block_context.end(), text,
                                              [&](TermId a, const std::string& t) { return Text(store, a) < t; }) -
                             block_context.begin());
}

void IncrementalExamples::State::Splice(const kg::TripleStore& store, TermId c,
                                        std::unordered_map<TermId, std::vector<bool>>* changed) {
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
  ContextGroup g;
  if (new_n > 0) g = Group(begin, rows);  // before the rows move into set
  for (size_t i = 0; i < new_n; ++i) {
    set->examples[begin + i] = std::move(rows[i]);
    row_pair[begin + i] = labels_of[i];
  }
  size_t next = p;
  if (new_n == 0 && exists) {
    set->contexts.erase(set->contexts.begin() + static_cast<ptrdiff_t>(p));
    block_context.erase(block_context.begin() + static_cast<ptrdiff_t>(p));
  } else if (new_n > 0) {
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

void IncrementalExamples::State::LayOut(const kg::TripleStore& store,
                                        std::unordered_map<TermId, std::vector<bool>>* changed) {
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

}  // namespace cage::embeddings
