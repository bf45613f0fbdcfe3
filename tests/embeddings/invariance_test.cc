// What is arbitrary in a frame must not change a score (docs/model.md, "Invariant geometry").
// SG14000-R's grasp relative position is measured along the object's extents in the robot's
// frame: along the vertical the sign means up, along the two horizontal axes it only says
// where the robot stood. This test writes a mirrored copy of the data set (every object's
// horizontal entries negated, the vertical found as the importer finds it), imports both and
// checks that a model trained invariant gives the same probabilities — so the same ranking —
// on every test context, while the raw-position model does not.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>

#include "cage/datasets/csv.h"
#include "cage/datasets/sg14000.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/kg/grasp_semantics.h"
#include "test_data.h"

namespace cage::embeddings {
namespace {

namespace fs = std::filesystem;

// The grasps.csv of `dir` with every object's horizontal relative-position entries negated.
std::string MirroredGrasps(const std::string& dir) {
  auto objects = datasets::ReadCsvFile(dir + "/objects.csv");
  auto grasps = datasets::ReadCsvFile(dir + "/grasps.csv");
  EXPECT_TRUE(objects.ok() && grasps.ok());
  const int oid = objects->Column("object_id");
  std::map<std::string, std::vector<float>> shape_of;
  const char* shape_cols[] = {"object_spherical_resemblance", "object_cylindrical_resemblance", "object_elongatedness_0",
                              "object_elongatedness_1",       "object_volume",                  "object_opening"};
  for (const auto& row : objects->rows) {
    std::vector<float> v;
    for (const char* c : shape_cols) v.push_back(std::stof(row.cells[objects->Column(c)]));
    shape_of[row.cells[oid]] = v;
  }
  const int gid = grasps->Column("object_id");
  int pos[3], angle = grasps->Column("grasp_opening_angle"), dist = grasps->Column("grasp_opening_distance");
  for (int k = 0; k < 3; ++k) pos[k] = grasps->Column("grasp_relative_position_" + std::to_string(k));
  // The vertical entry of each object, as the importer derives it (kg/grasp_semantics.h).
  std::map<std::string, std::vector<kg::GraspGeometry>> geometry;
  for (const auto& row : grasps->rows) {
    kg::GraspGeometry g;
    for (int k = 0; k < 3; ++k) g.relative_position[k] = std::stod(row.cells[pos[k]]);
    g.opening_angle = std::stod(row.cells[angle]);
    g.opening_distance = std::stod(row.cells[dist]);
    geometry[row.cells[gid]].push_back(g);
  }
  std::map<std::string, int> vertical;
  for (const auto& [id, g] : geometry) {
    auto shape = kg::ShapeDescriptor::FromSg14000(shape_of[id]);
    EXPECT_TRUE(shape.ok());
    auto semantics = kg::DeriveGraspSemantics(*shape, g);
    EXPECT_TRUE(semantics.ok());
    vertical[id] = semantics->object.vertical_axis;
  }
  std::string out;
  for (size_t i = 0; i < grasps->header.size(); ++i) out += (i ? "," : "") + grasps->header[i];
  out += "\n";
  for (const auto& row : grasps->rows) {
    std::vector<std::string> cells = row.cells;
    for (int k = 0; k < 3; ++k) {
      if (k == vertical[row.cells[gid]]) continue;
      std::string& c = cells[pos[k]];
      c = c.front() == '-' ? c.substr(1) : "-" + c;
    }
    for (size_t i = 0; i < cells.size(); ++i) out += (i ? "," : "") + cells[i];
    out += "\n";
  }
  return out;
}

ExampleSet Walk(const std::string& dir) {
  auto store = kg::TripleStore::InMemory();
  auto imported = datasets::ImportSg14000(*store, {.dir = dir, .assign_grasp_parts = true});
  EXPECT_TRUE(imported.ok()) << imported.status().ToString();
  auto set = ExtractExamples(*store);
  EXPECT_TRUE(set.ok()) << set.status().ToString();
  return std::move(set).value();
}

TEST(Invariance, MirroringTheHorizontalAxesKeepsTheRanking) {
  const std::string data = ::cage::testing::Sg14000Dir();
  CAGE_REQUIRE_DATA(data + "/labels.csv", "SG14000-R");
  const fs::path mirrored = fs::temp_directory_path() / ("cage_mirrored_sg14000_" + std::to_string(getpid()));
  fs::create_directories(mirrored);
  fs::copy_file(data + "/objects.csv", mirrored / "objects.csv", fs::copy_options::overwrite_existing);
  fs::copy_file(data + "/labels.csv", mirrored / "labels.csv", fs::copy_options::overwrite_existing);
  std::ofstream(mirrored / "grasps.csv") << MirroredGrasps(data);
  const ExampleSet original = Walk(data);
  const ExampleSet flipped = Walk(mirrored.string());
  fs::remove_all(mirrored);
  ASSERT_EQ(original.size(), flipped.size());
  size_t changed_rows = 0;
  for (size_t r = 0; r < original.size(); ++r) changed_rows += original.grasp_of(r).dense != flipped.grasp_of(r).dense;
  ASSERT_GT(changed_rows, original.size() / 2) << "the mirror changed the raw descriptors";

  // Train on the objects with an even id, test on the rest (the same rows in both sets).
  std::vector<size_t> train, test;
  for (size_t r = 0; r < original.size(); ++r) (original.examples[r].object % 2 == 0 ? train : test).push_back(r);
  auto max_change = [&](const ModelOptions& options) {
    auto model = WideDeepModel::Train(original, train, options);
    EXPECT_TRUE(model.ok()) << model.status().ToString();
    auto a = (*model)->Predict(original, test), b = (*model)->Predict(flipped, test);
    EXPECT_TRUE(a.ok() && b.ok());
    return (*a - *b).cwiseAbs().maxCoeff();
  };
  ModelOptions options;
  options.epochs = 20;
  options.invariant_geometry = true;
  EXPECT_EQ(max_change(options), 0.0) << "an invariant model's probabilities moved under the mirror";
  options.invariant_geometry = false;  // the raw position: the mirror is visible to it
  EXPECT_GT(max_change(options), 1e-3) << "the test's mirror changes nothing a raw model reads";
}

}  // namespace
}  // namespace cage::embeddings
