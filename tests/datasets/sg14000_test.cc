#include "cage/datasets/sg14000.h"

#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>

#include <gtest/gtest.h>

#include "test_data.h"

#include "cage/datasets/csv.h"
#include "cage/kg/classes.h"
#include "cage/kg/reasoning.h"
#include "cage/kg/vocabulary.h"
#include "sg14000_fixture.h"

namespace cage::datasets {
namespace {

using kg::vocab::Node;
namespace vocab = kg::vocab;

std::string RealDir() { return ::cage::testing::Sg14000Dir(); }

size_t CountType(const kg::TripleStore& s, std::string_view cls) { return s.Subjects(vocab::Type(), Node(cls)).size(); }

TEST(Sg14000Import, CountsMatchTheCsvFiles) {
  CAGE_REQUIRE_DATA(RealDir() + "/labels.csv", "SG14000-R");
  auto store = kg::TripleStore::InMemory();
  auto summary = ImportSg14000(*store, {.dir = RealDir()});
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  EXPECT_EQ(summary->objects, 32u);
  EXPECT_EQ(summary->contexts, 448u);
  EXPECT_EQ(summary->grasps, 640u);
  EXPECT_EQ(summary->labels, 8960u);
  EXPECT_EQ(summary->labels_not_suitable, 6935u);
  EXPECT_EQ(summary->labels_neutral, 774u);
  EXPECT_EQ(summary->labels_suitable, 1251u);
  EXPECT_EQ(summary->nan_values_imputed, 50u);  // object 2, grasps 13 and 14: 25 bins each
  EXPECT_EQ(CountType(*store, vocab::kObject), 32u);
  EXPECT_EQ(CountType(*store, vocab::kContext), 448u);
  EXPECT_EQ(CountType(*store, vocab::kGrasp), 640u);
  EXPECT_EQ(CountType(*store, vocab::kLabel), 8960u);
  EXPECT_EQ(CountType(*store, vocab::kTask), 7u);
  EXPECT_EQ(CountType(*store, vocab::kObjectClass), 4u);
  EXPECT_EQ(CountType(*store, vocab::kState), 6u);  // filled, empty (shared), has_stuff, lid_on, lid_off, hot
  EXPECT_TRUE(store->Contains(Node("has_stuff"), vocab::Type(), Node(vocab::kState)));
  EXPECT_TRUE(store->Contains(Node("lid_on"), vocab::Type(), Node(vocab::kState)));

  // Parts: object 5 lists "support grasp".
  EXPECT_TRUE(store->Contains(Node("sg14000_obj_5"), Node(vocab::kHasPart), Node("sg14000_obj_5_part_0")));
  EXPECT_TRUE(store->Contains(Node("sg14000_obj_5_part_0"), Node(vocab::kAffordanceP), Node("support")));
  auto parts = kg::ObjectParts(*store, Node("sg14000_obj_5"));
  ASSERT_TRUE(parts.ok());
  ASSERT_EQ(parts->size(), 2u);
  EXPECT_EQ((*parts)[0].material, Node("wood"));  // inherited from the object

  // Class defaults for object 3 (a bowl listing none): the bowl mode is {contain, w_grasp}.
  auto defaults = kg::ObjectParts(*store, Node("sg14000_obj_3"));
  ASSERT_TRUE(defaults.ok());
  ASSERT_EQ(defaults->size(), 2u);
  EXPECT_EQ((*defaults)[0].provenance.origin, kg::Origin::kInferred);
  std::vector<std::string> affs;
  for (const auto& p : *defaults) affs.push_back(p.affordance.LocalName());
  std::sort(affs.begin(), affs.end());
  EXPECT_EQ(affs, (std::vector<std::string>{"contain", "w_grasp"}));

  // Descriptors: 98 grasp base features, 6 object scalars, 640 ESF bins, no NaN anywhere.
  auto d = store->Object(Node("sg14000_obj_2_grasp_13"), Node(vocab::kDescriptor));
  ASSERT_TRUE(d.has_value());
  ASSERT_EQ(d->vector().size(), 98u);
  for (float v : d->vector()) EXPECT_TRUE(std::isfinite(v));
  EXPECT_EQ(store->Object(Node("sg14000_obj_2"), Node(vocab::kDescriptor))->vector().size(), 6u);
  EXPECT_EQ(store->Object(Node("sg14000_obj_2"), Node(vocab::kEsf))->vector().size(), 640u);

  // Context and label shape.
  const std::string ctx = Sg14000ContextNode("scoop", 1, "has stuff");
  EXPECT_EQ(ctx, "sg14000_ctx_scoop_1_has_stuff");
  EXPECT_EQ(store->Object(Node(ctx), Node(vocab::kStateP)), Node("has_stuff"));
  EXPECT_EQ(store->Object(Node(ctx), Node(vocab::kTaskP)), Node("scoop"));
  EXPECT_EQ(store->Subjects(Node(vocab::kContextP), Node(ctx)).size(), 20u);
}

// The class ontology comes with the data: every SG14000-R class has its WordNet 3.0 chain in the
// store, none is unmapped, and the classes stay the four the data holds.
TEST(Sg14000Import, WritesTheClassHypernyms) {
  CAGE_REQUIRE_DATA(RealDir() + "/labels.csv", "SG14000-R");
  auto store = kg::TripleStore::InMemory();
  auto summary = ImportSg14000(*store, {.dir = RealDir()});
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  EXPECT_EQ(summary->class_ontology_triples, kg::ClassOntology().size());
  EXPECT_NE(summary->ToString().find(std::to_string(kg::ClassOntology().size()) + " class-ontology triples"), std::string::npos)
      << summary->ToString();
  EXPECT_TRUE(kg::HasClassOntology(*store));
  EXPECT_TRUE(kg::UnmappedClasses(*store).empty());
  for (const char* cls : {"bottle", "bowl", "pan", "spatula"}) EXPECT_TRUE(store->Object(Node(cls), Node("synset"))) << cls;
  auto chain = [&](const char* cls) {
    std::vector<kg::Term> h = kg::Hypernyms(*store, Node(cls));
    h.resize(std::min<size_t>(h.size(), 2));
    return h;
  };
  EXPECT_EQ(chain("bottle"), (std::vector<kg::Term>{Node("wn_vessel_n_03"), Node("wn_container_n_01")}));
  EXPECT_EQ(chain("spatula"), (std::vector<kg::Term>{Node("wn_turner_n_08"), Node("wn_cooking_utensil_n_01")}));
  EXPECT_EQ(store->StatementsAbout(Node("wn_vessel_n_03")).front().provenance.source, kg::kClassOntologySource);
  EXPECT_EQ(CountType(*store, vocab::kObjectClass), 4u);
}

TEST(Sg14000Import, ImportingTwiceIsIdempotent) {
  CAGE_REQUIRE_DATA(RealDir() + "/labels.csv", "SG14000-R");
  auto store = kg::TripleStore::InMemory();
  auto first = ImportSg14000(*store, {.dir = RealDir(), .assign_grasp_parts = true});
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  const size_t size = store->size();
  EXPECT_EQ(first->triples_added, size);
  EXPECT_EQ(first->grasp_parts_assigned, 640u);
  auto second = ImportSg14000(*store, {.dir = RealDir(), .assign_grasp_parts = true});
  ASSERT_TRUE(second.ok());
  EXPECT_EQ(second->triples_added, 0u);
  EXPECT_EQ(second->triples_unchanged, first->triples_added + first->triples_unchanged);
  EXPECT_EQ(store->size(), size);
}

TEST(Sg14000Import, TinyFixtureImportsWithClassDefaultsAndImputation) {
  auto dir = testing::TinySg14000::Write("ok");
  auto store = kg::TripleStore::InMemory();
  auto s = ImportSg14000(*store, {.dir = dir, .assign_grasp_parts = true});
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  EXPECT_EQ(s->objects, 2u);
  EXPECT_EQ(s->contexts, 8u);
  EXPECT_EQ(s->labels, 24u);
  EXPECT_EQ(s->nan_values_imputed, 2u);
  auto d = store->Object(Node("sg14000_obj_0_grasp_2"), Node(vocab::kDescriptor));
  ASSERT_TRUE(d);
  EXPECT_FLOAT_EQ(d->vector()[5], 0.5f);  // mean of the object's other grasps
  // Object 3 lists no parts: its grasps go to the class's typical parts, inferred.
  auto part = kg::GraspPart(*store, Node("sg14000_obj_3_grasp_1"));
  ASSERT_TRUE(part.ok());
  ASSERT_TRUE(part->has_value());
  EXPECT_EQ((*part)->provenance.origin, kg::Origin::kInferred);
  EXPECT_EQ((*part)->affordance, Node("w_grasp"));  // the low opening-angle grasp: the wall
  EXPECT_EQ((*part)->material, Node("paper"));
  std::filesystem::remove_all(dir);
}

struct BrokenCase {
  std::string name, labels, grasps_extra, objects_extra, expect;
};

TEST(Sg14000Import, MalformedRowsReportFileAndLineAndChangeNothing) {
  const std::string header = "object_id,grasp_idx,task,state,label\n";
  const std::string good = "0,0,pour,filled,1\n0,1,pour,filled,0\n";
  std::vector<BrokenCase> cases = {
      {"width", header + good + "0,2,pour,filled\n", "", "", "labels.csv:4"},
      {"label", header + good + "0,2,pour,filled,2\n", "", "", "labels.csv:4"},
      {"object", header + good + "7,2,pour,filled,1\n", "", "", "labels.csv:4"},
      {"number", header + "0,x,pour,filled,1\n", "", "", "labels.csv:2"},
      {"duplicate", header + good + "0,0,pour,filled,-1\n", "", "", "labels.csv:4"},
      {"grasp_number", "", "0,9,0.1,0.2,zero,0.9,0.03,0.5,0.5\n", "", "grasps.csv:8"},
      {"grasp_object", "", "9,0,0.1,0.2,0.3,0.9,0.03,0.5,0.5\n", "", "grasps.csv:8"},
      {"object_width", "", "", "5,bowl,glass,contain,x\n", "objects.csv:4"},
  };
  for (const auto& c : cases) {
    auto dir = testing::TinySg14000::Write(c.name, c.labels, c.grasps_extra, c.objects_extra);
    auto store = kg::TripleStore::InMemory();
    kg::Batch seed;
    seed.Add(Node("x"), Node(vocab::kName), kg::Term::String("before"), {kg::Origin::kAsserted, "test"});
    ASSERT_TRUE(store->Apply(seed).ok());
    auto s = ImportSg14000(*store, {.dir = dir});
    ASSERT_FALSE(s.ok()) << c.name;
    EXPECT_EQ(s.status().code(), StatusCode::kParseError) << c.name;
    EXPECT_NE(s.status().message().find(c.expect), std::string::npos) << c.name << ": " << s.status().message();
    EXPECT_EQ(store->size(), 1u) << c.name;
    std::filesystem::remove_all(dir);
  }
}

TEST(Sg14000Import, MissingFolderIsNotFound) {
  auto store = kg::TripleStore::InMemory();
  auto s = ImportSg14000(*store, {.dir = "/nonexistent/sg14000"});
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kNotFound);
}

// The grasp -> part rule never reads labels: shuffling the label column leaves every onPart
// fact unchanged.
TEST(GraspParts, AssignmentIgnoresLabels) {
  CAGE_REQUIRE_DATA(RealDir() + "/labels.csv", "SG14000-R");
  namespace fs = std::filesystem;
  fs::path dir = fs::temp_directory_path() / ("cage_sg_shuffled_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  fs::copy_file(RealDir() + "/objects.csv", dir / "objects.csv", fs::copy_options::overwrite_existing);
  fs::copy_file(RealDir() + "/grasps.csv", dir / "grasps.csv", fs::copy_options::overwrite_existing);
  auto labels = ReadCsvFile(RealDir() + "/labels.csv");
  ASSERT_TRUE(labels.ok());
  std::vector<std::string> values;
  for (auto& r : labels->rows) values.push_back(r.cells[4]);
  std::mt19937_64 rng(7);
  std::shuffle(values.begin(), values.end(), rng);
  {
    std::ofstream out(dir / "labels.csv");
    out << "object_id,grasp_idx,task,state,label\n";
    for (size_t i = 0; i < labels->rows.size(); ++i) {
      const auto& c = labels->rows[i].cells;
      out << c[0] << "," << c[1] << "," << c[2] << "," << c[3] << "," << values[i] << "\n";
    }
  }
  for (GraspPartRule rule : {GraspPartRule::kGeometricV1, GraspPartRule::kSiteV2}) {
    auto a = kg::TripleStore::InMemory(), b = kg::TripleStore::InMemory();
    ASSERT_TRUE(ImportSg14000(*a, {.dir = RealDir(), .assign_grasp_parts = true, .grasp_part_rule = rule}).ok());
    ASSERT_TRUE(ImportSg14000(*b, {.dir = dir.string(), .assign_grasp_parts = true, .grasp_part_rule = rule}).ok());
    size_t compared = 0, derived = 0;
    // Every rule-derived fact (onPart, the shape and grasp-site facts) of every grasp and object.
    auto rule_facts = [](const kg::TripleStore& store, const kg::Term& node) {
      std::vector<std::string> out;
      for (const kg::Statement& st : store.StatementsAbout(node))
        if (st.provenance.source.rfind("rule:", 0) == 0)
          out.push_back(st.predicate.ToCompact() + " " + st.object.ToCompact() + " " + st.provenance.source);
      std::sort(out.begin(), out.end());
      return out;
    };
    for (const kg::Term& g : a->Subjects(vocab::Type(), Node(vocab::kGrasp))) {
      auto pa = a->Object(g, Node(vocab::kOnPart)), pb = b->Object(g, Node(vocab::kOnPart));
      ASSERT_TRUE(pa && pb);
      EXPECT_EQ(*pa, *pb) << g.ToCompact();
      auto fa = rule_facts(*a, g);
      EXPECT_EQ(fa, rule_facts(*b, g)) << g.ToCompact();
      derived += fa.size();
      ++compared;
    }
    for (const kg::Term& o : a->Subjects(vocab::Type(), Node(vocab::kObject))) {
      auto fa = rule_facts(*a, o);
      EXPECT_EQ(fa.size(), 4u) << o.ToCompact() << ": upright shape, footprint, containment, size";
      EXPECT_EQ(fa, rule_facts(*b, o)) << o.ToCompact();
    }
    EXPECT_EQ(compared, 640u);
    EXPECT_GE(derived, 640u * 4) << "onPart, region, protrusion and site geometry at least, per grasp";
  }
  auto a = kg::TripleStore::InMemory(), b = kg::TripleStore::InMemory();
  ASSERT_TRUE(ImportSg14000(*a, {.dir = RealDir()}).ok());
  ASSERT_TRUE(ImportSg14000(*b, {.dir = dir.string()}).ok());
  // And the labels really differ.
  size_t differing = 0;
  for (const kg::Term& l : a->Subjects(vocab::Type(), Node(vocab::kLabel)))
    if (a->Object(l, Node(vocab::kLabelValue)) != b->Object(l, Node(vocab::kLabelValue))) ++differing;
  EXPECT_GT(differing, 1000u);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace cage::datasets
