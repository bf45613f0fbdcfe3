// Every layer of the Wide&Deep network, and the whole network, checked against Ceres's
// numeric differentiation (ceres::DynamicNumericDiffCostFunction, central differences) in
// double precision. Each check differentiates L = sum(R .* output) for a fixed random R, so the
// analytic backward pass (a vector-Jacobian product with R) must equal the numeric gradient.
#include <ceres/dynamic_numeric_diff_cost_function.h>
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <random>

#include "network_internal.h"

namespace cage::embeddings::internal {
namespace {

using Md = Mat<double>;

// Adapts a scalar function of a flat vector to a Ceres dynamic cost function.
struct ScalarFunctor {
  std::function<double(const std::vector<double>&)> f;
  size_t n = 0;
  bool operator()(double const* const* params, double* residual) const {
    std::vector<double> x(params[0], params[0] + n);
    residual[0] = f(x);
    return true;
  }
};

// Numeric gradient of f at x computed by Ceres.
std::vector<double> CeresGradient(std::function<double(const std::vector<double>&)> f, const std::vector<double>& x) {
  auto* functor = new ScalarFunctor{std::move(f), x.size()};
  ceres::NumericDiffOptions options;
  options.relative_step_size = 1e-6;
  ceres::DynamicNumericDiffCostFunction<ScalarFunctor, ceres::CENTRAL> cost(functor, ceres::TAKE_OWNERSHIP, options);
  cost.AddParameterBlock(static_cast<int>(x.size()));
  cost.SetNumResiduals(1);
  std::vector<double> jac(x.size());
  double residual;
  const double* params[] = {x.data()};
  double* jacobians[] = {jac.data()};
  EXPECT_TRUE(cost.Evaluate(params, &residual, jacobians));
  return jac;
}

void ExpectClose(const std::vector<double>& analytic, const std::vector<double>& numeric, const std::string& what) {
  ASSERT_EQ(analytic.size(), numeric.size()) << what;
  double max_err = 0, max_mag = 0;
  for (size_t i = 0; i < analytic.size(); ++i) {
    max_err = std::max(max_err, std::abs(analytic[i] - numeric[i]));
    max_mag = std::max(max_mag, std::abs(numeric[i]));
  }
  EXPECT_GT(max_mag, 0.0) << what << ": gradient is identically zero, the check would be vacuous";
  EXPECT_LT(max_err, 1e-6 * std::max(1.0, max_mag)) << what << ": max |analytic - numeric| = " << max_err;
}

Md Random(Eigen::Index r, Eigen::Index c, std::mt19937_64& rng, double scale = 1.0) {
  std::normal_distribution<double> g(0.0, scale);
  Md m(r, c);
  for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = g(rng);
  return m;
}

// Packs matrices into one vector and back.
std::vector<double> Pack(const std::vector<const Md*>& ms) {
  std::vector<double> x;
  for (const Md* m : ms) x.insert(x.end(), m->data(), m->data() + m->size());
  return x;
}
void Unpack(const std::vector<double>& x, const std::vector<Md*>& ms) {
  size_t k = 0;
  for (Md* m : ms) {
    std::copy(x.begin() + k, x.begin() + k + m->size(), m->data());
    k += m->size();
  }
}
double Dot(const Md& a, const Md& b) { return (a.array() * b.array()).sum(); }

TEST(GradientCheck, DenseLayer) {
  std::mt19937_64 rng(1);
  Md X = Random(5, 4, rng), W = Random(4, 3, rng), b = Random(1, 3, rng), R = Random(5, 3, rng);
  Md dW = Md::Zero(4, 3), db = Md::Zero(1, 3), dX;
  DenseBackward(X, W, R, &dW, &db, &dX);
  auto f = [&](const std::vector<double>& x) {
    Md X2 = X, W2 = W, b2 = b, Z;
    Unpack(x, {&X2, &W2, &b2});
    DenseForward(X2, W2, b2, &Z);
    return Dot(Z, R);
  };
  ExpectClose(Pack({&dX, &dW, &db}), CeresGradient(f, Pack({&X, &W, &b})), "dense");
}

TEST(GradientCheck, ReluAndDropout) {
  std::mt19937_64 rng(2);
  Md Z = Random(6, 5, rng), R = Random(6, 5, rng), mask;
  DropoutMask<double>(6, 5, 0.3, rng, &mask);
  ASSERT_GT((mask.array() == 0).count(), 0);
  ASSERT_GT((mask.array() > 0).count(), 0);
  Md A = Z;
  ReluForward(&A);
  A.array() *= mask.array();
  Md d = R;
  d.array() *= mask.array();
  ReluBackward(A, &d);
  auto f = [&](const std::vector<double>& x) {
    Md Z2 = Z;
    Unpack(x, {&Z2});
    ReluForward(&Z2);
    Z2.array() *= mask.array();
    return Dot(Z2, R);
  };
  ExpectClose(Pack({&d}), CeresGradient(f, Pack({&Z})), "relu+dropout");
}

TEST(GradientCheck, EmbeddingLookup) {
  std::mt19937_64 rng(3);
  Md table = Random(4, 3, rng), R = Random(5, 7, rng);
  IntMat ids(5, 2);
  ids << 0, 1, 2, 3, 2, 0, 1, 1, 3, 2;  // column 1 is looked up (stride 2)
  Md dtable = Md::Zero(4, 3);
  EmbeddingBackward(R, ids.data() + 1, 2, 5, 2, &dtable);
  auto f = [&](const std::vector<double>& x) {
    Md t = table, out = Md::Zero(5, 7);
    Unpack(x, {&t});
    EmbeddingForward(t, ids.data() + 1, 2, 5, 2, &out);
    return Dot(out, R);
  };
  ExpectClose(Pack({&dtable}), CeresGradient(f, Pack({&table})), "embedding");
}

void CheckPool(bool max) {
  std::mt19937_64 rng(4);
  const std::vector<int> offsets = {0, 3, 3, 4, 7};  // segments of 3, 0, 1 and 3 rows
  Md H = Random(7, 4, rng), R = Random(4, 4, rng), pooled, dH;
  IntMat argmax;
  PoolForward(H, offsets, max, &pooled, &argmax);
  EXPECT_TRUE(pooled.row(1).isZero());  // empty segment
  PoolBackward(R, offsets, max, argmax, 7, &dH);
  auto f = [&](const std::vector<double>& x) {
    Md H2 = H, p;
    IntMat am;
    Unpack(x, {&H2});
    PoolForward(H2, offsets, max, &p, &am);
    return Dot(p, R);
  };
  ExpectClose(Pack({&dH}), CeresGradient(f, Pack({&H})), max ? "max pool" : "mean pool");
}
TEST(GradientCheck, MeanPooling) { CheckPool(false); }
TEST(GradientCheck, MaxPooling) { CheckPool(true); }

TEST(GradientCheck, WideLayer) {
  std::mt19937_64 rng(5);
  Md W = Random(9, 3, rng), b = Random(1, 3, rng), R = Random(4, 3, rng);
  IntMat ids(4, 3);
  ids << 0, 4, 8, 1, 4, 7, 2, 5, 7, 0, 6, 8;
  Md dW = Md::Zero(9, 3), db = Md::Zero(1, 3);
  WideBackward(R, ids, &dW, &db);
  auto f = [&](const std::vector<double>& x) {
    Md W2 = W, b2 = b, out;
    Unpack(x, {&W2, &b2});
    WideForward(W2, b2, ids, &out);
    return Dot(out, R);
  };
  ExpectClose(Pack({&dW, &db}), CeresGradient(f, Pack({&W, &b})), "wide");
}

TEST(GradientCheck, SoftmaxCrossEntropy) {
  std::mt19937_64 rng(6);
  Md logits = Random(6, 3, rng, 2.0), probs, dlogits;
  const std::vector<int> labels = {0, 2, 1, 2, 2, 0};
  Softmax(logits, &probs);
  for (Eigen::Index i = 0; i < probs.rows(); ++i) EXPECT_NEAR(probs.row(i).sum(), 1.0, 1e-12);
  CrossEntropy(probs, labels, &dlogits);
  auto f = [&](const std::vector<double>& x) {
    Md l = logits, p;
    Unpack(x, {&l});
    Softmax(l, &p);
    return CrossEntropy<double>(p, labels, nullptr);
  };
  ExpectClose(Pack({&dlogits}), CeresGradient(f, Pack({&logits})), "softmax cross-entropy");
}

// A small batch exercising every block: embeddings, parts (shared tables), object and grasp
// dense inputs, wide slots.
EncodedBatch<double> ToyBatch(const NetShape& s, std::mt19937_64& rng) {
  EncodedBatch<double> b;
  const int n = 7;
  b.cat.resize(n, kFieldCount);
  std::uniform_int_distribution<int> any(0, 1 << 20);
  for (int i = 0; i < n; ++i)
    for (int f = 0; f < kFieldCount; ++f) b.cat(i, f) = any(rng) % s.vocab[f];
  b.wide.resize(n, s.wide_terms);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < s.wide_terms; ++k) b.wide(i, k) = any(rng) % s.wide_slots;
  b.object = {0, 1, 2, 0, 1, 2, 0};
  b.part_offsets = {0, 2, 5, 5};  // the third object has no parts
  b.parts.resize(5, 2);
  for (int p = 0; p < 5; ++p) {
    b.parts(p, 0) = any(rng) % s.vocab[kGraspAffordance];
    b.parts(p, 1) = any(rng) % s.vocab[kGraspMaterial];
  }
  b.object_dense = Random(3, s.object_dense, rng);
  b.grasp_dense = Random(n, s.grasp_dense, rng);
  b.labels = {0, 1, 2, 2, 0, 2, 1};
  return b;
}

void CheckNetwork(NetShape s, const std::string& what) {
  std::mt19937_64 rng(7);
  Network<double> net;
  net.Init(s, rng);
  // Non-zero wide weights and biases so every gradient path carries signal.
  for (Md& p : net.params) p = Random(p.rows(), p.cols(), rng, 0.5);
  const EncodedBatch<double> batch = ToyBatch(s, rng);
  ForwardCache<double> cache;
  net.Forward(batch, nullptr, &cache);
  Md dlogits;
  CrossEntropy(cache.probs, batch.labels, &dlogits);
  std::vector<Md> grads(net.params.size());
  for (size_t i = 0; i < grads.size(); ++i) grads[i].setZero(net.params[i].rows(), net.params[i].cols());
  net.Backward(batch, cache, dlogits, &grads);

  std::vector<const Md*> cp;
  std::vector<const Md*> cg;
  for (size_t i = 0; i < grads.size(); ++i) {
    cp.push_back(&net.params[i]);
    cg.push_back(&grads[i]);
  }
  const std::vector<double> x0 = Pack(cp);
  auto f = [&](const std::vector<double>& x) {
    Network<double> n2 = net;
    std::vector<Md*> ps;
    for (Md& p : n2.params) ps.push_back(&p);
    Unpack(x, ps);
    ForwardCache<double> c;
    n2.Forward(batch, nullptr, &c);
    return CrossEntropy<double>(c.probs, batch.labels, nullptr);
  };
  const std::vector<double> numeric = CeresGradient(f, x0), analytic = Pack(cg);
  ExpectClose(analytic, numeric, what);
  // Per parameter block too, so a failure names the layer.
  size_t k = 0;
  for (size_t i = 0; i < grads.size(); ++i) {
    const size_t len = static_cast<size_t>(grads[i].size());
    if (len == 0) continue;
    double err = 0;
    for (size_t j = k; j < k + len; ++j) err = std::max(err, std::abs(analytic[j] - numeric[j]));
    EXPECT_LT(err, 1e-6) << what << ": parameter block " << i;
    k += len;
  }
}

NetShape ToyShape() {
  NetShape s;
  s.vocab[kTask] = 4;
  s.vocab[kState] = 3;
  s.vocab[kClass] = 3;
  s.vocab[kGraspAffordance] = 5;
  s.vocab[kGraspMaterial] = 4;
  s.wide_slots = 12;
  s.wide_terms = 4;
  s.embedding_dim = 3;
  s.part_dim = 4;
  s.grasp_dense = 3;
  s.object_dense = 2;
  s.hidden = {6, 5};
  return s;
}

TEST(GradientCheck, WholeNetworkMeanPooling) { CheckNetwork(ToyShape(), "network, mean pooling"); }
TEST(GradientCheck, WholeNetworkMaxPooling) {
  NetShape s = ToyShape();
  s.max_pool = true;
  CheckNetwork(s, "network, max pooling");
}
TEST(GradientCheck, WholeNetworkAblations) {
  NetShape s = ToyShape();
  s.use_field[kState] = false;
  s.use_field[kTask] = false;
  CheckNetwork(s, "network without task and state");
  s = ToyShape();
  s.use_parts = false;
  s.grasp_dense = 0;
  s.object_dense = 0;
  CheckNetwork(s, "network without parts and dense");
  s = ToyShape();
  s.use_deep = false;
  CheckNetwork(s, "wide only");
  s = ToyShape();
  s.use_wide = false;
  s.hidden = {};
  CheckNetwork(s, "deep only, no hidden layer");
}


// The inference path (projected embedding tables, no cache) gives Forward's numbers, for every
// shape the ablations produce, and falls back to Forward when its tables are stale.
TEST(Inference, InferMatchesForwardForEveryShape) {
  std::vector<NetShape> shapes(6, ToyShape());
  shapes[1].max_pool = true;
  shapes[2].use_field[kState] = shapes[2].use_field[kTask] = false;
  shapes[3].use_parts = false;
  shapes[3].grasp_dense = shapes[3].object_dense = 0;
  shapes[4].use_deep = false;
  shapes[5].use_wide = false;
  shapes[5].hidden = {};
  for (size_t k = 0; k < shapes.size(); ++k) {
    std::mt19937_64 rng(11 + k);
    Network<double> net;
    net.Init(shapes[k], rng);
    for (Md& p : net.params) p = Random(p.rows(), p.cols(), rng, 0.5);
    const EncodedBatch<double> batch = ToyBatch(shapes[k], rng);
    ForwardCache<double> cache;
    net.Forward(batch, nullptr, &cache);
    net.PrepareInference();
    Md probs, wide, deep;
    net.Infer(batch, &probs, &wide, &deep);
    EXPECT_LT((probs - cache.probs).cwiseAbs().maxCoeff(), 1e-12) << "shape " << k;
    EXPECT_LT((wide - cache.wide_logits).cwiseAbs().maxCoeff(), 1e-12) << "shape " << k;
    EXPECT_LT((deep - cache.deep_logits).cwiseAbs().maxCoeff(), 1e-12) << "shape " << k;
    // Changed weights without PrepareInference: Init marks the tables stale, Infer falls back.
    net.Init(shapes[k], rng);
    for (Md& p : net.params) p = Random(p.rows(), p.cols(), rng, 0.5);
    net.Forward(batch, nullptr, &cache);
    net.Infer(batch, &probs);
    EXPECT_LT((probs - cache.probs).cwiseAbs().maxCoeff(), 1e-12) << "stale tables, shape " << k;
  }
}


// Objects with the same parts and dense row share one signature; any difference (a part, the
// parts' order, one dense value) separates them; numbers follow the first appearance.
TEST(ObjectSignatures, EqualObjectsShareOneAndAnyDifferenceSeparates) {
  EncodedBatch<double> b;
  b.part_offsets = {0, 2, 4, 6, 8, 8, 10};
  b.parts.resize(10, 2);
  const int rows[10][2] = {{1, 2}, {3, 0}, {1, 2}, {3, 0}, {1, 2}, {3, 0}, {3, 0}, {1, 2}, {1, 2}, {3, 1}};
  for (int p = 0; p < 10; ++p) b.parts(p, 0) = rows[p][0], b.parts(p, 1) = rows[p][1];
  b.object_dense.resize(6, 2);
  b.object_dense << 0.5, -1.0,   // 0
      0.5, -1.0,                 // 1: object 0 again
      0.5, std::nextafter(-1.0, 0.0),  // 2: one dense value one ulp away
      0.5, -1.0,                 // 3: object 0's parts in the other order
      0.5, -1.0,                 // 4: no parts
      0.5, -1.0;                 // 5: another material on the second part
  EXPECT_EQ(ObjectSignatures(b), (std::vector<int>{0, 0, 1, 2, 3, 4}));
}

// Two rows on two equal objects, or on one object slot they share: the same loss and the same
// gradient of every parameter (training encodes each signature once per batch on this).
TEST(ObjectSignatures, SharingAnObjectSlotGivesTheSameLossAndGradients) {
  for (const bool max_pool : {false, true}) {
    NetShape s = ToyShape();
    s.max_pool = max_pool;
    std::mt19937_64 rng(11);
    Network<double> net;
    net.Init(s, rng);
    for (Md& p : net.params) p = Random(p.rows(), p.cols(), rng, 0.5);
    EncodedBatch<double> apart = ToyBatch(s, rng);  // objects 0 (2 parts), 1 (3 parts), 2 (none)
    // Object 1 made a copy of object 0.
    apart.part_offsets = {0, 2, 4, 4};
    Eigen::Matrix<int, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> parts(4, 2);
    parts << apart.parts(0, 0), apart.parts(0, 1), apart.parts(1, 0), apart.parts(1, 1), apart.parts(0, 0),
        apart.parts(0, 1), apart.parts(1, 0), apart.parts(1, 1);
    apart.parts = parts;
    apart.object_dense.row(1) = apart.object_dense.row(0);
    ASSERT_EQ(ObjectSignatures(apart), (std::vector<int>{0, 0, 1}));
    EncodedBatch<double> shared = apart;  // objects 0 and 1 in one slot
    shared.part_offsets = {0, 2, 2};
    shared.parts = apart.parts.topRows(2);
    Md dense(2, apart.object_dense.cols());
    dense.row(0) = apart.object_dense.row(0);
    dense.row(1) = apart.object_dense.row(2);
    shared.object_dense = dense;
    for (int& o : shared.object) o = o == 2 ? 1 : 0;

    double loss[2];
    std::vector<Md> grads[2];
    for (int k = 0; k < 2; ++k) {
      const EncodedBatch<double>& batch = k == 0 ? apart : shared;
      ForwardCache<double> cache;
      net.Forward(batch, nullptr, &cache);
      Md dlogits;
      loss[k] = CrossEntropy(cache.probs, batch.labels, &dlogits);
      grads[k].resize(net.params.size());
      for (size_t i = 0; i < net.params.size(); ++i) grads[k][i].setZero(net.params[i].rows(), net.params[i].cols());
      net.Backward(batch, cache, dlogits, &grads[k]);
    }
    EXPECT_NEAR(loss[0], loss[1], 1e-12) << "max pooling " << max_pool;
    double largest = 0;
    for (size_t i = 0; i < net.params.size(); ++i) {
      if (grads[0][i].size() == 0) continue;
      EXPECT_LT((grads[0][i] - grads[1][i]).cwiseAbs().maxCoeff(), 1e-12) << "parameter block " << i << ", max pooling " << max_pool;
      largest = std::max(largest, grads[0][i].cwiseAbs().maxCoeff());
    }
    EXPECT_GT(largest, 0.0);
  }
}

}  // namespace
}  // namespace cage::embeddings::internal
