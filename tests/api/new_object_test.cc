// Meeting a new object (docs/results.md, "Objects never seen"): the README's robot loop on the
// real mug captures with a model trained on all of SG14000-R, which holds no mug. Runs the cage
// binary of this build, offline (no DDS).
//
// What must hold: the perceived parts (body, opening, handle) arrive through the graph's
// affordance ontology — 0 unmapped affordances — so the only unfamiliar value is the class;
// the reply says so; the context is not rejected, and the model is not certain that nothing
// suits (issue 22 found every p(suitable) 0.000); the top grasp for pouring is not on the
// opening (the class-agnostic head scores the mug: embeddings/class_agnostic.h). One taught label
// (a handle grasp, suitable for pour/hot) then moves the handle grasps more than the others.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>

#include "shell.h"
#include "test_data.h"

namespace {

namespace fs = std::filesystem;
using cage::api::testing::ShellRun;
using nlohmann::json;

const std::string kCage = std::string(CAGE_BINARY_DIR) + "/bin/cage";
ShellRun Sh(const std::string& cmd, bool with_stderr = true) { return cage::api::testing::RunShell(cmd, with_stderr); }

class NewObject : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("cage_new_object_" + std::to_string(getpid()));
    fs::create_directories(dir_);
    if (!fs::exists(cage::testing::Sg14000Dir() + "/labels.csv")) return;
    const ShellRun import = Sh(kCage + " graph import --store " + Store() + " --sg14000 " + cage::testing::Sg14000Dir() +
                               " --assign-grasp-parts");
    ASSERT_EQ(import.code, 0) << import.out;
    const ShellRun train = Sh(kCage + " train --store " + Store() + " --out " + Model());
    ASSERT_EQ(train.code, 0) << train.out;
    trained_ = true;
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  void SetUp() override {
    CAGE_REQUIRE_DATA(cage::testing::Sg14000Dir() + "/labels.csv", "SG14000-R");
    CAGE_REQUIRE_DATA(cage::testing::RealRgbdDir() + "/mug_1/depth.png", "the real RGB-D captures");
    ASSERT_TRUE(trained_);
  }
  static std::string Store() { return (dir_ / "sg.db").string(); }
  static std::string Model() { return (dir_ / "sg.model").string(); }

  // Perceives a capture into the store; returns the object id.
  static std::string Perceive(const std::string& capture) {
    const ShellRun r = Sh(kCage + " perceive --rgbd " + cage::testing::RealRgbdDir() + "/" + capture +
                          " --materials ceramic --store " + Store());
    EXPECT_EQ(r.code, 0) << r.out;
    return "cage:perceived_" + capture;
  }
  // The rank reply (JSON) for a stored object.
  static json Rank(const std::string& object, const std::string& task, const std::string& state) {
    const ShellRun r = Sh(kCage + " rank --offline --store " + Store() + " --model " + Model() + " --object " + object +
                              " --task " + task + " --state " + state + " --json",
                          /*with_stderr=*/false);
    EXPECT_EQ(r.code, 0) << r.out;
    return json::parse(r.out);
  }
  // grasp id -> the part it is on (cage:onPart).
  static std::map<std::string, std::string> PartsOf(const std::string& object) {
    const ShellRun r = Sh(kCage + " graph query --store " + Store() + " --json --limit 1000 '?g cage:graspOf " + object +
                              " . ?g cage:onPart ?p'",
                          false);
    EXPECT_EQ(r.code, 0) << r.out;
    std::map<std::string, std::string> out;
    const json result = json::parse(r.out);  // kept alive for the loop (a temporary's member would not be)
    for (const json& row : result["rows"]) out[row["g"].get<std::string>()] = row["p"].get<std::string>();
    EXPECT_FALSE(out.empty()) << r.out;
    return out;
  }

  static inline fs::path dir_;
  static inline bool trained_ = false;
};

TEST_F(NewObject, PerceivedPartsAreReadThroughTheOntology) {
  Perceive("mug_1");
  const ShellRun stats = Sh(kCage + " graph stats --json --store " + Store(), false);
  ASSERT_EQ(stats.code, 0) << stats.out;
  const json j = json::parse(stats.out);
  EXPECT_TRUE(j["affordance_ontology"].get<bool>());
  EXPECT_TRUE(j["unmapped_affordances"].empty()) << j["unmapped_affordances"].dump();
  const ShellRun show = Sh(kCage + " graph show cage:handle --store " + Store(), false);
  EXPECT_NE(show.out.find("affords"), std::string::npos) << show.out;
  // The class comes with its WordNet hypernyms (kg/classes.h): a mug is a drinking vessel, as a
  // bottle and a bowl are vessels.
  EXPECT_TRUE(j["class_ontology"].get<bool>());
  EXPECT_TRUE(j["unmapped_classes"].empty()) << j["unmapped_classes"].dump();
  const ShellRun mug = Sh(kCage + " graph show cage:mug --store " + Store(), false);
  EXPECT_NE(mug.out.find("hypernyms (WordNet 3.0, nearest first): drinking vessel, vessel, container"), std::string::npos)
      << mug.out;
}

TEST_F(NewObject, AMugForPouringIsNotRejectedAndNotScoredAsCertainlyUnsuitable) {
  for (const std::string capture : {"mug_1", "mug_2"}) {
    const std::string object = Perceive(capture);
    const json reply = Rank(object, "pour", "hot");
    EXPECT_FALSE(reply["rejected"].get<bool>()) << capture;
    // The reply names what was unfamiliar: the class, and nothing the ontology maps.
    std::vector<std::string> unfamiliar;
    for (const json& s : reply.value("context_steps", json::array()))
      if (s["kind"] == "unfamiliar") unfamiliar.push_back(s["subject"].get<std::string>() + "=" + s["object"].get<std::string>());
    EXPECT_EQ(unfamiliar, std::vector<std::string>{"class=mug"}) << capture << ": " << reply.dump(1).substr(0, 2000);
    const auto parts = PartsOf(object);
    ASSERT_FALSE(reply["grasps"].empty());
    const std::string top = reply["grasps"][0]["id"];
    ASSERT_TRUE(parts.count(top)) << capture << ": " << top << " lies on no part (" << parts.size() << " grasps on parts)";
    const double best = reply["grasps"][0]["p_suitable"];
    EXPECT_GE(best, 0.01) << capture << ": every grasp scored (almost) certainly unsuitable";
    std::printf("%s pour/hot: top grasp %s on %s, p(suitable) %.3f\n", capture.c_str(), top.c_str(), parts.at(top).c_str(), best);
    EXPECT_EQ(parts.at(top).find("_part_opening"), std::string::npos) << capture << ": the top grasp for pouring is on the opening";
    // Every context step of a reply scored by the head says so.
    bool says_head = false;
    for (const json& s : reply["context_steps"])
      says_head |= s["kind"] == "unfamiliar" && s["text"].get<std::string>().find("class-agnostic head") != std::string::npos;
    EXPECT_TRUE(says_head) << capture;
  }
}

TEST_F(NewObject, OneTaughtHandleGraspMovesTheHandleGraspsMoreThanTheOthers) {
  const std::string object = Perceive("mug_1");
  const auto parts = PartsOf(object);
  const json before = Rank(object, "pour", "hot");
  std::string handle;
  for (const auto& [grasp, part] : parts)
    if (part.find("_part_handle") != std::string::npos && handle.empty()) handle = grasp;
  ASSERT_FALSE(handle.empty()) << "mug_1 has no grasp on its handle";
  // Teach into a copy of the store, retrain from scratch on it (cage train), rank again.
  const std::string taught_store = (dir_ / "taught.db").string(), taught_model = (dir_ / "taught.model").string();
  fs::copy_file(Store(), taught_store, fs::copy_options::overwrite_existing);
  const ShellRun teach = Sh(kCage + " teach --store " + taught_store + " --object " + object +
                            " --task pour --state hot --grasp " + handle + " --label suitable");
  ASSERT_EQ(teach.code, 0) << teach.out;
  const ShellRun train = Sh(kCage + " train --store " + taught_store + " --out " + taught_model);
  ASSERT_EQ(train.code, 0) << train.out;
  const ShellRun rank = Sh(kCage + " rank --offline --store " + taught_store + " --model " + taught_model + " --object " +
                               object + " --task pour --state hot --json",
                           false);
  ASSERT_EQ(rank.code, 0) << rank.out;
  const json after = json::parse(rank.out);
  std::map<std::string, double> p_before;
  for (const json& g : before["grasps"]) p_before[g["id"]] = g["p_suitable"];
  std::map<std::string, std::pair<double, int>> rise;  // part kind -> (sum of rises, grasps)
  for (const json& g : after["grasps"]) {
    const std::string id = g["id"];
    if (!parts.count(id)) continue;
    const std::string& part = parts.at(id);
    const std::string kind = part.substr(part.rfind('_') + 1);
    rise[kind].first += g["p_suitable"].get<double>() - p_before.at(id);
    rise[kind].second += 1;
  }
  ASSERT_TRUE(rise.count("handle") && rise.count("opening")) << rank.out.substr(0, 2000);
  const double handle_rise = rise["handle"].first / rise["handle"].second;
  const double opening_rise = rise["opening"].first / rise["opening"].second;
  std::printf("after one taught handle grasp: mean rise handle %+.3f (%d grasps), opening %+.3f (%d), body %+.3f (%d)\n",
              handle_rise, rise["handle"].second, opening_rise, rise["opening"].second,
              rise.count("body") ? rise["body"].first / rise["body"].second : 0.0, rise["body"].second);
  EXPECT_GT(handle_rise, opening_rise + 0.05);
  EXPECT_EQ(after["grasps"][0]["id"], handle) << "the taught grasp is not first";
}

}  // namespace
