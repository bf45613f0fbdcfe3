// The model file: magic, format version, payload (options, vocabularies, cross pairs,
// standardisation, weights, the class-agnostic head) and its FNV-1a checksum; Save and Load.
#include "cage/embeddings/model.h"
#include "cage/embeddings/model_file.h"

#include <algorithm>
#include <cstring>
#include <fstream>
#include <random>

#include "cage/kg/hash.h"
#include "cage/kg/input.h"

#include "model_internal.h"

namespace cage::embeddings {
namespace {

bool AllFinite(const std::vector<float>& v) {
  return std::all_of(v.begin(), v.end(), [](float x) { return std::isfinite(x); });
}

// The model file's checksum: FNV-1a 64-bit as kg/hash.h defines it (one definition).
uint64_t Fnv1a(std::string_view bytes) { return Fnv1a64(bytes); }

constexpr char kMagic[8] = {'C', 'A', 'G', 'E', 'W', 'D', 'M', '\n'};
// 2: grasp_descriptor_dims; 3: grasp semantics, no_class, class_oov_rate; 4: a class-agnostic head
// after the weights. A model without a head is written as version 3, byte for byte as before.
constexpr uint32_t kFormatVersion = 4;
constexpr uint32_t kFormatWithoutHead = 3;

}  // namespace

void WideDeepModel::Impl::Serialize(Writer& w) const {
  const ModelOptions& o = options;
  w.Pod<uint8_t>(o.features.grasp_descriptor);
  w.Pod<uint8_t>(o.features.object_descriptor);
  w.Pod<uint8_t>(o.features.object_esf);
  w.Pod<int32_t>(o.features.grasp_descriptor_dims);
  w.Pod<int32_t>(o.embedding_dim);
  w.Pod<int32_t>(o.part_dim);
  w.Pod<uint32_t>(static_cast<uint32_t>(o.hidden.size()));
  for (int h : o.hidden) w.Pod<int32_t>(h);
  w.Pod<double>(o.dropout);
  w.Pod<uint8_t>(o.pooling == Pooling::kMax);
  w.Pod<uint32_t>(static_cast<uint32_t>(o.crosses.size()));
  for (Cross c : o.crosses) w.Pod<int32_t>(static_cast<int32_t>(c));
  for (bool b : {o.wide_only, o.deep_only, o.no_state, o.no_task, o.no_part_pooling, o.no_dense, o.grasp_semantics,
                 o.no_class, o.site_geometry})
    w.Pod<uint8_t>(b);
  w.Pod<double>(o.class_oov_rate);
  w.Pod<int32_t>(o.min_steps);
  w.Pod<int32_t>(o.epochs);
  for (double d : {o.learning_rate, o.beta1, o.beta2, o.epsilon, o.weight_decay, o.oov_rate}) w.Pod<double>(d);
  w.Pod<int32_t>(o.batch_size);
  w.Pod<uint64_t>(o.seed);
  for (const Vocab& v : vocabs) {
    w.Pod<uint32_t>(static_cast<uint32_t>(v.values.size() - 1));
    for (size_t i = 1; i < v.values.size(); ++i) w.Str(v.values[i]);
  }
  for (const auto& pairs : cross_pairs) {
    w.Pod<uint64_t>(pairs.size());
    for (uint64_t k : pairs) w.Pod<uint64_t>(k);
  }
  for (const Standardizer* s : {&grasp_std, &object_std, &site_std}) {
    w.Floats(s->mean.data(), s->mean.size());
    w.Floats(s->inv_std.data(), s->inv_std.size());
  }
  w.Pod<uint32_t>(static_cast<uint32_t>(net.params.size()));
  for (const Mat<float>& p : net.params) {
    w.Pod<int64_t>(p.rows());
    w.Pod<int64_t>(p.cols());
    w.Floats(p.data(), static_cast<size_t>(p.size()));
  }
  if (head) {  // version 4
    std::string bytes;
    head->Serialize(&bytes);
    w.Array(bytes.data(), bytes.size());
  }
}

Status WideDeepModel::Impl::Deserialize(Reader& r, uint32_t version) {
  const Status truncated = DataLossError("model data truncated");
  ModelOptions& o = options;
  uint8_t b8;
  int32_t i32;
  uint32_t u32;
  auto flag = [&](bool* out) {
    if (!r.Pod(&b8)) return false;
    *out = b8 != 0;
    return true;
  };
  if (!flag(&o.features.grasp_descriptor) || !flag(&o.features.object_descriptor) || !flag(&o.features.object_esf))
    return truncated;
  if (!r.Pod(&o.features.grasp_descriptor_dims)) return truncated;  // range: o.Validate() below
  if (!r.Pod(&o.embedding_dim) || !r.Pod(&o.part_dim) || !r.Pod(&u32) || u32 > 64) return truncated;
  o.hidden.assign(u32, 0);
  for (int& h : o.hidden)
    if (!r.Pod(&h)) return truncated;
  bool max_pool;
  if (!r.Pod(&o.dropout) || !flag(&max_pool) || !r.Pod(&u32) || u32 > 64) return truncated;
  o.pooling = max_pool ? Pooling::kMax : Pooling::kMean;
  o.crosses.clear();
  for (uint32_t i = 0; i < u32; ++i) {
    if (!r.Pod(&i32)) return truncated;
    if (i32 < 0 || i32 > static_cast<int32_t>(kLastCross)) return DataLossError("unknown cross id");
    o.crosses.push_back(static_cast<Cross>(i32));
  }
  for (bool* b : {&o.wide_only, &o.deep_only, &o.no_state, &o.no_task, &o.no_part_pooling, &o.no_dense,
                  &o.grasp_semantics, &o.no_class, &o.site_geometry})
    if (!flag(b)) return truncated;
  if (!r.Pod(&o.class_oov_rate) || !r.Pod(&o.min_steps)) return truncated;
  o.features.grasp_semantics = o.grasp_semantics || o.site_geometry;
  o.invariant_geometry = false;  // from the standardiser, once it is read (ReadsRelativePosition)
  if (!r.Pod(&o.epochs)) return truncated;
  for (double* d : {&o.learning_rate, &o.beta1, &o.beta2, &o.epsilon, &o.weight_decay, &o.oov_rate})
    if (!r.Pod(d)) return truncated;
  if (!r.Pod(&o.batch_size) || !r.Pod(&o.seed)) return truncated;
  Status valid = o.Validate();
  if (!valid.ok()) return DataLossError("model options invalid: " + valid.message());
  for (Vocab& v : vocabs) {
    if (!r.Pod(&u32)) return truncated;
    for (uint32_t i = 0; i < u32; ++i) {
      std::string s;
      if (!r.Str(&s)) return truncated;
      v.Add(s);
    }
    if (v.size() != static_cast<int>(u32) + 1) return DataLossError("duplicate vocabulary entry");
  }
  // Active crosses are re-derived from the options, as at training.
  for (Cross c : o.crosses) {
    auto [a, b] = CrossFields(c);
    if (!FieldUsed(a) || !FieldUsed(b) || std::find(crosses.begin(), crosses.end(), c) != crosses.end()) continue;
    crosses.push_back(c);
  }
  cross_ids.assign(crosses.size(), {});
  cross_pairs.assign(crosses.size(), {});
  for (size_t c = 0; c < crosses.size(); ++c) {
    uint64_t n;
    if (!r.Pod(&n) || n > (1u << 24)) return truncated;
    for (uint64_t i = 0; i < n; ++i) {
      uint64_t k;
      if (!r.Pod(&k)) return truncated;
      cross_pairs[c].push_back(k);
      cross_ids[c].emplace(k, static_cast<int>(i) + 1);
    }
  }
  BuildGroups();
  for (Standardizer* s : {&grasp_std, &object_std, &site_std}) {
    if (!r.Floats(&s->mean) || !r.Floats(&s->inv_std)) return truncated;
    if (s->mean.size() != s->inv_std.size()) return DataLossError("standardisation sizes differ");
    if (!AllFinite(s->mean) || !AllFinite(s->inv_std)) return DataLossError("standardisation holds non-finite values");
  }
  {
    // A model trained invariant reads its relative position as 0: its standardiser says so.
    const Standardizer& g = grasp_std;
    o.invariant_geometry = g.dim() >= kRelativePositionDims;
    for (int j = 0; j < std::min(kRelativePositionDims, g.dim()); ++j) o.invariant_geometry &= g.inv_std[j] == 0.0f;
  }
  std::mt19937_64 rng(0);
  net.Init(Shape(), rng);  // allocates the expected shapes; weights are overwritten below
  if (!r.Pod(&u32)) return truncated;
  if (u32 != net.params.size())
    return DataLossError("model holds " + std::to_string(u32) + " parameter blocks, its options imply " +
                         std::to_string(net.params.size()));
  for (size_t i = 0; i < net.params.size(); ++i) {
    int64_t rows, cols;
    std::vector<float> data;
    if (!r.Pod(&rows) || !r.Pod(&cols) || !r.Floats(&data)) return truncated;
    if (rows != net.params[i].rows() || cols != net.params[i].cols() || static_cast<int64_t>(data.size()) != rows * cols)
      return DataLossError("parameter block " + std::to_string(i) + " has shape " + std::to_string(rows) + "x" +
                           std::to_string(cols) + ", expected " + std::to_string(net.params[i].rows()) + "x" +
                           std::to_string(net.params[i].cols()));
    if (!AllFinite(data)) return DataLossError("parameter block " + std::to_string(i) + " holds non-finite values");
    if (!data.empty()) std::memcpy(net.params[i].data(), data.data(), data.size() * sizeof(float));
  }
  if (version >= 4) {
    std::vector<char> bytes;
    if (!r.Array(&bytes)) return truncated;
    auto h = ClassAgnosticHead::Deserialize(std::string_view(bytes.data(), bytes.size()));
    if (!h.ok()) return h.status();
    head = std::move(*h);
    o.class_agnostic_head = true;
    o.head = head->options();
  }
  if (!r.done()) return DataLossError("trailing bytes after the weights");
  // A model that does not read the object descriptor says so in its standardiser.
  o.ignore_object_descriptor = object_std.dim() > 0 && std::all_of(object_std.inv_std.begin(), object_std.inv_std.end(),
                                                                   [](float v) { return v == 0.0f; });
  net.PrepareInference();
  return Status::Ok();
}

std::string SealModelFile(uint32_t version, std::string_view payload) {
  Writer file;
  file.str().append(kMagic, sizeof(kMagic));
  file.Pod<uint32_t>(version);
  file.Pod<uint64_t>(payload.size());
  file.str() += payload;
  file.Pod<uint64_t>(Fnv1a(payload));
  return std::move(file.str());
}

StatusOr<ModelFileFrame> OpenModelFile(std::string_view bytes) {
  if (bytes.size() < sizeof(kMagic) || std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) != 0)
    return ParseError("not a CAGE model file (bad magic)");
  Reader header(bytes.substr(sizeof(kMagic)));
  ModelFileFrame frame;
  uint64_t size;
  if (!header.Pod(&frame.version)) return DataLossError("model file truncated in its header");
  if (frame.version != kFormatVersion && frame.version != kFormatWithoutHead)
    return FailedPreconditionError("model format version " + std::to_string(frame.version) + ", this build reads versions " +
                                   std::to_string(kFormatWithoutHead) + " and " + std::to_string(kFormatVersion));
  if (!header.Pod(&size)) return DataLossError("model file truncated in its header");
  const size_t head = sizeof(kMagic) + sizeof(uint32_t) + sizeof(uint64_t);
  if (bytes.size() < head + size + sizeof(uint64_t))
    return DataLossError("model file truncated: " + std::to_string(bytes.size()) + " bytes, expected " +
                         std::to_string(head + size + sizeof(uint64_t)));
  if (bytes.size() > head + size + sizeof(uint64_t)) return DataLossError("model file has trailing bytes");
  frame.payload = bytes.substr(head, size);
  uint64_t checksum;
  std::memcpy(&checksum, bytes.data() + head + size, sizeof(checksum));
  if (checksum != Fnv1a(frame.payload)) return DataLossError("model file corrupt: checksum mismatch");
  return frame;
}

std::string WideDeepModel::Serialize() const {
  Writer payload;
  impl_->Serialize(payload);
  return SealModelFile(impl_->head ? kFormatVersion : kFormatWithoutHead, payload.str());
}

StatusOr<std::unique_ptr<WideDeepModel>> WideDeepModel::Deserialize(std::string_view bytes) {
  CAGE_ASSIGN_OR_RETURN(const ModelFileFrame frame, OpenModelFile(bytes));
  auto impl = std::make_unique<Impl>();
  Reader r(frame.payload);
  CAGE_RETURN_IF_ERROR(impl->Deserialize(r, frame.version));
  return std::unique_ptr<WideDeepModel>(new WideDeepModel(std::move(impl)));
}

Status WideDeepModel::Save(const std::string& path) const {
  const std::string bytes = Serialize();
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return IoError("cannot write " + tmp);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out) return IoError("write failed: " + tmp);
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) return IoError("cannot rename " + tmp + " to " + path);
  return Status::Ok();
}

StatusOr<std::unique_ptr<WideDeepModel>> WideDeepModel::Load(const std::string& path) {
  CAGE_ASSIGN_OR_RETURN(const std::string bytes, kg::ReadInputFile(path, kg::InputKind::kModel));
  auto model = Deserialize(bytes);
  if (!model.ok()) return model.status().WithContext(path);
  return model;
}

}  // namespace cage::embeddings
