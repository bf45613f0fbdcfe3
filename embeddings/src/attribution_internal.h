// What the stages of an exact attribution share (internal to embeddings/src):
//   attribution.cc       a row's inputs as named groups (BuildPath), the network's weights in
//                        double once per model (AttributionNet), Attribute / AttributeVersus
//   attribution_path.cc  the path integral: integrated gradients along a RowPath, piece by piece
//                        where the network is linear, and the logits at a point of the path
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
  std::vector<MatD> wt;    // their transposes (a unit's column as a row)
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

// Integrated gradients of F along keep = (α, ..., α), α from 0 to 1, exactly: each group's value
// into `out` (they sum to F(1) - F(0) up to rounding). Returns the number of linear pieces.
// Mean pooling: one pass over the kinks, each unit that switches updating the slopes below it and
// the logits' Jacobian above it by a rank-one change; max pooling (whose arg-max switches too):
// IntegrateByPieces.
int Integrate(const NetD& net, const RowPath& r, std::vector<double>* out);

// The same integral with a full forward and backward pass on each piece: any network (max
// pooling included); the reference the rank-one updates are tested against.
int IntegrateByPieces(const NetD& net, const RowPath& r, std::vector<double>* out);

}  // namespace cage::embeddings::attribution_internal
