// Perception behaviour that needs no real data: bad input gives clear errors, materials,
// graph facts pass the schema, ReplacingBatch keeps re-perceiving idempotent.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "cage/kg/reasoning.h"
#include "cage/kg/vocabulary.h"
#include "cage/perception/io.h"
#include "cage/perception/pipeline.h"
#include "test_util.h"

namespace cage::perception {
namespace {

namespace fs = std::filesystem;

fs::path TempDir(const std::string& name) {
  fs::path d = fs::temp_directory_path() / ("cage_perception_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void WriteText(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

// A synthetic capture folder: depth `w`x`h` filled with `mm`, colour `cw`x`ch`.
fs::path MakeCapture(const std::string& name, int w, int h, uint16_t mm, int cw, int ch) {
  const fs::path d = TempDir(name);
  cv::imwrite((d / "depth.png").string(), cv::Mat(h, w, CV_16UC1, cv::Scalar(mm)));
  cv::imwrite((d / "color.png").string(), cv::Mat(ch, cw, CV_8UC3, cv::Scalar(10, 20, 30)));
  WriteText(d / "camera_intrinsics.txt", "500 0 320\n0 500 240\n0 0 1\n");
  WriteText(d / "camera_pose.txt", "1 0 0 0\n0 -1 0 0\n0 0 -1 0.5\n0 0 0 1\n");
  return d;
}

TEST(RgbdIo, MissingFolderIsNotFound) {
  auto f = LoadRgbdFolder("/nonexistent/capture");
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), StatusCode::kNotFound);
  EXPECT_NE(f.status().message().find("/nonexistent/capture"), std::string::npos);
}

TEST(RgbdIo, MissingDepthFileNamesIt) {
  const fs::path d = MakeCapture("nodepth", 64, 48, 500, 64, 48);
  fs::remove(d / "depth.png");
  auto f = LoadRgbdFolder(d.string());
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), StatusCode::kNotFound);
  EXPECT_NE(f.status().message().find("depth.png"), std::string::npos) << f.status().ToString();
}

TEST(RgbdIo, EmptyDepthIsInvalidArgument) {
  const fs::path d = MakeCapture("emptydepth", 64, 48, 0, 64, 48);
  auto f = LoadRgbdFolder(d.string());
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(f.status().message().find("no valid reading"), std::string::npos) << f.status().ToString();
}

TEST(RgbdIo, MismatchedColourAndDepthSizesAreRejected) {
  const fs::path d = MakeCapture("mismatch", 64, 48, 500, 32, 24);
  auto f = LoadRgbdFolder(d.string());
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(f.status().message().find("32x24"), std::string::npos) << f.status().ToString();
}

TEST(RgbdIo, EightBitDepthIsRejected) {
  const fs::path d = MakeCapture("depth8", 64, 48, 500, 64, 48);
  cv::imwrite((d / "depth.png").string(), cv::Mat(48, 64, CV_8UC1, cv::Scalar(50)));
  auto f = LoadRgbdFolder(d.string());
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), StatusCode::kInvalidArgument);
}

TEST(RgbdIo, MalformedIntrinsicsAreParseErrors) {
  const fs::path d = MakeCapture("badk", 64, 48, 500, 64, 48);
  WriteText(d / "camera_intrinsics.txt", "500 0 320\n0 500\n");
  auto f = LoadRgbdFolder(d.string());
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), StatusCode::kParseError);
  EXPECT_NE(f.status().message().find("camera_intrinsics.txt"), std::string::npos) << f.status().ToString();
}

TEST(RgbdIo, NonRotationPoseIsParseError) {
  const fs::path d = MakeCapture("badpose", 64, 48, 500, 64, 48);
  WriteText(d / "camera_pose.txt", "2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");
  auto f = LoadRgbdFolder(d.string());
  ASSERT_FALSE(f.ok());
  EXPECT_EQ(f.status().code(), StatusCode::kParseError);
}

// OpenCV picks a decoder by content: a fuzzed DICOM named image.png made GDCM abort the process
// (tests/fuzz/corpus/fuzz_png/dicom_named_png). Only PNG bytes are decoded, whatever the name.
TEST(ImageIo, OnlyPngIsDecodedWhateverTheFileIsCalled) {
  const std::string dicom = std::string(CAGE_SOURCE_DIR) + "/tests/fuzz/corpus/fuzz_png/dicom_named_png";
  const fs::path d = TempDir("notpng");
  fs::copy_file(dicom, d / "depth.png");
  cv::imwrite((d / "real.jpg").string(), cv::Mat(8, 8, CV_8UC3, cv::Scalar(10, 20, 30)));
  fs::copy_file(d / "real.jpg", d / "color.png");
  for (const auto& [file, result] :
       {std::pair{d / "depth.png", LoadDepthImage((d / "depth.png").string()).status()},
        std::pair{d / "color.png", LoadColorImage((d / "color.png").string()).status()},
        std::pair{d / "color.png", LoadLabelImage((d / "color.png").string()).status()}}) {
    EXPECT_EQ(result.code(), StatusCode::kParseError) << file << ": " << result.ToString();
    EXPECT_NE(result.message().find("is not a PNG file (CAGE reads PNG images only)"), std::string::npos) << result.ToString();
  }
  cv::imwrite((d / "ok.png").string(), cv::Mat(8, 8, CV_8UC3, cv::Scalar(10, 20, 30)));
  auto ok = LoadColorImage((d / "ok.png").string());
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_EQ(ok->width, 8);
  EXPECT_EQ(ok->data[0], 10);  // OpenCV's BGR order, kept
}

TEST(CloudIo, MissingAndUnknownFormatAreErrors) {
  EXPECT_EQ(LoadCloudFile("/nonexistent.pcd").status().code(), StatusCode::kNotFound);
  const fs::path d = TempDir("xyz");
  WriteText(d / "c.xyz", "0 0 0\n");
  EXPECT_EQ(LoadCloudFile((d / "c.xyz").string()).status().code(), StatusCode::kInvalidArgument);
  WriteText(d / "bad.pcd", "this is not a pcd file\n");
  EXPECT_FALSE(LoadCloudFile((d / "bad.pcd").string()).ok());
}

TEST(CloudIo, PcdRoundTripKeepsPointsAndColours) {
  Cloud c;
  for (int i = 0; i < 10; ++i) {
    c.points.emplace_back(0.01f * i, -0.02f * i, 0.5f);
    c.rgb.push_back({static_cast<uint8_t>(i), 100, 200});
  }
  const fs::path d = TempDir("roundtrip");
  ASSERT_TRUE(SaveCloudFile(c, (d / "c.pcd").string()).ok());
  auto back = LoadCloudFile((d / "c.pcd").string());
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ASSERT_EQ(back->size(), 10u);
  ASSERT_TRUE(back->has_rgb());
  EXPECT_NEAR(back->points[7].y(), -0.14f, 1e-6);
  EXPECT_EQ(back->rgb[7][0], 7);
  EXPECT_EQ(back->rgb[7][2], 200);
}

TEST(SceneSegmentation, CloudWithNoPlaneIsFailedPrecondition) {
  // Points on a sphere: no plane holds a quarter of them.
  Cloud c;
  std::mt19937_64 rng(3);
  std::normal_distribution<float> n(0, 1);
  for (int i = 0; i < 4000; ++i) {
    Eigen::Vector3f p(n(rng), n(rng), n(rng));
    c.points.push_back(0.1f * p.normalized());
  }
  auto plane = FitTablePlane(c, Eigen::Vector3d(0, 0, 1), SceneOptions{});
  ASSERT_FALSE(plane.ok());
  EXPECT_EQ(plane.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(plane.status().message().find("no table plane"), std::string::npos) << plane.status().ToString();
  auto seg = SegmentScene(c, Eigen::Vector3d(0, 0, 1));
  EXPECT_EQ(seg.status().code(), StatusCode::kFailedPrecondition);
}

TEST(SceneSegmentation, EmptyDepthFrameIsInvalidArgument) {
  RgbdFrame f;
  f.camera.intrinsics << 500, 0, 320, 0, 500, 240, 0, 0, 1;
  EXPECT_EQ(UnprojectDepth(f).status().code(), StatusCode::kInvalidArgument);
  f.depth.width = 4;
  f.depth.height = 4;
  f.depth.millimetres.assign(16, 0);
  auto c = UnprojectDepth(f);
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("no depth reading"), std::string::npos);
}

TEST(SceneSegmentation, SyntheticTableAndBoxAreSeparated) {
  Cloud c;
  for (int i = 0; i < 100; ++i)
    for (int j = 0; j < 100; ++j) c.points.emplace_back(0.005f * i, 0.005f * j, 0.0f);
  for (int i = 0; i < 20; ++i)
    for (int j = 0; j < 20; ++j)
      for (int k = 1; k <= 10; ++k) {
        if (i == 0 || j == 0 || i == 19 || j == 19 || k == 10) c.points.emplace_back(0.2f + 0.003f * i, 0.2f + 0.003f * j, 0.005f * k);
      }
  auto seg = SegmentScene(c, Eigen::Vector3d(0.25, 0.25, 1.0));
  ASSERT_TRUE(seg.ok()) << seg.status().ToString();
  EXPECT_GT(seg->table.normal.z(), 0.999);
  EXPECT_NEAR(seg->table.d, 0.0, 1e-3);
  EXPECT_GT(seg->object.size(), 500u);
  for (const auto& p : seg->object.points) EXPECT_GT(p.z(), 0.005f);
  ASSERT_TRUE(seg->object.has_normals());
}

TEST(GraspsCsv, BadRowsNameTheLine) {
  const fs::path d = TempDir("grasps");
  WriteText(d / "g.csv", "grasp_id,m00,m01,m02,m03,m10,m11,m12,m13,m20,m21,m22,m23,m30,m31,m32,m33\n"
                         "0,1,0,0,0.1,0,1,0,0.2,0,0,1,0.3,0,0,0,1\n"
                         "1,1,0,0,0.1,0,1,0\n");
  auto g = LoadGraspsCsv((d / "g.csv").string());
  ASSERT_FALSE(g.ok());
  EXPECT_EQ(g.status().code(), StatusCode::kParseError);
  EXPECT_NE(g.status().message().find(":3:"), std::string::npos) << g.status().ToString();
  WriteText(d / "s.csv", "grasp_id,m00,m01,m02,m03,m10,m11,m12,m13,m20,m21,m22,m23,m30,m31,m32,m33\n"
                         "0,2,0,0,0.1,0,1,0,0.2,0,0,1,0.3,0,0,0,1\n");
  EXPECT_NE(LoadGraspsCsv((d / "s.csv").string()).status().message().find("rigid"), std::string::npos);
  EXPECT_EQ(LoadGraspsCsv("/nonexistent.csv").status().code(), StatusCode::kNotFound);
}

// A flat plate on the table seen from above: `width` x `length` metres at height `z`, every
// normal facing up (as a single view sees a thin flat object), points 2 mm apart.
Cloud FlatPlate(double width, double length, double z = 0.003) {
  Cloud c;
  for (double x = -width / 2; x <= width / 2 + 1e-9; x += 0.002)
    for (double y = -length / 2; y <= length / 2 + 1e-9; y += 0.002) {
      c.points.emplace_back(static_cast<float>(x), static_cast<float>(y), static_cast<float>(z));
      c.normals.emplace_back(0.0f, 0.0f, 1.0f);
    }
  return c;
}

// Issue 12: a thin flat object seen from one side has no opposing normals; the sampler pinches
// it across its width, from edge to edge of its outline, with the fingers closing across it.
TEST(GraspSampler, PinchesAThinFlatPlateAcrossItsWidth) {
  const Cloud plate = FlatPlate(0.03, 0.20);  // a spatula handle's proportions
  AntipodalOptions opt;
  opt.count = 20;
  const Eigen::Vector3d camera(0.0, -0.3, 0.5);
  auto a = SampleAntipodalGrasps(plate, opt, Eigen::Vector3d::UnitZ(), camera);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  EXPECT_GE(a->size(), 10u);
  auto b = SampleAntipodalGrasps(plate, opt, Eigen::Vector3d::UnitZ(), camera);
  ASSERT_TRUE(b.ok());
  ASSERT_EQ(a->size(), b->size()) << "deterministic for a seed";
  for (size_t k = 0; k < a->size(); ++k) {
    const Grasp& g = (*a)[k];
    EXPECT_EQ(g.centre(), (*b)[k].centre());
    EXPECT_EQ(g.source, "perception:pinch-sampler");
    EXPECT_NEAR(g.width, 0.03, 0.006) << "across the 3 cm width, not along the 20 cm length";
    const Eigen::Matrix3d r = g.pose.linear();
    EXPECT_LT((r.transpose() * r - Eigen::Matrix3d::Identity()).norm(), 1e-9);
    EXPECT_GT(std::abs(r.col(0).x()), 0.9) << "closing axis across the plate (x)";
    EXPECT_LT(r.col(2).z(), -0.9) << "approach from above";
    EXPECT_NEAR(g.centre().z(), 0.003, 1e-3) << "centre on the plate";
    EXPECT_LE(std::abs(g.centre().y()), 0.1 + 1e-6);
  }
}

// Nothing a parallel gripper can close on: a typed error saying what each pass tried and why.
TEST(GraspSampler, NoGraspIsAFailedPreconditionThatSaysWhy) {
  const Cloud wide = FlatPlate(0.30, 0.30);  // wider than the gripper both ways
  AntipodalOptions opt;
  opt.max_trials = 2000;
  auto none = SampleAntipodalGrasps(wide, opt);
  ASSERT_FALSE(none.ok());
  EXPECT_EQ(none.status().code(), StatusCode::kFailedPrecondition);
  const std::string& m = none.status().message();
  EXPECT_NE(m.find("no antipodal pair"), std::string::npos) << m;
  EXPECT_NE(m.find("pinch pass"), std::string::npos) << m;
  EXPECT_NE(m.find("wider than"), std::string::npos) << m;
  opt.pinch = false;
  none = SampleAntipodalGrasps(FlatPlate(0.03, 0.2), opt);
  ASSERT_FALSE(none.ok()) << "without the pinch pass a flat plate has no grasp";
  EXPECT_NE(none.status().message().find("pinch pass off"), std::string::npos) << none.status().message();
}

TEST(GraspsCsv, PoseVectorIsTranslationThenUnitQuaternion) {
  Grasp g;
  g.pose = Eigen::Translation3d(0.1, 0.2, 0.3) * Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitZ());
  const auto v = g.PoseVector();
  ASSERT_EQ(v.size(), 7u);
  EXPECT_FLOAT_EQ(v[0], 0.1f);
  EXPECT_FLOAT_EQ(v[2], 0.3f);
  EXPECT_NEAR(v[3], std::cos(0.25), 1e-6);
  EXPECT_NEAR(v[6], std::sin(0.25), 1e-6);
}

PartSegmentation TwoParts() {
  PartSegmentation s;
  s.parts.resize(2);
  s.parts[0].name = "body";
  s.parts[0].affordance = "contain";
  s.parts[1].name = "handle";
  s.parts[1].affordance = "grasp";
  return s;
}

TEST(Materials, GivenLabelsByPartAffordanceAndDefault) {
  auto labels = ParseMaterialLabels("ceramic, grasp=plastic");
  ASSERT_TRUE(labels.ok());
  PartSegmentation s = TwoParts();
  ASSERT_TRUE(AssignGivenMaterials(*labels, &s).ok());
  EXPECT_EQ(s.parts[0].material, "ceramic");
  EXPECT_EQ(s.parts[1].material, "plastic");
  EXPECT_EQ(s.parts[1].material_source, "perception:given-label");
  auto typo = ParseMaterialLabels("hndle=metal");
  ASSERT_TRUE(typo.ok());
  Status st = AssignGivenMaterials(*typo, &s);
  EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(st.message().find("hndle"), std::string::npos);
  EXPECT_FALSE(ParseMaterialLabels("a,b").ok());
}

// Fixture spectra: three smooth reference curves; readings are noisy copies sampled on a
// different wavelength grid.
double Curve(const std::string& m, double nm) {
  const double x = (nm - 400) / 300;
  if (m == "ceramic") return 0.8 + 0.1 * x;
  if (m == "metal") return 0.3 + 0.5 * x * x;
  return 0.2 + 0.6 * std::exp(-std::pow((x - 0.5) / 0.15, 2));  // plastic: a coloured peak
}

TEST(Materials, NearestSpectrumClassifierMatchesTheFixture) {
  const fs::path d = TempDir("spectra");
  std::ofstream lib(d / "library.csv");
  lib << "material";
  for (int nm = 400; nm <= 700; nm += 25) lib << "," << nm;
  lib << "\n";
  for (const char* m : {"ceramic", "metal", "plastic"}) {
    lib << m;
    for (int nm = 400; nm <= 700; nm += 25) lib << "," << Curve(m, nm);
    lib << "\n";
  }
  lib.close();
  std::ofstream rd(d / "readings.csv");
  rd << "part";
  for (int nm = 390; nm <= 710; nm += 10) rd << "," << nm;
  rd << "\n";
  std::mt19937_64 rng(11);
  std::normal_distribution<double> noise(0, 0.01);
  const std::map<std::string, std::string> truth = {{"body", "ceramic"}, {"handle", "plastic"}};
  for (const auto& [part, m] : truth) {
    rd << part;
    for (int nm = 390; nm <= 710; nm += 10) rd << "," << Curve(m, nm) + noise(rng);
    rd << "\n";
  }
  rd.close();
  auto library = LoadSpectralLibrary((d / "library.csv").string());
  ASSERT_TRUE(library.ok()) << library.status().ToString();
  auto readings = LoadSpectralReadings((d / "readings.csv").string());
  ASSERT_TRUE(readings.ok()) << readings.status().ToString();
  NearestSpectrumClassifier clf(*library);
  auto metal = clf.Classify({{400, 500, 600, 700}, {Curve("metal", 400), Curve("metal", 500), Curve("metal", 600), Curve("metal", 700)}});
  ASSERT_TRUE(metal.ok()) << metal.status().ToString();
  EXPECT_EQ(metal->material, "metal");
  PartSegmentation s = TwoParts();
  ASSERT_TRUE(AssignSpectralMaterials(clf, *readings, &s).ok());
  EXPECT_EQ(s.parts[0].material, "ceramic");
  EXPECT_EQ(s.parts[1].material, "plastic");
  EXPECT_EQ(s.parts[1].material_source, "perception:spectral:nearest-spectrum");
  // A reading that does not cover the library's range is an error, not a guess.
  EXPECT_EQ(clf.Classify({{450, 500}, {0.5, 0.5}}).status().code(), StatusCode::kInvalidArgument);
}

// A small hand-made perceived object.
PerceivedObject TinyObject() {
  PerceivedObject o;
  o.object_class = "mug";
  o.input_source = "unit-test";
  for (int i = 0; i < 20; ++i) o.object.points.emplace_back(0.01f * i, 0, 0.05f);
  o.parts = TwoParts();
  o.parts.source = "perception:geometric-segmenter";
  o.parts.labels.assign(20, 0);
  for (int i = 10; i < 20; ++i) o.parts.labels[i] = 1;
  o.parts.parts[0].material = "ceramic";
  o.parts.parts[0].material_source = "perception:given-label";
  for (int k = 0; k < 3; ++k) {
    Grasp g;
    g.index = k;
    g.pose.translation() = Eigen::Vector3d(0.08 * k, 0, 0.06);
    g.source = "perception:grasps-csv";
    g.descriptor.assign(kGraspDescriptorSize, 0.5f);
    o.grasps.push_back(g);
  }
  EXPECT_TRUE(AssignGraspsToParts(o.object, o.parts, &o.grasps).ok());
  o.object_descriptor.assign(kObjectDescriptorSize, 0.1f);
  return o;
}

TEST(GraphFacts, BatchPassesTheSchemaAndCarriesProvenance) {
  auto store = kg::TripleStore::InMemory(/*validate=*/true);
  PerceivedObject o = TinyObject();
  auto batch = ToGraphBatch(o, {.id = "unit_mug"});
  ASSERT_TRUE(batch.ok()) << batch.status().ToString();
  Status s = store->Apply(*batch);
  ASSERT_TRUE(s.ok()) << s.ToString();
  namespace v = kg::vocab;
  EXPECT_TRUE(store->Contains(v::Node("unit_mug"), v::Node(v::kInstanceOf), v::Node("mug")));
  auto parts = kg::ObjectParts(*store, v::Node("unit_mug"));
  ASSERT_TRUE(parts.ok()) << parts.status().ToString();
  ASSERT_EQ(parts->size(), 2u);
  EXPECT_TRUE(store->Contains(v::Node("unit_mug_part_handle"), v::Node(v::kAffordanceP), v::Node("grasp")));
  EXPECT_TRUE(store->Contains(v::Node("unit_mug_grasp_2"), v::Node(v::kOnPart), v::Node("unit_mug_part_handle")));
  EXPECT_TRUE(store->Contains(v::Node("unit_mug_grasp_0"), v::Node(v::kOnPart), v::Node("unit_mug_part_body")));
  auto gp = kg::GraspPart(*store, v::Node("unit_mug_grasp_2"));
  ASSERT_TRUE(gp.ok());
  ASSERT_TRUE(gp->has_value());
  // Provenance of the derived link.
  const auto on = store->Match(store->Lookup(v::Node("unit_mug_grasp_2")), store->Lookup(v::Node(v::kOnPart)), std::nullopt);
  ASSERT_EQ(on.size(), 1u);
  EXPECT_EQ(store->provenance(on[0]).source, "perception:nearest-point");
  EXPECT_EQ(store->provenance(on[0]).origin, kg::Origin::kInferred);
  const auto aff = store->Match(store->Lookup(v::Node("unit_mug_part_handle")), store->Lookup(v::Node(v::kAffordanceP)), std::nullopt);
  ASSERT_EQ(aff.size(), 1u);
  EXPECT_EQ(store->provenance(aff[0]).source, "perception:geometric-segmenter");
  const auto mat = store->Match(store->Lookup(v::Node("unit_mug_part_body")), store->Lookup(v::Node(v::kMaterialP)), std::nullopt);
  ASSERT_EQ(mat.size(), 1u);
  EXPECT_EQ(store->provenance(mat[0]).source, "perception:given-label");
}

TEST(GraphFacts, RePerceivingReplacesInsteadOfPilingUp) {
  auto store = kg::TripleStore::InMemory(true);
  PerceivedObject o = TinyObject();
  ASSERT_TRUE(store->Apply(*ToGraphBatch(o, {.id = "unit_mug"})).ok());
  const size_t before = store->size();
  // Different descriptors and one grasp fewer: a plain re-apply would break cardinality 1.
  o.grasps.pop_back();
  for (Grasp& g : o.grasps) g.descriptor.assign(kGraspDescriptorSize, 0.25f);
  auto batch = ToGraphBatch(o, {.id = "unit_mug"});
  ASSERT_TRUE(batch.ok());
  Status s = store->Apply(ReplacingBatch(*store, "unit_mug", *batch));
  ASSERT_TRUE(s.ok()) << s.ToString();
  namespace v = kg::vocab;
  EXPECT_TRUE(store->Objects(v::Node("unit_mug_grasp_2"), v::Node(v::kGraspOf)).empty());
  EXPECT_LT(store->size(), before);
  EXPECT_EQ(store->Objects(v::Node("unit_mug_grasp_0"), v::Node(v::kDescriptor)).size(), 1u);
}

TEST(GraphFacts, BadNamesAreRejected) {
  PerceivedObject o = TinyObject();
  EXPECT_EQ(ToGraphBatch(o, {.id = ""}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ToGraphBatch(o, {.id = "has space"}).status().code(), StatusCode::kInvalidArgument);
  o.object_class = "";
  EXPECT_EQ(ToGraphBatch(o, {.id = "ok"}).status().code(), StatusCode::kInvalidArgument);
}

TEST(GeometricSegmenter, UnknownClassAndTinyCloudAreErrors) {
  Cloud c;
  for (int i = 0; i < 100; ++i) c.points.emplace_back(0.001f * i, 0, 0.01f);
  GeometricPartSource seg;
  SegmentationInput in;
  in.object = &c;
  in.object_class = "teapot";
  auto r = seg.Segment(in);
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("teapot"), std::string::npos);
  Cloud tiny;
  tiny.points.emplace_back(0, 0, 0);
  in.object = &tiny;
  in.object_class = "mug";
  EXPECT_EQ(seg.Segment(in).status().code(), StatusCode::kInvalidArgument);
}

TEST(MaskPartSource, NeedsACameraAndAMatchingSize) {
  Cloud c;
  for (int i = 0; i < 100; ++i) c.points.emplace_back(0.001f * i, 0, 0.5f);
  Image mask;
  mask.width = 64;
  mask.height = 48;
  mask.channels = 1;
  mask.data.assign(64 * 48, 1);
  MaskPartSource src(mask);
  SegmentationInput in;
  in.object = &c;
  EXPECT_EQ(src.Segment(in).status().code(), StatusCode::kFailedPrecondition);
  CameraModel cam;
  cam.width = 640;
  cam.height = 480;
  in.camera = &cam;
  auto r = src.Segment(in);
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("64x48"), std::string::npos);
}

}  // namespace
}  // namespace cage::perception
