// Attributions of a score to named input groups, exact (WideDeepModel::Attribute).
//
// What is explained: the log-odds of p(suitable), F = log p(suitable) / (1 - p(suitable)), of
// one (context, grasp) row — a monotone function of the p(suitable) the ranking sorts by, so a
// group that raises F raises the grasp in the ranking.
//
// The groups are the model's inputs by what they mean: the task, the state, the object class,
// the grasp's affordance and material, each grasp-site and shape fact (approach, height region,
// protrusion, along the long axis, upright shape, footprint, containment, size), each wide
// cross (a learned weight of a pair of facts, e.g. task × class), each part's affordance and
// material, the grasp's geometry as named quantities (opening angle, opening distance, height
// along the up axis, |along| and |across| the footprint's long axis, towards the wide end), the
// image-patch features and the object's shape descriptor as one group each.
//
// The baseline: every categorical input out of vocabulary (its learned OOV embedding and OOV
// wide weight; an OOV member makes a cross its OOV slot too), every dense input at the
// training mean (standardised 0), every part present with an OOV affordance and material:
// the model's own "knows nothing about this grasp" input.
//
// The method, network rows: DeepLIFT's rescale rule against the baseline's activations. The
// network is ReLU layers over linear ones (embeddings, the part encoder, mean pooling, the MLP):
// one forward pass at the baseline and one at the input give each ReLU's multiplier, its output's
// change over its input's (0 where the input does not change), whose product with the input's
// change is the output's change exactly; the linear layers pass the multipliers on through their
// weights, and F's multipliers of the three logits are F integrated in closed form along the
// straight line between the two ends' logits (softplus). A group's value is its input's change
// times its multiplier: one backward pass per row (~1 µs for the starter model).
// Max pooling (ModelOptions::pooling, not the default), whose arg-max has no exact multiplier:
// integrated gradients along the straight path, computed exactly piece by piece where the network
// is linear (Attribution::segments pieces).
// Guarantee (completeness, "summation to delta"): the groups' values sum to F(input) -
// F(baseline) up to rounding (double precision; tested to 1e-6 on the golden cases and on
// SG14000-R rows).
// Rows the class-agnostic head scored (a class the network has too few contexts of): the head
// is a logistic regression, so its terms (ClassAgnosticHead::Contributions) are exact; the
// baseline is the head's intercept and calibration bias (every input at its training mean).
//
// Contrast, two ways, both exact:
//   AttributeVersus(A, B) (what traces show): the same method with B's inputs as the baseline
//     (B's activations as the reference); the groups' values sum to F(A) - F(B), and a group
//     whose input is the same in both grasps has none — only what differs separates them.
//   Contrast(a, b): two rows' attributions against the common baseline, group by group; the
//     differences sum to F(A) - F(B) too, but a group equal in both can carry a difference
//     through its interactions with the others.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace cage::embeddings {

enum class InputGroupKind : uint8_t {
  kField,           // a categorical field: task, state, class, grasp affordance / material, a site or shape fact
  kCross,           // a wide cross of two fields
  kPartAffordance,  // one part's affordance
  kPartMaterial,    // one part's material
  kQuantity,        // a named quantity of the grasp's geometry (GraspQuantity)
  kDescriptor,      // the image-patch features (index 0) or the object's shape descriptor (index 1)
  kHeadTerm,        // a term of the class-agnostic head
};

// The grasp's geometry as the network reads it (SG14000 layout and cage:siteGeometry).
enum GraspQuantity : int {
  // The raw relative position along the object's longest, middle and shortest extent (SG14000
  // descriptor entries 0-2; read only without invariant geometry).
  kPositionLongestAxis = 0,
  kPositionMiddleAxis,
  kPositionShortestAxis,
  kOpeningAngle,          // cos of the approach with straight down (descriptor and site)
  kOpeningDistance,       // height relative to the opening plane
  kSiteHeight,            // height along the up axis (0 centre, +0.5 top)
  kSiteAlong,             // |along| the footprint's long axis
  kSiteAcross,            // |across| it
  kSiteTowardsWideEnd,    // along the long axis, wide end positive
  kGraspDescriptor,       // a grasp descriptor not in the SG14000 layout, as one group
  kQuantityCount
};

// One group's share of F(input) - F(baseline).
struct InputAttribution {
  InputGroupKind kind = InputGroupKind::kField;
  int index = -1;  // kField: the field (0 task, 1 state, 2 class, 3 grasp affordance, 4 grasp
                   // material, 5.. approach, region, protrusion, along, shape, footprint,
                   // containment, size); kCross: the model's active cross; kQuantity: a
                   // GraspQuantity; kDescriptor: 0 image-patch features, 1 object descriptor
  int part = -1;   // parts: index into the row's object parts
  // What the group is ("task", "approach", "task×class", "opening angle", a head term's name) and
  // its value ("handover", "approach_side", "handover×bowl"; "" for quantities). Views into the
  // model or static storage: valid as long as the model.
  std::string_view name, value;
  double value_attribution = 0.0;
  // Kind, index and part: the same group in two rows of one object has the same key.
  uint64_t key() const {
    return (uint64_t(kind) << 56) | (uint64_t(uint32_t(index) & 0xffffff) << 32) | uint32_t(part);
  }
};

struct Attribution {
  double logit = 0.0;           // F(input), in double
  double baseline_logit = 0.0;  // F(baseline)
  bool class_agnostic = false;  // the row was scored (and is explained) by the class-agnostic head
  int segments = 0;             // integrated gradients' linear pieces (max pooling); 0: the rescale rule or the head
  // Every group whose input differs from the baseline, in a fixed order per model and object;
  // the values sum to logit - baseline_logit.
  std::vector<InputAttribution> groups;
  // WideDeepModel::AttributeVersus only: each group's value in the other row ("" = baseline).
  std::vector<std::string_view> versus_values;
  // WideDeepModel::Attribute only: the index (into its rows) of the row whose computation this
  // attribution is — its own, or an earlier row's with the same network inputs, of which it is a
  // copy bit for bit (two attributions with the same source are equal).
  size_t source = 0;
};

// One group's part of F(A) - F(B): a's and b's values against the same baseline (0 where a row
// lacks the group).
struct ContrastTerm {
  InputAttribution a;  // the group (as in a; as in b when a lacks it)
  double in_a = 0.0, in_b = 0.0;
  std::string_view value_b;  // the group's value in b
  double difference() const { return in_a - in_b; }
};

// The groups that separate `a` from `b`, largest |difference| first (ties in group order);
// their differences sum to a.logit - b.logit up to rounding. Groups with no difference are
// left out.
std::vector<ContrastTerm> Contrast(const Attribution& a, const Attribution& b);

}  // namespace cage::embeddings
