// Issue 12, the robot loop, as a user runs it: the `cage` binary of this build perceives the
// real captures and ranks their grasps (offline and over DDS), teaches labels, and serves with
// background retraining. Domains 160-179 (docs/service.md).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <thread>

#include "shell.h"
#include "test_data.h"

namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

const std::string kCage = std::string(CAGE_BINARY_DIR) + "/bin/cage";
const std::string kStarter = std::string(CAGE_SOURCE_DIR) + "/datasets/starter";

using cage::api::testing::ShellRun;
ShellRun Sh(const std::string& cmd) { return cage::api::testing::RunShell(cmd); }

// A scratch folder for one test, removed with it.
struct Scratch {
  fs::path dir;
  explicit Scratch(const std::string& name)
      : dir(fs::temp_directory_path() / ("cage_robot_loop_" + name + "_" + std::to_string(getpid()))) {
    fs::remove_all(dir);
    fs::create_directories(dir);
  }
  ~Scratch() { fs::remove_all(dir); }
  std::string operator/(const std::string& f) const { return (dir / f).string(); }
};

// `cage serve ARGS` in a child process, stopped (SIGTERM) and reaped on destruction.
struct Served {
  pid_t pid = -1;
  explicit Served(const std::string& args) {
    pid = fork();
    if (pid == 0) {
      execl("/bin/sh", "sh", "-c", ("exec " + kCage + " serve " + args + " >/dev/null 2>&1").c_str(), nullptr);
      _exit(127);
    }
  }
  ~Served() { Stop(); }
  void Stop() {
    if (pid <= 0) return;
    kill(pid, SIGTERM);
    int status = 0;
    waitpid(pid, &status, 0);
    pid = -1;
  }
};

// Waits until a server answers on `domain` (a graph query), at most `timeout`.
bool WaitForServer(int domain, std::chrono::seconds timeout = 20s) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (Sh(kCage + " graph query --remote --domain " + std::to_string(domain) +
           " --timeout-ms 1000 '?s a cage:Task' --limit 1").code == 0)
      return true;
    std::this_thread::sleep_for(100ms);
  }
  return false;
}

bool Contains(const std::string& text, const std::string& what) { return text.find(what) != std::string::npos; }

// A decision line: the best grasp's pose in the capture's frame, or a rejection with its reason.
void ExpectPoseOrReasonedRejection(const ShellRun& r, const std::string& what) {
  if (r.code == 0) {
    EXPECT_TRUE(Contains(r.out, "decision: execute cage:perceived_")) << what << "\n" << r.out;
    EXPECT_TRUE(Contains(r.out, "in frame world")) << what << "\n" << r.out;
  } else {
    ASSERT_EQ(r.code, 3) << what << ": neither a pose (0) nor a rejection (3)\n" << r.out;
    EXPECT_TRUE(Contains(r.out, "decision: REJECTED")) << what << "\n" << r.out;
    EXPECT_TRUE(Contains(r.out, "why (the best candidate): ")) << what << "\n" << r.out;
  }
}

// `cage perceive --rank` on each real capture: perceive (sampled grasps, no grasps.csv),
// write the facts, rank what the graph now holds, print the best pose or the reasoned
// rejection, draw the ranking; offline with the starter model, and over DDS for the pan.
TEST(RobotLoop, PerceiveRankOnTheFourCapturesGivesAPoseOrAReasonedRejection) {
  ASSERT_TRUE(fs::exists(kCage)) << kCage;
  const std::string captures = cage::testing::RealRgbdDir();
  CAGE_REQUIRE_DATA(captures + "/spat_1/depth.png", "the real RGB-D captures");
  Scratch s("perceive_rank");
  ASSERT_EQ(Sh(kCage + " graph import --store " + (s / "starter.db") + " --rdf " + kStarter + "/starter.ttl").code, 0);
  ASSERT_EQ(Sh(kCage + " train --store " + (s / "starter.db") + " --out " + (s / "starter.cage") +
               " --no-grasp-descriptor --no-object-descriptor").code, 0);
  const struct {
    const char* capture;
    const char* task_state;
  } runs[] = {{"mug_1", "--task handover --state hot"}, {"mug_2", "--task pour"}, {"pan_1", "--task pour"},
              {"spat_1", "--task scoop"}};
  int executed = 0;
  for (const auto& run : runs) {
    const std::string png = s / (std::string(run.capture) + ".png");
    ShellRun r = Sh(kCage + " perceive --rgbd " + captures + "/" + run.capture + " --materials metal " + run.task_state +
                    " --rank --model " + (s / "starter.cage") + " --store " + (s / "robot.db") + " --draw " + png);
    ExpectPoseOrReasonedRejection(r, run.capture);
    EXPECT_TRUE(Contains(r.out, "ranking: ")) << r.out;
    EXPECT_TRUE(Contains(r.out, "model ")) << "the reply names the model version\n" << r.out;
    EXPECT_GT(fs::exists(png) ? fs::file_size(png) : 0u, 1000u) << "the ranking's drawing";
    executed += r.code == 0;
  }
  EXPECT_GE(executed, 1) << "at least one capture gets a grasp to execute";
  // The facts stayed in the graph: ranking them again needs no perception.
  ShellRun again = Sh(kCage + " rank --offline --store " + (s / "robot.db") + " --model " + (s / "starter.cage") +
                      " --object cage:perceived_spat_1 --task scoop");
  EXPECT_TRUE(again.code == 0 || again.code == 3) << again.out;
  EXPECT_TRUE(Contains(again.out, "cage:perceived_spat_1_grasp_")) << again.out;

  // Over DDS: the object travels inline (the server's graph does not hold it). SG14000-R knows
  // the pan's affordances (contain, grasp).
  const std::string sg = cage::testing::Sg14000Dir();
  CAGE_REQUIRE_DATA(sg + "/objects.csv", "SG14000-R");
  ASSERT_EQ(Sh(kCage + " graph import --store " + (s / "sg.db") + " --sg14000 " + sg).code, 0);
  ASSERT_EQ(Sh(kCage + " train --store " + (s / "sg.db") + " --out " + (s / "sg.cage") + " --epochs 20").code, 0);
  Served server("--store " + (s / "sg.db") + " --model " + (s / "sg.cage") + " --domain 160");
  ASSERT_TRUE(WaitForServer(160)) << "cage serve on domain 160";
  ShellRun dds = Sh(kCage + " perceive --rgbd " + captures + "/pan_1 --materials metal --task pour --rank --domain 160 "
                    "--timeout-ms 5000 --draw " + (s / "pan_dds.png"));
  ExpectPoseOrReasonedRejection(dds, "pan_1 over DDS");
  EXPECT_TRUE(Contains(dds.out, "over DDS domain 160")) << dds.out;
}

}  // namespace
