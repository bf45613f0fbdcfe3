// The perception pipeline end to end: RGB-D frame or cloud file -> object cloud -> parts and
// affordances -> materials -> grasps with their parts -> VF descriptors, timed per stage.
// ToGraphBatch() turns the result into knowledge-graph facts (one kg::Batch); DrawPerception()
// draws it for a human to check.
//
//   PerceptionInput in;
//   CAGE_ASSIGN_OR_RETURN(in.frame, LoadRgbdFolder(dir));
//   PerceptionOptions opt;
//   opt.object_class = "mug";
//   opt.grasps_csv = dir + "/grasps.csv";
//   auto obj = Perceive(in, opt);                      // Status names the failing stage
//   auto batch = ToGraphBatch(*obj, {.id = "real_mug_1"});
//   CAGE_RETURN_IF_ERROR(store->Apply(*batch));
//
// Guarantees: deterministic for a given input and options (all sampling is seeded); every
// failure is a Status whose message starts with the stage ("table removal: ..."); a cloud
// beyond CaptureLimits (io.h) is kOutOfRange before any stage runs; an exception a library
// throws (OpenCV, PCL, Ceres) is caught here and returned as kInternal naming the input, as is
// one from DrawPerception: nothing thrown leaves the module.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "cage/kg/grasp_semantics.h"
#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"
#include "cage/perception/descriptors.h"
#include "cage/perception/grasps.h"
#include "cage/perception/materials.h"
#include "cage/perception/parts.h"
#include "cage/perception/scene.h"
#include "cage/perception/types.h"

namespace cage::perception {

struct PerceptionInput {
  std::optional<RgbdFrame> frame;   // a capture (depth + camera, colour optional), or
  std::optional<Cloud> cloud;       // a cloud in a z-up world frame (scene or cut-out object)
  std::optional<Image> mask;        // affordance label image (needs frame's camera)
  std::string source;               // where the cloud came from (provenance, reports)
};

struct PerceptionOptions {
  std::string object_class;          // "mug", "pan", "spatula", ... (needed by the geometric segmenter)
  SceneOptions scene;
  GeometricPartSource::Options geometric;
  MaskPartSource::Options mask;
  MaterialLabels materials;          // given labels
  const MaterialClassifier* material_classifier = nullptr;  // with spectral_readings
  std::map<std::string, SpectralReading> spectral_readings;
  std::string grasps_csv;            // given grasps; empty = sample
  // Given grasps: metres along the approach axis from the pose origin to the grasp centre;
  // negative = estimate it (EstimateGraspCentreOffset).
  double grasp_centre_offset = -1.0;
  AntipodalOptions sampler;          // used when grasps_csv is empty and sample_grasps
  bool sample_grasps = true;
  DescriptorOptions descriptors;
  bool compute_descriptors = true;
};

struct StageTiming {
  std::string stage;
  double milliseconds = 0.0;
};

struct PerceivedObject {
  std::string object_class;
  std::string input_source;         // folder / file the data came from
  bool from_cut_out = false;        // the cloud had no table: used as the object directly
  size_t scene_points = 0;
  std::optional<SceneSegmentation> scene;  // without its object copy (see `object`)
  Plane table;
  Cloud object;                     // world frame, with normals
  PartSegmentation parts;
  std::vector<Grasp> grasps;
  std::array<float, kEsfSize> esf{};  // PCL's raw ESF
  std::vector<float> object_descriptor;  // 646 floats (empty if not computed)
  ObjectFrame frame;
  // The class-agnostic shape and grasp-site facts of the object and its grasps, derived from the
  // SG14000-layout descriptors by kg::DeriveGraspSemantics (the rule the SG14000 importer uses),
  // with the vertical known from the table. Empty without descriptors.
  std::optional<kg::GraspSemantics> semantics;
  std::vector<StageTiming> timings;
  std::vector<std::string> notes;
  std::optional<CameraModel> camera;
};

StatusOr<PerceivedObject> Perceive(const PerceptionInput& input, const PerceptionOptions& options);

// How far the label-free grasp -> part rule v2 (kg::AssignPartsBySite, on the grasp-site facts)
// agrees with the parts perception found for the same grasps (nearest segmented point): a check
// of the rule that SG14000-R's import relies on, on real clouds. Grasps on no part are left out.
struct PartRuleAgreement {
  size_t grasps = 0, agree = 0;
  // counts[perceived part][rule part], both indices into object.parts.parts.
  std::vector<std::vector<size_t>> counts;
  double fraction() const { return grasps ? static_cast<double>(agree) / static_cast<double>(grasps) : 0.0; }
  std::string ToString(const PerceivedObject& object) const;  // "52 of 64 grasps (81.2%) ..." + confusion
};
// kFailedPrecondition without semantics (descriptors not computed) or without parts.
StatusOr<PartRuleAgreement> CheckPartRule(const PerceivedObject& object);

// Readable summary: points, parts with sizes, grasps per part, notes.
std::string PerceptionReport(const PerceivedObject& object);

struct GraphOptions {
  // Node id (local name in cage:); parts are <id>_part_<name>, grasps <id>_grasp_<index>.
  std::string id = "perceived_object";
  // Also write the 640-float ESF (cage:esf) and the descriptors (cage:descriptor).
  bool write_descriptors = true;
  // The frame the grasp poses are in (cage:poseFrame): the capture's world frame (camera_pose.txt
  // maps the camera into it; a cloud file's own frame for --cloud input). "" writes none.
  std::string pose_frame = "world";
};

// All facts of one perceived object in one batch, each with its provenance:
//   object: rdf:type cage:Object, instanceOf <class> (class typed cage:ObjectClass), name, source,
//           esf (640, normalised), descriptor (the 6 object features, as the SG14000 importer), hasPart                               asserted, "perception:<input>"
//   part:   rdf:type cage:Part, name, affordance (typed cage:Affordance)     inferred, parts.source
//           material (typed cage:Material)                        part.material_source
//   grasp:  rdf:type cage:Grasp, graspOf, graspIndex, pose, poseFrame, descriptor   grasp.source
//           onPart                                                 inferred, "perception:nearest-point"
//   shape and grasp-site facts (semantics)                         inferred, "rule:grasp-geometry-v1"
// kInvalidArgument for an empty id or a class/affordance/material that is not a valid local name.
StatusOr<kg::Batch> ToGraphBatch(const PerceivedObject& object, const GraphOptions& options);

// A ranking of the object's grasps to draw over the perception (cage perceive --rank --draw).
struct GraspRankMark {
  int grasp = -1;          // index into PerceivedObject::grasps
  int rank = 0;            // 1 = best
  double p_suitable = 0.0;
};
struct RankingDrawing {
  std::string title;                // e.g. "pour (hot)"
  std::vector<GraspRankMark> marks;  // best first
  double reject_threshold = 0.0;
  bool rejected = false;            // the whole context was rejected
};

// Draws the colour image (or, for cloud input, a top-down rendering of the cloud) with the
// object's points coloured by part and each grasp marked (circle + closing line) in its part's
// colour; a legend lists parts with sizes and grasp counts. With a ranking, the grasps are
// marked by it instead: coloured from red (p(suitable) 0) to green (1), the best one ringed and
// numbered 1 (the next four numbered too), grasps below the reject threshold (all of them when
// the context is rejected) crossed out in grey, and the legend says which is best or that the
// context was rejected.
StatusOr<Image> DrawPerception(const PerceivedObject& object, const PerceptionInput& input,
                               const RankingDrawing* ranking = nullptr);

// The fixed colour (BGR) of part k in drawings.
std::array<uint8_t, 3> PartColor(int k);

}  // namespace cage::perception

namespace cage::perception {

// `batch` preceded by removals of every fact currently in `store` about the object node it
// writes, that object's parts (hasPart) and grasps (graspOf): re-perceiving an object replaces
// its facts instead of piling up a second descriptor or stale grasps. Shared nodes (classes,
// affordances, materials) are left alone.
kg::Batch ReplacingBatch(const kg::TripleStore& store, const std::string& object_id, const kg::Batch& batch);

}  // namespace cage::perception
