// Training: Fit (the rows encoded once, shuffled batches gathered from them, feature-level
// OOV dropout, the fused Adam step), WideDeepModel::Train and ContinueTraining.
#include "cage/embeddings/model.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <numeric>
#include <random>
#include <sstream>

#include "cage/kg/timing.h"
#include "model_internal.h"

namespace cage::embeddings {

std::string TrainSummary::ToString() const {
  std::ostringstream s;
  s << "trained on " << examples << " examples, " << parameters << " parameters, " << epochs << " epochs in "
    << seconds << " s";
  if (build_seconds > 0 || head_seconds > 0)
    s << " (and " << build_seconds << " s building the vocabularies, " << head_seconds << " s fitting the head)";
  s << "\n";
  if (!epoch_loss.empty())
    s << "loss: first epoch " << epoch_loss.front() << ", last epoch " << epoch_loss.back() << "\n";
  return s.str();
}

Status WideDeepModel::Impl::Fit(const ExampleSet& set, std::span<const size_t> rows, TrainSummary* summary,
                                const EpochCallback& on_epoch) {
  const auto start = std::chrono::steady_clock::now();
  std::mt19937_64 rng(options.seed);
  if (!warm_start) net.Init(Shape(), rng);
  const size_t N = rows.size();

  // Encode every training row once; batches gather from these.
  EncodedBatch<float> all;
  CAGE_RETURN_IF_ERROR(Encode(set, rows, &all));
  // Per training row: its object's row in `all`'s unique-object arrays.
  const Eigen::Index U_all = all.objects();
  const int K = static_cast<int>(groups.size());
  // Objects with the same inputs to the object path (the same (affordance, material) parts in
  // the same order and the same dense row) get the same object embedding: a batch encodes each
  // such signature once, so its cost per row does not grow with the number of objects (a batch
  // of 128 rows held ~106 distinct objects of SG14000-R x10's 320, which are 24 signatures;
  // docs/service.md).
  const std::vector<int> signature = internal::ObjectSignatures(all);
  std::vector<int> representative;  // signature -> its first object in `all`
  for (Eigen::Index u = 0; u < U_all; ++u)
    if (signature[u] == static_cast<int>(representative.size())) representative.push_back(static_cast<int>(u));

  std::vector<Mat<float>> grads(net.params.size()), m(net.params.size()), v(net.params.size());
  for (size_t i = 0; i < net.params.size(); ++i) {
    grads[i].setZero(net.params[i].rows(), net.params[i].cols());
    m[i] = grads[i];
    v[i] = grads[i];
  }
  std::vector<size_t> order(N);
  std::iota(order.begin(), order.end(), size_t{0});
  const int B = options.batch_size;
  EncodedBatch<float> batch;
  ForwardCache<float> cache;
  Mat<float> dlogits;
  std::vector<int> local(representative.size(), -1);  // signature -> its row in the batch
  std::vector<int> used_signatures;
  const uint32_t oov_threshold = static_cast<uint32_t>(options.oov_rate * 65536.0);
  const bool oov = oov_threshold > 0;
  const uint32_t class_oov_threshold =
      static_cast<uint32_t>(std::min(65536.0, options.class_oov_rate * 65536.0));
  const bool class_oov = class_oov_threshold > 0 && FieldUsed(internal::kClass);
  double b1t = 1.0, b2t = 1.0;
  if (summary) {
    summary->examples = N;
    summary->parameters = net.ParameterCount();
    summary->epoch_loss.clear();
  }
  int epochs = options.epochs;
  if (options.min_steps > 0 && N > 0) {
    const size_t batches = (N + static_cast<size_t>(B) - 1) / static_cast<size_t>(B);
    epochs = std::max<int>(epochs, static_cast<int>((static_cast<size_t>(options.min_steps) + batches - 1) / batches));
  }
  // The shuffled rows are read at random: on a large set each is a cache (and TLB) miss, so the
  // next batch's rows are fetched while this one is computed.
  auto prefetch = [&all](size_t r) {
    const auto lines = [](const void* p, size_t bytes) {
      const uintptr_t begin = reinterpret_cast<uintptr_t>(p), end = begin + bytes;
      for (uintptr_t line = begin & ~uintptr_t{63}; line < end; line += 64)
        __builtin_prefetch(reinterpret_cast<const void*>(line));
    };
    const Eigen::Index i = static_cast<Eigen::Index>(r);
    lines(all.cat.row(i).data(), sizeof(int) * static_cast<size_t>(all.cat.cols()));
    lines(all.sem.row(i).data(), sizeof(int) * static_cast<size_t>(all.sem.cols()));
    lines(all.wide.row(i).data(), sizeof(int) * static_cast<size_t>(all.wide.cols()));
    if (all.grasp_dense.cols() > 0)
      lines(all.grasp_dense.row(i).data(), sizeof(float) * static_cast<size_t>(all.grasp_dense.cols()));
    __builtin_prefetch(&all.labels[r]);
    __builtin_prefetch(&all.object[r]);
  };
  for (int epoch = 1; epoch <= epochs; ++epoch) {
    std::shuffle(order.begin(), order.end(), rng);
    double epoch_loss = 0.0;
    for (size_t i = 0; i < std::min<size_t>(B, N); ++i) prefetch(order[i]);
    for (size_t s = 0; s < N; s += B) {
      const Eigen::Index n = static_cast<Eigen::Index>(std::min<size_t>(B, N - s));
      for (size_t i = s + B; i < std::min<size_t>(s + 2 * static_cast<size_t>(B), N); ++i) prefetch(order[i]);
      // Gather the batch.
      batch.cat.resize(n, kFieldCount);
      batch.sem.resize(n, kSemanticCount);
      batch.wide.resize(n, K);
      batch.object.resize(n);
      batch.labels.resize(n);
      batch.grasp_dense.resize(n, all.grasp_dense.cols());
      used_signatures.clear();
      for (Eigen::Index i = 0; i < n; ++i) {
        const Eigen::Index r = static_cast<Eigen::Index>(order[s + i]);
        batch.cat.row(i) = all.cat.row(r);
        batch.sem.row(i) = all.sem.row(r);
        batch.wide.row(i) = all.wide.row(r);
        batch.labels[i] = all.labels[r];
        if (all.grasp_dense.cols() > 0) batch.grasp_dense.row(i) = all.grasp_dense.row(r);
        const int sig = signature[all.object[r]];
        if (local[sig] < 0) {
          local[sig] = static_cast<int>(used_signatures.size());
          used_signatures.push_back(sig);
        }
        batch.object[i] = local[sig];
        if (oov || class_oov) {
          // Feature-level dropout to OOV trains the OOV embeddings and wide weights.
          uint64_t bits = rng();
          bool changed = false;
          for (int f = 0; f < kFieldCount; ++f, bits >>= 12)
            if ((bits & 0xfff) < (oov_threshold >> 4)) {
              batch.cat(i, f) = 0;
              changed = true;
            }
          if (class_oov && batch.cat(i, internal::kClass) != 0 && (rng() & 0xffff) < class_oov_threshold) {
            batch.cat(i, internal::kClass) = 0;
            changed = true;
          }
          if (changed) {
            int ids[kAllFields];
            for (int f = 0; f < kFieldCount; ++f) ids[f] = batch.cat(i, f);
            for (int f = kFieldCount; f < kAllFields; ++f) ids[f] = batch.sem(i, f - kFieldCount);
            WideIds(ids, batch.wide.row(i).data());
          }
        }
      }
      const Eigen::Index U = static_cast<Eigen::Index>(used_signatures.size());
      batch.part_offsets.assign(1, 0);
      batch.object_dense.resize(U, all.object_dense.cols());
      int P = 0;
      for (int sig : used_signatures) P += all.part_offsets[representative[sig] + 1] - all.part_offsets[representative[sig]];
      batch.parts.resize(P, 2);
      int p = 0;
      for (Eigen::Index u = 0; u < U; ++u) {
        const int sig = used_signatures[u], o = representative[sig];
        for (int q = all.part_offsets[o]; q < all.part_offsets[o + 1]; ++q, ++p) batch.parts.row(p) = all.parts.row(q);
        batch.part_offsets.push_back(p);
        if (all.object_dense.cols() > 0) batch.object_dense.row(u) = all.object_dense.row(o);
        local[sig] = -1;
      }

      net.Forward(batch, &rng, &cache);
      const float loss = internal::CrossEntropy(cache.probs, batch.labels, &dlogits);
      epoch_loss += double(loss) * n;
      for (Mat<float>& g : grads) g.setZero();
      net.Backward(batch, cache, dlogits, &grads);

      // Adam (bias-corrected, as in Kingma & Ba / PyTorch).
      b1t *= options.beta1;
      b2t *= options.beta2;
      const float lr = static_cast<float>(options.learning_rate / (1.0 - b1t));
      const float c2 = static_cast<float>(1.0 / std::sqrt(1.0 - b2t));
      const float beta1 = static_cast<float>(options.beta1), beta2 = static_cast<float>(options.beta2);
      const float eps = static_cast<float>(options.epsilon), wd = static_cast<float>(options.weight_decay);
      for (size_t i = 0; i < net.params.size(); ++i) {
        const Eigen::Index len = net.params[i].size();
        if (len == 0) continue;
        if (wd > 0 && !internal::IsBias(static_cast<int>(i))) grads[i] += wd * net.params[i];
        float* __restrict w = net.params[i].data();
        const float* __restrict g = grads[i].data();
        float* __restrict mi = m[i].data();
        float* __restrict vi = v[i].data();
        for (Eigen::Index k = 0; k < len; ++k) {  // one fused, vectorised pass
          mi[k] = beta1 * mi[k] + (1 - beta1) * g[k];
          vi[k] = beta2 * vi[k] + (1 - beta2) * g[k] * g[k];
          w[k] -= lr * mi[k] / (std::sqrt(vi[k]) * c2 + eps);
        }
      }
    }
    epoch_loss /= std::max<size_t>(1, N);
    if (!std::isfinite(epoch_loss))  // a diverged model would rank every grasp with NaN
      return FailedPreconditionError("training diverged at epoch " + std::to_string(epoch) +
                                     ": the loss is not finite (try a lower learning_rate)");
    if (summary) summary->epoch_loss.push_back(epoch_loss);
    if (on_epoch) on_epoch(epoch, epoch_loss);
  }
  if (summary) {
    summary->epochs = epochs;
    summary->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  net.PrepareInference();
  {
    std::lock_guard<std::mutex> lock(attribution_mu);
    attribution_net.reset();  // made again from the new weights on the next attribution
  }
  return Status::Ok();
}

StatusOr<std::unique_ptr<WideDeepModel>> WideDeepModel::Train(const ExampleSet& set, std::span<const size_t> rows,
                                                              const ModelOptions& options, TrainSummary* summary,
                                                              const EpochCallback& on_epoch,
                                                              const ClassAgnosticHead* fitted_head) {
  CAGE_RETURN_IF_ERROR(options.Validate());
  if (fitted_head && !(options.class_agnostic_head && fitted_head->options() == options.head))
    return InvalidArgumentError("the fitted class-agnostic head was fitted with other options than the model's");
  if (rows.empty()) return InvalidArgumentError("no training rows");
  for (size_t r : rows)
    if (r >= set.examples.size())
      return InvalidArgumentError("training row " + std::to_string(r) + " out of range (" +
                                  std::to_string(set.examples.size()) + " examples)");
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  impl->options.features = set.options;
  if (options.invariant_geometry) impl->options.site_geometry = true;  // the site stands in for the position
  // Ranking walks the grasp-site facts only for a model that reads them.
  impl->options.features.grasp_semantics = impl->options.grasp_semantics || impl->options.site_geometry;
  const auto build_start = std::chrono::steady_clock::now();
  CAGE_RETURN_IF_ERROR(impl->Build(set, rows));
  if (summary) summary->build_seconds = SecondsSince(build_start);
  // As a loaded model reports it: only a descriptor the walk found can be left unread.
  impl->options.ignore_object_descriptor &= impl->object_std.dim() > 0;
  CAGE_RETURN_IF_ERROR(impl->Fit(set, rows, summary, on_epoch));
  if (fitted_head) {
    impl->head = *fitted_head;
  } else if (options.class_agnostic_head) {
    const auto head_start = std::chrono::steady_clock::now();
    CAGE_ASSIGN_OR_RETURN(ClassAgnosticHead head, ClassAgnosticHead::Fit(set, rows, options.head));
    impl->head = std::move(head);
    if (summary) summary->head_seconds = SecondsSince(head_start);
  }
  return std::unique_ptr<WideDeepModel>(new WideDeepModel(std::move(impl)));
}

StatusOr<std::unique_ptr<WideDeepModel>> WideDeepModel::ContinueTraining(const WideDeepModel& from, const ExampleSet& set,
                                                                         std::span<const size_t> rows,
                                                                         const WarmStartOptions& warm,
                                                                         TrainSummary* summary) {
  if (warm.epochs < 1) return InvalidArgumentError("warm start: epochs must be at least 1");
  if (!(warm.learning_rate > 0)) return InvalidArgumentError("warm start: learning_rate must be positive");
  if (rows.empty()) return InvalidArgumentError("no training rows");
  for (size_t r : rows)
    if (r >= set.examples.size())
      return InvalidArgumentError("training row " + std::to_string(r) + " out of range (" +
                                  std::to_string(set.examples.size()) + " examples)");
  // A deep copy through the model file: vocabulary, standardisation, groups and weights.
  CAGE_ASSIGN_OR_RETURN(std::unique_ptr<WideDeepModel> copy, Deserialize(from.Serialize()));
  Impl& impl = *copy->impl_;
  impl.options.epochs = warm.epochs;
  impl.options.min_steps = 0;
  impl.options.learning_rate = warm.learning_rate;
  impl.options.seed = warm.seed;
  impl.warm_start = true;
  CAGE_RETURN_IF_ERROR(impl.Fit(set, rows, summary, {}));
  impl.warm_start = false;
  if (impl.head) {  // refitted on the same rows: cheap, and a taught label reaches it at once
    CAGE_ASSIGN_OR_RETURN(ClassAgnosticHead head, ClassAgnosticHead::Fit(set, rows, impl.head->options()));
    impl.head = std::move(head);
  }
  return copy;
}

StatusOr<std::unique_ptr<WideDeepModel>> WideDeepModel::Train(const ExampleSet& set, const ModelOptions& options,
                                                              TrainSummary* summary, const EpochCallback& on_epoch) {
  std::vector<size_t> rows(set.size());
  std::iota(rows.begin(), rows.end(), size_t{0});
  return Train(set, rows, options, summary, on_epoch);
}

}  // namespace cage::embeddings
