// The training walk: every labelled grasp of the store (ExtractExamples) as an example row,
// its object, grasp and context facts pooled once.
#include "cage/embeddings/features.h"

#include <algorithm>
#include <map>
#include <optional>

#include "cage/kg/affordances.h"
#include "cage/kg/reasoning.h"

#include "features_internal.h"

namespace cage::embeddings {

StatusOr<ExampleSet> ExtractExamples(const kg::TripleStore& store, const FeatureOptions& options) {
  ExampleSet set;
  set.options = options;
  FactPool pool(&set.facts);
  const auto label_p = store.Lookup(vocab::Node(vocab::kLabelValue));
  if (!label_p) return set;

  // Every label node with its value, in node order (deterministic).
  std::vector<std::pair<kg::Term, int>> labels;
  Status bad;
  store.Match(std::nullopt, *label_p, std::nullopt, [&](const kg::EncodedTriple& t) {
    const kg::Term& value = store.term(t.o);
    if (value.kind() != kg::TermKind::kInteger || value.integer() < -1 || value.integer() > 1) {
      bad = InvalidArgumentError("label " + store.term(t.s).ToCompact() + ": value " + value.ToCompact() +
                                 " is not -1, 0 or 1");
      return false;
    }
    labels.emplace_back(store.term(t.s), static_cast<int>(value.integer()));
    return true;
  });
  CAGE_RETURN_IF_ERROR(bad);

  struct ContextEntry {
    std::string task, state;
    kg::Term object;
    ObjectEntry object_entry;
    std::vector<uint32_t> facts;
  };
  std::map<std::string, ContextEntry> contexts;  // by IRI
  std::map<std::string, ObjectEntry> objects;
  std::map<std::string, GraspEntry> grasps;
  struct Pending {
    std::string context;
    std::string grasp;
    int label;
  };
  std::vector<Pending> pending;

  const kg::Term context_p = vocab::Node(vocab::kContextP), grasp_p = vocab::Node(vocab::kGraspP);
  for (const auto& [label_node, value] : labels) {
    auto ctx = store.Object(label_node, context_p);
    auto grasp = store.Object(label_node, grasp_p);
    if (!ctx || !grasp)
      return InvalidArgumentError("label " + label_node.ToCompact() + " lacks cage:context or cage:grasp");
    auto cit = contexts.find(ctx->text());
    if (cit == contexts.end()) {
      ContextEntry ce;
      auto task = FirstStatement(store, *ctx, vocab::Node(vocab::kTaskP));
      auto object = FirstStatement(store, *ctx, vocab::Node(vocab::kObjectP));
      if (!task || !object)
        return InvalidArgumentError("context " + ctx->ToCompact() + " lacks cage:task or cage:object");
      ce.task = LocalOf(task->object);
      ce.object = object->object;
      ce.facts.push_back(pool.Add(*task));
      if (auto state = FirstStatement(store, *ctx, vocab::Node(vocab::kStateP))) {
        ce.state = LocalOf(state->object);
        ce.facts.push_back(pool.Add(*state));
      }
      ce.facts.push_back(pool.Add(*object));
      auto oit = objects.find(ce.object.text());
      if (oit == objects.end()) {
        CAGE_ASSIGN_OR_RETURN(ObjectEntry oe, WalkObject(store, ce.object, options, pool, set));
        oit = objects.emplace(ce.object.text(), std::move(oe)).first;
      }
      ce.object_entry = oit->second;
      cit = contexts.emplace(ctx->text(), std::move(ce)).first;
    }
    if (!grasps.count(grasp->text())) {
      CAGE_ASSIGN_OR_RETURN(GraspEntry ge, WalkGrasp(store, *grasp, options, pool, set));
      grasps.emplace(grasp->text(), std::move(ge));
    }
    pending.push_back({ctx->text(), grasp->text(), value});
  }

  // Sort: context IRI, then grasp index (if any), then grasp IRI; one example per pair, the
  // first label read (by value term, then label node) when a pair has several (stable, so that
  // IncrementalExamples can tell which).
  std::stable_sort(pending.begin(), pending.end(), [&](const Pending& a, const Pending& b) {
    if (a.context != b.context) return a.context < b.context;
    const int ia = grasps.at(a.grasp).grasp_index, ib = grasps.at(b.grasp).grasp_index;
    if (ia != ib) return ia < ib;
    return a.grasp < b.grasp;
  });
  pending.erase(std::unique(pending.begin(), pending.end(),
                            [](const Pending& a, const Pending& b) {
                              return a.context == b.context && a.grasp == b.grasp;
                            }),
                pending.end());

  for (const Pending& p : pending) {
    const ContextEntry& ce = contexts.at(p.context);
    const GraspEntry& ge = grasps.at(p.grasp);
    Example e;
    e.context = kg::Term::Iri(p.context).ToCompact();
    e.label = p.label;
    e.task = ce.task;
    e.state = ce.state;
    e.object = ce.object_entry.index;
    e.grasp = ge.index;
    e.facts = ce.facts;
    e.facts.insert(e.facts.end(), ce.object_entry.facts.begin(), ce.object_entry.facts.end());
    e.facts.insert(e.facts.end(), ge.facts.begin(), ge.facts.end());
    if (set.contexts.empty() || set.contexts.back().context != e.context) {
      ContextGroup g;
      g.context = e.context;
      g.task = e.task;
      g.state = e.state;
      g.object = e.object;
      set.contexts.push_back(std::move(g));
    }
    set.contexts.back().rows.push_back(set.examples.size());
    set.examples.push_back(std::move(e));
  }
  return set;
}

}  // namespace cage::embeddings
