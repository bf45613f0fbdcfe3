// RDF interchange: our N-Triples and Turtle are read by another RDF tool (rdflib) with the same
// triple count, round-trip through our own importer, and import errors name file:line.
#include "cage/kg/rdf_io.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>

#include "cage/kg/vocabulary.h"

namespace cage::kg {
namespace {

using vocab::Node;
namespace fs = std::filesystem;

std::unique_ptr<TripleStore> Sample() {
  auto store = TripleStore::InMemory();
  Batch b;
  std::vector<float> esf(640, 0.0f);
  esf[3] = 1.5e-7f;
  esf[639] = 0.25f;
  b.Add(Node("bowl"), vocab::Type(), Node("ObjectClass"));
  b.Add(Node("pour"), vocab::Type(), Node("Task"));
  b.Add(Node("obj_1"), Node("instanceOf"), Node("bowl"), {Origin::kAsserted, "test"});
  b.Add(Node("obj_1"), Node("esf"), Term::FloatVector(esf));
  b.Add(Node("obj_1"), Node("name"), Term::String("glass bowl \"dotted\"\twith ü and \\"));
  b.Add(Node("obj_1"), Node("material"), Node("glass"));
  b.Add(Node("obj_1"), Node("hasPart"), Node("obj_1_part_0"));
  b.Add(Node("obj_1_part_0"), Node("affordance"), Node("contain"));
  b.Add(Node("obj_1_grasp_0"), Node("graspOf"), Node("obj_1"));
  b.Add(Node("obj_1_grasp_0"), Node("graspIndex"), Term::Integer(0));
  b.Add(Node("obj_1_grasp_0"), Node("pose"), Term::FloatVector({0.1f, -0.2f, 0.3f, 1, 0, 0, 0}));
  b.Add(Node("obj_1_grasp_0"), Term::Iri("http://example.org/score"), Term::Double(0.5));
  b.Add(Node("obj_1_grasp_0"), Term::Iri("http://example.org/score2"), Term::Double(3));
  b.Add(Node("ctx"), Node("task"), Node("pour"));
  b.Add(Node("ctx"), Node("object"), Node("obj_1"));
  b.Add(Node("lbl"), Node("context"), Node("ctx"));
  b.Add(Node("lbl"), Node("grasp"), Node("obj_1_grasp_0"));
  b.Add(Node("lbl"), Node("label"), Term::Integer(-1));
  Status s = store->Apply(b);
  EXPECT_TRUE(s.ok()) << s.ToString();
  return store;
}

std::string TempFile(const std::string& name) {
  fs::path dir = fs::temp_directory_path() / ("cage_rdf_test_" + std::to_string(getpid()));
  fs::create_directories(dir);
  return (dir / name).string();
}

// Triple count as rdflib sees it, or -1 if python/rdflib is missing.
int RdflibCount(const std::string& path, const char* format) {
  const char* python = fs::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
  std::string cmd = std::string(python) + " -c \"import sys, rdflib; g = rdflib.Graph(); g.parse(sys.argv[1], format=sys.argv[2]); print(len(g))\" '" +
                    path + "' " + format + " 2>&1";
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) return -1;
  std::string out;
  char buf[256];
  while (fgets(buf, sizeof buf, pipe)) out += buf;
  int rc = pclose(pipe);
  if (rc != 0) {
    ADD_FAILURE() << "rdflib failed on " << path << ":\n" << out;
    return -2;
  }
  return std::stoi(out);
}

TEST(RdfIo, RdflibReadsOurNTriplesAndTurtleWithTheSameCount) {
  auto store = Sample();
  for (auto [format, ext, rdflib_name] : {std::tuple{RdfFormat::kNTriples, ".nt", "nt"}, std::tuple{RdfFormat::kTurtle, ".ttl", "turtle"}}) {
    const std::string path = TempFile(std::string("sample") + ext);
    ASSERT_TRUE(ExportRdfFile(*store, path, format).ok());
    EXPECT_EQ(RdflibCount(path, rdflib_name), static_cast<int>(store->size())) << path;
  }
}

TEST(RdfIo, OwnExportRoundTrips) {
  auto store = Sample();
  for (RdfFormat format : {RdfFormat::kNTriples, RdfFormat::kTurtle}) {
    auto text = ExportRdfString(*store, format);
    ASSERT_TRUE(text.ok());
    auto copy = TripleStore::InMemory();
    auto summary = ImportRdfString(*copy, *text, format, "export");
    ASSERT_TRUE(summary.ok()) << summary.status().ToString() << "\n" << *text;
    EXPECT_EQ(summary->triples_read, store->size());
    ASSERT_EQ(copy->size(), store->size());
    store->Match(std::nullopt, std::nullopt, std::nullopt, [&](const EncodedTriple& t) {
      Statement st = store->Decode(t);
      EXPECT_TRUE(copy->Contains(st.subject, st.predicate, st.object))
          << st.subject.ToCompact() << " " << st.predicate.ToCompact() << " " << st.object.ToNTriples();
      return true;
    });
    // Re-importing is idempotent.
    auto again = ImportRdfString(*copy, *text, format, "export");
    ASSERT_TRUE(again.ok());
    EXPECT_EQ(again->added, 0u);
  }
  EXPECT_TRUE(ExportRdfString(*store, RdfFormat::kTurtle)->find("@prefix cage:") != std::string::npos);
}

TEST(RdfIo, ImportFileUsesExtensionAndProvenance) {
  const std::string path = TempFile("starter.ttl");
  {
    std::ofstream out(path);
    out << "@prefix cage: <https://w3id.org/cage/ns#> .\n"
           "cage:mug a cage:ObjectClass .\n"
           "cage:mug_1 cage:instanceOf cage:mug ;\n"
           "  cage:hasPart cage:mug_1_handle .\n"
           "cage:mug_1_handle cage:affordance cage:handle .\n";
  }
  auto store = TripleStore::InMemory();
  auto summary = ImportRdfFile(*store, path);
  ASSERT_TRUE(summary.ok()) << summary.status().ToString();
  EXPECT_EQ(summary->added, 4u);
  auto t = store->Match(store->Lookup(Node("mug_1")), store->Lookup(Node("hasPart")), std::nullopt);
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(store->provenance(t[0]).source, "rdf:starter.ttl");
  EXPECT_FALSE(RdfFormatFromPath("x.rdf").ok());
  EXPECT_EQ(ImportRdfFile(*store, TempFile("nope.nt")).status().code(), StatusCode::kNotFound);
}

TEST(RdfIo, ErrorsNameTheLineAndImportNothing) {
  auto store = TripleStore::InMemory();
  const std::string prefix = "@prefix cage: <https://w3id.org/cage/ns#> .\n";
  struct Case { std::string text; StatusCode code; std::string expected; };
  const Case cases[] = {
      {prefix + "cage:a cage:name \"ok\" .\ncage:b cage:name \"ok\" .\ncage:c cage:hasPart _:x .\n", StatusCode::kParseError,
       "bad.ttl:4: blank node"},
      {prefix + "cage:a cage:name \"ok\" .\ncage:b cage:name \"ok\"\ncage:c cage:name \"x\" .\n", StatusCode::kParseError, "bad.ttl:4:"},
      {prefix + "cage:a cage:name \"ok\" .\n\ncage:l cage:label \"2\"^^<http://www.w3.org/2001/XMLSchema#integer> .\n", StatusCode::kSchemaViolation,
       "bad.ttl:4: cage:label value 2 is outside [-1, 1]"},
      {prefix + "cage:a cage:name \"ok\" .\ncage:l cage:graspIndex \"x\"^^<http://www.w3.org/2001/XMLSchema#integer> .\n", StatusCode::kParseError,
       "bad.ttl:3: 'x' is not an integer"},
      {prefix + "cage:a cage:name \"ok\" .\nnope:a cage:name \"x\" .\n", StatusCode::kParseError, "bad.ttl:3"},
  };
  for (const Case& c : cases) {
    auto r = ImportRdfString(*store, c.text, RdfFormat::kTurtle, "bad.ttl");
    ASSERT_FALSE(r.ok()) << c.text;
    EXPECT_EQ(r.status().code(), c.code) << r.status().ToString();
    EXPECT_NE(r.status().message().find(c.expected), std::string::npos) << r.status().message();
    EXPECT_EQ(store->size(), 0u) << "a failed import changed the store";
  }
}

}  // namespace
}  // namespace cage::kg
