#include "cage/kg/affordances.h"

#include <gtest/gtest.h>

#include "cage/kg/reasoning.h"
#include "cage/kg/vocabulary.h"

namespace cage::kg {
namespace {

Term N(std::string_view local) { return vocab::Node(local); }

std::unique_ptr<TripleStore> StoreWithOntology() {
  auto store = TripleStore::InMemory(/*validate=*/true);
  Batch b;
  AddAffordanceOntology(&b);
  const Status applied = store->Apply(b);
  EXPECT_TRUE(applied.ok()) << applied.ToString();
  return store;
}

TEST(AffordanceOntology, IsValidAgainstTheSchemaAndIdempotent) {
  auto store = StoreWithOntology();
  ASSERT_GT(AffordanceOntology().size(), 40u);
  EXPECT_TRUE(HasAffordanceOntology(*store));
  const size_t size = store->size();
  Batch again;
  AddAffordanceOntology(&again);
  ApplySummary summary;
  ASSERT_TRUE(store->Apply(again, &summary).ok());
  EXPECT_EQ(summary.added, 0u);
  EXPECT_EQ(store->size(), size);
  for (const Statement& st : AffordanceOntology())
    EXPECT_EQ(st.provenance.source, kAffordanceOntologySource) << st.subject.ToCompact();
}

TEST(AffordanceOntology, EveryPartKindReachesABasicAffordance) {
  auto store = StoreWithOntology();
  size_t kinds = 0;
  for (const Statement& st : AffordanceOntology()) {
    if (st.predicate != N("affords") && st.predicate != N("subKindOf")) continue;
    ++kinds;
    const AffordanceResolution r = ResolveAffordance(*store, st.subject);
    EXPECT_TRUE(r.mapped) << st.subject.ToCompact() << " maps to nothing basic";
    EXPECT_FALSE(r.evidence.empty()) << st.subject.ToCompact();
  }
  EXPECT_GE(kinds, 15u);
}

TEST(AffordanceOntology, ResolvesKindsSubKindsAndBasicNames) {
  auto store = StoreWithOntology();
  const AffordanceResolution handle = ResolveAffordance(*store, N("handle"));
  EXPECT_TRUE(handle.mapped);
  EXPECT_EQ(handle.canonical, N("grasp"));
  ASSERT_EQ(handle.evidence.size(), 1u);
  EXPECT_EQ(handle.evidence[0].predicate, N("affords"));

  const AffordanceResolution rim = ResolveAffordance(*store, N("rim"));  // rim -> opening -> contain
  EXPECT_TRUE(rim.mapped);
  EXPECT_EQ(rim.canonical, N("contain"));
  ASSERT_EQ(rim.evidence.size(), 2u);
  EXPECT_EQ(rim.evidence[0].object, N("opening"));

  const AffordanceResolution grasp = ResolveAffordance(*store, N("grasp"));  // SG14000-R's names map to themselves
  EXPECT_TRUE(grasp.mapped);
  EXPECT_EQ(grasp.canonical, N("grasp"));
  EXPECT_TRUE(grasp.evidence.empty());

  const AffordanceResolution unknown = ResolveAffordance(*store, N("sprocket"));
  EXPECT_FALSE(unknown.mapped);
  EXPECT_EQ(unknown.canonical, N("sprocket"));
  EXPECT_TRUE(unknown.evidence.empty());
}

TEST(AffordanceOntology, CyclesAndStoresWithoutItAreUnmapped) {
  auto store = TripleStore::InMemory(/*validate=*/false);
  Batch b;
  b.Add(N("a"), N("subKindOf"), N("b"));
  b.Add(N("b"), N("subKindOf"), N("a"));
  b.Add(N("p"), N("affordance"), N("a"));
  b.Add(N("q"), N("affordance"), N("handle"));
  ASSERT_TRUE(store->Apply(b).ok());
  EXPECT_FALSE(HasAffordanceOntology(*store));
  EXPECT_FALSE(ResolveAffordance(*store, N("a")).mapped);
  const std::vector<Term> unmapped = UnmappedAffordances(*store);
  ASSERT_EQ(unmapped.size(), 2u);
  EXPECT_EQ(unmapped[0], N("a"));
  EXPECT_EQ(unmapped[1], N("handle"));
}

TEST(AffordanceOntology, ObjectPartsReadAPartKindAsWhatItAffords) {
  auto store = StoreWithOntology();
  Batch b;
  b.Add(N("mug_x"), vocab::Type(), N("Object"));
  b.Add(N("mug_x"), N("hasPart"), N("mug_x_handle"));
  b.Add(N("mug_x_handle"), N("affordance"), N("handle"));
  b.Add(N("mug_x"), N("hasPart"), N("mug_x_thing"));
  b.Add(N("mug_x_thing"), N("affordance"), N("sprocket"));
  b.Add(N("g"), N("graspOf"), N("mug_x"));
  b.Add(N("g"), N("onPart"), N("mug_x_handle"));
  ASSERT_TRUE(store->Apply(b).ok());
  auto parts = ObjectParts(*store, N("mug_x"));
  ASSERT_TRUE(parts.ok()) << parts.status().ToString();
  ASSERT_EQ(parts->size(), 2u);
  const PartFact& handle = (*parts)[0].part == N("mug_x_handle") ? (*parts)[0] : (*parts)[1];
  const PartFact& thing = (*parts)[0].part == N("mug_x_handle") ? (*parts)[1] : (*parts)[0];
  EXPECT_EQ(handle.kind, N("handle"));
  EXPECT_EQ(handle.affordance, N("grasp"));
  EXPECT_TRUE(handle.affordance_mapped);
  bool cites_ontology = false;
  for (const Statement& st : handle.evidence) cites_ontology |= st.predicate == N("affords");
  EXPECT_TRUE(cites_ontology) << "the evidence names the ontology triple it followed";
  EXPECT_EQ(thing.affordance, N("sprocket"));
  EXPECT_FALSE(thing.affordance_mapped);
  auto on = GraspPart(*store, N("g"));
  ASSERT_TRUE(on.ok() && on->has_value());
  EXPECT_EQ((*on)->affordance, N("grasp"));
  const std::vector<Term> unmapped = UnmappedAffordances(*store);
  ASSERT_EQ(unmapped.size(), 1u);
  EXPECT_EQ(unmapped[0], N("sprocket"));
}

}  // namespace
}  // namespace cage::kg
