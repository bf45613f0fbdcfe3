// Explanations: a scored row's wide terms (the largest kept), its OOV features and missing
// descriptors, and each part's effect by leaving it out (one batch for all explained rows);
// rows the class-agnostic head scored are explained by the head (ExplainByHead).
#include "cage/embeddings/model.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <string>
#include <xxhash.h>

#include "model_internal.h"

namespace cage::embeddings {
namespace {


// std::stable_sort without its temporary buffer: insertion sort, for the few wide terms and
// parts of one explanation.
template <typename T, typename Less>
void StableSortSmall(std::vector<T>& v, Less less) {
  for (size_t i = 1; i < v.size(); ++i)
    for (size_t j = i; j > 0 && less(v[j], v[j - 1]); --j) std::swap(v[j], v[j - 1]);
}

// What StableSortSmall(v, less) then v.resize(m) leaves, without sorting the rest: the m first
// in `less` order, ties in their order in v (a wide explanation keeps 3 of ~20 terms).
template <typename T, typename Less>
void StableTopSmall(std::vector<T>& v, size_t m, Less less) {
  size_t kept = 0;  // v[0, kept) holds the best so far, in order; kept <= i
  for (size_t i = 0; i < v.size() && m > 0; ++i) {
    const T x = v[i];
    size_t j = kept;
    while (j > 0 && less(x, v[j - 1])) --j;  // after every one it does not beat
    if (j >= m) continue;
    for (size_t k = std::min(kept, m - 1); k > j; --k) v[k] = v[k - 1];
    v[j] = x;
    kept = std::min(kept + 1, m);
  }
  v.resize(std::min(kept, v.size()));
}

// One wide term of an explained row, before the few largest are kept.
struct TermWeight {
  double weight, magnitude;  // magnitude = |weight|, the order they are kept in
  size_t group;
  int slot;
};

// Working memory of Explain, one per thread: a server explaining replies of about the same
// size allocates nothing here after the first.
struct ExplainScratch {
  EncodedBatch<float> left;                     // the leave-one-part-out rows
  std::vector<std::pair<size_t, int>> left_of;  // per left-out row: (explained row, part index)
  std::vector<int> first_left;                  // per explained row: its first left-out row (-1: none)
  std::vector<int> slots;                       // open-addressing table of explained rows by input hash
  std::vector<int> first_variant;               // per object: its first variant (-1: none yet)
  std::vector<std::pair<int, int>> variants;    // (object, dropped part); an object's are consecutive
  std::vector<TermWeight> terms;
  std::vector<Eigen::Index> positions;
  Mat<float> left_wide, p_without;
  Network<float>::Scratch net;
};
ExplainScratch& ThreadExplainScratch() {
  thread_local ExplainScratch scratch;
  return scratch;
}

// Copies row `from` of `in` to row `to` of `out` (same column count, row-major).
template <typename M>
void CopyRow(const M& in, Eigen::Index from, M* out, Eigen::Index to) {
  const Eigen::Index cols = in.cols();
  if (cols > 0) std::copy_n(in.data() + from * cols, cols, out->data() + to * cols);
}

// Row `r` of a row-major matrix as bytes.
template <typename M>
std::string_view RowBytes(const M& m, Eigen::Index r) {
  const size_t n = static_cast<size_t>(m.cols()) * sizeof(typename M::Scalar);
  return {reinterpret_cast<const char*>(m.data()) + static_cast<size_t>(r) * n, n};
}

// Everything the network reads of batch row `b` (leave-one-part-out included): its object, its
// categorical ids, its wide ids and its grasp inputs. Rows alike in all of these have the same
// leave-one-part-out probabilities, so they are computed once.
bool SameNetworkInputs(const EncodedBatch<float>& batch, Eigen::Index a, Eigen::Index b) {
  using internal::SameRow;
  return batch.object[a] == batch.object[b] && SameRow(batch.cat, a, b) && SameRow(batch.wide, a, b) &&
         SameRow(batch.grasp_dense, a, b);
}
// SameNetworkInputs and the semantic fields' ids: everything Explain reads of the batch row.
bool SameInputs(const EncodedBatch<float>& batch, Eigen::Index a, Eigen::Index b) {
  return SameNetworkInputs(batch, a, b) && internal::SameRow(batch.sem, a, b);
}
uint64_t NetworkInputsHash(const EncodedBatch<float>& batch, Eigen::Index b) {
  uint64_t h = static_cast<uint64_t>(batch.object[b]);
  for (std::string_view bytes : {RowBytes(batch.cat, b), RowBytes(batch.wide, b), RowBytes(batch.grasp_dense, b)})
    h = XXH3_64bits_withSeed(bytes.data(), bytes.size(), h);
  return h;
}

}  // namespace


// `positions[i]`: the batch row of set row `rows[i]`. `result`'s elements are reused.
Status WideDeepModel::Impl::Explain(const ExampleSet& set, const ScoredBatch::Impl& scored, std::span<const size_t> rows,
                                    std::span<const Eigen::Index> positions, size_t max_wide_terms,
                                    std::vector<ScoreBreakdown>* result) const {
  const EncodedBatch<float>& batch = scored.batch;
  std::vector<ScoreBreakdown>& out = *result;
  out.resize(rows.size());
  ExplainScratch& w = ThreadExplainScratch();
  const bool part_effects = !options.wide_only && !options.no_part_pooling;
  // The leave-one-part-out rows of every explained row, one batch: row i's categorical, wide
  // and grasp inputs with a variant of its object that lacks one part. Variants are shared by
  // the rows of one object, and rows with the same network inputs (alike grasps on one part)
  // share their left-out rows: only the first of them is in the batch.
  w.left_of.clear();
  w.variants.clear();
  w.first_variant.assign(static_cast<size_t>(batch.objects()), -1);
  w.first_left.assign(rows.size(), -1);
  size_t table = 16;
  while (table < 2 * rows.size()) table *= 2;
  if (part_effects) w.slots.assign(table, -1);
  std::vector<TermWeight>& terms = w.terms;
  terms.reserve(groups.size());
  bool previous_field_oov = false;  // the row before has a field out of the vocabulary

  for (size_t i = 0; i < rows.size(); ++i) {
    const size_t row = rows[i];
    const Eigen::Index b = positions[i];
    ScoreBreakdown& o = out[i];
    // Its vectors are written over, not cleared first where they are assigned whole (a reused
    // breakdown's elements are then assigned, not made again); its parts below.
    o.missing.clear();
    o.probabilities = scored.probs.row(b).transpose().cast<double>();
    o.class_agnostic = !scored.network_suitable.empty() && !std::isnan(scored.network_suitable[static_cast<size_t>(b)]);
    o.network_suitable = o.class_agnostic ? scored.network_suitable[static_cast<size_t>(b)] : o.probabilities(kColSuitable);
    o.wide_logits = scored.wide_logits.row(b).transpose().cast<double>();
    o.deep_logits = scored.deep_logits.row(b).transpose().cast<double>();

    const Example& e = set.examples[row];
    const ObjectFeatures& object = set.objects[e.object];
    const GraspFeatures& grasp = set.grasps[e.grasp];
    auto missing = [&](const std::vector<float>& v, const char* what) {
      const size_t bad = std::count_if(v.begin(), v.end(), [](float x) { return !std::isfinite(x); });
      if (v.empty()) o.missing.push_back(std::string(what) + " descriptor");
      else if (bad) o.missing.push_back(std::string(what) + " descriptor (" + std::to_string(bad) + " non-finite values)");
    };
    const int u = batch.object[b];
    // A row with the previous row's object and inputs (alike grasps rank next to each other)
    // has its OOV features, wide terms and left-out rows, unless a field of it is out of the
    // vocabulary (its words are the row's own value): taken, not found again. Its missing
    // descriptors are its own (read from its raw values).
    if (i > 0 && !previous_field_oov && e.object == set.examples[rows[i - 1]].object &&
        SameInputs(batch, positions[i - 1], b)) {
      ScoreBreakdown& before = out[i - 1];
      o.oov.assign(before.oov.begin(), before.oov.end());
      o.wide_terms.assign(before.wide_terms.begin(), before.wide_terms.end());
      if (grasp_std.dim() > 0) missing(grasp.dense, "grasp");
      if (object_std.dim() > 0) missing(object.dense, "object");
      w.first_left[i] = w.first_left[i - 1];  // the same object: its variants are made
      continue;
    }
    previous_field_oov = false;
    o.wide_terms.clear();
    o.oov.clear();
    int cat[kAllFields];  // the network's fields, then the semantic ones
    for (int f = 0; f < kFieldCount; ++f) cat[f] = batch.cat(b, f);
    for (int f = kFieldCount; f < kAllFields; ++f) cat[f] = batch.sem(b, f - kFieldCount);
    for (int f = 0; f < kAllFields; ++f) {
      if (cat[f] != 0 || !FieldUsed(f)) continue;
      const std::string* values[kAllFields] = {&e.task, &e.state, &object.object_class, &grasp.affordance, &grasp.material};
      SemanticValues(object, grasp, values + kFieldCount);
      o.oov.push_back(std::string(kFieldNames[f]) + "=" + *values[f]);
      previous_field_oov = true;
    }
    if (!options.wide_only) {
      for (int q = batch.part_offsets[u], j = 0; q < batch.part_offsets[u + 1]; ++q, ++j) {
        if (batch.parts(q, 0) == 0) o.oov.push_back("part affordance=" + object.parts[j].affordance);
        if (batch.parts(q, 1) == 0) o.oov.push_back("part material=" + object.parts[j].material);
      }
    }
    if (!options.deep_only) {
      const int* wide_ids = batch.wide.data() + b * batch.wide.cols();
      for (size_t k = 0; k < groups.size(); ++k) {
        const WideGroup& g = groups[k];
        if (wide_ids[k] != g.offset || g.cross < 0) continue;
        auto [fa, fb] = CrossFields(crosses[g.cross]);
        if (cat[fa] != 0 && cat[fb] != 0) o.oov.emplace_back(WideName(wide_ids[k]));
      }
      // The wide terms are a function of the row's wide ids: rows with the previous row's ids
      // (alike grasps rank next to each other) take its terms.
      if (i > 0 &&
          std::equal(wide_ids, wide_ids + groups.size(), batch.wide.data() + positions[i - 1] * batch.wide.cols())) {
        o.wide_terms.assign(out[i - 1].wide_terms.begin(), out[i - 1].wide_terms.end());
      } else {
        terms.clear();
        const float* wide_w = net.params[internal::kWideW].data();  // row-major, 3 columns
        for (size_t k = 0; k < groups.size(); ++k) {
          const int slot = wide_ids[k];
          const float* wr = wide_w + static_cast<Eigen::Index>(slot) * 3;
          const double weight = double(wr[2]) - 0.5 * (double(wr[0]) + double(wr[1]));
          terms.push_back({weight, std::abs(weight), k, slot});
        }
        StableTopSmall(terms, max_wide_terms, [](const TermWeight& x, const TermWeight& y) { return x.magnitude > y.magnitude; });
        for (const TermWeight& t : terms) o.wide_terms.push_back({WideName(t.slot), t.weight, t.slot == groups[t.group].offset});
      }
    }
    if (grasp_std.dim() > 0) missing(grasp.dense, "grasp");
    if (object_std.dim() > 0) missing(object.dense, "object");

    if (!part_effects) continue;
    const int parts = batch.part_offsets[u + 1] - batch.part_offsets[u];
    if (w.first_variant[u] < 0) {
      w.first_variant[u] = static_cast<int>(w.variants.size());
      for (int j = 0; j < parts; ++j) w.variants.emplace_back(u, j);
    }
    if (parts == 0) continue;
    // Alike rows mostly follow each other (they score the same): the previous row's inputs first.
    if (i > 0 && w.first_left[i - 1] >= 0 && SameNetworkInputs(batch, positions[i - 1], b)) {
      w.first_left[i] = w.first_left[i - 1];
      continue;
    }
    size_t slot = NetworkInputsHash(batch, b) & (table - 1);
    while (w.slots[slot] >= 0 && !SameNetworkInputs(batch, positions[w.slots[slot]], b)) slot = (slot + 1) & (table - 1);
    if (w.slots[slot] >= 0) {  // an earlier row with these inputs: its left-out rows
      w.first_left[i] = w.first_left[w.slots[slot]];
      continue;
    }
    w.slots[slot] = static_cast<int>(i);
    w.first_left[i] = static_cast<int>(w.left_of.size());
    for (int j = 0; j < parts; ++j) w.left_of.emplace_back(i, j);
  }
  if (w.left_of.empty()) {
    for (ScoreBreakdown& o : out) o.parts.clear();
    return Status::Ok();
  }

  // Encode the left-out rows from the scored batch.
  EncodedBatch<float>& left = w.left;
  const Eigen::Index n = static_cast<Eigen::Index>(w.left_of.size());
  left.cat.resize(n, batch.cat.cols());
  left.wide.resize(n, batch.wide.cols());
  left.grasp_dense.resize(n, batch.grasp_dense.cols());
  left.object.resize(n);
  left.labels.assign(n, 0);
  // A left-out row's wide ids are its explained row's, so are its wide logits (computed by Score).
  Mat<float>& left_wide = w.left_wide;
  left_wide.resize(n, scored.wide_logits.cols());
  for (Eigen::Index r = 0; r < n; ++r) {
    const Eigen::Index b = positions[w.left_of[r].first];
    CopyRow(batch.cat, b, &left.cat, r);
    CopyRow(batch.wide, b, &left.wide, r);
    CopyRow(scored.wide_logits, b, &left_wide, r);
    CopyRow(batch.grasp_dense, b, &left.grasp_dense, r);
    left.object[r] = w.first_variant[batch.object[b]] + w.left_of[r].second;
  }
  const Eigen::Index V = static_cast<Eigen::Index>(w.variants.size());
  left.object_dense.resize(V, batch.object_dense.cols());
  left.part_offsets.assign(1, 0);
  Eigen::Index P = 0;
  for (const auto& [u, j] : w.variants) P += batch.part_offsets[u + 1] - batch.part_offsets[u] - 1;
  left.parts.resize(P, 2);
  Eigen::Index p = 0;
  for (Eigen::Index v = 0; v < V; ++v) {
    const auto [u, j] = w.variants[v];
    for (int q = batch.part_offsets[u]; q < batch.part_offsets[u + 1]; ++q)
      if (q - batch.part_offsets[u] != j) CopyRow(batch.parts, q, &left.parts, p++);
    left.part_offsets.push_back(static_cast<int>(p));
    CopyRow(batch.object_dense, u, &left.object_dense, v);
  }
  Mat<float>& p_without = w.p_without;
  net.Infer(left, &p_without, nullptr, nullptr, &w.net, left_wide.cols() == 3 ? &left_wide : nullptr);
  if (!p_without.allFinite()) {
    std::vector<size_t> left_rows(w.left_of.size());
    for (size_t r = 0; r < w.left_of.size(); ++r) left_rows[r] = rows[w.left_of[r].first];
    return RequireFiniteScores(p_without, left_rows, "probabilities without one part");
  }
  for (size_t i = 0; i < rows.size(); ++i) {
    ScoreBreakdown& o = out[i];
    if (w.first_left[i] < 0) {
      o.parts.clear();
      continue;
    }
    // The previous row's effects when it left out the same rows and scored the same.
    if (i > 0 && w.first_left[i] == w.first_left[i - 1] && o.network_suitable == out[i - 1].network_suitable &&
        &set.object_of(rows[i]) == &set.object_of(rows[i - 1])) {
      o.parts.assign(out[i - 1].parts.begin(), out[i - 1].parts.end());
      continue;
    }
    const std::vector<PartFeature>& parts = set.object_of(rows[i]).parts;
    o.parts.clear();
    for (size_t j = 0; j < parts.size(); ++j) {
      const PartFeature& part = parts[j];
      PartEffect& effect = o.parts.emplace_back();
      effect.part = part.part;  // views into the set
      effect.affordance = part.affordance;
      effect.material = part.material;
      effect.p_suitable_without = double(p_without(w.first_left[i] + static_cast<Eigen::Index>(j), kColSuitable));
      effect.delta = o.network_suitable - effect.p_suitable_without;  // the network's effect
    }
    // Sorted as they are made (a row that takes the previous row's effects takes them sorted).
    StableSortSmall(o.parts, [](const PartEffect& a, const PartEffect& b) { return a.delta > b.delta; });
  }
  return Status::Ok();
}

// A row the class-agnostic head scored is explained by the head (after Explain).
void WideDeepModel::Impl::ExplainByHead(const ExampleSet& set, std::span<const size_t> rows, size_t max_wide_terms,
                                        std::vector<ScoreBreakdown>* out) const {
  // A row the class-agnostic head scored is explained by the head: its exact terms stand where
  // the network's wide terms were; the network's part effects and OOV features did not form
  // the score and are left out (the reply's unfamiliar step says what was unfamiliar).
  if (!head) return;
  thread_local std::vector<ClassAgnosticHead::Contribution> terms;
  for (size_t i = 0; i < rows.size(); ++i) {
    ScoreBreakdown& o = (*out)[i];
    if (!o.class_agnostic) continue;
    o.parts.clear();
    o.oov.clear();
    head->Contributions(set, rows[i], max_wide_terms, &terms);
    o.wide_terms.clear();
    for (const auto& t : terms) o.wide_terms.push_back({t.feature, t.value, false});
  }
}

Status WideDeepModel::Explain(const ExampleSet& set, const ScoredBatch& scored, std::span<const size_t> rows,
                              size_t max_wide_terms, std::vector<ScoreBreakdown>* out) const {
  if (!scored.impl_ || scored.impl_->batch.size() != static_cast<Eigen::Index>(set.size()))
    return InvalidArgumentError("Explain: the scored batch is not Score() of this set");
  std::vector<Eigen::Index>& positions = ThreadExplainScratch().positions;
  positions.clear();
  for (size_t r : rows) {
    if (r >= set.size()) return InvalidArgumentError("row " + std::to_string(r) + " out of range");
    positions.push_back(static_cast<Eigen::Index>(r));
  }
  CAGE_RETURN_IF_ERROR(impl_->Explain(set, *scored.impl_, rows, positions, max_wide_terms, out));
  impl_->ExplainByHead(set, rows, max_wide_terms, out);
  return Status::Ok();
}

StatusOr<std::vector<ScoreBreakdown>> WideDeepModel::Explain(const ExampleSet& set, const ScoredBatch& scored,
                                                             std::span<const size_t> rows,
                                                             size_t max_wide_terms) const {
  std::vector<ScoreBreakdown> out;
  CAGE_RETURN_IF_ERROR(Explain(set, scored, rows, max_wide_terms, &out));
  return out;
}

StatusOr<ScoreBreakdown> WideDeepModel::Explain(const ExampleSet& set, size_t row, size_t max_wide_terms) const {
  if (row >= set.size()) return InvalidArgumentError("row " + std::to_string(row) + " out of range");
  const size_t rows[1] = {row};
  CAGE_ASSIGN_OR_RETURN(ScoredBatch scored, impl_->Score(set, rows));
  const Eigen::Index positions[1] = {0};
  std::vector<ScoreBreakdown> out;
  CAGE_RETURN_IF_ERROR(impl_->Explain(set, *scored.impl_, rows, positions, max_wide_terms, &out));
  impl_->ExplainByHead(set, rows, max_wide_terms, &out);
  return std::move(out.front());
}

}  // namespace cage::embeddings
