#include "cage/embeddings/features.h"

#include <gtest/gtest.h>

#include <set>

#include "toy_graph.h"

namespace cage::embeddings {
namespace {

using testing::BuildToyGraph;

TEST(ExtractExamples, WalksEveryLabelledPair) {
  auto store = kg::TripleStore::InMemory();
  BuildToyGraph(*store, 3);
  auto set = ExtractExamples(*store);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  // 4 mugs/pans x 4 contexts x 6 grasps + 2 knives x 3 contexts x 6 grasps.
  EXPECT_EQ(set->size(), 4u * 4 * 6 + 2u * 3 * 6);
  EXPECT_EQ(set->contexts.size(), 4u * 4 + 2u * 3);
  EXPECT_EQ(set->objects.size(), 6u);
  EXPECT_EQ(set->grasps.size(), 36u);
  for (const ContextGroup& g : set->contexts) EXPECT_EQ(g.rows.size(), 6u) << g.context;
  std::set<std::string> tasks;
  for (const Example& e : set->examples) {
    tasks.insert(e.task);
    EXPECT_FALSE(set->grasp_of(&e - set->examples.data()).affordance.empty());
    EXPECT_EQ(set->grasp_of(&e - set->examples.data()).dense.size(), 3u);
    EXPECT_EQ(set->object_of(&e - set->examples.data()).dense.size(), 2u);
  }
  EXPECT_EQ(tasks, (std::set<std::string>{"pour", "cut", "handover"}));
}

TEST(ExtractExamples, GraspDescriptorDimsKeepsTheLeadingEntries) {
  auto store = kg::TripleStore::InMemory();
  BuildToyGraph(*store, 2);
  auto all = ExtractExamples(*store, {.grasp_descriptor_dims = 0});
  auto two = ExtractExamples(*store, {.grasp_descriptor_dims = 2});
  auto more = ExtractExamples(*store, {.grasp_descriptor_dims = 10});  // longer than stored: untouched
  ASSERT_TRUE(all.ok() && two.ok() && more.ok());
  ASSERT_EQ(all->grasps.size(), two->grasps.size());
  for (size_t g = 0; g < all->grasps.size(); ++g) {
    const std::vector<float>& full = all->grasps[g].dense;
    ASSERT_EQ(full.size(), 3u);
    EXPECT_EQ(two->grasps[g].dense, std::vector<float>(full.begin(), full.begin() + 2));
    EXPECT_EQ(more->grasps[g].dense, full);
  }
  EXPECT_EQ(two->options.grasp_descriptor_dims, 2);
}

TEST(ExtractExamples, PartsMaterialsAndClassDefaults) {
  auto store = kg::TripleStore::InMemory();
  BuildToyGraph(*store, 1);
  auto set = ExtractExamples(*store);
  ASSERT_TRUE(set.ok());
  bool saw_pan2 = false, saw_knife = false;
  for (const ObjectFeatures& o : set->objects) {
    if (o.object == "cage:pan_2") {
      saw_pan2 = true;
      ASSERT_EQ(o.parts.size(), 2u);
      for (const PartFeature& p : o.parts) {
        EXPECT_TRUE(p.inferred) << p.part;
        EXPECT_EQ(p.material, "metal");  // inherited from the object
      }
    }
    if (o.object == "cage:knife_1") {
      saw_knife = true;
      ASSERT_EQ(o.parts.size(), 2u);
      for (const PartFeature& p : o.parts) {
        EXPECT_FALSE(p.inferred);
        EXPECT_EQ(p.material, p.affordance == "handle" ? "wood" : "metal");
      }
    }
  }
  EXPECT_TRUE(saw_pan2);
  EXPECT_TRUE(saw_knife);
}

TEST(ExtractExamples, RecordsTheTriplesItUsed) {
  auto store = kg::TripleStore::InMemory();
  BuildToyGraph(*store, 1);
  auto set = ExtractExamples(*store);
  ASSERT_TRUE(set.ok());
  const Example& e = set->examples.front();
  std::set<std::string> predicates;
  bool inferred = false;
  for (uint32_t f : e.facts) {
    ASSERT_LT(f, set->facts.size());
    predicates.insert(set->facts[f].predicate.LocalName());
  }
  for (const Example& x : set->examples)
    for (uint32_t f : x.facts) inferred |= set->facts[f].provenance.origin == kg::Origin::kInferred;
  for (const char* p : {"task", "object", "instanceOf", "hasPart", "affordance", "onPart", "descriptor"})
    EXPECT_TRUE(predicates.count(p)) << p;
  EXPECT_TRUE(inferred) << "class defaults / inherited materials must appear as inferred facts";
}

TEST(ExtractExamples, EmptyGraphGivesEmptySet) {
  auto store = kg::TripleStore::InMemory();
  auto set = ExtractExamples(*store);
  ASSERT_TRUE(set.ok());
  EXPECT_EQ(set->size(), 0u);
}

TEST(ExamplesFromRequest, InlineObjectAndStoredObject) {
  auto store = kg::TripleStore::InMemory();
  BuildToyGraph(*store, 1);
  RankRequest r;
  r.task = "cage:pour";
  r.state = "hot";
  r.object.object_class = "mug";
  r.object.material = "ceramic";
  r.object.parts = {{"body", "contain", ""}, {"handle", "handle", "plastic"}};
  r.grasps = {{.id = "a", .part_id = "handle", .descriptor = {1, 0, 0}}, {.id = "b", .part_id = "body"}};
  auto set = ExamplesFromRequest(*store, r);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  ASSERT_EQ(set->size(), 2u);
  EXPECT_EQ(set->examples[0].task, "pour");
  EXPECT_EQ(set->grasp_of(0).affordance, "handle");
  EXPECT_EQ(set->grasp_of(0).material, "plastic");
  EXPECT_EQ(set->grasp_of(1).material, "ceramic");
  EXPECT_TRUE(set->grasp_of(1).dense.empty());
  // task, state, class, 2 x (hasPart, affordance, material): the context's facts come first,
  // then each grasp's onPart.
  EXPECT_EQ(set->context_facts, 9u);
  ASSERT_EQ(set->facts.size(), 11u);
  for (size_t i = set->context_facts; i < set->facts.size(); ++i)
    EXPECT_EQ(set->facts[i].predicate.ToCompact(), "cage:onPart") << i;

  r.object = {};
  r.object.id = "knife_1";
  r.grasps = {{.id = "knife_1_grasp_0"}, {.id = "x", .part_id = "cage:knife_1_handle"}};
  set = ExamplesFromRequest(*store, r);
  ASSERT_TRUE(set.ok()) << set.status().ToString();
  EXPECT_EQ(set->object_of(0).object_class, "knife");
  EXPECT_EQ(set->grasp_of(0).affordance, "blade");     // from the store's onPart
  EXPECT_EQ(set->grasp_of(0).dense.size(), 3u);      // from the store's descriptor
  EXPECT_EQ(set->grasp_of(1).affordance, "handle");
}

// Every field ExamplesFromRequest writes, of two sets.
void ExpectSameSet(const ExampleSet& a, const ExampleSet& b) {
  ASSERT_EQ(a.size(), b.size());
  ASSERT_EQ(a.grasps.size(), b.grasps.size());
  ASSERT_EQ(a.objects.size(), b.objects.size());
  ASSERT_EQ(a.facts.size(), b.facts.size());
  EXPECT_EQ(a.context_facts, b.context_facts);
  for (size_t i = 0; i < a.facts.size(); ++i) {
    EXPECT_EQ(a.facts[i].subject, b.facts[i].subject) << i;
    EXPECT_EQ(a.facts[i].predicate, b.facts[i].predicate) << i;
    EXPECT_EQ(a.facts[i].object, b.facts[i].object) << i;
    EXPECT_EQ(a.facts[i].provenance.source, b.facts[i].provenance.source) << i;
  }
  for (size_t r = 0; r < a.size(); ++r) {
    const Example &x = a.examples[r], &y = b.examples[r];
    EXPECT_EQ(x.context, y.context);
    EXPECT_EQ(x.label, y.label);
    EXPECT_EQ(x.task, y.task);
    EXPECT_EQ(x.state, y.state);
    EXPECT_EQ(x.object, y.object);
    EXPECT_EQ(x.grasp, y.grasp);
    EXPECT_EQ(x.facts, y.facts) << r;
  }
  for (size_t g = 0; g < a.grasps.size(); ++g) {
    const GraspFeatures &x = a.grasps[g], &y = b.grasps[g];
    EXPECT_EQ(x.grasp, y.grasp);
    EXPECT_EQ(x.part, y.part);
    EXPECT_EQ(x.affordance, y.affordance);
    EXPECT_EQ(x.material, y.material);
    EXPECT_EQ(x.dense, y.dense) << x.grasp;
    EXPECT_EQ(x.site, y.site);
    EXPECT_EQ(x.approach, y.approach);
    EXPECT_EQ(x.region, y.region);
    EXPECT_EQ(x.protrusion, y.protrusion);
    EXPECT_EQ(x.along, y.along);
  }
  for (size_t o = 0; o < a.objects.size(); ++o) {
    EXPECT_EQ(a.objects[o].object, b.objects[o].object);
    EXPECT_EQ(a.objects[o].object_class, b.objects[o].object_class);
    EXPECT_EQ(a.objects[o].dense, b.objects[o].dense);
    ASSERT_EQ(a.objects[o].parts.size(), b.objects[o].parts.size());
    for (size_t j = 0; j < a.objects[o].parts.size(); ++j) {
      EXPECT_EQ(a.objects[o].parts[j].part, b.objects[o].parts[j].part);
      EXPECT_EQ(a.objects[o].parts[j].affordance, b.objects[o].parts[j].affordance);
      EXPECT_EQ(a.objects[o].parts[j].material, b.objects[o].parts[j].material);
    }
  }
  ASSERT_EQ(a.contexts.size(), b.contexts.size());
  for (size_t c = 0; c < a.contexts.size(); ++c) EXPECT_EQ(a.contexts[c].rows, b.contexts[c].rows);
}

// The reusing form (a ranker keeps one set per thread) leaves nothing of the request before:
// after a larger request with descriptors on a stored object, a smaller inline one without
// descriptors, and the other way round, the set equals the one a fresh walk gives.
TEST(ExamplesFromRequest, AReusedSetEqualsAFreshOne) {
  auto store = kg::TripleStore::InMemory();
  BuildToyGraph(*store, 3);
  RankRequest stored;
  stored.task = "cut";
  stored.object.id = "knife_1";
  stored.grasps = {{.id = "knife_1_grasp_0"}, {.id = "x", .part_id = "cage:knife_1_handle", .descriptor = {1, 2, 3}},
                   {.id = "y", .descriptor = {4, 5, 6}}, {.id = "z"}, {.id = "knife_1_grasp_3"}};
  RankRequest inline_mug;
  inline_mug.task = "pour";
  inline_mug.state = "hot";
  inline_mug.object.object_class = "mug";
  inline_mug.object.material = "ceramic";
  inline_mug.object.parts = {{"body", "contain", ""}, {"handle", "handle", "plastic"}};
  inline_mug.grasps = {{.id = "a", .part_id = "body"}, {.id = "b", .part_id = "handle", .descriptor = {0.5f}}};
  const FeatureOptions options;
  for (const auto& [first, second] : {std::pair(&stored, &inline_mug), std::pair(&inline_mug, &stored)}) {
    ExampleSet reused;
    ASSERT_TRUE(ExamplesFromRequest(*store, *first, options, {}, &reused).ok());
    ASSERT_EQ(reused.size(), first->grasps.size());
    ASSERT_TRUE(ExamplesFromRequest(*store, *second, options, {}, &reused).ok());
    auto fresh = ExamplesFromRequest(*store, *second, options);
    ASSERT_TRUE(fresh.ok()) << fresh.status().ToString();
    ExpectSameSet(reused, *fresh);
  }
  // A failed walk leaves the set to be written again: the next request's is whole.
  RankRequest bad = inline_mug;
  bad.grasps[1].part_id = "lid";
  ExampleSet reused;
  ASSERT_TRUE(ExamplesFromRequest(*store, stored, options, {}, &reused).ok());
  EXPECT_EQ(ExamplesFromRequest(*store, bad, options, {}, &reused).code(), StatusCode::kNotFound);
  ASSERT_TRUE(ExamplesFromRequest(*store, inline_mug, options, {}, &reused).ok());
  ExpectSameSet(reused, *ExamplesFromRequest(*store, inline_mug, options));
}

TEST(ExamplesFromRequest, UnknownObjectOrPartIsNotFound) {
  auto store = kg::TripleStore::InMemory();
  BuildToyGraph(*store, 1);
  RankRequest r;
  r.task = "pour";
  r.object.id = "no_such_object";
  r.grasps = {{.id = "a"}};
  EXPECT_EQ(ExamplesFromRequest(*store, r).status().code(), StatusCode::kNotFound);
  r.object.id = "mug_1";
  r.grasps = {{.id = "a", .part_id = "spout"}};
  auto bad = ExamplesFromRequest(*store, r);
  EXPECT_EQ(bad.status().code(), StatusCode::kNotFound);
  EXPECT_NE(bad.status().message().find("spout"), std::string::npos);
}

}  // namespace
}  // namespace cage::embeddings
