#include "cage/kg/classes.h"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "cage/kg/vocabulary.h"
#include "test_data.h"

namespace cage::kg {
namespace {

Term N(std::string_view local) { return vocab::Node(local); }

std::unique_ptr<TripleStore> StoreWithClasses() {
  auto store = TripleStore::InMemory(/*validate=*/true);
  Batch b;
  AddClassOntology(&b);
  const Status applied = store->Apply(b);
  EXPECT_TRUE(applied.ok()) << applied.ToString();
  return store;
}

// The first `n` hypernyms of `cls`, by local name.
std::vector<std::string> Nearest(const TripleStore& store, std::string_view cls, size_t n) {
  std::vector<std::string> out;
  for (const Term& h : Hypernyms(store, N(cls)))
    if (out.size() < n) out.push_back(h.LocalName());
  return out;
}

TEST(ClassOntology, IsValidAgainstTheSchemaAndIdempotent) {
  auto store = StoreWithClasses();
  ASSERT_GT(ClassOntology().size(), 200u);
  EXPECT_TRUE(HasClassOntology(*store));
  const size_t size = store->size();
  Batch again;
  AddClassOntology(&again);
  ApplySummary summary;
  ASSERT_TRUE(store->Apply(again, &summary).ok());
  EXPECT_EQ(summary.added, 0u);
  EXPECT_EQ(store->size(), size);
  for (const Statement& st : ClassOntology()) EXPECT_EQ(st.provenance.source, kClassOntologySource) << st.subject.ToCompact();
}

// What WordNet 3.0 says (data.noun), checked by hand against `wn bottle -hypen` and the like.
TEST(ClassOntology, BottleIsAVesselAndAContainer) {
  auto store = StoreWithClasses();
  EXPECT_EQ(store->Object(N("bottle"), N("synset")), Term::String("bottle.n.01"));
  EXPECT_EQ(Nearest(*store, "bottle", 3), (std::vector<std::string>{"wn_vessel_n_03", "wn_container_n_01", "wn_instrumentality_n_03"}));
  const std::vector<Term> all = Hypernyms(*store, N("bottle"));
  ASSERT_FALSE(all.empty());
  EXPECT_EQ(all.back(), N("wn_entity_n_01"));
  EXPECT_EQ(store->Object(N("wn_container_n_01"), Term::Iri(std::string(vocab::kRdfsLabel))), Term::String("container"));
}

TEST(ClassOntology, SpatulaIsATurnerAndACookingUtensil) {
  auto store = StoreWithClasses();
  EXPECT_EQ(store->Object(N("spatula"), N("synset")), Term::String("spatula.n.01"));
  EXPECT_EQ(Nearest(*store, "spatula", 4), (std::vector<std::string>{"wn_turner_n_08", "wn_cooking_utensil_n_01",
                                                                     "wn_kitchen_utensil_n_01", "wn_utensil_n_01"}));
  // SG14000-R's pan is a cooking utensil too: the two meet there, not at container.
  EXPECT_EQ(Nearest(*store, "pan", 1), (std::vector<std::string>{"wn_cooking_utensil_n_01"}));
}

TEST(ClassOntology, MugIsADrinkingVesselAndAContainerLikeBottleAndBowl) {
  auto store = StoreWithClasses();
  EXPECT_EQ(store->Object(N("mug"), N("synset")), Term::String("mug.n.04"));
  EXPECT_EQ(Nearest(*store, "mug", 3), (std::vector<std::string>{"wn_drinking_vessel_n_01", "wn_vessel_n_03", "wn_container_n_01"}));
  EXPECT_EQ(Nearest(*store, "bowl", 2), (std::vector<std::string>{"wn_vessel_n_03", "wn_container_n_01"}));
  // A synset may have two hypernyms: a pot is a cooking utensil and a vessel.
  EXPECT_EQ(Nearest(*store, "pot", 2), (std::vector<std::string>{"wn_cooking_utensil_n_01", "wn_vessel_n_03"}));
}

TEST(ClassOntology, EverySynsetIsLabelledSourcedAndReachesEntity) {
  auto store = StoreWithClasses();
  const std::vector<Term> synsets = store->Subjects(vocab::Type(), N("Synset"));
  ASSERT_GT(synsets.size(), 40u);
  for (const Term& s : synsets) {
    SCOPED_TRACE(s.ToCompact());
    EXPECT_TRUE(store->Object(s, N("synset")).has_value());
    EXPECT_TRUE(store->Object(s, Term::Iri(std::string(vocab::kRdfsLabel))).has_value());
    const std::optional<Term> source = store->Object(s, N("source"));
    ASSERT_TRUE(source.has_value());
    EXPECT_EQ(source->text().rfind("WordNet 3.0 noun ", 0), 0u) << source->text();
    if (s != N("wn_entity_n_01")) EXPECT_EQ(Hypernyms(*store, s).back(), N("wn_entity_n_01"));
  }
}

TEST(ClassOntology, ClassesWithoutASynsetAreReported) {
  auto store = StoreWithClasses();
  Batch b;
  b.Add(N("obj_a"), N(vocab::kInstanceOf), N("mug"));
  b.Add(N("obj_b"), N(vocab::kInstanceOf), N("gizmo"));
  ASSERT_TRUE(store->Apply(b).ok());
  EXPECT_EQ(UnmappedClasses(*store), (std::vector<Term>{N("gizmo")}));
  EXPECT_TRUE(Hypernyms(*store, N("gizmo")).empty());

  auto bare = TripleStore::InMemory(/*validate=*/true);
  ASSERT_TRUE(bare->Apply(b).ok());
  EXPECT_FALSE(HasClassOntology(*bare));
  EXPECT_EQ(UnmappedClasses(*bare), (std::vector<Term>{N("gizmo"), N("mug")}));
}

TEST(ClassOntology, HypernymCyclesEnd) {
  auto store = TripleStore::InMemory(/*validate=*/true);
  Batch b;
  b.Add(N("a"), N("hypernym"), N("b"));
  b.Add(N("b"), N("hypernym"), N("a"));
  ASSERT_TRUE(store->Apply(b).ok());
  EXPECT_EQ(Hypernyms(*store, N("a")), (std::vector<Term>{N("b")}));
}

// kg/vocab/classes.ttl is generated: a fresh run of scripts/wordnet_classes.py over WordNet 3.0
// must write it byte for byte (so a hand edit, or a map change not regenerated, fails here).
TEST(ClassOntology, CommittedFileIsWhatTheGeneratorWrites) {
  const std::string wordnet = "/usr/share/wordnet";
  if (!std::filesystem::exists(wordnet + "/data.noun")) {
    if (::cage::testing::DataRequired())
      FAIL() << "WordNet 3.0 not found at " << wordnet << " and CAGE_REQUIRE_DATA=1 (scripts/deps.sh installs wordnet-base)";
    GTEST_SKIP() << "WordNet 3.0 not found at " << wordnet << " (apt-get install wordnet-base, as scripts/deps.sh does)";
  }
  const std::string source = CAGE_SOURCE_DIR;
  const std::string command = "python3 " + source + "/scripts/wordnet_classes.py --wordnet " + wordnet + " --out -";
  FILE* pipe = popen(command.c_str(), "r");
  ASSERT_NE(pipe, nullptr) << command;
  std::string generated;
  char buffer[4096];
  for (size_t n; (n = std::fread(buffer, 1, sizeof buffer, pipe)) > 0;) generated.append(buffer, n);
  ASSERT_EQ(pclose(pipe), 0) << command;
  std::ifstream committed_file(source + "/kg/vocab/classes.ttl", std::ios::binary);
  std::ostringstream committed;
  committed << committed_file.rdbuf();
  ASSERT_GT(generated.size(), 1000u);
  EXPECT_TRUE(generated == committed.str())
      << "kg/vocab/classes.ttl differs from what scripts/wordnet_classes.py writes: run python3 scripts/wordnet_classes.py";
}

}  // namespace
}  // namespace cage::kg
