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
#include <set>
#include <vector>

#include "cage/api/teach.h"
#include "cage/datasets/metrics.h"
#include "cage/embeddings/features.h"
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
  return Status::Ok();
}

std::string RetrainSummary::ToString() const {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "%s %s: check-slice MAP %.4f vs %.4f of the serving %s (%zu contexts); %zu examples, %zu taught; "
                "extract %.0f ms, train %.0f ms, check %.0f ms, store %.0f ms, swap %.0f ms",
                accepted ? "accepted" : "REFUSED", version.c_str(), map_new, map_serving, serving.c_str(),
                holdout_contexts, examples, taught, extract_s * 1e3, train_s * 1e3, check_s * 1e3, store_s * 1e3,
                swap_s * 1e3);
  return buf;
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

StatusOr<RetrainSummary> RetrainOnce(kg::TripleStore& store, const embeddings::Ranker& serving,
                                     const RetrainOptions& options, kg::StoredModel* stored) {
  RetrainSummary summary;
  summary.serving = serving.version();
  const embeddings::WideDeepModel& from = *serving.shared_model();
  auto t = Clock::now();
  StatusOr<embeddings::ExampleSet> extracted = InternalError("not extracted");
  std::set<std::pair<std::string, std::string>> taught;  // (context, grasp) of taught labels
  {
    const auto reading = store.LockForReading();
    extracted = embeddings::ExtractExamples(store, from.features());
    for (const kg::Term& l : store.Subjects(vocab::Type(), vocab::Node(vocab::kLabel))) {
      if (!IsTaughtLabel(store, l)) continue;
      const auto c = store.Object(l, vocab::Node(vocab::kContextP));
      const auto g = store.Object(l, vocab::Node(vocab::kGraspP));
      if (c && g) taught.emplace(c->ToCompact(), g->ToCompact());
    }
  }
  if (!extracted.ok()) return extracted.status();
  const embeddings::ExampleSet& set = *extracted;
  if (set.size() == 0) return FailedPreconditionError("the graph holds no labels to train on");
  summary.extract_s = SecondsSince(t);

  // Held out: a fixed share of the contexts, by a hash of their node, none with a taught label.
  std::set<std::string> taught_contexts;
  for (const auto& tc : taught) taught_contexts.insert(tc.first);
  std::vector<size_t> train_rows, holdout_rows, holdout_contexts;
  const uint64_t cut = static_cast<uint64_t>(options.holdout * 1000.0);
  for (size_t c = 0; c < set.contexts.size(); ++c) {
    const embeddings::ContextGroup& g = set.contexts[c];
    const uint64_t h = std::strtoull(embeddings::ContentHash(g.context).substr(0, 8).c_str(), nullptr, 16) % 1000;
    const bool held = h < cut && !taught_contexts.count(g.context);
    if (held) holdout_contexts.push_back(c);
    for (size_t r : g.rows) {
      if (held) holdout_rows.push_back(r);
      // Every label is trained on, the check slice too: leaving it out made each warm start
      // forget it a little, and over successive retrainings (each checked against the one
      // before) the slice's MAP drifted down, 0.98 -> 0.95 in five teaches on SG14000-R.
      const bool is_taught = taught.count({set.examples[r].context, set.grasps[set.examples[r].grasp].grasp}) > 0;
      const int copies = is_taught ? options.taught_weight : 1;
      if (is_taught) ++summary.taught;
      for (int k = 0; k < copies; ++k) train_rows.push_back(r);
    }
  }
  summary.examples = set.size();
  summary.holdout_contexts = holdout_contexts.size();
  if (train_rows.empty()) return FailedPreconditionError("every label is held out: nothing to train on");

  t = Clock::now();
  CAGE_ASSIGN_OR_RETURN(
      std::unique_ptr<embeddings::WideDeepModel> model,
      embeddings::WideDeepModel::ContinueTraining(
          from, set, train_rows, {.epochs = options.epochs, .learning_rate = options.learning_rate, .seed = options.seed}));
  summary.train_s = SecondsSince(t);

  t = Clock::now();
  if (!holdout_rows.empty()) {
    CAGE_ASSIGN_OR_RETURN(Eigen::MatrixXd p_new, model->Predict(set, holdout_rows));
    CAGE_ASSIGN_OR_RETURN(Eigen::MatrixXd p_old, from.Predict(set, holdout_rows));
    summary.map_new = MeanAp(set, holdout_contexts, holdout_rows, p_new);
    summary.map_serving = MeanAp(set, holdout_contexts, holdout_rows, p_old);
  }
  summary.accepted = summary.map_new >= summary.map_serving - options.tolerance;
  summary.check_s = SecondsSince(t);

  t = Clock::now();
  const std::string bytes = model->Serialize();
  const auto now = std::chrono::system_clock::now();
  const int64_t now_ms = std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count();
  char description[384];
  std::snprintf(description, sizeof description,
                "%s by cage serve --retrain: warm start from %s, %d epochs, %zu examples (%zu taught, x%d); check-slice "
                "MAP %.4f vs %.4f serving (%zu contexts, tolerance %.3f)",
                summary.accepted ? "retrained" : "REFUSED", summary.serving.c_str(), options.epochs, summary.examples,
                summary.taught, options.taught_weight, summary.map_new, summary.map_serving, summary.holdout_contexts,
                options.tolerance);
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
    StatusOr<RetrainSummary> summary = RetrainOnce(store_, *live_.ranker(), options_, &stored);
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
