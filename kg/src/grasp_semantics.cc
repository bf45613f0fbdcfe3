#include "cage/kg/grasp_semantics.h"

#include <algorithm>
#include <cmath>
#include <initializer_list>

#include "cage/kg/vocabulary.h"

namespace cage::kg {
namespace {

bool Finite(double v) { return std::isfinite(v); }

// |Pearson r| of two equally long series; 0 when either is constant.
double AbsCorrelation(const std::vector<double>& a, const std::vector<double>& b) {
  const double n = static_cast<double>(a.size());
  double ma = 0, mb = 0;
  for (size_t i = 0; i < a.size(); ++i) ma += a[i], mb += b[i];
  ma /= n, mb /= n;
  double sab = 0, saa = 0, sbb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  if (saa <= 1e-18 || sbb <= 1e-18) return 0.0;
  return std::abs(sab) / std::sqrt(saa * sbb);
}

// The first part (listed order) whose affordance is in `wanted` (tried in `wanted` order).
int FirstPart(std::span<const std::string> parts, std::initializer_list<std::string_view> wanted) {
  for (std::string_view w : wanted)
    for (size_t i = 0; i < parts.size(); ++i)
      if (parts[i] == w) return static_cast<int>(i);
  return -1;
}

}  // namespace

StatusOr<GraspGeometry> GraspGeometry::FromSg14000(std::span<const float> d) {
  if (d.size() < 5)
    return InvalidArgumentError("grasp descriptor has " + std::to_string(d.size()) +
                                " values; the SG14000 layout needs at least 5 (relative position x3, opening angle, "
                                "opening distance)");
  for (size_t i = 0; i < 5; ++i)
    if (!std::isfinite(d[i])) return InvalidArgumentError("grasp descriptor entry " + std::to_string(i) + " is not finite");
  GraspGeometry g;
  for (int k = 0; k < 3; ++k) g.relative_position[k] = d[k];
  g.opening_angle = d[3];
  g.opening_distance = d[4];
  return g;
}

StatusOr<ShapeDescriptor> ShapeDescriptor::FromSg14000(std::span<const float> d) {
  if (d.size() < 6)
    return InvalidArgumentError("object descriptor has " + std::to_string(d.size()) +
                                " values; the SG14000 layout needs 6 (spherical, cylindrical, elongatedness x2, "
                                "volume, opening)");
  for (size_t i = 0; i < 6; ++i)
    if (!std::isfinite(d[i])) return InvalidArgumentError("object descriptor entry " + std::to_string(i) + " is not finite");
  ShapeDescriptor s;
  s.elongatedness_0 = d[2];
  s.elongatedness_1 = d[3];
  s.volume_cm3 = d[4];
  s.opening = d[5] > 0.5f;
  if (s.elongatedness_0 < 0 || s.elongatedness_0 > 1 || s.elongatedness_1 < 0 || s.elongatedness_1 > 1)
    return InvalidArgumentError("object descriptor: elongatedness must be extent ratios in [0, 1]");
  if (s.volume_cm3 < 0) return InvalidArgumentError("object descriptor: volume must be >= 0");
  return s;
}

std::string_view LocalName(UprightShape v) {
  switch (v) {
    case UprightShape::kTall: return "shape_tall";
    case UprightShape::kSquat: return "shape_squat";
    case UprightShape::kFlat: return "shape_flat";
  }
  return "";
}
std::string_view LocalName(Footprint v) { return v == Footprint::kElongated ? "footprint_elongated" : "footprint_compact"; }
std::string_view LocalName(SizeClass v) {
  switch (v) {
    case SizeClass::kSmall: return "size_small";
    case SizeClass::kMedium: return "size_medium";
    case SizeClass::kLarge: return "size_large";
  }
  return "";
}
std::string_view LocalName(Approach v) {
  switch (v) {
    case Approach::kAbove: return "approach_above";
    case Approach::kSide: return "approach_side";
    case Approach::kBelow: return "approach_below";
    case Approach::kUnknown: break;
  }
  return "";
}
std::string_view LocalName(HeightRegion v) {
  switch (v) {
    case HeightRegion::kRim: return "region_rim";
    case HeightRegion::kUpper: return "region_upper";
    case HeightRegion::kMiddle: return "region_middle";
    case HeightRegion::kLower: return "region_lower";
    case HeightRegion::kBase: return "region_base";
  }
  return "";
}
std::string_view LocalName(Protrusion v) {
  switch (v) {
    case Protrusion::kOnMainBody: return "on_main_body";
    case Protrusion::kProtruding: return "protruding";
    case Protrusion::kUnknown: break;
  }
  return "";
}
std::string_view LocalName(AxisPosition v) {
  switch (v) {
    case AxisPosition::kWideEnd: return "long_axis_wide_end";
    case AxisPosition::kMiddle: return "long_axis_middle";
    case AxisPosition::kNarrowEnd: return "long_axis_narrow_end";
    case AxisPosition::kUnknown: break;
  }
  return "";
}
std::string_view ContainmentName(bool container) { return container ? "hollow_container" : "non_container"; }
bool IsContainerName(std::string_view local_name) { return local_name == ContainmentName(true); }

StatusOr<GraspSemantics> DeriveGraspSemantics(const ShapeDescriptor& shape, std::span<const GraspGeometry> grasps,
                                              const GraspSemanticsOptions& o) {
  if (o.vertical_axis < -1 || o.vertical_axis > 2) return InvalidArgumentError("vertical_axis must be -1, 0, 1 or 2");
  if (!Finite(shape.elongatedness_0) || !Finite(shape.elongatedness_1) || !Finite(shape.volume_cm3))
    return InvalidArgumentError("object shape: non-finite value");
  for (size_t i = 0; i < grasps.size(); ++i) {
    const GraspGeometry& g = grasps[i];
    if (!Finite(g.opening_angle) || !Finite(g.opening_distance) ||
        !std::all_of(g.relative_position.begin(), g.relative_position.end(), Finite))
      return InvalidArgumentError("grasp " + std::to_string(i) + ": non-finite geometry");
  }
  GraspSemantics out;
  ObjectShapeFacts& obj = out.object;

  // The vertical entry: given, found from the opening distance, or the shortest extent.
  obj.vertical_axis = 2;
  if (o.vertical_axis >= 0) {
    obj.vertical_axis = o.vertical_axis;
  } else if (shape.opening && grasps.size() >= 3) {
    std::vector<double> dist(grasps.size()), coord(grasps.size());
    for (size_t i = 0; i < grasps.size(); ++i) dist[i] = grasps[i].opening_distance;
    double best = 0;
    for (int k = 0; k < 3; ++k) {
      for (size_t i = 0; i < grasps.size(); ++i) coord[i] = grasps[i].relative_position[k];
      const double r = AbsCorrelation(coord, dist);
      if (r > best + 1e-12) best = r, obj.vertical_axis = k;
    }
    obj.vertical_from_opening = best >= o.vertical_min_correlation;
    if (!obj.vertical_from_opening) obj.vertical_axis = 2;
  }
  // Extents relative to the longest, sorted longest first as the layout is.
  const double extent[3] = {1.0, std::clamp(shape.elongatedness_0, 0.0, 1.0), std::clamp(shape.elongatedness_1, 0.0, 1.0)};
  const int va = obj.vertical_axis;
  int h[2], n = 0;
  for (int k = 0; k < 3; ++k)
    if (k != va) h[n++] = k;
  obj.long_axis = h[0];  // the longer horizontal extent (lower index)
  obj.cross_axis = h[1];
  obj.vertical_extent = extent[va];
  const double long_extent = std::max(extent[h[0]], extent[h[1]]), short_extent = std::min(extent[h[0]], extent[h[1]]);
  obj.horizontal_ratio = long_extent > 1e-12 ? short_extent / long_extent : 1.0;
  if (va == 0) obj.upright = UprightShape::kTall;
  else if (long_extent > 1e-12 && obj.vertical_extent / long_extent < 0.25) obj.upright = UprightShape::kFlat;
  else obj.upright = UprightShape::kSquat;
  obj.footprint = obj.horizontal_ratio < o.elongated_ratio ? Footprint::kElongated : Footprint::kCompact;
  obj.container = shape.opening;
  obj.size = shape.volume_cm3 < o.small_below ? SizeClass::kSmall
             : shape.volume_cm3 < o.large_from ? SizeClass::kMedium
                                               : SizeClass::kLarge;

  // Orientation of the long axis: the end whose grasps spread more across it is the wide end.
  if (!grasps.empty()) {
    double mean_cross = 0;
    for (const GraspGeometry& g : grasps) mean_cross += g.relative_position[obj.cross_axis];
    mean_cross /= static_cast<double>(grasps.size());
    double spread[2] = {0, 0};
    int count[2] = {0, 0};
    for (const GraspGeometry& g : grasps) {
      const int side = g.relative_position[obj.long_axis] >= 0 ? 0 : 1;
      const double c = g.relative_position[obj.cross_axis] - mean_cross;
      spread[side] += c * c;
      ++count[side];
    }
    const double pos = count[0] ? spread[0] / count[0] : 0, neg = count[1] ? spread[1] / count[1] : 0;
    obj.long_axis_sign = neg > pos ? -1 : 1;
  }

  const bool can_protrude = obj.horizontal_ratio < o.protrusion_ratio;
  for (const GraspGeometry& g : grasps) {
    GraspSiteFacts f;
    if (shape.opening) {
      f.approach = g.opening_angle > o.approach_cos    ? Approach::kAbove
                   : g.opening_angle < -o.approach_cos ? Approach::kBelow
                                                       : Approach::kSide;
    }
    f.height = g.relative_position[va];
    f.region = f.height >= o.rim_above     ? HeightRegion::kRim
               : f.height >= o.upper_above ? HeightRegion::kUpper
               : f.height > o.lower_below  ? HeightRegion::kMiddle
               : f.height > o.base_below   ? HeightRegion::kLower
                                           : HeightRegion::kBase;
    f.along_axis = obj.long_axis_sign * g.relative_position[obj.long_axis];
    f.cross_axis = g.relative_position[obj.cross_axis];
    f.opening_angle = g.opening_angle;
    // The main body is the wide end's part of the long extent, as long as the short extent.
    f.protrusion = can_protrude && f.along_axis < 0.5 - obj.horizontal_ratio - o.protrusion_margin
                       ? Protrusion::kProtruding
                       : Protrusion::kOnMainBody;
    if (obj.footprint == Footprint::kElongated) {
      f.along = f.along_axis >= o.end_beyond    ? AxisPosition::kWideEnd
                : f.along_axis <= -o.end_beyond ? AxisPosition::kNarrowEnd
                                                : AxisPosition::kMiddle;
    }
    out.grasps.push_back(f);
  }
  return out;
}

std::array<float, 5> GraspSiteFacts::SiteGeometry() const {
  return {static_cast<float>(height), static_cast<float>(opening_angle), static_cast<float>(std::abs(along_axis)),
          static_cast<float>(std::abs(cross_axis)), static_cast<float>(along_axis)};
}

void AddGraspSemanticsFacts(const GraspSemantics& s, const Term& object, std::span<const Term> grasps,
                            const SourceLocation& where, Batch* batch) {
  const Provenance rule{Origin::kInferred, "rule:" + std::string(kGraspSemanticsRule)};
  const Term type = vocab::Type();
  auto fact = [&](const Term& subject, std::string_view predicate, std::string_view value, std::string_view cls) {
    if (value.empty()) return;
    batch->Add(vocab::Node(value), type, vocab::Node(cls), rule, where);
    batch->Add(subject, vocab::Node(predicate), vocab::Node(value), rule, where);
  };
  const ObjectShapeFacts& o = s.object;
  fact(object, vocab::kUprightShapeP, LocalName(o.upright), vocab::kUprightShape);
  fact(object, vocab::kFootprintP, LocalName(o.footprint), vocab::kFootprint);
  fact(object, vocab::kContainmentP, ContainmentName(o.container), vocab::kContainment);
  fact(object, vocab::kSizeClassP, LocalName(o.size), vocab::kSizeClass);
  for (size_t i = 0; i < grasps.size() && i < s.grasps.size(); ++i) {
    const GraspSiteFacts& g = s.grasps[i];
    fact(grasps[i], vocab::kApproachP, LocalName(g.approach), vocab::kApproach);
    fact(grasps[i], vocab::kHeightRegionP, LocalName(g.region), vocab::kHeightRegion);
    fact(grasps[i], vocab::kProtrusionP, LocalName(g.protrusion), vocab::kProtrusion);
    fact(grasps[i], vocab::kAlongAxisP, LocalName(g.along), vocab::kAxisPosition);
    const auto site = g.SiteGeometry();
    batch->Add(grasps[i], vocab::Node(vocab::kSiteGeometryP), Term::FloatVector({site.begin(), site.end()}), rule, where);
  }
}

std::string DescribeGraspSite(const GraspSiteWords& w) {
  const bool container = IsContainerName(w.containment);
  std::string out;
  if (w.approach == "approach_above") out = "grasp from above";
  else if (w.approach == "approach_side") out = "side grasp";
  else if (w.approach == "approach_below") out = "grasp from below";
  else out = "grasp";
  std::string where;
  if (w.region == "region_rim") where = container ? "at the rim" : "at the top";
  else if (w.region == "region_upper") where = container ? "below the rim" : "in the upper part";
  else if (w.region == "region_middle") where = "halfway up";
  else if (w.region == "region_lower") where = "in the lower part";
  else if (w.region == "region_base") where = "at the base";
  if (!where.empty()) out += " " + where;
  if (w.protrusion == "protruding") out += ", on a part sticking out of the main body (handle-like)";
  if (w.along == "long_axis_wide_end") out += ", at the wide end";
  else if (w.along == "long_axis_narrow_end") out += ", at the narrow end";
  else if (w.along == "long_axis_middle") out += ", midway along the long axis";
  std::string object;
  if (w.upright == "shape_tall") object = "tall";
  else if (w.upright == "shape_squat") object = "squat";
  else if (w.upright == "shape_flat") object = "flat";
  if (w.footprint == "footprint_elongated") object += std::string(object.empty() ? "" : ", ") + "elongated";
  if (!w.containment.empty() || !object.empty()) {
    const std::string noun = container ? "container" : "object";
    const bool vowel = !object.empty() ? std::string("aeiou").find(object[0]) != std::string::npos : false;
    out += std::string(" of ") + (object.empty() ? "a " : (vowel ? "an " : "a ")) + object + (object.empty() ? "" : " ") + noun;
  }
  return out;
}

std::vector<int> AssignPartsBySite(std::span<const std::string> parts, const GraspSemantics& s) {
  std::vector<int> out(s.grasps.size(), -1);
  if (parts.empty()) return out;
  const bool container = s.object.container;
  // Whether the object's footprint lets a part stick out: then a "grasp" part is that part
  // (a pan's handle), otherwise it is the main body one holds (a bottle's body).
  const int handle = FirstPart(parts, {"handle", "grasp"});
  const int rim = FirstPart(parts, {"opening", "contain"});
  const int working = FirstPart(parts, {"support", "display", "pound", "contain", "opening"});
  const int wall = FirstPart(parts, {"body", "w_grasp"});
  bool any_protruding = false;
  for (const GraspSiteFacts& g : s.grasps) any_protruding |= g.protrusion == Protrusion::kProtruding;
  const int main_body = wall >= 0                         ? wall
                        : (any_protruding || handle < 0)  ? (container ? (rim >= 0 ? rim : working) : working)
                                                          : handle;
  for (size_t i = 0; i < s.grasps.size(); ++i) {
    const GraspSiteFacts& g = s.grasps[i];
    int part = -1;
    if (g.protrusion == Protrusion::kProtruding) part = handle;
    if (part < 0 && container && g.region == HeightRegion::kRim) part = rim;
    if (part < 0 && !container && g.protrusion != Protrusion::kProtruding &&
        (g.along == AxisPosition::kWideEnd || (any_protruding && g.along != AxisPosition::kNarrowEnd)))
      part = working;
    if (part < 0) part = main_body;
    if (part < 0) part = handle >= 0 ? handle : 0;
    out[i] = part;
  }
  return out;
}

}  // namespace cage::kg
