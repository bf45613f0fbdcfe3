// IncrementalExamples' walk of what changed (incremental_examples_internal.h): the labels and
// contexts an update touches read again into the maps (set is not touched), then the objects and
// grasps they use walked into set, with the nodes their facts name as their dependents.
#include <algorithm>
#include <iterator>

#include "incremental_examples_internal.h"

namespace cage::embeddings {

// ---- Labels and contexts (the maps only; set is not touched) ---------------------------

void IncrementalExamples::State::DropLabel(TermId l) {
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

void IncrementalExamples::State::ReadLabel(const kg::TripleStore& store, TermId l) {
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

void IncrementalExamples::State::ReadContext(const kg::TripleStore& store, TermId c) {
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

void IncrementalExamples::State::Depend(const kg::TripleStore& store, uint64_t key, Item& item,
                                        std::vector<uint32_t> facts, TermId self, std::optional<TermId> extra) {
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

Status IncrementalExamples::State::WalkObjectInto(const kg::TripleStore& store, TermId o) {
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

Status IncrementalExamples::State::WalkGraspInto(const kg::TripleStore& store, TermId g) {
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

}  // namespace cage::embeddings
