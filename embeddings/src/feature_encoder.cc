// The model's encoder: vocabularies, active crosses, wide groups and the dense standardiser
// built from the training rows (Build), and the rows of an ExampleSet encoded into the
// network's batch (Encode); WideDeepModel::InVocabulary.
#include "cage/embeddings/model.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "model_internal.h"

namespace cage::embeddings {

Status WideDeepModel::Impl::Build(const ExampleSet& set, std::span<const size_t> rows) {
  // Values are numbered in the order the rows first show them. An object's or a grasp's values
  // are added at its first row only: adding a known value again changes nothing, so the order
  // (and every id) is the same as adding them at every row, without a lookup per row.
  std::vector<char> object_seen(set.objects.size(), 0);
  std::vector<int> grasp_seen_with(set.grasps.size(), -1);  // the object of the grasp's first row
  for (size_t r : rows) {
    const Example& e = set.examples[r];
    vocabs[kVTask].Add(e.task);
    vocabs[kVState].Add(e.state);
    const ObjectFeatures& o = set.objects[e.object];
    const GraspFeatures& g = set.grasps[e.grasp];
    const bool new_object = !object_seen[e.object];
    const bool new_grasp = grasp_seen_with[e.grasp] != e.object;  // semantics read the pair
    object_seen[e.object] = 1;
    grasp_seen_with[e.grasp] = e.object;
    if (new_object) vocabs[kVClass].Add(o.object_class);
    if (new_grasp) {
      vocabs[kVAffordance].Add(g.affordance);
      vocabs[kVMaterial].Add(g.material);
      if (options.grasp_semantics) {
        const std::string* sem[kSemanticCount];
        SemanticValues(o, g, sem);
        for (int f = kFieldCount; f < kAllFields; ++f) vocabs[kFieldVocab[f]].Add(*sem[f - kFieldCount]);
      }
    }
    if (new_object)
      for (const PartFeature& p : o.parts) {
        vocabs[kVAffordance].Add(p.affordance);
        vocabs[kVMaterial].Add(p.material);
      }
  }
  for (Cross c : options.crosses) {
    auto [a, b] = CrossFields(c);
    if (!FieldUsed(a) || !FieldUsed(b)) continue;
    if (std::find(crosses.begin(), crosses.end(), c) != crosses.end()) continue;
    crosses.push_back(c);
  }
  cross_ids.assign(crosses.size(), {});
  cross_pairs.assign(crosses.size(), {});
  LookupCache lookups(crosses.size());
  for (size_t r : rows) {
    int cat[kAllFields];
    Categorical(set, r, cat, nullptr, &lookups);
    for (size_t c = 0; c < crosses.size(); ++c) {
      auto [a, b] = CrossFields(crosses[c]);
      const uint64_t key = PairKey(cat[a], cat[b]);
      if (key == lookups.cross_key[c]) continue;  // the previous row's pair: known already
      lookups.cross_key[c] = key;
      if (cross_ids[c].emplace(key, static_cast<int>(cross_pairs[c].size()) + 1).second) cross_pairs[c].push_back(key);
    }
  }
  BuildGroups();

  // Dense dimensions and statistics (training rows only).
  // block 0: grasp descriptor, 1: object descriptor, 2: grasp site geometry.
  auto block = [&](int which, size_t r) -> const std::vector<float>& {
    return which == 0 ? set.grasp_of(r).dense : which == 1 ? set.object_of(r).dense : set.grasp_of(r).site;
  };
  auto stats = [&](int which, Standardizer* st) -> Status {
    static const char* kBlock[] = {"grasp descriptors", "object descriptors", "grasp site geometries"};
    int dim = -1;
    for (size_t r : rows) {
      const std::vector<float>& v = block(which, r);
      if (v.empty()) continue;
      if (dim < 0) dim = static_cast<int>(v.size());
      if (static_cast<int>(v.size()) != dim)
        return InvalidArgumentError(std::string(kBlock[which]) + " of different sizes (" + std::to_string(dim) +
                                    " and " + std::to_string(v.size()) + ")");
    }
    if (dim <= 0 || options.no_dense || options.wide_only) return Status::Ok();
    std::vector<double> sum(dim, 0.0), sq(dim, 0.0), count(dim, 0.0);
    for (size_t r : rows) {
      const std::vector<float>& v = block(which, r);
      if (v.empty()) continue;
      for (int j = 0; j < dim; ++j)
        if (std::isfinite(v[j])) {
          sum[j] += v[j];
          sq[j] += double(v[j]) * v[j];
          count[j] += 1;
        }
    }
    st->mean.assign(dim, 0.0f);
    st->inv_std.assign(dim, 1.0f);
    for (int j = 0; j < dim; ++j) {
      if (count[j] == 0) continue;
      const double m = sum[j] / count[j];
      const double var = std::max(0.0, sq[j] / count[j] - m * m);
      st->mean[j] = static_cast<float>(m);
      st->inv_std[j] = var > 1e-12 ? static_cast<float>(1.0 / std::sqrt(var)) : 1.0f;
    }
    return Status::Ok();
  };
  CAGE_RETURN_IF_ERROR(stats(0, &grasp_std));
  CAGE_RETURN_IF_ERROR(stats(1, &object_std));
  if (options.site_geometry) CAGE_RETURN_IF_ERROR(stats(2, &site_std));
  if (options.invariant_geometry)  // the relative position reads as 0 whatever its value
    for (int j = 0; j < std::min(kRelativePositionDims, grasp_std.dim()); ++j) grasp_std.mean[j] = 0, grasp_std.inv_std[j] = 0;
  if (options.ignore_object_descriptor)  // the network reads 0 for it; the head reads it
    std::fill(object_std.mean.begin(), object_std.mean.end(), 0.0f),
        std::fill(object_std.inv_std.begin(), object_std.inv_std.end(), 0.0f);
  return Status::Ok();
}

void WideDeepModel::Impl::BuildGroups() {
  groups.clear();
  int offset = 0;
  static constexpr int kWideFields[] = {internal::kTask, internal::kClass, internal::kState,
                                        internal::kGraspAffordance, internal::kGraspMaterial,
                                        kApproach, kRegion, kProtrusion, kAlong,
                                        kShape, kFootprint, kContainment, kSize};
  for (int f : kWideFields) {
    if (!FieldUsed(f)) continue;
    WideGroup g;
    g.field = f;
    g.offset = offset;
    g.size = vocabs[kFieldVocab[f]].size();
    offset += g.size;
    groups.push_back(g);
  }
  for (size_t c = 0; c < crosses.size(); ++c) {
    WideGroup g;
    g.cross = static_cast<int>(c);
    g.offset = offset;
    g.size = static_cast<int>(cross_pairs[c].size()) + 1;
    offset += g.size;
    groups.push_back(g);
  }
  wide_names.clear();
  wide_name_offsets.assign(1, 0);
  for (const WideGroup& g : groups)
    for (int slot = 0; slot < g.size; ++slot) {
      wide_names += WideFeatureName(g, slot);
      wide_name_offsets.push_back(static_cast<uint32_t>(wide_names.size()));
    }
}

NetShape WideDeepModel::Impl::Shape() const {
  NetShape s;
  for (int f = 0; f < kFieldCount; ++f) {
    s.vocab[f] = vocabs[kFieldVocab[f]].size();
    s.use_field[f] = FieldUsed(f);
  }
  s.wide_slots = groups.empty() ? 0 : groups.back().offset + groups.back().size;
  s.wide_terms = static_cast<int>(groups.size());
  s.embedding_dim = options.embedding_dim;
  s.part_dim = options.part_dim;
  s.grasp_dense = grasp_std.dim() + site_std.dim() + SemanticColumns(true);
  s.object_dense = object_std.dim() + SemanticColumns(false);
  s.hidden = options.hidden;
  s.use_wide = !options.deep_only;
  s.use_deep = !options.wide_only;
  s.use_parts = !options.no_part_pooling;
  s.max_pool = options.pooling == Pooling::kMax;
  s.dropout = options.dropout;
  return s;
}

void WideDeepModel::Impl::Categorical(const ExampleSet& set, size_t r, int* cat, std::vector<std::string>* oov,
                 LookupCache* cache) const {
  const Example& e = set.examples[r];
  const ObjectFeatures& o = set.objects[e.object];
  const GraspFeatures& g = set.grasps[e.grasp];
  const std::string* values[kAllFields] = {&e.task, &e.state, &o.object_class, &g.affordance, &g.material};
  SemanticValues(o, g, values + kFieldCount);
  for (int f = 0; f < kAllFields; ++f) {
    if (!cache) {
      cat[f] = vocabs[kFieldVocab[f]].Id(*values[f]);
    } else {
      if (cache->id[f] < 0 || *values[f] != cache->value[f]) {
        cache->value[f] = *values[f];
        cache->id[f] = vocabs[kFieldVocab[f]].Id(*values[f]);
      }
      cat[f] = cache->id[f];
    }
    if (cat[f] == 0 && oov && FieldUsed(f)) oov->push_back(std::string(kFieldNames[f]) + "=" + *values[f]);
    if (!FieldUsed(f)) cat[f] = 0;  // an unused field never reaches a cross
  }
}

std::string WideDeepModel::Impl::WideFeatureName(const WideGroup& g, int slot_in_group) const {
  if (g.field >= 0) {
    const Vocab& v = vocabs[kFieldVocab[g.field]];
    return std::string(kFieldNames[g.field]) + "=" + (slot_in_group == 0 ? "<oov>" : v.values[slot_in_group]);
  }
  auto [a, b] = CrossFields(crosses[g.cross]);
  std::string name = std::string(kFieldNames[a]) + "×" + kFieldNames[b] + "=";
  if (slot_in_group == 0) return name + "<unseen pair>";
  const uint64_t key = cross_pairs[g.cross][slot_in_group - 1];
  // A model file's pair outside the vocabulary can never match a row (ids are in range).
  auto label = [](const Vocab& v, uint64_t id) {
    if (id >= v.values.size()) return std::string("<not in the vocabulary>");
    return v.values[id].empty() ? std::string("none") : v.values[id];
  };
  return name + label(vocabs[kFieldVocab[a]], key >> 32) + "×" + label(vocabs[kFieldVocab[b]], key & 0xffffffffu);
}

Status WideDeepModel::Impl::Encode(const ExampleSet& set, std::span<const size_t> rows, EncodedBatch<float>* b, int drop_part) const {
  const Eigen::Index n = static_cast<Eigen::Index>(rows.size());
  const int K = static_cast<int>(groups.size());
  b->cat.resize(n, kFieldCount);
  b->sem.resize(n, kSemanticCount);
  b->wide.resize(n, K);
  b->object.assign(n, 0);
  b->labels.assign(n, 0);
  b->part_offsets.assign(1, 0);
  const int grasp_semantic = SemanticColumns(true), object_semantic = SemanticColumns(false);
  b->grasp_dense.resize(n, grasp_std.dim() + site_std.dim() + grasp_semantic);
  std::vector<int> object_first_row;
  std::vector<int> local(set.objects.size(), -1), order;
  LookupCache lookups(crosses.size());
  for (Eigen::Index i = 0; i < n; ++i) {
    const size_t r = rows[i];
    if (r >= set.examples.size()) return InvalidArgumentError("row " + std::to_string(r) + " out of range");
    const Example& e = set.examples[r];
    if (e.object < 0 || e.object >= static_cast<int>(set.objects.size()) || e.grasp < 0 ||
        e.grasp >= static_cast<int>(set.grasps.size()))
      return InvalidArgumentError("row " + std::to_string(r) + ": object or grasp index out of range");
    int ids[kAllFields];
    Categorical(set, r, ids, nullptr, &lookups);
    for (int f = 0; f < kFieldCount; ++f) b->cat(i, f) = ids[f];
    for (int f = kFieldCount; f < kAllFields; ++f) b->sem(i, f - kFieldCount) = ids[f];
    WideIds(ids, b->wide.row(i).data(), &lookups);
    b->labels[i] = std::clamp(e.label, -1, 1) + 1;
    if (local[e.object] < 0) {
      local[e.object] = static_cast<int>(order.size());
      order.push_back(e.object);
      object_first_row.push_back(static_cast<int>(i));
    }
    b->object[i] = local[e.object];
    if (grasp_std.dim() > 0) {
      const std::vector<float>& v = set.grasps[e.grasp].dense;
      if (!v.empty() && static_cast<int>(v.size()) != grasp_std.dim())
        return InvalidArgumentError("grasp " + set.grasps[e.grasp].grasp + ": descriptor has " + std::to_string(v.size()) +
                                    " values, the model expects " + std::to_string(grasp_std.dim()));
      grasp_std.Apply(v, b->grasp_dense.row(i).data());
    }
    if (site_std.dim() > 0) {
      const std::vector<float>& v = set.grasps[e.grasp].site;  // missing or another size: the mean
      site_std.Apply(v, b->grasp_dense.row(i).data() + grasp_std.dim());
    }
    if (grasp_semantic > 0)
      SemanticOneHot(ids + kFieldCount, true, b->grasp_dense.row(i).data() + grasp_std.dim() + site_std.dim());
  }
  const Eigen::Index U = static_cast<Eigen::Index>(order.size());
  b->object_dense.resize(U, object_std.dim() + object_semantic);
  std::vector<std::pair<int, int>> parts;
  for (Eigen::Index u = 0; u < U; ++u) {
    const ObjectFeatures& o = set.objects[order[u]];
    for (size_t j = 0; j < o.parts.size(); ++j) {
      if (static_cast<int>(j) == drop_part) continue;
      parts.emplace_back(vocabs[kVAffordance].Id(o.parts[j].affordance), vocabs[kVMaterial].Id(o.parts[j].material));
    }
    b->part_offsets.push_back(static_cast<int>(parts.size()));
    if (object_std.dim() > 0) {
      if (!o.dense.empty() && static_cast<int>(o.dense.size()) != object_std.dim())
        return InvalidArgumentError("object " + o.object + ": descriptor has " + std::to_string(o.dense.size()) +
                                    " values, the model expects " + std::to_string(object_std.dim()));
      object_std.Apply(o.dense, b->object_dense.row(u).data());
    }
    if (object_semantic > 0) {
      int sem_ids[kSemanticCount];
      for (int f = 0; f < kSemanticCount; ++f) sem_ids[f] = b->sem(object_first_row[u], f);
      SemanticOneHot(sem_ids, false, b->object_dense.row(u).data() + object_std.dim());
    }
  }
  b->parts.resize(static_cast<Eigen::Index>(parts.size()), 2);
  for (size_t p = 0; p < parts.size(); ++p) {
    b->parts(p, 0) = parts[p].first;
    b->parts(p, 1) = parts[p].second;
  }
  return Status::Ok();
}

bool WideDeepModel::InVocabulary(std::string_view field, std::string_view value) const {
  int v = -1;
  if (field == "task") v = kVTask;
  else if (field == "state") v = kVState;
  else if (field == "class") v = kVClass;
  else if (field == "affordance") v = kVAffordance;
  else if (field == "material") v = kVMaterial;
  for (int f = kFieldCount; f < kAllFields; ++f)
    if (field == kFieldNames[f]) v = kFieldVocab[f];
  if (v < 0) return false;
  return impl_->vocabs[v].Id(std::string(value)) != 0;
}

}  // namespace cage::embeddings
