// Hostile input to the `cage` binary of this build (issue 23): each case is a probe's repro
// that aborted, took gigabytes or lost a correction, and must now be a typed error with its
// documented exit code. No DDS: perceive, rank --offline and teach --store only.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

#include "shell.h"
#include "test_data.h"
#include "test_files.h"

namespace {

namespace fs = std::filesystem;
using cage::api::testing::RunShell;
using cage::api::testing::ShellRun;

const std::string kCage = std::string(CAGE_BINARY_DIR) + "/bin/cage";
const std::string kSource = CAGE_SOURCE_DIR;

fs::path TempDir(const std::string& name) { return cage::testing::TempDir("cage_cli_hardening", name); }
std::string Read(const fs::path& p) { return cage::testing::ReadFile(p); }
void Write(const fs::path& p, const std::string& text) { cage::testing::WriteFile(p, text); }

// stdout and stderr of one run, apart.
struct CageRun {
  int code = -1;
  std::string out, err;
};
CageRun Cage(const std::string& args, const fs::path& dir) {
  const fs::path err = dir / "stderr.txt";
  const ShellRun r = RunShell("(" + kCage + " " + args + " 2>" + err.string() + ")", false);
  return {r.code, r.out, Read(err)};
}

// The probe's repro: one point of a real cut-out cloud at 1e30 made OpenCV's cv::Mat assert
// inside the pinch pass; the exception escaped and the process aborted (exit 134).
TEST(CliHardening, PerceiveWithAHugeCoordinateIsATypedErrorNotAnAbort) {
  const std::string mug = cage::testing::RealRgbdDir() + "/mug_1/object_cloud.pcd";
  CAGE_REQUIRE_DATA(mug, "real_rgbd/mug_1");
  const fs::path d = TempDir("huge");
  std::istringstream in(Read(mug));
  std::string line, out;
  bool data = false, replaced = false;
  while (std::getline(in, line)) {
    if (data && !replaced) {
      line = "1e30 1e30 1e30 0";
      replaced = true;
    }
    data |= line.rfind("DATA", 0) == 0;
    out += line + "\n";
  }
  ASSERT_TRUE(replaced);
  Write(d / "huge.pcd", out);
  const CageRun r = Cage("perceive --cloud " + (d / "huge.pcd").string() + " --object-class mug --materials ceramic --store " +
                         (d / "s.db").string(),
                     d);
  EXPECT_EQ(r.code, 1) << "exit 134 was the abort\n" << r.err;
  EXPECT_NE(r.err.find("out of range"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("huge.pcd"), std::string::npos) << "names the input: " << r.err;
  EXPECT_NE(r.err.find("point 0"), std::string::npos) << r.err;
}

// A PNG header claiming 30000 x 30000 pixels (a 1.7 MB file of that size decoded to 3.6 GB):
// refused from its header, before decoding. The header is patched into a small real PNG, so
// the decoder would fail on it; the limit's message shows it never got there.
TEST(CliHardening, PerceiveRefusesAHugeImageFromItsHeader) {
  const std::string capture = cage::testing::RealRgbdDir() + "/mug_1";
  CAGE_REQUIRE_DATA(capture + "/depth.png", "real_rgbd/mug_1");
  const fs::path d = TempDir("bomb");
  for (const char* f : {"camera_intrinsics.txt", "camera_pose.txt"}) fs::copy_file(capture + "/" + f, d / f);
  std::string png = Read(kSource + "/tests/fuzz/corpus/fuzz_png/depth16.png");
  ASSERT_GE(png.size(), 24u);
  ASSERT_EQ(png.substr(12, 4), "IHDR");
  const char side[4] = {0, 0, 0x75, 0x30};  // 30000, big-endian
  png.replace(16, 4, side, 4);
  png.replace(20, 4, side, 4);
  Write(d / "depth.png", png);
  const CageRun r = Cage("perceive --rgbd " + d.string() + " --object-class mug --materials ceramic", d);
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("30000x30000 pixels, above the limit"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("refused before decoding"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("depth.png"), std::string::npos) << r.err;
}

// 200 KB of '[' as a request file took 1.9 GB per 80 KB and ended in std::bad_alloc: now an
// error naming the limit (the request is parsed before the store or model is opened).
TEST(CliHardening, DeeplyNestedRequestIsRefusedNamingTheLimit) {
  const fs::path d = TempDir("deep");
  Write(d / "deep.json", std::string(200000, '['));
  const CageRun r = Cage("rank --offline --store " + (d / "none.db").string() + " --model " + (d / "none.model").string() +
                         " --request " + (d / "deep.json").string(),
                     d);
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_NE(r.err.find("nested deeper than 16 levels"), std::string::npos) << r.err;
}

// A teach id reused with another label was "already taught ...: suitable" with exit 0 while
// the store kept the first label. Now: a conflict (exit 9) that writes nothing; every ack
// states the label stored; a correction is a new teach id.
TEST(CliHardening, TeachIdReusedWithAnotherLabelIsAConflictAndTheAckSaysWhatIsStored) {
  const fs::path d = TempDir("teach");
  const std::string store = (d / "st.db").string();
  ASSERT_EQ(Cage("graph import --store " + store + " --rdf " + kSource + "/datasets/starter/starter.ttl", d).code, 0);
  const std::string teach = "teach --store " + store +
                            " --object cage:starter_mug_1 --task pour --grasp cage:starter_mug_1_grasp_2 --json";
  auto ack = [&](const CageRun& r) {
    EXPECT_EQ(r.code, 0) << r.out << r.err;
    EXPECT_TRUE(nlohmann::json::accept(r.out)) << r.out;
    return nlohmann::json::parse(r.out, nullptr, false);
  };
  nlohmann::json first = ack(Cage(teach + " --label unsuitable --teach-id X", d));
  EXPECT_EQ(first["label"], "unsuitable");
  EXPECT_EQ(first["label_value"], -1);
  EXPECT_EQ(first["repeated"], false);

  const CageRun conflict = Cage(teach + " --label suitable --teach-id X", d);
  EXPECT_EQ(conflict.code, 9) << conflict.out << conflict.err;
  EXPECT_EQ(conflict.out, "") << "nothing on stdout for a failed teach";
  EXPECT_NE(conflict.err.find("teach id X already taught unsuitable"), std::string::npos) << conflict.err;
  EXPECT_NE(conflict.err.find("new teach id"), std::string::npos) << conflict.err;

  nlohmann::json again = ack(Cage(teach + " --label unsuitable --teach-id X", d));
  EXPECT_EQ(again["repeated"], true);
  EXPECT_EQ(again["label"], "unsuitable") << "the conflict wrote nothing";

  nlohmann::json fix = ack(Cage(teach + " --label suitable --teach-id Y", d));
  EXPECT_EQ(fix["label"], "suitable");
  EXPECT_EQ(fix["label_node"], first["label_node"]) << "one label per pair: the correction supersedes";

  // X retried after Y's correction: repeated, and the ack says what is stored now.
  nlohmann::json retried = ack(Cage(teach + " --label unsuitable --teach-id X", d));
  EXPECT_EQ(retried["repeated"], true);
  EXPECT_EQ(retried["label"], "suitable");
  const CageRun human = Cage("teach --store " + store +
                             " --object cage:starter_mug_1 --task pour --grasp cage:starter_mug_1_grasp_2 --label unsuitable"
                             " --teach-id X",
                         d);
  EXPECT_EQ(human.code, 0) << human.err;
  EXPECT_NE(human.out.find("the store now holds suitable"), std::string::npos) << human.out;
}

}  // namespace
