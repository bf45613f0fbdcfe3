// cage::embeddings::ClassAgnosticHead — a calibrated logistic regression that scores a grasp on
// an object class the model never saw.
//
// What carries grasp knowledge to a new class is where a grasp sits on the object and what the
// part under it affords, not which class it is (docs/results.md, "Objects never seen"). The head
// reads only that, in forms an arbitrary choice of frame cannot change, per task (a shared
// block plus one block per training task, each an intercept and weights on):
//   - the grasp's site in the object's own frame (cage:siteGeometry: height along the up axis,
//     opening angle, |along the long axis|, |across it|, along towards the wide end) and its
//     opening distance (SG14000 descriptor entry 4), each also squared (so "mid-height" is
//     linear in the weights);
//   - with `object_shape`, the object's shape scalars (its cage:descriptor: spherical and
//     cylindrical resemblance, elongatedness x2, log volume, opening) — only when the walk
//     collected them;
//   - with `shape_facts`, the object's shape facts as one-hots (upright shape, footprint,
//     containment, size class; kg/grasp_semantics.h);
//   - with `part_affordance`, the affordance of the part under the grasp (after the graph's
//     affordance ontology), with `state` the context's state, and with `state_x_affordance`
//     their pair — one-hots over the values of the training rows (others read as all zero).
// Never the class, the grasp's raw relative position (whose horizontal sign only says where the
// robot stood) or the image histograms. Every feature is standardised on the training rows.
//
// Fit minimises the mean negative log-likelihood of "suitable" (label 1) vs not + l2/2 |w|²
// with Ceres's L-BFGS from w = 0: deterministic and convex. Rows with the same inputs are summed
// as one group (same objective, fewer and denser rows); rows that all carry one label give an
// intercept-only head, which ties every grasp. With `calibrate` and at least two
// object classes in the rows, the logit is then calibrated for classes never seen: the head is
// refitted once per training class with that class left out, its logits on the left-out class
// collected, and a scale a and bias b fitted (Ceres, NLL of sigmoid(a z + b)) on those — the
// temperature the head needs on a class it did not see, chosen without the class it will meet.
//
// The WideDeepModel keeps one (ModelOptions::class_agnostic_head) and uses it for rows whose
// class is out of its vocabulary; `cage eval`'s LR baseline is the geometry-only variant
// (LinearProbeOptions in datasets/linear_probe.h).
#pragma once

#include <cstdint>
#include <map>
#include <span>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "cage/embeddings/features.h"
#include "cage/kg/status.h"

namespace cage::embeddings {

// The defaults are the product's head: geometry and shape, calibrated. On SG14000-R's held-out
// classes the one-hots only lowered the ranking (`cage eval --protocol class,class-all`: class
// MAP 0.757 without them, 0.701-0.722 with part affordance, state and their pair or the shape
// facts; docs/results.md): they are there to be measured, not used.
struct ClassAgnosticOptions {
  bool object_shape = true;          // the object's shape scalars (needs the object descriptor)
  bool shape_facts = false;          // the object's shape facts, one-hot
  bool part_affordance = false;      // the grasp's part affordance, one-hot
  bool state = false;                // the context's state, one-hot
  bool state_x_affordance = false;   // (state, part affordance), one-hot
  bool calibrate = true;             // leave-one-class-out temperature and bias
  // A class with fewer labelled contexts than this in the rows fitted on is one the network
  // has not learnt: the model scores it with the head too. One taught label makes a class
  // "seen" but not known — the network then memorised one grasp of it (task x class) and
  // pushed every grasp of the object to 1.0 (docs/results.md, "Objects never seen").
  int min_class_contexts = 3;
  // The labels of such thinly known classes (a taught grasp on a perceived mug) are kept as a
  // memory: each moves the logit of the grasps of its task, state and class by
  // memory_gain x (label - the head's p) x exp(-d² / 2 memory_bandwidth²), d the distance
  // between the two grasps' sites in standard deviations, halved when they lie on parts of
  // different affordances. One label then moves the grasps near it, not the others. At most
  // kMaxMemory labels (the first ones in row order).
  double memory_gain = 4.0;
  double memory_bandwidth = 0.5;
  double l2 = 1e-2;                 // ridge penalty on every weight
  int max_iterations = 200;         // L-BFGS iterations per fit

  bool operator==(const ClassAgnosticOptions&) const = default;
  // Ok, or kInvalidArgument naming the bad field.
  Status Validate() const;
};

class ClassAgnosticHead {
 public:
  // Fits on `rows` of `set` (duplicates allowed). kInvalidArgument for a row out of range, no
  // rows or invalid options; kInternal when the solver fails.
  static StatusOr<ClassAgnosticHead> Fit(const ExampleSet& set, std::span<const size_t> rows,
                                         const ClassAgnosticOptions& options = {});

  // The calibrated logit of "suitable" and its probability for one row of a set (the set may
  // be another than the one fitted on: values the head never saw read as zero one-hots).
  double Logit(const ExampleSet& set, size_t row) const;  // memory included
  double Suitable(const ExampleSet& set, size_t row) const;

  // The row's logit taken apart, exactly: per input, scale x (shared + task weight) x its
  // standardised value ("site height", "site height²", "affordance=grasp", ...), the intercept,
  // the calibration bias and the memory's pull ("taught labels nearby"); they sum to Logit.
  // The inputs' terms largest |contribution| first, at most max_terms - 2 of them (0 = all),
  // then the intercept and the calibration bias. The names are views into the head (valid as
  // long as it) or static.
  struct Contribution {
    std::string_view feature;
    double value = 0.0;
  };
  void Contributions(const ExampleSet& set, size_t row, size_t max_terms, std::vector<Contribution>* out) const;

  const ClassAgnosticOptions& options() const { return options_; }
  // True when `object_class` (a local name) had at least options().min_class_contexts labelled
  // contexts in the rows fitted on: the model uses the head for every other class ("" included).
  bool Fitted(const std::string& object_class) const {
    auto it = class_contexts_.find(object_class);
    return it != class_contexts_.end() && it->second >= options_.min_class_contexts;
  }
  // Labelled contexts per object class in the rows fitted on.
  const std::map<std::string, int>& class_contexts() const { return class_contexts_; }
  // The leave-one-class-out calibration: logit scale and bias (1, 0 when not calibrated) and
  // how many classes were left out to fit them (0 = not calibrated).
  double calibration_scale() const { return scale_; }
  double calibration_bias() const { return bias_; }
  int calibration_classes() const { return calibration_classes_; }
  static constexpr size_t kMaxMemory = 4096;
  size_t memory_size() const { return memory_.size(); }

  // Binary form (little-endian, embedded in the model file). Deserialize checks every size and
  // value: kDataLoss naming what is wrong.
  void Serialize(std::string* out) const;
  static StatusOr<ClassAgnosticHead> Deserialize(std::string_view bytes);

  // The row's inputs before standardisation: its numeric entries, and the one-hot column of
  // each categorical value of the row the head knows (a test checks that mirroring an object
  // changes none of them).
  void Inputs(const ExampleSet& set, size_t row, std::vector<double>* numeric, std::vector<int>* onehots) const;

 private:
  double RawLogit(const ExampleSet& set, size_t row) const;
  // The memory's pull on a row's logit (0 without memory).
  double MemoryShift(const ExampleSet& set, size_t row) const;
  struct Memory {
    std::string task, state, object_class, affordance;
    std::vector<double> site;  // standardised linear numeric entries
    double residual = 0.0;     // label (1 suitable, else 0) - the head's p
  };
  std::vector<double> SiteKey(const ExampleSet& set, size_t row) const;
  struct Grouping;  // class_agnostic.cc
  // The head's weights on the groups `groups` of `grouping` (the rows they stand for), without
  // class counts, calibration or memory. No groups: kInvalidArgument ("no training rows").
  static StatusOr<ClassAgnosticHead> FitGroups(const Grouping& grouping, std::span<const uint32_t> groups,
                                               const ClassAgnosticOptions& options);
  // The leave-one-class-out scale and bias (Fit with options.calibrate), fitted on the groups of
  // Fit's rows.
  Status Calibrate(const ExampleSet& set, std::span<const size_t> rows, const Grouping& grouping);

  ClassAgnosticOptions options_;
  std::vector<std::string> tasks_;        // one block per task, in this order
  std::vector<std::string> categories_;   // "affordance=grasp", "state=hot", ... (one-hot columns)
  std::unordered_map<std::string, int> task_index_, category_index_;  // inverse of the two above
  std::map<std::string, int> class_contexts_;  // object class -> labelled contexts in the fitted rows
  int numeric_ = 0;                       // numeric entries before the one-hots
  std::vector<double> mean_, inv_std_;    // per base feature (numeric, then one-hots)
  std::vector<double> weights_;           // [1, base] shared, then per task
  double scale_ = 1.0, bias_ = 0.0;
  int calibration_classes_ = 0;
  std::vector<Memory> memory_;
};

}  // namespace cage::embeddings
