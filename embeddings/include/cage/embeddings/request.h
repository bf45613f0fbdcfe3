// A rank request: task, state, object (stored or inline, with parts) and grasp candidates, and
// the hard bounds on it (RequestLimits). The umbrella header rank_request.h says what the fields
// mean and how JSON writes them.
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <vector>

namespace cage::embeddings {

// Hard bounds on a request, shared with the DDS IDL (api/idl/cage.idl) and checked by
// ValidateRankRequest. Exceeding one is an error reply, never a dropped sample.
struct RequestLimits {
  static constexpr size_t kMaxGrasps = 512;
  static constexpr size_t kMaxParts = 32;
  static constexpr size_t kMaxDescriptor = 1024;  // floats per descriptor
  static constexpr float kMaxDescriptorMagnitude = 1e9f;  // |finite value|; NaN/inf in a grasp descriptor = missing
  static constexpr size_t kMaxString = 256;       // bytes per id / vocabulary term
  static constexpr size_t kMaxTraceSteps = 64;    // per ranked grasp
  // Nesting of '[' and '{' in request / reply JSON (a request needs 4, a reply 6): deeper
  // input is refused before it is parsed.
  static constexpr size_t kMaxJsonDepth = 16;
};

struct PartSpec {
  std::string id;          // unique within the object
  std::string affordance;  // e.g. "handle"
  std::string material;    // optional ("" = unknown; the object's material is used)
};

struct ObjectSpec {
  std::string id;  // an object node in the store ("cage:..." or local name); empty = inline
  // Inline description (ignored when `id` is set):
  std::string object_class;
  std::string material;  // optional object-level material
  std::vector<PartSpec> parts;
  std::vector<float> descriptor;  // optional dense object features
};

struct GraspCandidate {
  std::string id;
  std::array<double, 3> position{0, 0, 0};
  std::array<double, 4> orientation{1, 0, 0, 0};  // unit quaternion w, x, y, z
  // The frame position and orientation are in ("world", "object", a robot's frame id); "" =
  // not named (the frame the caller's poses are in). Carried to the ranked grasp unchanged.
  std::string frame{};
  // False only for a stored grasp without a cage:pose (e.g. SG14000-R's): it has no pose to
  // execute (position and orientation are then the identity, frame "").
  bool has_pose = true;
  std::string part_id{};            // optional: the part the grasp lies on
  std::vector<float> descriptor{};  // optional dense grasp features
};

struct RankRequest {
  std::string task;
  std::string state;  // "" = no state
  ObjectSpec object;
  std::vector<GraspCandidate> grasps;
  int top_k = 0;  // 0 = all
  bool explain = false;
  double reject_threshold = 0.01;  // reject the context when every p(suitable) is below
};

// True when the request asks for the stored grasps of its object (an object id, no grasps).
inline bool RanksStoredGrasps(const RankRequest& request) {
  return request.grasps.empty() && !request.object.id.empty();
}

}  // namespace cage::embeddings
