// The attribution and contrast steps of a trace (attribution.h's groups in words a person can
// check): each group as the graph triple it stands for and a phrase ("side grasp", "the handle
// (grasp, ceramic)", "height along the up axis 0.31"), its share of the log-odds of p(suitable),
// and for a contrast its share of the difference between two grasps.
#include <algorithm>
#include <cmath>
#include <string>

#include "cage/kg/format.h"
#include "cage/kg/vocabulary.h"
#include "ranker_internal.h"

namespace cage::embeddings {
namespace {

using V = std::string_view;

// InputAttribution::index of the site and shape fields (attribution.h).
enum : int { kApproach = 5, kRegion, kProtrusion, kAlong, kShape, kFootprint, kContainment, kSize };
constexpr int kFirstObjectSemantic = kShape;

// A semantic value's words (kg/grasp_semantics.h's names).
V ValueWords(V v) {
  struct Word {
    V name, words;
  };
  static constexpr Word kWords[] = {
      {"approach_above", "grasp from above"}, {"approach_side", "side grasp"}, {"approach_below", "grasp from below"},
      {"region_rim", "at the rim (top)"}, {"region_upper", "in the upper part"}, {"region_middle", "at mid-height"},
      {"region_lower", "in the lower part"}, {"region_base", "at the base"},
      {"protruding", "on a part sticking out of the main body (handle-like)"}, {"on_main_body", "on the main body"},
      {"long_axis_wide_end", "at the wide end"}, {"long_axis_middle", "midway along the long axis"},
      {"long_axis_narrow_end", "at the narrow end"}, {"shape_tall", "a tall object"}, {"shape_squat", "a squat object"},
      {"shape_flat", "a flat object"}, {"footprint_elongated", "an elongated footprint"},
      {"footprint_compact", "a compact footprint"}, {"hollow_container", "a hollow container"},
      {"non_container", "not a container"}, {"size_small", "small"}, {"size_medium", "medium-sized"},
      {"size_large", "large"}};
  for (const Word& w : kWords)
    if (w.name == v) return w.words;
  return v;
}

// The groups of `a` largest |value| first, ties in group order (a stable insertion sort: a row
// has a few dozen groups, and std::stable_sort's buffer cost more than the sort).
void LargestFirst(const Attribution& a, std::vector<size_t>* order) {
  const size_t n = a.groups.size();
  order->resize(n);
  for (size_t i = 0; i < n; ++i) {
    const double v = std::abs(a.groups[i].value_attribution);
    size_t j = i;
    for (; j > 0 && v > std::abs(a.groups[(*order)[j - 1]].value_attribution); --j) (*order)[j] = (*order)[j - 1];
    (*order)[j] = i;
  }
}

// The predicate of a field (a cage: local name).
V FieldPredicate(int field) {
  namespace vocab = kg::vocab;
  switch (field) {
    case 0: return vocab::kTaskP;
    case 1: return vocab::kStateP;
    case 2: return vocab::kInstanceOf;
    case 3: return vocab::kAffordanceP;
    case 4: return vocab::kMaterialP;
    case kApproach: return vocab::kApproachP;
    case kRegion: return vocab::kHeightRegionP;
    case kProtrusion: return vocab::kProtrusionP;
    case kAlong: return vocab::kAlongAxisP;
    case kShape: return vocab::kUprightShapeP;
    case kFootprint: return vocab::kFootprintP;
    case kContainment: return vocab::kContainmentP;
    default: return vocab::kSizeClassP;
  }
}

}  // namespace

std::string Ranker::Impl::StoredSitePhrase(const GraspFeatures& grasp, const ObjectFeatures& object) const {
  std::string phrase = SitePhrase(grasp, object);
  if (!phrase.empty() || !store || grasp.grasp.find(':') == std::string::npos) return phrase;
  // A model that does not read the grasp-site facts walks none: the graph's own, for the words.
  namespace vocab = kg::vocab;
  const kg::Term g = kg::Term::Iri(vocab::Expand(grasp.grasp));
  auto local = [&](std::string_view p, const kg::Term& s) {
    auto o = store->Object(s, vocab::Node(p));
    return o && o->is_iri() ? std::string(o->LocalName()) : std::string();
  };
  GraspFeatures site = grasp;
  site.approach = local(vocab::kApproachP, g);
  site.region = local(vocab::kHeightRegionP, g);
  site.protrusion = local(vocab::kProtrusionP, g);
  site.along = local(vocab::kAlongAxisP, g);
  ObjectFeatures shape;
  if (object.object.find(':') != std::string::npos) {
    const kg::Term o = kg::Term::Iri(vocab::Expand(object.object));
    shape.upright = local(vocab::kUprightShapeP, o);
    shape.footprint = local(vocab::kFootprintP, o);
    shape.containment = local(vocab::kContainmentP, o);
    shape.size = local(vocab::kSizeClassP, o);
  }
  return SitePhrase(site, shape);
}

Ranker::Impl::GroupText Ranker::Impl::DescribeGroup(const InputAttribution& g, const ExampleSet& set, size_t row,
                                                    TraceWriter& w) const {
  const GraspFeatures& grasp = set.grasp_of(row);
  const ObjectFeatures& object = set.object_of(row);
  const V object_node = object.object == "inline" ? V("<inline>") : w.Name(object.object);
  // Written when a group names the grasp (most name the context, the object or a part).
  auto grasp_node = [&] {
    const bool bare = grasp.grasp.find(':') == std::string::npos;
    return w.Cat({bare ? "<" : "", grasp.grasp, bare ? ">" : ""});
  };
  auto cage = [&](V local) { return w.Cat({"cage:", local}); };
  auto part_words = [&](const PartFeature& p) {
    return w.Cat({"the ", p.kind.empty() ? V("part") : V(p.kind), " (", p.affordance.empty() ? V("no affordance") : V(p.affordance),
                  p.material.empty() ? "" : ", ", p.material, ")"});
  };
  auto part_node = [&](const std::string& part) {
    return part.find(':') == std::string::npos ? w.Cat({"<", part, ">"}) : w.Name(part);
  };
  switch (g.kind) {
    case InputGroupKind::kField: {
      const int f = g.index;
      if (g.value.empty()) return {"", cage(FieldPredicate(f)), "", w.Cat({g.name, " unknown to the model"})};
      const V pred = cage(FieldPredicate(f)), obj = cage(g.value);
      if (f == 0) return {"<request>", pred, obj, w.Cat({"the task ", g.value})};
      if (f == 1) return {"<request>", pred, obj, w.Cat({"the state ", g.value})};
      if (f == 2) return {object_node, pred, obj, w.Cat({"the object is ", Article(g.value), g.value})};
      if (f == 3 || f == 4) {
        const V part = grasp.part.empty() ? grasp_node() : part_node(grasp.part);
        return {part, pred, obj,
                w.Cat({"the grasp's part ", f == 3 ? "affords " : "is ", g.value})};
      }
      const V subject = f < kFirstObjectSemantic ? grasp_node() : object_node;
      return {subject, pred, obj, w.Cat({f < kFirstObjectSemantic ? V() : V("the object: "), ValueWords(g.value)})};
    }
    case InputGroupKind::kCross: {
      if (g.value.empty()) return {"<model>", w.Cat({"cross ", g.name}), "", V("a pairing the model never saw")};
      std::string words(g.value);
      for (size_t at; (at = words.find("×")) != std::string::npos;) words.replace(at, std::string("×").size(), " with ");
      return {"<model>", w.Cat({"cross ", g.name}), w.Add(g.value), w.Cat({"the pairing ", w.Add(words), " (learned together)"})};
    }
    case InputGroupKind::kPartAffordance:
    case InputGroupKind::kPartMaterial: {
      const bool aff = g.kind == InputGroupKind::kPartAffordance;
      if (g.part < 0 || static_cast<size_t>(g.part) >= object.parts.size()) return {"<part>", "", w.Add(g.value), w.Add(g.value)};
      if (g.value.empty()) return {"<part>", "", "", aff ? V("an affordance unknown to the model") : V("a material unknown to the model")};
      const PartFeature& p = object.parts[static_cast<size_t>(g.part)];
      return {part_node(p.part), cage(aff ? kg::vocab::kAffordanceP : kg::vocab::kMaterialP), cage(g.value),
              w.Cat({part_words(p), aff ? ": what it affords" : ": its material"})};
    }
    case InputGroupKind::kQuantity: {
      // The quantity's value as the grasp's facts hold it.
      double value = std::nan("");
      const std::vector<float>& site = grasp.site;
      const std::vector<float>& d = grasp.dense;
      switch (g.index) {
        case kPositionLongestAxis:
        case kPositionMiddleAxis:
        case kPositionShortestAxis: value = d.size() > 2 ? d[static_cast<size_t>(g.index)] : value; break;
        case kOpeningAngle: value = site.size() == 5 ? site[1] : d.size() > 3 ? d[3] : value; break;
        case kOpeningDistance: value = d.size() > 4 ? d[4] : value; break;
        case kSiteHeight: value = site.size() == 5 ? site[0] : value; break;
        case kSiteAlong: value = site.size() == 5 ? site[2] : value; break;
        case kSiteAcross: value = site.size() == 5 ? site[3] : value; break;
        case kSiteTowardsWideEnd: value = site.size() == 5 ? site[4] : value; break;
        default: break;
      }
      const bool from_site = g.index >= kSiteHeight && g.index <= kSiteTowardsWideEnd;
      const V number = std::isfinite(value) ? w.Add(FixedDigits(value, 2)) : V();
      // Where that puts the grasp, in the words of its grasp-site facts (cage:approach,
      // cage:heightRegion, ...: the same geometry by the graph's rule), when it has them.
      const std::string site_phrase = StoredSitePhrase(grasp, object);
      const V where = site_phrase.empty() ? V() : w.Add(site_phrase);
      const V named = w.Cat({g.name, number.empty() ? "" : " ", number});
      return {grasp_node(), from_site ? cage(kg::vocab::kSiteGeometryP) : V("cage:descriptor"), named,
              where.empty() ? named : w.Cat({named, " (", where, ")"})};
    }
    case InputGroupKind::kDescriptor:
      return {g.index == 0 ? grasp_node() : object_node, "cage:descriptor", w.Add(g.name),
              g.index == 0 ? V("the image-patch features around the grasp") : V("the object's shape descriptor")};
    case InputGroupKind::kHeadTerm:
      return {"<head>", "term", w.Add(g.name), w.Cat({"the class-agnostic head's ", g.name})};
  }
  return {"", "", "", ""};
}

void Ranker::Impl::AttributionSteps(const ExampleSet& set, size_t row, const Attribution& a, size_t top, TraceWriter& w,
                                    std::vector<TraceStep>* steps) const {
  const size_t n = a.groups.size();
  thread_local std::vector<size_t> order;
  LargestFirst(a, &order);
  const V method = a.class_agnostic ? V("the class-agnostic head's exact terms")
                    : a.segments > 0 ? w.Cat({"exact integrated gradients, ", w.Add(std::to_string(a.segments)), " linear pieces"})
                                     : V("DeepLIFT's rescale rule against the baseline's activations");
  steps->push_back({w.reason, "log-odds(suitable)", "baseline", w.Add(FixedDigits(a.baseline_logit, 2, true)), a.logit,
                    w.Cat({"log-odds of p(suitable) ", FixedDigits(a.logit, 2, true), " = ", FixedDigits(a.baseline_logit, 2, true),
                           a.class_agnostic ? " (the head with every input at its training mean)"
                                            : " (every fact unknown to the model, every measure at its training mean)",
                           " + the shares of the ", w.Add(std::to_string(n)), " inputs that differ from it (", method,
                           "); the largest follow"})});
  for (size_t k = 0; k < n && k < top; ++k) {
    const InputAttribution& g = a.groups[order[k]];
    const GroupText t = DescribeGroup(g, set, row, w);
    steps->push_back({w.reason, t.subject, t.predicate, t.object, g.value_attribution,
                      w.Cat({FixedDigits(g.value_attribution, 2, true), " ", t.words})});
  }
}

void Ranker::Impl::ContrastSteps(const ExampleSet& set, size_t row, size_t versus_row, const Attribution& path,
                                 size_t top, TraceWriter& w, std::vector<TraceStep>* steps) const {
  const size_t n = path.groups.size();
  thread_local std::vector<size_t> order;
  LargestFirst(path, &order);
  const double diff = path.logit - path.baseline_logit;
  const V other = w.Name(set.grasp_of(versus_row).grasp);
  const V total = w.Add(FixedDigits(diff, 2, true));
  const V method = path.class_agnostic ? V("the class-agnostic head's terms")
                    : path.segments > 0 ? w.Cat({"exact integrated gradients from that grasp's inputs to this one's, ",
                                                 w.Add(std::to_string(path.segments)), " linear pieces"})
                                        : V("DeepLIFT's rescale rule from that grasp's activations to this one's");
  steps->push_back({w.contrast, other, "log-odds difference", total, diff,
                    w.Cat({"vs ", other, ": log-odds of p(suitable) ", FixedDigits(path.logit, 2, true), " here, ",
                           FixedDigits(path.baseline_logit, 2, true), " there; the difference ", total,
                           " is the sum of the shares of the ", w.Add(std::to_string(n)), " inputs that differ (", method,
                           "); the largest follow"})});
  for (size_t k = 0; k < n && k < top; ++k) {
    const InputAttribution& g = path.groups[order[k]];
    const GroupText here = DescribeGroup(g, set, row, w);
    InputAttribution there_group = g;  // the same group as the other grasp has it
    there_group.value = order[k] < path.versus_values.size() ? path.versus_values[order[k]] : V();
    const GroupText there = DescribeGroup(there_group, set, versus_row, w);
    const double share = diff != 0 ? 100.0 * g.value_attribution / diff : 0.0;
    steps->push_back({w.contrast, other, here.predicate, here.object, g.value_attribution,
                      w.Cat({FixedDigits(g.value_attribution, 2, true), " (", FixedDigits(share, 0), "% of the difference) ",
                             here.words, " here, ", there.words, " there"})});
  }
}

void Ranker::Impl::WhySteps(const ExampleSet& set, size_t row, const Attribution& a, const Versus* versus, bool full,
                            TraceWriter& w, std::vector<TraceStep>* steps) const {
  if (versus && versus->path) ContrastSteps(set, row, versus->row, *versus->path, kContrastSteps, w, steps);
  AttributionSteps(set, row, a, full ? kReasonSteps : kRankReasonSteps, w, steps);
}

bool Ranker::Impl::NamesTheGrasp(const Attribution& a, const GraspFeatures& grasp) {
  // DescribeGroup's subjects and words: the grasp's node for its site facts, quantities and
  // image-patch features, and for its affordance and material when it names no part.
  return std::any_of(a.groups.begin(), a.groups.end(), [&](const InputAttribution& g) {
    switch (g.kind) {
      case InputGroupKind::kField:
        return (g.index >= kApproach && g.index < kFirstObjectSemantic) || ((g.index == 3 || g.index == 4) && grasp.part.empty());
      case InputGroupKind::kQuantity: return true;
      case InputGroupKind::kDescriptor: return g.index == 0;
      default: return false;
    }
  });
}

}  // namespace cage::embeddings
