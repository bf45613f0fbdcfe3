// A rank request on the starter knowledge base's mug (datasets/starter/starter.ttl, compiled
// into `cage` by starter_kb.cc): an inline ceramic mug with its three parts (handle, body,
// base) and `grasps` candidates g0, g1, ... laid on the parts in turn. Written once for what
// ranks it: `cage bench rank`, the golden cases' traced-rank test and the reply-memory test.
//
//   StarterMugRequest({.grasps = 50, .explain = true})  // pour, filled: the bench's request
//
// Header only, so that tests can build it without linking the command line.
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <utility>

#include "cage/embeddings/request.h"

namespace cage::cli {

struct StarterMugRequestOptions {
  size_t grasps = 50;
  std::string task = "pour";
  std::string state = "filled";
  std::string part_material = "ceramic";  // of each part ("": not given)
  // Grasp i's position is (x_spacing * i, 0, 0.05); none: every grasp at the origin.
  std::optional<double> x_spacing = 0.001;
  bool explain = false;
};

inline embeddings::RankRequest StarterMugRequest(const StarterMugRequestOptions& options) {
  embeddings::RankRequest r;
  r.task = options.task;
  r.state = options.state;
  r.object.object_class = "mug";
  r.object.material = "ceramic";
  const std::string& m = options.part_material;
  r.object.parts = {{"handle", "handle", m}, {"body", "contain", m}, {"base", "support", m}};
  const char* parts[] = {"handle", "body", "base"};
  for (size_t i = 0; i < options.grasps; ++i) {
    embeddings::GraspCandidate g;
    g.id = "g" + std::to_string(i);
    g.part_id = parts[i % 3];
    if (options.x_spacing) g.position = {*options.x_spacing * static_cast<double>(i), 0.0, 0.05};
    r.grasps.push_back(std::move(g));
  }
  r.explain = options.explain;
  return r;
}

}  // namespace cage::cli
