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
