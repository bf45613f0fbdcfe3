// Parts and affordances of a perceived object, from two interchangeable sources behind one
// interface (PartSource):
//
//  * MaskPartSource — an affordance label image from any 2D detector (e.g. AffordanceNet's
//    output, one label id per pixel). Each object point is projected through the camera model
//    and takes the label under it, as the CAGE paper maps AffordanceNet masks onto the cloud.
//    Points that fall on background (label 0) or outside the image take the label of the
//    nearest labelled point; labels mapped to no affordance are dropped.
//  * GeometricPartSource — a built-in segmenter for when no detector is available. It fits
//    primitives with Ceres (the body cylinder of a mug, the rim circle of a pan) and splits the
//    object by class: mug/cup -> body, opening (rim), handle; pan -> contain, handle (grasp);
//    spatula/whisk/turner -> support (blade), grasp (handle). See docs/perception.md for how it
//    decides and where it fails.
//
//   GeometricPartSource seg;
//   auto parts = seg.Segment({.object = cloud, .table = plane, .object_class = "mug"});
//   for (const Part& p : parts->parts) std::cout << p.name << " " << p.indices.size();
//
// Guarantees: every point gets at most one part (PartSegmentation::labels); parts are never
// empty; results are deterministic. Unknown classes, degenerate clouds and failed fits return
// a Status (kInvalidArgument / kFailedPrecondition) naming the reason.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "cage/kg/status.h"
#include "cage/perception/types.h"

namespace cage::perception {

struct Part {
  std::string name;        // unique within the object: "body", "handle", "contain", ...
  std::string affordance;  // cage: affordance local name: "contain", "handle", "grasp", ...
  std::string material;    // cage: material local name, "" = unknown (see materials.h)
  std::string material_source;  // provenance source of the material ("perception:given-label")
  std::vector<int> indices;     // indices into the object cloud
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
};

// A primitive the geometric segmenter fitted (for reports, drawings and tests).
struct PrimitiveFit {
  std::string kind;  // "cylinder" (vertical, mugs), "circle" (pan rim), "axis" (tools)
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  double radius = 0.0;
  double rms = 0.0;            // residual RMS of the inliers (metres)
  double inlier_fraction = 0.0;
  int iterations = 0;          // Ceres iterations
};

struct PartSegmentation {
  std::vector<Part> parts;
  std::vector<int> labels;            // per object point: index into parts, or -1
  std::string source;                 // provenance source: "perception:mask", ...
  std::vector<PrimitiveFit> fits;     // geometric source only
  std::vector<std::string> notes;     // how it decided, warnings (missing handle, ...)
};

// What a part source sees.
struct SegmentationInput {
  const Cloud* object = nullptr;       // world frame, with normals
  Plane table;                         // the supporting plane (normal up)
  std::string object_class;            // "mug", "pan", "spatula", ... (may be empty)
  const CameraModel* camera = nullptr;  // needed by MaskPartSource
};

class PartSource {
 public:
  virtual ~PartSource() = default;
  // Provenance source written with the facts ("perception:mask").
  virtual std::string Source() const = 0;
  virtual StatusOr<PartSegmentation> Segment(const SegmentationInput& input) const = 0;
};

// AffordanceNet / IIT-AFF label ids: 1 contain, 2 cut, 3 display, 4 engine, 5 grasp, 6 hit,
// 7 pound, 8 support, 9 w-grasp (written w_grasp in the cage: vocabulary).
std::map<int, std::string> AffordanceNetLabels();

class MaskPartSource : public PartSource {
 public:
  struct Options {
    // Label id -> affordance; ids not listed (and 0) are background.
    std::map<int, std::string> labels = AffordanceNetLabels();
    // Unlabelled points further than this from a labelled point stay without a part.
    double max_fill_distance = 0.02;
  };
  MaskPartSource(Image mask, Options options);
  explicit MaskPartSource(Image mask) : MaskPartSource(std::move(mask), Options{}) {}
  std::string Source() const override { return "perception:mask"; }
  StatusOr<PartSegmentation> Segment(const SegmentationInput& input) const override;

 private:
  Image mask_;
  Options options_;
};

class GeometricPartSource : public PartSource {
 public:
  struct Options {
    // Mugs: points further than this outside the fitted body cylinder may be handle.
    double handle_margin = 0.008;
    // Mugs: the rim band (opening) is the top this-many metres of the body.
    double rim_band = 0.012;
    // Mugs: the handle sector is this wide (degrees) around the densest outside direction.
    double handle_sector_deg = 70.0;
    // Mugs: fewer outside points than this -> no handle part (occluded / no handle).
    int min_handle_points = 60;
    // Pans: points beyond the fitted rim circle by this much are the handle.
    double pan_handle_margin = 0.008;
    // Tools: slices along the long axis for the width profile.
    int profile_bins = 40;
    // Robust loss scale for the Ceres fits (metres).
    double loss_scale = 0.004;
  };
  GeometricPartSource() : GeometricPartSource(Options{}) {}
  explicit GeometricPartSource(Options options) : options_(options) {}
  std::string Source() const override { return "perception:geometric-segmenter"; }
  StatusOr<PartSegmentation> Segment(const SegmentationInput& input) const override;

  // The classes it knows, and the family each maps to ("mug", "pan", "tool").
  static std::string FamilyOf(const std::string& object_class);

 private:
  Options options_;
};

// Recomputes every part's centroid from the cloud.
void UpdateCentroids(const Cloud& cloud, PartSegmentation* parts);

}  // namespace cage::perception
