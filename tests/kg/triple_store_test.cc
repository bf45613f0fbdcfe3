#include "cage/kg/triple_store.h"

#include <gtest/gtest.h>

#include "cage/kg/reasoning.h"
#include "cage/kg/vocabulary.h"

namespace cage::kg {
namespace {

using vocab::Node;

TEST(TripleStore, AddDuplicateIsIdempotent) {
  auto store = TripleStore::InMemory(/*validate=*/false);
  Batch b;
  b.Add(Node("mug_1"), Node("instanceOf"), Node("mug"));
  b.Add(Node("mug_1"), Node("instanceOf"), Node("mug"));
  ApplySummary summary;
  ASSERT_TRUE(store->Apply(b, &summary).ok());
  EXPECT_EQ(store->size(), 1u);
  EXPECT_EQ(summary.added, 1u);
  EXPECT_EQ(summary.unchanged, 1u);
}

TEST(TripleStore, MatchAnswersEveryBoundCombination) {
  auto store = TripleStore::InMemory(false);
  Batch b;
  b.Add(Node("a"), Node("p"), Node("x"));
  b.Add(Node("a"), Node("q"), Node("x"));
  b.Add(Node("b"), Node("p"), Node("y"));
  ASSERT_TRUE(store->Apply(b).ok());
  auto id = [&](const char* n) { return store->Lookup(Node(n)); };
  EXPECT_EQ(store->Match(id("a"), std::nullopt, std::nullopt).size(), 2u);
  EXPECT_EQ(store->Match(std::nullopt, id("p"), std::nullopt).size(), 2u);
  EXPECT_EQ(store->Match(std::nullopt, std::nullopt, id("x")).size(), 2u);
  EXPECT_EQ(store->Match(id("a"), std::nullopt, id("x")).size(), 2u);
  EXPECT_EQ(store->Match(id("a"), id("p"), std::nullopt).size(), 1u);
  EXPECT_EQ(store->Match(std::nullopt, id("p"), id("y")).size(), 1u);
  EXPECT_EQ(store->Match(id("b"), id("p"), id("y")).size(), 1u);
  EXPECT_EQ(store->Match(std::nullopt, std::nullopt, std::nullopt).size(), 3u);
}

TEST(Reasoning, ClassDefaultsAreInferredWhenObjectListsNoParts) {
  auto store = TripleStore::InMemory(false);
  Batch b;
  b.Add(Node("bowl_3"), Node("instanceOf"), Node("bowl"));
  b.Add(Node("bowl_3"), Node("material"), Node("plastic"));
  b.Add(Node("bowl"), Node("typicalPart"), Node("bowl_typical_contain"));
  b.Add(Node("bowl_typical_contain"), Node("affordance"), Node("contain"));
  ASSERT_TRUE(store->Apply(b).ok());
  auto parts = ObjectParts(*store, Node("bowl_3"));
  ASSERT_TRUE(parts.ok());
  ASSERT_EQ(parts->size(), 1u);
  EXPECT_EQ((*parts)[0].affordance, Node("contain"));
  EXPECT_EQ((*parts)[0].provenance.origin, Origin::kInferred);
  ASSERT_TRUE((*parts)[0].material.has_value());
  EXPECT_EQ(*(*parts)[0].material, Node("plastic"));
  EXPECT_FALSE(ObjectParts(*store, Node("nope")).ok());
}

}  // namespace
}  // namespace cage::kg
