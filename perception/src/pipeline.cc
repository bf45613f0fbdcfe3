// The pipeline driver: runs the stages in order, times them, and prefixes each stage's errors
// with its name. Also the report and the graph facts.
#include "cage/perception/pipeline.h"

#include <chrono>
#include <cmath>
#include <map>
#include <sstream>

#include "cage/kg/affordances.h"
#include "cage/kg/classes.h"
#include "cage/kg/vocabulary.h"
#include "cage/perception/io.h"
#include "library_errors_internal.h"

namespace cage::perception {
namespace {

using Clock = std::chrono::steady_clock;

class StageTimer {
 public:
  StageTimer(std::vector<StageTiming>* out, std::string stage) : out_(out), stage_(std::move(stage)), start_(Clock::now()) {}
  ~StageTimer() {
    out_->push_back({stage_, std::chrono::duration<double, std::milli>(Clock::now() - start_).count()});
  }

 private:
  std::vector<StageTiming>* out_;
  std::string stage_;
  Clock::time_point start_;
};

std::string Num(double v, int precision = 3) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", precision, v);
  return buf;
}

bool ValidLocalName(const std::string& s) {
  if (s.empty() || s.size() > 200) return false;
  for (char c : s) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || c == '.')) return false;
  }
  return true;
}

StatusOr<PerceivedObject> PerceiveStages(const PerceptionInput& input, const PerceptionOptions& options) {
  PerceivedObject out;
  out.object_class = options.object_class;
  if (input.frame.has_value() == input.cloud.has_value()) {
    return InvalidArgumentError("perceive: give exactly one of an RGB-D frame or a cloud");
  }
  // ---- 1. Scene -> object ------------------------------------------------------------------
  Eigen::Vector3d viewpoint;
  if (input.frame) {
    out.input_source = input.frame->source;
    out.camera = input.frame->camera;
    viewpoint = input.frame->camera.Centre();
    Cloud scene;
    {
      StageTimer t(&out.timings, "unproject");
      auto s = UnprojectDepth(*input.frame, options.scene);
      if (!s.ok()) return s.status().WithContext("unproject");
      scene = std::move(s).value();
    }
    out.scene_points = scene.size();
    auto seg = SegmentScene(scene, viewpoint, options.scene);
    if (!seg.ok()) return seg.status().WithContext("table removal");
    for (const auto& [stage, ms] : seg->timings) out.timings.push_back({stage, ms});
    out.table = seg->table;
    out.object = std::move(seg->object);
    seg->object = Cloud{};
    out.scene = std::move(seg).value();
  } else {
    const Cloud& cloud = *input.cloud;
    out.input_source = input.source;
    out.scene_points = cloud.size();
    if (cloud.empty()) return InvalidArgumentError("table removal: the cloud is empty");
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const auto& p : cloud.points) c += p.cast<double>();
    c /= static_cast<double>(cloud.size());
    viewpoint = c + Eigen::Vector3d(0, 0, 1.0);  // clouds are z-up: look from above
    StageTimer t(&out.timings, "table+clusters");
    SceneOptions scene_options = options.scene;
    scene_options.max_below_fraction = std::min(scene_options.max_below_fraction, 0.02);
    auto seg = SegmentScene(cloud, viewpoint, scene_options);
    if (seg.ok()) {
      // A table surrounds what stands on it. A plane no wider than the rest of the cloud is a
      // flat part of a cut-out object (a pan's or a mug's inside bottom), not a table.
      Eigen::Vector2d lo_in(1e9, 1e9), hi_in(-1e9, -1e9), lo_out(1e9, 1e9), hi_out(-1e9, -1e9);
      for (const auto& p : cloud.points) {
        if (std::abs(seg->table.SignedDistance(p.cast<double>())) >= scene_options.plane_distance) continue;
        lo_in = lo_in.cwiseMin(p.head<2>().cast<double>());
        hi_in = hi_in.cwiseMax(p.head<2>().cast<double>());
      }
      for (const auto& p : seg->object.points) {
        lo_out = lo_out.cwiseMin(p.head<2>().cast<double>());
        hi_out = hi_out.cwiseMax(p.head<2>().cast<double>());
      }
      if ((hi_in - lo_in).norm() < 1.5 * (hi_out - lo_out).norm()) {
        seg = FailedPreconditionError("no table plane found: the best plane (" + Num((hi_in - lo_in).norm(), 2) +
                                      " m across) is not much wider than the object on it (" +
                                      Num((hi_out - lo_out).norm(), 2) + " m)");
      }
    }
    if (seg.ok()) {
      out.table = seg->table;
      out.object = std::move(seg->object);
      seg->object = Cloud{};
      out.scene = std::move(seg).value();
    } else if (seg.status().code() == StatusCode::kFailedPrecondition &&
               seg.status().message().find("no table plane") != std::string::npos) {
      // A cut-out object: no table in the cloud. Assume the z-up world frame of the captures
      // with the table at z = 0, unless the object floats well away from it.
      out.from_cut_out = true;
      std::vector<float> zs;
      for (const auto& p : cloud.points) zs.push_back(p.z());
      std::nth_element(zs.begin(), zs.begin() + zs.size() / 100, zs.end());
      const double z_low = zs[zs.size() / 100];
      out.table.normal = Eigen::Vector3d::UnitZ();
      out.table.d = (z_low > -0.02 && z_low < 0.05) ? 0.0 : -z_low;
      out.notes.push_back("no table plane in the cloud (" + seg.status().message() +
                          "): treated as a cut-out object on the plane z = " + Num(-out.table.d));
      size_t removed = 0;
      auto clean = CleanObjectCloud(cloud, viewpoint, options.scene, &removed);
      if (!clean.ok()) return clean.status().WithContext("object cloud");
      out.object = std::move(clean).value();
    } else {
      return seg.status().WithContext("table removal");
    }
  }
  // ---- 2. Parts and affordances ------------------------------------------------------------
  {
    StageTimer t(&out.timings, "parts");
    SegmentationInput si;
    si.object = &out.object;
    si.table = out.table;
    si.object_class = options.object_class;
    si.camera = out.camera ? &*out.camera : nullptr;
    std::unique_ptr<PartSource> source;
    if (input.mask) {
      source = std::make_unique<MaskPartSource>(*input.mask, options.mask);
    } else {
      source = std::make_unique<GeometricPartSource>(options.geometric);
    }
    auto parts = source->Segment(si);
    if (!parts.ok()) return parts.status().WithContext("parts");
    out.parts = std::move(parts).value();
    if (out.parts.parts.empty()) return FailedPreconditionError("parts: the segmenter produced no part");
  }
  // ---- 3. Materials ------------------------------------------------------------------------
  {
    StageTimer t(&out.timings, "materials");
    Status s = AssignGivenMaterials(options.materials, &out.parts);
    if (!s.ok()) return s.WithContext("materials");
    if (options.material_classifier != nullptr && !options.spectral_readings.empty()) {
      s = AssignSpectralMaterials(*options.material_classifier, options.spectral_readings, &out.parts);
      if (!s.ok()) return s.WithContext("materials");
    }
  }
  // ---- 4. Grasps ---------------------------------------------------------------------------
  {
    StageTimer t(&out.timings, "grasps");
    if (!options.grasps_csv.empty()) {
      auto g = LoadGraspsCsv(options.grasps_csv);
      if (!g.ok()) return g.status().WithContext("grasps");
      out.grasps = std::move(g).value();
      double offset = options.grasp_centre_offset;
      if (offset < 0) {
        double median = 0;
        auto est = EstimateGraspCentreOffset(out.object, out.grasps, 0.15, &median);
        if (!est.ok()) return est.status().WithContext("grasps");
        offset = *est;
        out.notes.push_back("grasp centres are " + Num(offset * 1000, 0) +
                            " mm along the approach axis from the given poses (estimated: median centre-to-cloud " +
                            Num(median * 1000, 1) + " mm)");
      }
      for (Grasp& g : out.grasps) g.centre_offset = offset;
    } else if (options.sample_grasps) {
      auto g = SampleAntipodalGrasps(out.object, options.sampler, out.table.normal, viewpoint);
      if (!g.ok()) return g.status().WithContext("grasps");
      out.grasps = std::move(g).value();
    }
    Status s = AssignGraspsToParts(out.object, out.parts, &out.grasps);
    if (!s.ok()) return s.WithContext("grasps");
  }
  // ---- 5. Descriptors ----------------------------------------------------------------------
  out.frame = ComputeObjectFrame(out.object, out.table.normal);
  if (options.compute_descriptors) {
    {
      StageTimer t(&out.timings, "esf");
      auto esf = ComputeEsf(out.object);
      if (!esf.ok()) return esf.status().WithContext("descriptors");
      out.esf = *esf;
    }
    StageTimer t(&out.timings, "descriptors");
    out.object_descriptor = ObjectDescriptor(out.object, out.frame, out.parts, out.esf, options.descriptors);
    const bool opening = out.object_descriptor[5] > 0.5f;
    const Image* color = input.frame && !input.frame->color.empty() ? &input.frame->color : nullptr;
    for (Grasp& g : out.grasps) {
      g.descriptor = GraspDescriptor(g, out.object, out.frame, opening, color, out.camera ? &*out.camera : nullptr,
                                     options.descriptors);
    }
    // The same facts SG14000-R's import derives, from the same layout (vertical known here).
    auto shape = kg::ShapeDescriptor::FromSg14000(out.object_descriptor);
    if (!shape.ok()) return shape.status().WithContext("descriptors");
    std::vector<kg::GraspGeometry> geometry;
    for (const Grasp& g : out.grasps) {
      auto gg = kg::GraspGeometry::FromSg14000(g.descriptor);
      if (!gg.ok()) return gg.status().WithContext("descriptors: grasp " + std::to_string(g.index));
      geometry.push_back(*gg);
    }
    kg::GraspSemanticsOptions so;
    so.vertical_axis = out.frame.layout_vertical;
    auto semantics = kg::DeriveGraspSemantics(*shape, geometry, so);
    if (!semantics.ok()) return semantics.status().WithContext("descriptors");
    out.semantics = std::move(*semantics);
  }
  return out;
}

}  // namespace

StatusOr<PerceivedObject> Perceive(const PerceptionInput& input, const PerceptionOptions& options) {
  const std::string what = "perceive " + (input.frame ? input.frame->source : input.source);
  if (input.cloud) CAGE_RETURN_IF_ERROR(CheckCloudLimits(*input.cloud, what));
  return internal::CatchLibraryErrors(what, [&] { return PerceiveStages(input, options); });
}

StatusOr<PartRuleAgreement> CheckPartRule(const PerceivedObject& o) {
  if (!o.semantics) return FailedPreconditionError("part rule check: no grasp-site facts (descriptors were not computed)");
  if (o.parts.parts.empty()) return FailedPreconditionError("part rule check: perception found no parts");
  std::vector<std::string> affordances;
  for (const Part& p : o.parts.parts) affordances.push_back(p.affordance);
  const std::vector<int> rule = kg::AssignPartsBySite(affordances, *o.semantics);
  PartRuleAgreement a;
  a.counts.assign(affordances.size(), std::vector<size_t>(affordances.size(), 0));
  for (size_t i = 0; i < o.grasps.size() && i < rule.size(); ++i) {
    const int seen = o.grasps[i].part;
    if (seen < 0 || rule[i] < 0) continue;
    ++a.grasps;
    a.agree += seen == rule[i];
    ++a.counts[seen][rule[i]];
  }
  return a;
}

std::string PartRuleAgreement::ToString(const PerceivedObject& o) const {
  std::ostringstream s;
  s << "grasp -> part rule " << kg::kGraspPartRuleV2 << " vs perception's parts: " << agree << " of " << grasps
    << " grasps agree (" << Num(100.0 * fraction(), 1) << "%)\n";
  s << "  perceived part -> rule's part:";
  for (size_t i = 0; i < counts.size(); ++i)
    for (size_t j = 0; j < counts[i].size(); ++j)
      if (counts[i][j]) s << " " << o.parts.parts[i].name << "->" << o.parts.parts[j].name << " " << counts[i][j] << ";";
  s << "\n";
  return s.str();
}

std::string PerceptionReport(const PerceivedObject& o) {
  std::ostringstream s;
  s << "input: " << o.input_source << (o.from_cut_out ? " (cut-out cloud)" : "") << "\n";
  s << "scene points: " << o.scene_points;
  if (o.scene) {
    s << ", table plane inliers: " << o.scene->plane_inliers << ", clusters: " << o.scene->cluster_sizes.size()
      << " (largest " << (o.scene->cluster_sizes.empty() ? 0 : o.scene->cluster_sizes[0]) << "), outliers removed: "
      << o.scene->outliers_removed;
  }
  s << "\n";
  const double tilt = std::acos(std::clamp(o.table.normal.z(), -1.0, 1.0)) * 180 / 3.14159265358979;
  s << "table: normal " << Num(o.table.normal.x()) << " " << Num(o.table.normal.y()) << " " << Num(o.table.normal.z())
    << " (" << Num(tilt, 2) << " deg from world z), offset " << Num(-o.table.d * 1000, 1) << " mm\n";
  s << "object: " << o.object.size() << " points, class " << (o.object_class.empty() ? "?" : o.object_class) << "\n";
  std::vector<int> per_part(o.parts.parts.size(), 0);
  int none = 0;
  for (const Grasp& g : o.grasps) {
    if (g.part >= 0) ++per_part[g.part];
    else ++none;
  }
  s << "parts (" << o.parts.source << "):\n";
  for (size_t k = 0; k < o.parts.parts.size(); ++k) {
    const Part& p = o.parts.parts[k];
    s << "  " << p.name << "  affordance " << p.affordance << ", " << p.indices.size() << " points, material "
      << (p.material.empty() ? "?" : p.material) << ", grasps " << per_part[k] << "\n";
  }
  s << "grasps: " << o.grasps.size();
  if (none) s << " (" << none << " on no part)";
  double dmax = 0, dsum = 0;
  int n = 0;
  for (const Grasp& g : o.grasps) {
    if (g.part < 0) continue;
    dmax = std::max(dmax, g.part_distance);
    dsum += g.part_distance;
    ++n;
  }
  if (n) s << ", centre-to-part distance mean " << Num(dsum / n * 1000, 1) << " mm, max " << Num(dmax * 1000, 1) << " mm";
  s << "\n";
  for (const auto& note : o.parts.notes) s << "note: " << note << "\n";
  for (const auto& note : o.notes) s << "note: " << note << "\n";
  s << "timing:";
  for (const auto& t : o.timings) s << " " << t.stage << " " << Num(t.milliseconds, 1) << " ms;";
  s << "\n";
  return s.str();
}

StatusOr<kg::Batch> ToGraphBatch(const PerceivedObject& o, const GraphOptions& options) {
  namespace v = kg::vocab;
  if (!ValidLocalName(options.id)) {
    return InvalidArgumentError("graph: object id '" + options.id + "' must be a non-empty name of letters, digits, _ - .");
  }
  if (!ValidLocalName(o.object_class)) {
    return InvalidArgumentError("graph: object class '" + o.object_class + "' is not a valid name (pass --object-class)");
  }
  kg::Batch b;
  const kg::Provenance object_prov{kg::Origin::kAsserted, o.from_cut_out || !o.camera ? "perception:cloud" : "perception:rgbd"};
  const kg::Term obj = v::Node(options.id);
  const kg::Term type = v::Type();
  b.Add(obj, type, v::Node(v::kObject), object_prov);
  b.Add(v::Node(o.object_class), type, v::Node(v::kObjectClass), object_prov);
  b.Add(obj, v::Node(v::kInstanceOf), v::Node(o.object_class), object_prov);
  b.Add(obj, v::Node(v::kName), kg::Term::String(options.id), object_prov);
  if (!o.input_source.empty()) b.Add(obj, v::Node(v::kSource), kg::Term::String(o.input_source), object_prov);
  const kg::Provenance derived{kg::Origin::kInferred, "perception:descriptors"};
  if (options.write_descriptors && o.object_descriptor.size() == kObjectDescriptorSize) {
    b.Add(obj, v::Node(v::kEsf), kg::Term::FloatVector(std::vector<float>(o.object_descriptor.begin() + 6, o.object_descriptor.end())), derived);
    // The graph's convention (docs/datasets.md): the object's cage:descriptor holds the six
    // object-level features, the ESF goes to cage:esf.
    b.Add(obj, v::Node(v::kDescriptor),
          kg::Term::FloatVector(std::vector<float>(o.object_descriptor.begin(), o.object_descriptor.begin() + 6)), derived);
  }
  const kg::Provenance part_prov{kg::Origin::kInferred, o.parts.source};
  std::vector<kg::Term> part_nodes;
  for (const Part& p : o.parts.parts) {
    if (!ValidLocalName(p.name) || !ValidLocalName(p.affordance)) {
      return InvalidArgumentError("graph: part '" + p.name + "' / affordance '" + p.affordance + "' is not a valid name");
    }
    const kg::Term pn = v::Node(options.id + "_part_" + p.name);
    part_nodes.push_back(pn);
    b.Add(obj, v::Node(v::kHasPart), pn, part_prov);
    b.Add(pn, type, v::Node(v::kPart), part_prov);
    b.Add(pn, v::Node(v::kName), kg::Term::String(p.name), part_prov);
    b.Add(v::Node(p.affordance), type, v::Node(v::kAffordance), part_prov);
    b.Add(pn, v::Node(v::kAffordanceP), v::Node(p.affordance), part_prov);
    if (!p.material.empty()) {
      if (!ValidLocalName(p.material)) return InvalidArgumentError("graph: material '" + p.material + "' is not a valid name");
      const bool inferred = p.material_source.rfind("perception:spectral", 0) == 0;
      const kg::Provenance mp{inferred ? kg::Origin::kInferred : kg::Origin::kAsserted, p.material_source};
      b.Add(v::Node(p.material), type, v::Node(v::kMaterial), mp);
      b.Add(pn, v::Node(v::kMaterialP), v::Node(p.material), mp);
    }
  }
  const kg::Provenance on_part{kg::Origin::kInferred, "perception:nearest-point"};
  for (const Grasp& g : o.grasps) {
    const kg::Term gn = v::Node(options.id + "_grasp_" + std::to_string(g.index));
    const bool sampled = g.source == "perception:antipodal-sampler" || g.source == "perception:pinch-sampler";
    const kg::Provenance gp{sampled ? kg::Origin::kInferred : kg::Origin::kAsserted, g.source};
    b.Add(gn, type, v::Node(v::kGrasp), gp);
    b.Add(gn, v::Node(v::kGraspOf), obj, gp);
    b.Add(gn, v::Node(v::kGraspIndex), kg::Term::Integer(g.index), gp);
    b.Add(gn, v::Node(v::kPose), kg::Term::FloatVector(g.PoseVector()), gp);
    if (!options.pose_frame.empty()) b.Add(gn, v::Node(v::kPoseFrame), kg::Term::String(options.pose_frame), gp);
    if (options.write_descriptors && g.descriptor.size() == kGraspDescriptorSize) {
      b.Add(gn, v::Node(v::kDescriptor), kg::Term::FloatVector(g.descriptor), derived);
    }
    if (g.part >= 0 && g.part < static_cast<int>(part_nodes.size())) b.Add(gn, v::Node(v::kOnPart), part_nodes[g.part], on_part);
  }
  if (o.semantics && o.semantics->grasps.size() == o.grasps.size()) {
    std::vector<kg::Term> grasp_nodes;
    for (const Grasp& g : o.grasps) grasp_nodes.push_back(v::Node(options.id + "_grasp_" + std::to_string(g.index)));
    kg::AddGraspSemanticsFacts(*o.semantics, obj, grasp_nodes, {}, &b);
  }
  // The part kinds written above (body, opening, handle) mean what the affordance ontology says
  // they afford: the ontology goes into the graph with them (kg/affordances.h).
  kg::AddAffordanceOntology(&b);
  // And the class written above means what the class ontology says it is (kg/classes.h).
  kg::AddClassOntology(&b);
  return b;
}

}  // namespace cage::perception

namespace cage::perception {

kg::Batch ReplacingBatch(const kg::TripleStore& store, const std::string& object_id, const kg::Batch& batch) {
  namespace v = kg::vocab;
  const kg::Term obj = v::Node(object_id);
  std::vector<kg::Term> subjects = {obj};
  for (const kg::Term& p : store.Objects(obj, v::Node(v::kHasPart))) subjects.push_back(p);
  for (const kg::Term& g : store.Subjects(v::Node(v::kGraspOf), obj)) subjects.push_back(g);
  kg::Batch out;
  for (const kg::Term& s : subjects) {
    for (const kg::Statement& st : store.StatementsAbout(s)) out.Remove(st.subject, st.predicate, st.object);
  }
  for (const auto& op : batch.ops()) {
    const kg::Term &s = batch.subject(op), &p = batch.predicate(op), &o = batch.object(op);
    if (op.kind == kg::Batch::Op::Kind::kAdd) out.Add(s, p, o, batch.provenance(op), batch.where(op));
    else out.Remove(s, p, o, batch.where(op));
  }
  return out;
}

}  // namespace cage::perception
