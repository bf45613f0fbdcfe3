// Our SPARQL engine against a reference: Oxigraph (npm `oxigraph`, installed into the build tree
// by scripts/npm_deps.sh) loads the N-Triples export of the SG14000-R store and runs every query
// of tests/kg/sparql/*.rq (scripts/node/oxigraph_runner.cjs); each answer must be the same set of
// rows as ours — the same sequence for the files whose first line says "ordered". Terms compare
// exactly, except numbers, which compare by datatype and value (Oxigraph writes canonical forms).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "cage/datasets/sg14000.h"
#include "cage/kg/rdf_io.h"
#include "cage/kg/sparql.h"
#include "test_data.h"

namespace cage {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::string ReadFile(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// One binding as a comparable string: <iri>, or datatype + value (numbers by value).
std::string Canonical(const json& b) {
  const std::string value = b.at("value").get<std::string>();
  if (b.at("type") == "uri") return "<" + value + ">";
  const std::string xsd = "http://www.w3.org/2001/XMLSchema#";
  const std::string dt = b.contains("datatype") ? b.at("datatype").get<std::string>() : xsd + "string";
  if (dt == xsd + "integer") return "int:" + std::to_string(std::stoll(value));
  if (dt == xsd + "double" || dt == xsd + "decimal" || dt == xsd + "float") {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.17g", std::stod(value));
    return dt.substr(xsd.size()) + ":" + buf;
  }
  return "\"" + value + "\"^^" + dt;
}

struct Answer {
  std::vector<std::string> vars;
  std::vector<std::string> rows;  // "var=term;..." in vars' order
  std::optional<bool> boolean;
};

Answer Parse(const std::string& text) {
  const json j = json::parse(text);
  Answer a;
  if (j.contains("boolean")) {
    a.boolean = j.at("boolean").get<bool>();
    return a;
  }
  for (const auto& v : j.at("head").at("vars")) a.vars.push_back(v.get<std::string>());
  std::vector<std::string> sorted_vars = a.vars;
  std::sort(sorted_vars.begin(), sorted_vars.end());
  for (const auto& binding : j.at("results").at("bindings")) {
    std::string row;
    for (const std::string& v : sorted_vars) row += v + "=" + (binding.contains(v) ? Canonical(binding.at(v)) : "UNBOUND") + "; ";
    a.rows.push_back(row);
  }
  return a;
}

std::string Show(const std::vector<std::string>& rows, size_t n = 5) {
  std::string out;
  for (size_t i = 0; i < rows.size() && i < n; ++i) out += "\n    " + rows[i];
  if (rows.size() > n) out += "\n    ... (" + std::to_string(rows.size()) + " rows)";
  return out;
}

TEST(SparqlAgainstOxigraph, EveryQueryGivesTheSameAnswerOnSg14000) {
  CAGE_REQUIRE_DATA(testing::Sg14000Dir() + "/labels.csv", "SG14000-R");
  const fs::path node_modules = fs::path(CAGE_BINARY_DIR) / "node" / "node_modules";
  ASSERT_TRUE(fs::exists(node_modules / "oxigraph")) << "oxigraph is not installed in " << node_modules
                                                      << " (the build's cage_node_deps target installs it)";
  auto store = kg::TripleStore::InMemory();
  auto imported = datasets::ImportSg14000(*store, {.dir = testing::Sg14000Dir(), .assign_grasp_parts = true});
  ASSERT_TRUE(imported.ok()) << imported.status().ToString();

  const fs::path work = fs::path(CAGE_BINARY_DIR) / "tmp" / "sparql_oxigraph_test";
  fs::remove_all(work);
  fs::create_directories(work);
  const fs::path nt = work / "sg14000.nt";
  ASSERT_TRUE(kg::ExportRdfFile(*store, nt.string(), kg::RdfFormat::kNTriples).ok());

  std::vector<fs::path> queries;
  for (const auto& e : fs::directory_iterator(fs::path(CAGE_SOURCE_DIR) / "tests" / "kg" / "sparql"))
    if (e.path().extension() == ".rq") queries.push_back(e.path());
  std::sort(queries.begin(), queries.end());
  ASSERT_GE(queries.size(), 30u);

  std::string command = "node " + (fs::path(CAGE_SOURCE_DIR) / "scripts" / "node" / "oxigraph_runner.cjs").string() + " " +
                        node_modules.string() + " " + nt.string() + " " + (work / "oxigraph").string() + " 1";
  for (const auto& q : queries) command += " " + q.string();
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  std::string output;
  char buf[4096];
  while (size_t n = fread(buf, 1, sizeof buf, pipe)) output.append(buf, n);
  const int rc = pclose(pipe);
  ASSERT_EQ(rc, 0) << "the Oxigraph runner failed:\n" << output;
  ASSERT_NE(output.find("load "), std::string::npos) << output;
  EXPECT_NE(output.find(" " + std::to_string(store->size()) + "\n"), std::string::npos)
      << "Oxigraph did not load all " << store->size() << " triples:\n" << output.substr(0, output.find('\n'));

  size_t nonempty = 0;
  for (const auto& q : queries) {
    SCOPED_TRACE(q.filename().string());
    const std::string text = ReadFile(q);
    const bool ordered = text.substr(0, text.find('\n')).find("ordered") != std::string::npos;
    auto ours = kg::RunSparql(*store, text);
    ASSERT_TRUE(ours.ok()) << ours.status().ToString();
    const Answer mine = Parse(ours->ToJson());
    const Answer ref = Parse(ReadFile(work / "oxigraph" / (q.stem().string() + ".srj")));
    EXPECT_EQ(mine.boolean, ref.boolean);
    EXPECT_EQ(mine.vars, ref.vars);
    std::vector<std::string> a = mine.rows, b = ref.rows;
    if (!ordered) {
      std::sort(a.begin(), a.end());
      std::sort(b.begin(), b.end());
    }
    EXPECT_EQ(a, b) << "ours (" << a.size() << " rows):" << Show(a) << "\n  Oxigraph (" << b.size() << " rows):" << Show(b);
    if (!a.empty() || mine.boolean.value_or(false)) ++nonempty;
  }
  // A set whose answers were all empty would agree with any engine.
  EXPECT_GE(nonempty, queries.size() - 3);
}

}  // namespace
}  // namespace cage
