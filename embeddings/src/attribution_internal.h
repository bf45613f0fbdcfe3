// What the stages of an exact attribution share (internal to embeddings/src):
//   attribution.cc       a row's inputs as named groups (BuildPath), the network's weights in
//                        double once per model (AttributionNet), Attribute / AttributeVersus
//   attribution_path.cc  the shares of a RowPath's groups: DeepLIFT's rescale rule (one backward
//                        pass), or integrated gradients piece by piece (max pooling); the logits
//                        at a point of the path
#pragma once

#include <Eigen/Core>
#include <span>
#include <vector>

namespace cage::embeddings::attribution_internal {

using MatD = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowD = Eigen::RowVectorXd;

// The network as a path integral reads it: the part encoder, the pooled parts' rows of the first
// layer and the hidden layers, in double.
struct NetD {
  bool wide = false, deep = false, parts = false, max_pool = false;
  int d = 0, pd = 0, h1 = 0;
  MatD part_w, first_top;  // 2d x pd; pd x h1 (the pooled parts' rows of the first layer)
  RowD part_b;
  std::vector<MatD> w;     // hidden layers: W_l (in x out)
  std::vector<MatD> wt;    // their transposes (for the backward pass)
  std::vector<RowD> b;
};

// One row as lines from the baseline: input(m) = baseline + m_G (input - baseline) per group G.
struct RowPath {
  RowD A;            // first-layer pre-activation at the baseline, without the parts
  MatD U;            // G x h1: each group's first-layer direction (not the parts')
  MatD DW;           // G x 3: each group's wide-logit direction
  Eigen::RowVector3d w0 = Eigen::RowVector3d::Zero();  // wide logits at the baseline
  MatD P0;           // P x pd: part pre-activations at the baseline
  MatD PD;           // 2P x pd: part j's affordance direction (row 2j), material direction (2j + 1)
  std::vector<int> part_group;  // 2P: the group of each PD row (-1: none)
};

// F = l2 - log(exp l0 + exp l1): the log-odds of p(suitable) from the three logits.
double LogOdds(const Eigen::RowVector3d& l);

// The logits at `keep` (one weight per group: 0 the baseline, 1 the input).
Eigen::RowVector3d Evaluate(const NetD& net, const RowPath& r, std::span<const double> keep);

// DeepLIFT's rescale rule between the path's two ends, keep = 0 (`from`) and keep = 1 (`to`):
// each ReLU's multiplier is its output's change over its input's, the layers are linear, and F's
// multipliers of the logits are F integrated along the straight line between the two ends'
// logits (closed form). Each group's value into `out`: its input's change times its multiplier;
// they sum to F(to) - F(from) up to rounding (summation to delta), into *f_to and *f_from. One
// forward pass at each end and one backward pass. Networks without parts or with mean pooling.
// `start` (optional): the forward pass at `from` kept from an earlier call, used when `r` starts
// where that one did (the same A, P0 and w0 bit for bit: the baseline for every row of an object,
// the same grasp for every contrast against it), else made here and kept in it.
struct RescaleStart {
  bool valid = false;
  RowD A;
  MatD P0;
  Eigen::RowVector3d w0 = Eigen::RowVector3d::Zero();
  std::vector<RowD> from;  // per layer, as Rescale's
  MatD part_from;
};
void Rescale(const NetD& net, const RowPath& r, std::vector<double>* out, double* f_from, double* f_to,
             RescaleStart* start = nullptr);

// Integrated gradients of F along keep = (α, ..., α), α from 0 to 1, exactly: the path split
// where a ReLU or a max pooling's arg-max switches, a forward and backward pass per linear piece.
// Each group's value into `out` (they sum to F(1) - F(0) up to rounding). Returns the number of
// pieces. Any network; what max-pooling models are explained by.
int Integrate(const NetD& net, const RowPath& r, std::vector<double>* out);

}  // namespace cage::embeddings::attribution_internal
