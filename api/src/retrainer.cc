// The retrainer of `cage serve` (cage/api/retrainer.h). RetrainOnce reads the graph under LockForReading
// (the follower and the teach thread may write meanwhile), trains outside it, and writes the
// model through PutModel (one transaction, durable like every batch).
#include "cage/api/retrainer.h"

#include <spdlog/spdlog.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cinttypes>
#include <cstdio>
#include <map>
#include <random>
#include <set>
#include <unordered_set>
#include <vector>

#include "cage/api/teach.h"
#include "cage/datasets/metrics.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/incremental_examples.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/model_registry.h"
#include "cage/embeddings/ranker.h"
#include "cage/kg/timing.h"
#include "cage/kg/vocabulary.h"

namespace cage::api {

namespace vocab = kg::vocab;
using Clock = std::chrono::steady_clock;

Status RetrainOptions::Validate() const {
  if (after_labels < 0) return InvalidArgumentError("--retrain-after: must be >= 0");
  if (every.count() < 0) return InvalidArgumentError("--retrain-every: must be >= 0");
  if (epochs < 1 || epochs > 1000) return InvalidArgumentError("--retrain-epochs: 1 to 1000");
  if (!(learning_rate > 0) || learning_rate > 1) return InvalidArgumentError("--retrain-learning-rate: in (0, 1]");
  if (taught_weight < 1 || taught_weight > 1000) return InvalidArgumentError("--retrain-taught-weight: 1 to 1000");
  if (!(holdout > 0) || !(holdout < 1)) return InvalidArgumentError("--retrain-holdout: in (0, 1)");
  if (!(tolerance >= 0) || tolerance > 1) return InvalidArgumentError("--retrain-tolerance: in [0, 1]");
  if (nice < 0 || nice > 19) return InvalidArgumentError("--retrain-nice: 0 to 19");
  if (bounded_steps < 1 || bounded_steps > 100000) return InvalidArgumentError("--retrain-bounded-steps: 1 to 100000");
  if (full_every < 0) return InvalidArgumentError("--retrain-full-every: must be >= 0");
  if (check_contexts < 1) return InvalidArgumentError("--retrain-check-contexts: must be >= 1");
  return Status::Ok();
}

std::string RetrainSummary::ToString() const {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "%s %s: check-slice MAP %.4f vs %.4f of the serving %s (%zu contexts); %zu examples, %zu taught; "
                "extract %.1f ms, train %.0f ms, check %.0f ms, store %.0f ms, swap %.0f ms",
                accepted ? "accepted" : "REFUSED", version.c_str(), map_new, map_serving, serving.c_str(),
                holdout_contexts, examples, taught, extract_s * 1e3, train_s * 1e3, check_s * 1e3, store_s * 1e3,
                swap_s * 1e3);
  std::string out = buf;
  if (bounded)
    out += fell_back ? "; bounded model refused, full warm start instead"
                     : "; bounded: " + std::to_string(trained_rows) + " rows (" + std::to_string(changed_rows) + " changed)";
  return out;
}

namespace {

// Mean average precision over `contexts` (suitable = relevant; a context without a suitable
// grasp has no AP and is skipped), from p(suitable) of `rows` (the rows of those contexts).
double MeanAp(const embeddings::ExampleSet& set, const std::vector<size_t>& contexts, const std::vector<size_t>& rows,
              const Eigen::MatrixXd& p) {
  std::map<size_t, size_t> position;  // row -> its row in p
  for (size_t i = 0; i < rows.size(); ++i) position[rows[i]] = i;
  double sum = 0;
  size_t n = 0;
  for (size_t c : contexts) {
    std::vector<double> scores;
    std::vector<bool> relevant;
    for (size_t r : set.contexts[c].rows) {
      scores.push_back(p(static_cast<Eigen::Index>(position[r]), embeddings::kColSuitable));
      relevant.push_back(set.examples[r].label == vocab::kSuitable);
    }
    if (auto ap = datasets::AveragePrecision(scores, relevant)) {
      sum += *ap;
      ++n;
    }
  }
  return n == 0 ? 0.0 : sum / static_cast<double>(n);
}

}  // namespace

// ---- What a retraining keeps -----------------------------------------------------------------

struct RetrainState::Impl {
  std::unique_ptr<embeddings::IncrementalExamples> examples;
  embeddings::FeatureOptions features;
  std::unordered_set<kg::TermId> taught_labels;  // rdf:type cage:Label nodes a teach wrote
  std::unordered_set<std::string> taught_contexts;  // contexts with a taught row (never in the check slice)
  int since_full = 0;       // bounded retrainings since the last full one
  bool need_full = false;   // the last run failed or was refused
  uint64_t runs = 0;

  bool Taught(size_t row) const {
    for (kg::TermId l : examples->labels_of(row))
      if (taught_labels.count(l)) return true;
    return false;
  }
  // Whether label `l` is a taught rdf:type cage:Label node (as RetrainOnce has always read it).
  static bool IsTaught(const kg::TripleStore& store, kg::TermId l) {
    const kg::Term& node = store.term(l);
    return store.Contains(node, vocab::Type(), vocab::Node(vocab::kLabel)) && IsTaughtLabel(store, node);
  }
  void Recheck(const kg::TripleStore& store, size_t row) {
    for (kg::TermId l : examples->labels_of(row)) {
      if (IsTaught(store, l)) taught_labels.insert(l);
      else taught_labels.erase(l);
    }
    if (Taught(row)) taught_contexts.insert(examples->set().examples[row].context);
  }
  void RecheckAll(const kg::TripleStore& store) {
    taught_labels.clear();
    taught_contexts.clear();
    for (size_t r = 0; r < examples->set().size(); ++r) Recheck(store, r);
  }

  // Brings the examples up to date (or walks them); @pre store.LockForReading() held.
  StatusOr<embeddings::ExampleUpdate> Update(const kg::TripleStore& store, const embeddings::FeatureOptions& wanted) {
    embeddings::ExampleUpdate update;
    if (!examples || !(features == wanted)) {
      CAGE_ASSIGN_OR_RETURN(examples, embeddings::IncrementalExamples::Extract(store, wanted, &update));
      features = wanted;
    } else {
      CAGE_ASSIGN_OR_RETURN(update, examples->Update(store));
    }
    if (update.full) RecheckAll(store);
    else
      for (size_t r : update.changed_rows) Recheck(store, r);
    return update;
  }
};

RetrainState::RetrainState() : impl_(std::make_unique<Impl>()) {}
RetrainState::~RetrainState() = default;

Status RetrainState::Prime(const kg::TripleStore& store, const embeddings::FeatureOptions& features) {
  const auto reading = store.LockForReading();
  return impl_->Update(store, features).status();
}

std::vector<size_t> BoundedTrainingRows(std::span<const size_t> changed, size_t rows, std::span<const size_t> pool, int steps,
                                        int batch, uint64_t seed, const std::function<int(size_t)>& copies) {
  std::vector<size_t> out;
  for (size_t r : changed)
    for (int k = 0, n = copies ? copies(r) : 1; k < n; ++k) out.push_back(r);
  const size_t want = static_cast<size_t>(std::max(0, steps)) * static_cast<size_t>(std::max(1, batch));
  const size_t n = pool.empty() ? rows : pool.size();
  if (n > 0) {
    std::mt19937_64 rng(seed);
    std::uniform_int_distribution<size_t> pick(0, n - 1);
    while (out.size() < want) out.push_back(pool.empty() ? pick(rng) : pool[pick(rng)]);
  }
  // In row order: training shuffles its batches anyway, and encoding consecutive rows of one
  // context reuses their vocabulary and cross lookups.
  std::sort(out.begin(), out.end());
  return out;
}

StatusOr<RetrainSummary> RetrainOnce(kg::TripleStore& store, const embeddings::Ranker& serving,
                                     const RetrainOptions& options, kg::StoredModel* stored) {
  RetrainState state;
  return RetrainOnce(store, serving, options, stored, &state);
}

StatusOr<RetrainSummary> RetrainOnce(kg::TripleStore& store, const embeddings::Ranker& serving,
                                     const RetrainOptions& options, kg::StoredModel* stored, RetrainState* state_in) {
  RetrainState::Impl& state = *state_in->impl_;
  RetrainSummary summary;
  summary.serving = serving.version();
  const embeddings::WideDeepModel& from = *serving.shared_model();
  auto t = Clock::now();
  embeddings::ExampleUpdate update;
  {
    const auto reading = store.LockForReading();
    auto updated = state.Update(store, from.features());
    if (!updated.ok()) {
      state.need_full = true;
      return updated.status();
    }
    update = std::move(updated).value();
  }
  summary.extraction = update.ToString();
  const embeddings::ExampleSet& set = state.examples->set();
  if (set.size() == 0) return FailedPreconditionError("the graph holds no labels to train on");
  summary.extract_s = SecondsSince(t);
  ++state.runs;
  // Bounded only when the change is known, and not when the schedule or a failure asks for a full pass.
  const bool bounded = options.bounded && !update.full && !state.need_full &&
                       !(options.full_every > 0 && state.since_full + 1 >= options.full_every);

  // Held out: a fixed share of the contexts, by a hash of their node, none with a taught label.
  std::vector<size_t> holdout_rows, holdout_contexts;
  std::vector<std::pair<uint64_t, size_t>> held;  // (hash, context)
  const uint64_t cut = static_cast<uint64_t>(options.holdout * 1000.0);
  for (size_t c = 0; c < set.contexts.size(); ++c) {
    const embeddings::ContextGroup& g = set.contexts[c];
    const uint64_t h = std::strtoull(embeddings::ContentHash(g.context).substr(0, 8).c_str(), nullptr, 16) % 1000;
    if (h < cut && !state.taught_contexts.count(g.context)) held.emplace_back(h, c);
  }
  if (bounded && held.size() > static_cast<size_t>(options.check_contexts)) {
    std::nth_element(held.begin(), held.begin() + options.check_contexts, held.end());
    held.resize(static_cast<size_t>(options.check_contexts));
    std::sort(held.begin(), held.end(), [](const auto& a, const auto& b) { return a.second < b.second; });
  }
  for (const auto& [h, c] : held) {
    holdout_contexts.push_back(c);
    for (size_t r : set.contexts[c].rows) holdout_rows.push_back(r);
  }
  summary.examples = set.size();
  summary.holdout_contexts = holdout_contexts.size();
  summary.changed_rows = update.changed_rows.size();

  // Every label is trained on, the check slice too: leaving it out made each warm start forget
  // it a little, and over successive retrainings (each checked against the one before) the
  // slice's MAP drifted down, 0.98 -> 0.95 in five teaches on SG14000-R.
  auto full_rows = [&] {
    std::vector<size_t> rows;
    summary.taught = 0;
    for (const embeddings::ContextGroup& g : set.contexts)
      for (size_t r : g.rows) {
        const bool is_taught = state.Taught(r);
        if (is_taught) ++summary.taught;
        for (int k = 0, n = is_taught ? options.taught_weight : 1; k < n; ++k) rows.push_back(r);
      }
    return rows;
  };
  auto check = [&](const embeddings::WideDeepModel& model) -> Status {
    const auto tc = Clock::now();
    if (!holdout_rows.empty()) {
      CAGE_ASSIGN_OR_RETURN(Eigen::MatrixXd p_new, model.Predict(set, holdout_rows));
      CAGE_ASSIGN_OR_RETURN(Eigen::MatrixXd p_old, from.Predict(set, holdout_rows));
      summary.map_new = MeanAp(set, holdout_contexts, holdout_rows, p_new);
      summary.map_serving = MeanAp(set, holdout_contexts, holdout_rows, p_old);
    }
    summary.accepted = summary.map_new >= summary.map_serving - options.tolerance;
    summary.check_s += SecondsSince(tc);
    return Status::Ok();
  };
  const embeddings::WarmStartOptions warm{.epochs = options.epochs, .learning_rate = options.learning_rate, .seed = options.seed};

  std::unique_ptr<embeddings::WideDeepModel> model;
  if (bounded) {
    t = Clock::now();
    summary.bounded = true;
    summary.taught = 0;
    for (size_t r : update.changed_rows) summary.taught += state.Taught(r);
    const std::vector<size_t> rows = BoundedTrainingRows(
        update.changed_rows, set.size(), {}, options.bounded_steps, from.options().batch_size, options.seed + state.runs,
        // Each changed row as often as a full warm start would show it.
        [&](size_t r) { return options.epochs * (state.Taught(r) ? options.taught_weight : 1); });
    summary.trained_rows = rows.size();
    CAGE_ASSIGN_OR_RETURN(model, embeddings::WideDeepModel::ContinueTraining(
                                     from, set, rows, {.epochs = 1, .learning_rate = options.learning_rate, .seed = options.seed + state.runs}));
    summary.train_s = SecondsSince(t);
    CAGE_RETURN_IF_ERROR(check(*model));
    if (!summary.accepted) summary.fell_back = true;  // a full warm start instead
  }
  if (!bounded || summary.fell_back) {
    t = Clock::now();
    const std::vector<size_t> train_rows = full_rows();
    if (train_rows.empty()) return FailedPreconditionError("every label is held out: nothing to train on");
    summary.trained_rows = train_rows.size();
    CAGE_ASSIGN_OR_RETURN(model, embeddings::WideDeepModel::ContinueTraining(from, set, train_rows, warm));
    summary.train_s += SecondsSince(t);
    summary.check_s = 0;
    CAGE_RETURN_IF_ERROR(check(*model));
  }
  if (summary.bounded && !summary.fell_back) ++state.since_full;
  else state.since_full = 0;
  state.need_full = !summary.accepted;

  t = Clock::now();
  const std::string bytes = model->Serialize();
  const auto now = std::chrono::system_clock::now();
  const int64_t now_ms = std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count();
  char description[384];
  std::snprintf(description, sizeof description,
                "%s by cage serve --retrain: warm start from %s, %s, %zu examples (%zu taught, x%d); check-slice "
                "MAP %.4f vs %.4f serving (%zu contexts, tolerance %.3f)",
                summary.accepted ? "retrained" : "REFUSED", summary.serving.c_str(),
                summary.bounded && !summary.fell_back
                    ? ("bounded: " + std::to_string(summary.trained_rows) + " rows, " + std::to_string(summary.changed_rows) + " changed").c_str()
                    : (std::to_string(options.epochs) + " epochs").c_str(),
                summary.examples, summary.taught, options.taught_weight, summary.map_new, summary.map_serving,
                summary.holdout_contexts, options.tolerance);
  CAGE_ASSIGN_OR_RETURN(*stored, store.PutModel(bytes, {.created_unix_ms = now_ms,
                                                        .description = description,
                                                        .activate = summary.accepted,
                                                        .by = "cage serve --retrain"}));
  summary.version = embeddings::ModelVersion{stored->id, embeddings::UtcTimestamp(std::chrono::system_clock::time_point(
                                                             std::chrono::milliseconds(stored->created_unix_ms)))}
                        .ToString();
  summary.store_s = SecondsSince(t);
  return summary;
}

// ---- The thread ----------------------------------------------------------------------------------

Retrainer::Retrainer(kg::TripleStore& store, const LiveRankerBackend& live, RetrainOptions options, Swap swap)
    : store_(store), live_(live), options_(std::move(options)), swap_(std::move(swap)) {
  thread_ = std::thread([this] { Run(); });
}

Retrainer::~Retrainer() { Stop(); }

void Retrainer::OnTaught() {
  std::lock_guard<std::mutex> lock(mu_);
  ++pending_labels_;
  if (options_.after_labels > 0 && pending_labels_ >= options_.after_labels) cv_.notify_all();
}

void Retrainer::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

size_t Retrainer::runs() const {
  std::lock_guard<std::mutex> lock(mu_);
  return runs_;
}

void Retrainer::Run() {
  if (options_.nice != 0 && setpriority(PRIO_PROCESS, static_cast<id_t>(syscall(SYS_gettid)), options_.nice) != 0)
    spdlog::warn("retraining thread: setpriority({}) failed; it runs at the serving threads' priority", options_.nice);
  // The examples walked once now, so that each retraining reads only what changed since.
  const auto walk_start = Clock::now();
  if (Status s = state_.Prime(store_, live_.ranker()->model().features()); !s.ok())
    spdlog::warn("retraining thread: cannot walk the store's examples yet: {}", s.ToString());
  else spdlog::info("retraining thread: primed (the examples walked in {:.2f} s)", SecondsSince(walk_start));  // cage bench scale waits for it
  primed_ = true;
  uint64_t trained_at_commit = store_.commit_number();
  auto next_timed = options_.every.count() > 0 ? Clock::now() + options_.every : Clock::time_point::max();
  std::unique_lock<std::mutex> lock(mu_);
  while (!stop_) {
    const bool by_count = options_.after_labels > 0 && pending_labels_ >= options_.after_labels;
    const bool by_time = Clock::now() >= next_timed;
    if (!by_count && !by_time) {
      if (next_timed == Clock::time_point::max()) cv_.wait(lock);
      else cv_.wait_until(lock, next_timed);
      continue;
    }
    if (by_time) next_timed = Clock::now() + options_.every;
    // By time only when the graph changed since the last training (labels from anywhere).
    if (!by_count && store_.commit_number() == trained_at_commit) continue;
    pending_labels_ = 0;
    lock.unlock();
    const uint64_t commit_before = store_.commit_number();
    const auto start = Clock::now();
    kg::StoredModel stored;
    StatusOr<RetrainSummary> summary = RetrainOnce(store_, *live_.ranker(), options_, &stored, &state_);
    // This run's own PutModel is one commit: not a reason to train again. Anything more was
    // committed by others meanwhile, and the next timed round trains on it.
    const uint64_t commit_after = store_.commit_number();
    trained_at_commit = commit_after - commit_before <= 1 ? commit_after : commit_before;
    if (summary.ok() && summary->accepted) {
      const auto t = Clock::now();
      if (Status s = swap_(stored); !s.ok()) {
        spdlog::warn("retrained {} but could not serve it: {}", summary->version, s.ToString());
      }
      summary->swap_s = SecondsSince(t);
    }
    if (!summary.ok()) spdlog::warn("retraining failed: {}", summary.status().ToString());
    else if (summary->accepted) spdlog::info("retrain {} ({:.0f} ms in all)", summary->ToString(), SecondsSince(start) * 1e3);
    else spdlog::warn("retrain {}: kept serving {}", summary->ToString(), summary->serving);
    lock.lock();
    ++runs_;
  }
}

}  // namespace cage::api
