// Internal: the Wide&Deep network's layers and its batched forward/backward pass, templated on
// the scalar so training runs in float and the gradient checks (tests/embeddings) in double.
//
// Layout: a batch of n examples is a row per example. Every layer works on whole matrices
// (matrix-matrix products), never per sample. A dense layer is Z = X W + 1 b with W (in x out).
//
// The first deep layer is split into three blocks that are computed where they vary:
//   per example:  [task emb; state emb; class emb; grasp affordance emb; grasp material emb]
//   per object:   [pooled part embedding; standardised object descriptor]   (unique objects)
//   per example:  standardised grasp descriptor
// so an object's parts are encoded and pooled once per batch, not once per example.
#pragma once

#include <Eigen/Core>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>
#include <string>
#include <unordered_map>
#include <vector>

namespace cage::embeddings::internal {

template <typename T>
using Mat = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <typename T>
using RowVec = Eigen::Matrix<T, 1, Eigen::Dynamic>;
using IntMat = Eigen::Matrix<int, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Categorical fields of an example (column order of EncodedBatch::cat).
enum Field : int { kTask = 0, kState = 1, kClass = 2, kGraspAffordance = 3, kGraspMaterial = 4, kFieldCount = 5 };

// ---- Layers -----------------------------------------------------------------------------

// Z = X W + b.
template <typename T>
void DenseForward(const Mat<T>& X, const Mat<T>& W, const Mat<T>& b, Mat<T>* Z) {
  Z->resize(X.rows(), W.cols());
  Z->noalias() = X * W;
  Z->rowwise() += b.row(0);
}

// Gradients of a dense layer given dZ; dX may be null (inputs that need no gradient).
// dW and db are accumulated (+=).
template <typename T>
void DenseBackward(const Mat<T>& X, const Mat<T>& W, const Mat<T>& dZ, Mat<T>* dW, Mat<T>* db, Mat<T>* dX) {
  dW->noalias() += X.transpose() * dZ;
  if (db) db->row(0) += dZ.colwise().sum();
  if (dX) {
    dX->resize(dZ.rows(), W.rows());
    dX->noalias() = dZ * W.transpose();
  }
}

template <typename T>
void ReluForward(Mat<T>* Z) {
  *Z = Z->cwiseMax(T(0));
}
// dA -> dZ in place, using the activation A = relu(Z).
template <typename T>
void ReluBackward(const Mat<T>& A, Mat<T>* d) {
  d->array() *= (A.array() > T(0)).template cast<T>();
}

// Inverted dropout: mask entries are 0 or 1/(1-rate).
template <typename T>
void DropoutMask(Eigen::Index rows, Eigen::Index cols, double rate, std::mt19937_64& rng, Mat<T>* mask) {
  mask->resize(rows, cols);
  const T keep = T(1.0 / (1.0 - rate));
  const uint32_t threshold = static_cast<uint32_t>(rate * 65536.0);
  T* m = mask->data();
  const Eigen::Index n = rows * cols;
  for (Eigen::Index i = 0; i < n; i += 4) {
    uint64_t bits = rng();
    for (Eigen::Index j = i; j < std::min(n, i + 4); ++j, bits >>= 16)
      m[j] = (bits & 0xffff) < threshold ? T(0) : keep;
  }
}

// Rows of `table` gathered by `ids` into columns [col, col + d) of `out`.
template <typename T>
void EmbeddingForward(const Mat<T>& table, const int* ids, Eigen::Index stride, Eigen::Index n, Eigen::Index col,
                      Mat<T>* out) {
  const Eigen::Index d = table.cols();
  for (Eigen::Index i = 0; i < n; ++i) out->row(i).segment(col, d) = table.row(ids[i * stride]);
}
template <typename T>
void EmbeddingBackward(const Mat<T>& dout, const int* ids, Eigen::Index stride, Eigen::Index n, Eigen::Index col,
                       Mat<T>* dtable) {
  const Eigen::Index d = dtable->cols();
  for (Eigen::Index i = 0; i < n; ++i) dtable->row(ids[i * stride]) += dout.row(i).segment(col, d);
}

// Segment pooling: rows offsets[u] .. offsets[u+1] of H pooled into row u. An empty segment
// pools to zeros. Max records the arg-max row per (segment, column).
template <typename T>
void PoolForward(const Mat<T>& H, const std::vector<int>& offsets, bool max, Mat<T>* pooled, IntMat* argmax) {
  const Eigen::Index U = static_cast<Eigen::Index>(offsets.size()) - 1, k = H.cols();
  pooled->setZero(U, k);
  if (max) argmax->setConstant(U, k, -1);
  for (Eigen::Index u = 0; u < U; ++u) {
    const int a = offsets[u], b = offsets[u + 1];
    if (a == b) continue;
    if (!max) {
      pooled->row(u) = H.middleRows(a, b - a).colwise().sum() / T(b - a);
      continue;
    }
    for (Eigen::Index c = 0; c < k; ++c) {
      int best = a;
      for (int r = a + 1; r < b; ++r)
        if (H(r, c) > H(best, c)) best = r;
      (*pooled)(u, c) = H(best, c);
      (*argmax)(u, c) = best;
    }
  }
}
template <typename T>
void PoolBackward(const Mat<T>& dpooled, const std::vector<int>& offsets, bool max, const IntMat& argmax,
                  Eigen::Index rows, Mat<T>* dH) {
  const Eigen::Index U = static_cast<Eigen::Index>(offsets.size()) - 1, k = dpooled.cols();
  dH->setZero(rows, k);
  for (Eigen::Index u = 0; u < U; ++u) {
    const int a = offsets[u], b = offsets[u + 1];
    if (a == b) continue;
    if (!max) {
      const RowVec<T> g = dpooled.row(u) / T(b - a);
      for (int r = a; r < b; ++r) dH->row(r) = g;
      continue;
    }
    for (Eigen::Index c = 0; c < k; ++c) (*dH)(argmax(u, c), c) += dpooled(u, c);
  }
}

// Sparse linear (wide) layer: logits(i) = b + sum_k W.row(ids(i, k)).
template <typename T>
void WideForward(const Mat<T>& W, const Mat<T>& b, const IntMat& ids, Mat<T>* logits) {
  const Eigen::Index n = ids.rows(), K = ids.cols(), C = W.cols();
  logits->resize(n, C);
  if (C == 3) {  // the model's three labels: the sums in registers, added in the same order
    const T* w = W.data();
    const int* id = ids.data();
    for (Eigen::Index i = 0; i < n; ++i, id += K) {
      T l0 = b(0, 0), l1 = b(0, 1), l2 = b(0, 2);
      for (Eigen::Index k = 0; k < K; ++k) {
        const T* r = w + static_cast<Eigen::Index>(id[k]) * 3;
        l0 += r[0];
        l1 += r[1];
        l2 += r[2];
      }
      T* out = logits->data() + i * 3;
      out[0] = l0;
      out[1] = l1;
      out[2] = l2;
    }
    return;
  }
  for (Eigen::Index i = 0; i < n; ++i) {
    T* out = logits->data() + i * C;  // row-major rows
    for (Eigen::Index c = 0; c < C; ++c) out[c] = b(0, c);
    for (Eigen::Index k = 0; k < K; ++k) {
      const T* w = W.data() + ids(i, k) * C;
      for (Eigen::Index c = 0; c < C; ++c) out[c] += w[c];
    }
  }
}
template <typename T>
void WideBackward(const Mat<T>& dlogits, const IntMat& ids, Mat<T>* dW, Mat<T>* db) {
  db->row(0) += dlogits.colwise().sum();
  const Eigen::Index n = ids.rows(), K = ids.cols(), C = dW->cols();
  for (Eigen::Index i = 0; i < n; ++i) {
    const T* d = dlogits.data() + i * C;
    for (Eigen::Index k = 0; k < K; ++k) {
      T* w = dW->data() + ids(i, k) * C;
      for (Eigen::Index c = 0; c < C; ++c) w[c] += d[c];
    }
  }
}

// Row-wise softmax (numerically stable), on the raw rows: a batch has three columns, too few
// for Eigen's row expressions to pay for themselves.
template <typename T>
void Softmax(const Mat<T>& logits, Mat<T>* probs) {
  const Eigen::Index n = logits.rows(), C = logits.cols();
  probs->resize(n, C);
  for (Eigen::Index i = 0; i < n; ++i) {
    const T* l = logits.data() + i * C;  // row-major rows
    T* p = probs->data() + i * C;
    T m = l[0];
    for (Eigen::Index c = 1; c < C; ++c) m = l[c] > m ? l[c] : m;
    T sum(0);
    for (Eigen::Index c = 0; c < C; ++c) {
      using std::exp;
      p[c] = exp(l[c] - m);
      sum += p[c];
    }
    for (Eigen::Index c = 0; c < C; ++c) p[c] /= sum;
  }
}

// Mean cross-entropy over rows; dlogits = (P - Y) / n.
template <typename T>
T CrossEntropy(const Mat<T>& probs, const std::vector<int>& labels, Mat<T>* dlogits) {
  const Eigen::Index n = probs.rows();
  T loss(0);
  if (dlogits) *dlogits = probs / T(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    using std::log;
    loss -= log(std::max(probs(i, labels[i]), T(1e-30)));
    if (dlogits) (*dlogits)(i, labels[i]) -= T(1) / T(n);
  }
  return loss / T(n);
}

// ---- The network ------------------------------------------------------------------------

// Shapes and switches fixed at construction.
struct NetShape {
  int vocab[kFieldCount] = {0, 0, 0, 0, 0};  // table rows per field (affordance and material
                                            // tables are shared by grasp and parts)
  int wide_slots = 0;        // rows of the wide weight matrix
  int wide_terms = 0;        // active wide slots per example
  int embedding_dim = 8;
  int part_dim = 16;
  int grasp_dense = 0;       // standardised grasp descriptor size (0 = unused)
  int object_dense = 0;      // standardised object descriptor size (0 = unused)
  std::vector<int> hidden;   // MLP hidden widths
  bool use_wide = true, use_deep = true;
  bool use_field[kFieldCount] = {true, true, true, true, true};
  bool use_parts = true;
  bool max_pool = false;
  double dropout = 0.0;

  int EmbeddingInputs() const {
    int n = 0;
    for (int f = 0; f < kFieldCount; ++f) n += use_field[f] ? embedding_dim : 0;
    return n;
  }
  int ObjectInputs() const { return (use_parts ? part_dim : 0) + object_dense; }
  int FirstWidth() const { return hidden.empty() ? 3 : hidden[0]; }
};

// Parameter indices (every parameter is a matrix; biases are 1-row matrices).
enum ParamIndex : int {
  kWideW = 0, kWideB, kTableTask, kTableState, kTableClass, kTableAffordance, kTableMaterial,
  kPartW, kPartB, kFirstEmb, kFirstObj, kFirstGrasp, kFirstB, kLayersBegin  // then (W, b) pairs
};
inline int TableOf(int field) {
  switch (field) {
    case kTask: return kTableTask;
    case kState: return kTableState;
    case kClass: return kTableClass;
    case kGraspAffordance: return kTableAffordance;
    default: return kTableMaterial;
  }
}
inline bool IsBias(int index) {
  return index == kWideB || index == kPartB || index == kFirstB || (index >= kLayersBegin && (index - kLayersBegin) % 2 == 1);
}
inline bool IsTable(int index) { return index >= kTableTask && index <= kTableMaterial; }

// One encoded batch.
template <typename T>
struct EncodedBatch {
  IntMat cat;                 // n x kFieldCount vocabulary ids (0 = OOV)
  IntMat sem;                 // n x semantic fields: vocabulary ids of the model's wide-only /
                              // one-hot fields (feature_encoder.cc), not read by the network
  IntMat wide;                // n x wide_terms wide slot ids
  std::vector<int> object;    // n: row of the unique-object arrays
  std::vector<int> part_offsets{0};  // U + 1
  IntMat parts;               // P x 2: (affordance id, material id)
  Mat<T> object_dense;        // U x object_dense
  Mat<T> grasp_dense;         // n x grasp_dense
  std::vector<int> labels;    // n label columns (0 not suitable, 1 neutral, 2 suitable)
  Eigen::Index size() const { return cat.rows(); }
  Eigen::Index objects() const { return static_cast<Eigen::Index>(part_offsets.size()) - 1; }
};

// Per object of `b` (its unique-object arrays), its signature: objects numbered by their first
// appearance, and an object whose parts ((affordance, material) ids, in order) and dense row
// equal an earlier object's byte for byte takes that object's number. The object path reads
// nothing else, so objects of one signature have one object embedding: training encodes each
// signature once per batch (training.cc).
template <typename T>
std::vector<int> ObjectSignatures(const EncodedBatch<T>& all) {
  const size_t d = static_cast<size_t>(all.object_dense.cols());
  std::unordered_map<std::string, int> numbers;  // the object path's input bytes -> signature
  std::vector<int> signature(static_cast<size_t>(all.objects()));
  std::string key;
  for (size_t u = 0; u < signature.size(); ++u) {
    // The dense row (a fixed width), then the parts: one key per distinct input.
    key.assign(reinterpret_cast<const char*>(all.object_dense.data() + u * d), d * sizeof(T));
    const size_t first = static_cast<size_t>(all.part_offsets[u]), end = static_cast<size_t>(all.part_offsets[u + 1]);
    key.append(reinterpret_cast<const char*>(all.parts.data() + 2 * first), 2 * (end - first) * sizeof(int));
    signature[u] = numbers.emplace(key, static_cast<int>(numbers.size())).first->second;
  }
  return signature;
}

// Rows `a` and `b` of a row-major matrix of 4-byte scalars byte for byte, as words: a loop the
// compiler inlines (memcmp of the few dozen bytes of a row cost more than the comparison), two
// scalars at a time (8-byte words), then the odd one.
template <typename M>
bool SameRow(const M& m, Eigen::Index a, Eigen::Index b) {
  using Scalar = typename M::Scalar;
  static_assert(sizeof(Scalar) == sizeof(uint32_t));
  const size_t n = static_cast<size_t>(m.cols());
  const char* x = reinterpret_cast<const char*>(m.data() + static_cast<size_t>(a) * n);
  const char* y = reinterpret_cast<const char*>(m.data() + static_cast<size_t>(b) * n);
  const size_t bytes = n * sizeof(Scalar);
  size_t k = 0;
  for (; k + sizeof(uint64_t) <= bytes; k += sizeof(uint64_t)) {
    uint64_t u, v;
    std::memcpy(&u, x + k, sizeof u);
    std::memcpy(&v, y + k, sizeof v);
    if (u != v) return false;
  }
  if (k < bytes) {
    uint32_t u, v;
    std::memcpy(&u, x + k, sizeof u);
    std::memcpy(&v, y + k, sizeof v);
    if (u != v) return false;
  }
  return true;
}

template <typename T>
struct ForwardCache {
  Mat<T> wide_logits, deep_logits, logits, probs;
  Mat<T> emb_in;                   // n x EmbeddingInputs
  Mat<T> part_in, part_act;        // P x 2d, P x part_dim
  Mat<T> pooled;                   // U x part_dim
  IntMat argmax;
  Mat<T> object_in;                // U x ObjectInputs
  Mat<T> object_z;                 // U x FirstWidth
  std::vector<Mat<T>> acts;        // acts[0] = first layer output (after relu/dropout), ...
  std::vector<Mat<T>> masks;       // dropout masks per hidden layer (training only)
};

template <typename T>
class Network {
 public:
  NetShape shape;
  std::vector<Mat<T>> params;

  // Allocates parameters; initialisation: embeddings N(0, 0.1), weights Glorot-uniform,
  // biases and wide weights zero.
  void Init(const NetShape& s, std::mt19937_64& rng) {
    shape = s;
    prepared_ = false;
    params.assign(kLayersBegin + 2 * shape.hidden.size(), Mat<T>());
    const int d = shape.embedding_dim;
    auto glorot = [&](int in, int out) {
      Mat<T> w(in, out);
      const double a = std::sqrt(6.0 / std::max(1, in + out));
      std::uniform_real_distribution<double> u(-a, a);
      for (Eigen::Index i = 0; i < w.size(); ++i) w.data()[i] = T(u(rng));
      return w;
    };
    auto normal = [&](int rows, int cols) {
      Mat<T> w(rows, cols);
      std::normal_distribution<double> g(0.0, 0.1);
      for (Eigen::Index i = 0; i < w.size(); ++i) w.data()[i] = T(g(rng));
      return w;
    };
    params[kWideW] = Mat<T>::Zero(shape.use_wide ? shape.wide_slots : 0, 3);
    params[kWideB] = Mat<T>::Zero(1, 3);
    const bool deep = shape.use_deep;
    for (int f = 0; f < kFieldCount; ++f) {
      // The affordance / material tables also serve the parts.
      const bool needed = deep && (shape.use_field[f] || (shape.use_parts && (f == kGraspAffordance || f == kGraspMaterial)));
      params[TableOf(f)] = needed ? normal(shape.vocab[f], d) : Mat<T>(0, d);
    }
    const int h1 = shape.FirstWidth();
    params[kPartW] = deep && shape.use_parts ? glorot(2 * d, shape.part_dim) : Mat<T>(0, shape.part_dim);
    params[kPartB] = Mat<T>::Zero(1, deep && shape.use_parts ? shape.part_dim : 0);
    const int fan_in = shape.EmbeddingInputs() + shape.ObjectInputs() + shape.grasp_dense;
    // One Glorot draw for the whole first layer, split into its blocks.
    Mat<T> first = deep ? glorot(fan_in, h1) : Mat<T>(0, h1);
    const int e = deep ? shape.EmbeddingInputs() : 0, o = deep ? shape.ObjectInputs() : 0, g = deep ? shape.grasp_dense : 0;
    params[kFirstEmb] = first.topRows(e);
    params[kFirstObj] = first.middleRows(e, o);
    params[kFirstGrasp] = first.middleRows(e + o, g);
    params[kFirstB] = Mat<T>::Zero(1, deep ? h1 : 0);
    for (size_t l = 0; l < shape.hidden.size(); ++l) {
      const int in = shape.hidden[l];
      const int out = l + 1 < shape.hidden.size() ? shape.hidden[l + 1] : 3;
      params[kLayersBegin + 2 * l] = deep ? glorot(in, out) : Mat<T>(0, out);
      params[kLayersBegin + 2 * l + 1] = Mat<T>::Zero(1, deep ? out : 0);
    }
  }

  size_t ParameterCount() const {
    size_t n = 0;
    for (const Mat<T>& p : params) n += static_cast<size_t>(p.size());
    return n;
  }

  // Forward pass; `rng` non-null = training (dropout on).
  void Forward(const EncodedBatch<T>& batch, std::mt19937_64* rng, ForwardCache<T>* c) const {
    const Eigen::Index n = batch.size();
    if (shape.use_wide) {
      WideForward(params[kWideW], params[kWideB], batch.wide, &c->wide_logits);
    } else {
      c->wide_logits.setZero(n, 3);
    }
    if (shape.use_deep) {
      DeepForward(batch, rng, c);
      c->logits = c->wide_logits + c->deep_logits;
    } else {
      c->deep_logits.setZero(n, 3);
      c->logits = c->wide_logits;
    }
    Softmax(c->logits, &c->probs);
  }

  // Backward pass from dlogits; gradients accumulated into `grads` (same shapes as params).
  void Backward(const EncodedBatch<T>& batch, const ForwardCache<T>& c, const Mat<T>& dlogits,
                std::vector<Mat<T>>* grads) const {
    std::vector<Mat<T>>& g = *grads;
    if (shape.use_wide) WideBackward(dlogits, batch.wide, &g[kWideW], &g[kWideB]);
    if (!shape.use_deep) return;
    const size_t L = shape.hidden.size();
    // Back through the MLP: d is the gradient w.r.t. the output of layer l.
    Mat<T> d = dlogits, dprev;
    for (size_t l = L; l-- > 0;) {
      DenseBackward(c.acts[l], params[kLayersBegin + 2 * l], d, &g[kLayersBegin + 2 * l],
                    &g[kLayersBegin + 2 * l + 1], &dprev);
      // acts[l] = dropout(relu(z)): gradient through the mask then the relu.
      if (!c.masks.empty()) dprev.array() *= c.masks[l].array();
      ReluBackward(c.acts[l], &dprev);
      d.swap(dprev);
    }
    // d: gradient w.r.t. the first layer's pre-activation (n x h1).
    g[kFirstB].row(0) += d.colwise().sum();
    const Eigen::Index n = batch.size();
    if (shape.EmbeddingInputs() > 0) {
      Mat<T> demb;
      DenseBackward(c.emb_in, params[kFirstEmb], d, &g[kFirstEmb], static_cast<Mat<T>*>(nullptr), &demb);
      Eigen::Index col = 0;
      for (int f = 0; f < kFieldCount; ++f) {
        if (!shape.use_field[f]) continue;
        EmbeddingBackward(demb, batch.cat.data() + f, kFieldCount, n, col, &g[TableOf(f)]);
        col += shape.embedding_dim;
      }
    }
    if (shape.grasp_dense > 0)
      DenseBackward(batch.grasp_dense, params[kFirstGrasp], d, &g[kFirstGrasp], static_cast<Mat<T>*>(nullptr),
                    static_cast<Mat<T>*>(nullptr));
    if (shape.ObjectInputs() > 0) {
      const Eigen::Index U = batch.objects();
      Mat<T> dobj_z = Mat<T>::Zero(U, d.cols());
      for (Eigen::Index i = 0; i < n; ++i) dobj_z.row(batch.object[i]) += d.row(i);
      Mat<T> dobj_in;
      DenseBackward(c.object_in, params[kFirstObj], dobj_z, &g[kFirstObj], static_cast<Mat<T>*>(nullptr),
                    shape.use_parts ? &dobj_in : nullptr);
      if (shape.use_parts && batch.parts.rows() > 0) {
        Mat<T> dpooled = dobj_in.leftCols(shape.part_dim), dact;
        PoolBackward(dpooled, batch.part_offsets, shape.max_pool, c.argmax, batch.parts.rows(), &dact);
        ReluBackward(c.part_act, &dact);
        Mat<T> dpart_in;
        DenseBackward(c.part_in, params[kPartW], dact, &g[kPartW], &g[kPartB], &dpart_in);
        const Eigen::Index P = batch.parts.rows(), dd = shape.embedding_dim;
        for (Eigen::Index r = 0; r < P; ++r) {
          g[kTableAffordance].row(batch.parts(r, 0)) += dpart_in.row(r).head(dd);
          g[kTableMaterial].row(batch.parts(r, 1)) += dpart_in.row(r).tail(dd);
        }
      }
    }
  }

  // ---- Inference -------------------------------------------------------------------------
  // The first layer is linear in every embedding, so emb_f[id] W1_f = (E_f W1_f)[id]: after
  // PrepareInference, Infer replaces the embedding product by one row lookup per field. Call
  // it again whenever params change (after training, after loading); Init marks the tables
  // stale, and Infer then falls back to Forward. Same numbers as Forward up to float rounding
  // (tested).
  void PrepareInference() {
    projected_.assign(kFieldCount, Mat<T>());
    if (shape.use_deep && shape.EmbeddingInputs() > 0) {
      Eigen::Index col = 0;
      for (int f = 0; f < kFieldCount; ++f) {
        if (!shape.use_field[f]) continue;
        projected_[f] = params[TableOf(f)] * params[kFirstEmb].middleRows(col, shape.embedding_dim);
        col += shape.embedding_dim;
      }
    }
    prepared_ = true;
  }

  // Working memory of Infer; a caller that scores often keeps one (per thread) so repeated
  // calls of the same size allocate nothing.
  struct Scratch {
    Mat<T> logits, z, next;
    ForwardCache<T> object;  // object block only
  };

  // Probabilities (n x 3) of a batch, dropout off; wide / deep logits on request.
  // `known_wide`: the batch's wide logits, computed before (the rows' wide ids are those of a
  // batch already scored), used instead of the wide layer.
  void Infer(const EncodedBatch<T>& batch, Mat<T>* probs, Mat<T>* wide_logits = nullptr,
             Mat<T>* deep_logits = nullptr, Scratch* scratch = nullptr, const Mat<T>* known_wide = nullptr) const {
    if (!prepared_) {
      ForwardCache<T> c;
      Forward(batch, nullptr, &c);
      *probs = std::move(c.probs);
      if (wide_logits) *wide_logits = std::move(c.wide_logits);
      if (deep_logits) *deep_logits = std::move(c.deep_logits);
      return;
    }
    const Eigen::Index n = batch.size();
    Scratch local;
    Scratch& w = scratch ? *scratch : local;
    Mat<T>& logits = w.logits;
    if (shape.use_wide && known_wide) {
      logits = *known_wide;
    } else if (shape.use_wide) {
      WideForward(params[kWideW], params[kWideB], batch.wide, &logits);
    } else {
      logits.setZero(n, 3);
    }
    if (wide_logits) *wide_logits = logits;
    if (!shape.use_deep) {
      if (deep_logits) deep_logits->setZero(n, 3);
      Softmax(logits, probs);
      return;
    }
    const int h1 = shape.FirstWidth();
    ForwardCache<T>& c = w.object;
    if (shape.ObjectInputs() > 0) ObjectForward(batch, &c);
    Mat<T>& z = w.z;
    z.resize(n, h1);
    const T* bias = params[kFirstB].data();
    const bool objects = shape.ObjectInputs() > 0;
    int fields[kFieldCount], used = 0;
    for (int f = 0; f < kFieldCount; ++f)
      if (projected_[f].size() > 0) fields[used++] = f;
    for (Eigen::Index i = 0; i < n; ++i) {
      // z_i = ((bias + object) + field 0's row) + field 1's row + ..., element by element, in
      // that order; a block of kBlock elements is summed in registers and stored once.
      T* out = z.data() + i * h1;
      const T* o = objects ? c.object_z.data() + static_cast<Eigen::Index>(batch.object[i]) * h1 : nullptr;
      const T* rows[kFieldCount];
      for (int u = 0; u < used; ++u)
        rows[u] = projected_[fields[u]].data() + static_cast<Eigen::Index>(batch.cat(i, fields[u])) * h1;
      constexpr int kBlock = 8;
      using Block = Eigen::Array<T, kBlock, 1>;
      using In = Eigen::Map<const Block>;
      int k0 = 0;
      for (; k0 + kBlock <= h1; k0 += kBlock) {
        Block acc = o ? Block(In(bias + k0) + In(o + k0)) : Block(In(bias + k0));
        for (int u = 0; u < used; ++u) acc += In(rows[u] + k0);
        Eigen::Map<Block>(out + k0) = acc;
      }
      for (int k = k0; k < h1; ++k) {
        T acc = o ? bias[k] + o[k] : bias[k];
        for (int u = 0; u < used; ++u) acc += rows[u][k];
        out[k] = acc;
      }
    }
    if (shape.grasp_dense > 0) z.noalias() += batch.grasp_dense * params[kFirstGrasp];
    const Mat<T>& deep = HiddenLayers(&z, &w.next, nullptr, nullptr);
    if (deep_logits) *deep_logits = deep;
    logits += deep;
    Softmax(logits, probs);
  }

 private:
  std::vector<Mat<T>> projected_;  // per field: vocab x FirstWidth (empty = field unused)
  bool prepared_ = false;

  // First-layer contribution of every unique object (parts encoded and pooled, object
  // descriptor): c->object_z, U x FirstWidth. Needs ObjectInputs() > 0.
  void ObjectForward(const EncodedBatch<T>& batch, ForwardCache<T>* c) const {
    const int h1 = shape.FirstWidth();
    const Eigen::Index U = batch.objects();
    c->object_in.resize(U, shape.ObjectInputs());
    if (shape.use_parts) {
      const Eigen::Index P = batch.parts.rows(), dd = shape.embedding_dim;
      c->part_in.resize(P, 2 * dd);
      for (Eigen::Index r = 0; r < P; ++r) {
        c->part_in.row(r).head(dd) = params[kTableAffordance].row(batch.parts(r, 0));
        c->part_in.row(r).tail(dd) = params[kTableMaterial].row(batch.parts(r, 1));
      }
      DenseForward(c->part_in, params[kPartW], params[kPartB], &c->part_act);
      ReluForward(&c->part_act);
      PoolForward(c->part_act, batch.part_offsets, shape.max_pool, &c->pooled, &c->argmax);
      c->object_in.leftCols(shape.part_dim) = c->pooled;
    }
    if (shape.object_dense > 0) c->object_in.rightCols(shape.object_dense) = batch.object_dense;
    c->object_z.resize(U, h1);
    c->object_z.noalias() = c->object_in * params[kFirstObj];
  }

  void DeepForward(const EncodedBatch<T>& batch, std::mt19937_64* rng, ForwardCache<T>* c) const {
    const Eigen::Index n = batch.size();
    const int h1 = shape.FirstWidth();
    Mat<T> z = Mat<T>::Zero(n, h1);
    z.rowwise() += params[kFirstB].row(0);
    if (shape.EmbeddingInputs() > 0) {
      c->emb_in.resize(n, shape.EmbeddingInputs());
      Eigen::Index col = 0;
      for (int f = 0; f < kFieldCount; ++f) {
        if (!shape.use_field[f]) continue;
        EmbeddingForward(params[TableOf(f)], batch.cat.data() + f, kFieldCount, n, col, &c->emb_in);
        col += shape.embedding_dim;
      }
      z.noalias() += c->emb_in * params[kFirstEmb];
    }
    if (shape.grasp_dense > 0) z.noalias() += batch.grasp_dense * params[kFirstGrasp];
    if (shape.ObjectInputs() > 0) {
      ObjectForward(batch, c);
      for (Eigen::Index i = 0; i < n; ++i) z.row(i) += c->object_z.row(batch.object[i]);
    }
    Mat<T> spare;
    c->deep_logits = HiddenLayers(&z, &spare, rng, c);
  }

  // The layers after the first one's pre-activation `z` (n x FirstWidth), the one stack both
  // passes run: for each hidden layer relu, dropout (training: `rng` set), dense. `spare` is a
  // second buffer; the result (the deep logits) is one of the two. With `train`, each layer's
  // activation (after relu and dropout) and dropout mask are kept there for Backward.
  const Mat<T>& HiddenLayers(Mat<T>* z, Mat<T>* spare, std::mt19937_64* rng, ForwardCache<T>* train) const {
    const size_t L = shape.hidden.size();
    const bool dropout = rng && shape.dropout > 0;
    if (train) {
      train->acts.resize(L);
      train->masks.clear();
      if (dropout) train->masks.resize(L);
    }
    Mat<T>* cur = z;
    Mat<T>* out = spare;
    for (size_t l = 0; l < L; ++l) {
      ReluForward(cur);
      if (dropout) {
        DropoutMask(cur->rows(), cur->cols(), shape.dropout, *rng, &train->masks[l]);
        cur->array() *= train->masks[l].array();
      }
      const Mat<T>* in = cur;
      if (train) {  // kept for Backward; `cur` takes the old buffer, reused as an output below
        train->acts[l].swap(*cur);
        in = &train->acts[l];
      }
      DenseForward(*in, params[kLayersBegin + 2 * l], params[kLayersBegin + 2 * l + 1], out);
      std::swap(cur, out);
    }
    return *cur;
  }
};

}  // namespace cage::embeddings::internal
