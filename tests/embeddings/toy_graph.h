// Test-only: a small knowledge graph with a learnable grasp rule, written with kg::Batch.
//
// Mugs, knives and pans with parts (affordance, material), contexts (task, object, state) and
// grasps on parts with 3-float descriptors. The labels follow a fixed rule:
//   pour:     handle suitable; body neutral, or not suitable when the object is hot.
//   cut:      knife handle suitable, blade not suitable; nothing on a mug or pan suits cutting.
//   handover: knife blade suitable (the human gets the handle), knife handle not suitable;
//             mug/pan body suitable, handle neutral.
// pan_2 lists no parts: its parts come from the class defaults (cage:typicalPart, inferred).
#pragma once

#include <gtest/gtest.h>

#include <random>
#include <string>
#include <vector>

#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"

namespace cage::embeddings::testing {

inline kg::Term N(const std::string& local) { return kg::vocab::Node(local); }

struct ToyPart {
  std::string id, affordance, material;  // material "" = inherit the object's
};
struct ToyObject {
  std::string id, object_class, material;
  std::vector<ToyPart> parts;  // empty = class defaults
};

inline std::vector<ToyObject> ToyObjects() {
  return {
      {"mug_1", "mug", "ceramic", {{"mug_1_body", "contain", ""}, {"mug_1_handle", "handle", ""}}},
      {"mug_2", "mug", "plastic", {{"mug_2_body", "contain", ""}, {"mug_2_handle", "handle", ""}}},
      {"knife_1", "knife", "metal", {{"knife_1_blade", "blade", ""}, {"knife_1_handle", "handle", "wood"}}},
      {"knife_2", "knife", "metal", {{"knife_2_blade", "blade", ""}, {"knife_2_handle", "handle", "plastic"}}},
      {"pan_1", "pan", "metal", {{"pan_1_body", "contain", ""}, {"pan_1_handle", "handle", "wood"}}},
      {"pan_2", "pan", "metal", {}},
  };
}

// Label of a grasp on a part with `affordance` in a context.
inline int ToyLabel(const std::string& object_class, const std::string& task, const std::string& state,
                    const std::string& affordance) {
  const bool handle = affordance == "handle";
  if (task == "pour") return handle ? 1 : (state == "hot" ? -1 : 0);
  if (task == "cut") return object_class == "knife" ? (handle ? 1 : -1) : -1;
  // handover
  if (object_class == "knife") return handle ? -1 : 1;
  return handle ? 0 : 1;
}

// Writes the toy graph into `store`; `grasps_per_part` grasps on every part.
inline void BuildToyGraph(kg::TripleStore& store, int grasps_per_part = 3, uint64_t seed = 7) {
  kg::Batch b;
  const kg::Provenance src{kg::Origin::kAsserted, "toy"};
  auto add = [&](const kg::Term& s, std::string_view p, const kg::Term& o) { b.Add(s, N(std::string(p)), o, src); };
  namespace v = kg::vocab;
  add(N("pan"), v::kTypicalPart, N("pan_typical_body"));
  add(N("pan"), v::kTypicalPart, N("pan_typical_handle"));
  add(N("pan_typical_body"), v::kAffordanceP, N("contain"));
  add(N("pan_typical_handle"), v::kAffordanceP, N("handle"));
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> noise(0.0f, 0.3f);
  int label_id = 0;
  for (const ToyObject& o : ToyObjects()) {
    add(N(o.id), v::kInstanceOf, N(o.object_class));
    add(N(o.id), v::kMaterialP, N(o.material));
    add(N(o.id), v::kDescriptor, kg::Term::FloatVector({o.object_class == "knife" ? 1.0f : 0.0f, noise(rng)}));
    std::vector<ToyPart> parts = o.parts;
    if (parts.empty()) parts = {{"pan_typical_body", "contain", ""}, {"pan_typical_handle", "handle", ""}};
    for (const ToyPart& p : o.parts) {
      add(N(o.id), v::kHasPart, N(p.id));
      add(N(p.id), v::kAffordanceP, N(p.affordance));
      if (!p.material.empty()) add(N(p.id), v::kMaterialP, N(p.material));
    }
    std::vector<std::pair<std::string, std::string>> contexts;  // task, state
    if (o.object_class == "knife") contexts = {{"cut", ""}, {"handover", ""}, {"pour", ""}};
    else contexts = {{"pour", "hot"}, {"pour", "empty"}, {"handover", "empty"}, {"cut", "empty"}};
    int g = 0;
    std::vector<std::pair<std::string, std::string>> grasps;  // grasp id, affordance
    for (const ToyPart& p : parts) {
      for (int k = 0; k < grasps_per_part; ++k, ++g) {
        const std::string gid = o.id + "_grasp_" + std::to_string(g);
        add(N(gid), v::kGraspOf, N(o.id));
        add(N(gid), v::kGraspIndex, kg::Term::Integer(g));
        add(N(gid), v::kOnPart, N(p.id));
        const float h = p.affordance == "handle" ? 1.0f : 0.0f;
        add(N(gid), v::kDescriptor, kg::Term::FloatVector({h + noise(rng), noise(rng), noise(rng)}));
        grasps.emplace_back(gid, p.affordance);
      }
    }
    for (const auto& [task, state] : contexts) {
      const std::string cid = "ctx_" + task + "_" + o.id + (state.empty() ? "" : "_" + state);
      add(N(cid), v::kTaskP, N(task));
      if (!state.empty()) add(N(cid), v::kStateP, N(state));
      add(N(cid), v::kObjectP, N(o.id));
      for (const auto& [gid, affordance] : grasps) {
        const std::string lid = "label_" + std::to_string(label_id++);
        add(N(lid), v::kContextP, N(cid));
        add(N(lid), v::kGraspP, N(gid));
        add(N(lid), v::kLabelValue, kg::Term::Integer(ToyLabel(o.object_class, task, state, affordance)));
      }
    }
  }
  const Status s = store.Apply(b);
  ASSERT_TRUE(s.ok()) << s.ToString();
}

}  // namespace cage::embeddings::testing
