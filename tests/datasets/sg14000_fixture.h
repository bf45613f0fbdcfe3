// A tiny SG14000-shaped dataset written to a temp folder, for importer and evaluation tests.
#pragma once

#include <filesystem>
#include <fstream>
#include <random>
#include <string>

namespace cage::datasets::testing {

struct TinySg14000 {
  // 2 objects (a bowl with parts, a bowl without), 3 grasps each, tasks pour/lift, states
  // filled/empty: 8 contexts, 24 labels.
  static std::string Write(const std::string& name, const std::string& labels_override = "",
                           const std::string& grasps_extra = "", const std::string& objects_extra = "") {
    namespace fs = std::filesystem;
    fs::path dir = fs::temp_directory_path() / ("cage_sg_" + name + "_" + std::to_string(::getpid()));
    fs::create_directories(dir);
    std::ofstream o(dir / "objects.csv");
    o << "object_id,object_class,material,part_affordances,description,object_spherical_resemblance,"
         "object_cylindrical_resemblance,object_elongatedness_0,object_elongatedness_1,object_volume,object_opening";
    for (int i = 0; i < 640; ++i) o << ",object_esf_descriptor_" << i;
    o << "\n";
    for (int id : {0, 3}) {
      o << id << ",bowl," << (id == 0 ? "glass" : "paper") << "," << (id == 0 ? "contain w_grasp" : "")
        << ",a bowl,0.5,0.4,0.9,0.4,0.001,1";
      for (int i = 0; i < 640; ++i) o << "," << (i % 7) * 0.01;
      o << "\n";
    }
    o << objects_extra;
    std::ofstream g(dir / "grasps.csv");
    g << "object_id,grasp_idx,grasp_relative_position_0,grasp_relative_position_1,grasp_relative_position_2,"
         "grasp_opening_angle,grasp_opening_distance,grasp_intensity_histogram_0,grasp_intensity_histogram_1\n";
    for (int id : {0, 3})
      for (int k = 0; k < 3; ++k)
        g << id << "," << k << "," << 0.1 * k << ",0.2,0.5," << (k == 1 ? 0.4 : 0.95) << ",0.03,"
          << (id == 0 && k == 2 ? "nan,nan" : "0.5,0.5") << "\n";
    g << grasps_extra;
    std::ofstream l(dir / "labels.csv");
    if (!labels_override.empty()) {
      l << labels_override;
    } else {
      l << "object_id,grasp_idx,task,state,label\n";
      int n = 0;
      for (const char* task : {"pour", "lift"})
        for (int id : {0, 3})
          for (const char* state : {"filled", "empty"})
            for (int k = 0; k < 3; ++k) l << id << "," << k << "," << task << "," << state << "," << (n++ % 3) - 1 << "\n";
    }
    return dir.string();
  }
};

}  // namespace cage::datasets::testing
