// `cage bench perceive` — the time of each perception stage on the four real RGB-D captures,
// with the table stage's RANSAC on every point (no voxel grid) as the same-run baseline.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>

#include "cage/perception/io.h"
#include "cage/perception/pipeline.h"
#include "cli/commands.h"

namespace cage::cli {
namespace {

namespace fs = std::filesystem;
using namespace cage::perception;

struct BenchArgs {
  std::string data = std::string(CAGE_SHARED_DIR) + "/datasets/real_rgbd";
  int repeat = 3;
};

int RunBench(const BenchArgs& a) {
  const std::vector<std::pair<std::string, std::string>> captures = {
      {"mug_1", "mug"}, {"mug_2", "mug"}, {"pan_1", "pan"}, {"spat_1", "spatula"}};
  std::printf("cage bench perceive: %s, best of %d runs per capture, milliseconds\n", a.data.c_str(), a.repeat);
  const std::vector<std::string> stages = {"unproject", "table", "clusters", "outliers+normals", "parts",
                                           "materials", "grasps", "esf", "descriptors"};
  std::printf("%-8s %7s %7s |", "capture", "points", "object");
  for (const auto& st : stages) std::printf(" %*s", static_cast<int>(std::max<size_t>(7, st.size())), st.c_str());
  std::printf(" | %8s | %14s %8s\n", "total", "table no-voxel", "speedup");
  for (const auto& [name, cls] : captures) {
    const std::string dir = (fs::path(a.data) / name).string();
    auto frame = LoadRgbdFolder(dir);
    if (!frame.ok()) {
      std::cerr << "cage bench perceive: " << frame.status().ToString() << " (pass --data DIR)\n";
      return kExitError;
    }
    PerceptionInput in;
    in.frame = *frame;
    PerceptionOptions opt;
    opt.object_class = cls;
    opt.grasps_csv = dir + "/grasps.csv";
    std::map<std::string, double> best;
    double best_total = 1e300;
    size_t points = 0, object_points = 0;
    for (int r = 0; r < std::max(1, a.repeat); ++r) {
      auto obj = Perceive(in, opt);
      if (!obj.ok()) {
        std::cerr << "cage bench perceive: " << name << ": " << obj.status().ToString() << "\n";
        return kExitError;
      }
      double total = 0;
      for (const auto& t : obj->timings) {
        total += t.milliseconds;
        auto it = best.find(t.stage);
        if (it == best.end() || t.milliseconds < it->second) best[t.stage] = t.milliseconds;
      }
      best_total = std::min(best_total, total);
      points = obj->scene_points;
      object_points = obj->object.size();
    }
    // Baseline in the same run: the table stage with RANSAC on every point (no voxel grid).
    auto scene = UnprojectDepth(*frame);
    SceneOptions full;
    full.plane_voxel = 0;
    double baseline = 1e300;
    for (int r = 0; r < std::max(1, a.repeat); ++r) {
      auto seg = SegmentScene(*scene, frame->camera.Centre(), full);
      if (!seg.ok()) {
        std::cerr << "cage bench perceive: baseline " << name << ": " << seg.status().ToString() << "\n";
        return kExitError;
      }
      for (const auto& [stage, ms] : seg->timings) if (stage == "table") baseline = std::min(baseline, ms);
    }
    std::printf("%-8s %7zu %7zu |", name.c_str(), points, object_points);
    for (const auto& st : stages) std::printf(" %*.1f", static_cast<int>(std::max<size_t>(7, st.size())), best[st]);
    std::printf(" | %8.1f | %14.1f %7.2fx\n", best_total, baseline, baseline / std::max(1e-9, best["table"]));
  }
  std::printf("speedup = table stage with RANSAC on all points / with the %.0f mm voxel grid (same run)\n",
              SceneOptions{}.plane_voxel * 1000);
  return kExitOk;
}

}  // namespace

void RegisterPerceiveBench(CommandGroups& groups) {
  auto bench = std::make_shared<BenchArgs>();
  CLI::App* b = groups.bench->add_subcommand("perceive", "Time each perception stage on the four real RGB-D captures");
  b->add_option("--data", bench->data, "Folder with mug_1, mug_2, pan_1, spat_1 (default: ../shared/datasets/real_rgbd beside the repository)");
  b->add_option("--repeat", bench->repeat, "Runs per capture (best is reported)");
  b->callback([bench]() { ExitWith(RunBench(*bench)); });
}

}  // namespace cage::cli
