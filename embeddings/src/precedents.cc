// Precedents: the labelled examples of the store, walked once (Precedents), indexed by their
// task, class, state and grasp affordance, searched for the grasps most like a ranked one
// (FindPrecedents), and what a trace quotes of them (PrecedentSteps).
#include "cage/embeddings/ranker.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "ranker_internal.h"

namespace cage::embeddings {

const ExampleRows& Ranker::Impl::Precedents() const {
  std::call_once(once_, [&] {
    if (precedent_walk) {  // a snapshot of the walk other rankers of the store share
      auto snapshot = precedent_walk->Snapshot(model->features());
      precedents_ = snapshot.ok() ? *snapshot : ExampleRows::Of({});
    } else {
      auto set = ExtractExamples(*store, model->features());
      precedents_ = ExampleRows::Of(set.ok() ? std::move(set).value() : ExampleSet{});
    }
    const ExampleRows& ps = *precedents_;
    // Each precedent's task, class and state as small ids, compared by FindPrecedents.
    precedent_context_.reserve(ps.size());
    auto intern = [](std::unordered_map<std::string_view, int>& m, std::string_view v) {
      return m.emplace(v, static_cast<int>(m.size())).first->second;
    };
    precedent_affordance_.reserve(ps.size());
    for (size_t r = 0; r < ps.size(); ++r) {
      precedent_context_.push_back({intern(context_ids_[0], ps.example(r).task),
                                    intern(context_ids_[1], ps.object_of(r).object_class),
                                    intern(context_ids_[2], ps.example(r).state)});
      const std::string& affordance = ps.grasp_of(r).affordance;
      precedent_affordance_.push_back(affordance.empty() ? -1 : intern(context_ids_[3], affordance));
    }
  });
  return *precedents_;
}

Ranker::Impl::PrecedentSearch::Result& Ranker::Impl::FindPrecedents(const ExampleSet& query, size_t row, PrecedentSearch* search) const {
  const ExampleRows& p = Precedents();
  const Example& q = query.examples[row];
  const GraspFeatures& qg = query.grasp_of(row);
  const ObjectFeatures& qo = query.object_of(row);
  if (!search->ready) {
    // The query's task, class and state as the precedents' ids (-1: no precedent has it).
    auto id = [](const std::unordered_map<std::string_view, int>& m, std::string_view v) {
      const auto it = m.find(v);
      return it == m.end() ? -1 : it->second;
    };
    search->context[0] = id(context_ids_[0], q.task);
    search->context[1] = id(context_ids_[1], qo.object_class);
    search->context[2] = id(context_ids_[2], q.state);
    search->context_score.clear();
    search->ready = true;
  }
  PrecedentSearch::ByAffordance& same = ForAffordance(qg.affordance, search);
  if (qg.dense.empty() && same.has_result) return same.result;
  std::vector<PrecedentSearch::Candidate>& top = search->top;
  top.clear();
  for (const uint32_t r : *same.best) {
    const GraspFeatures& g = p.grasp_of(r);
    double d = 0;
    if (g.dense.size() == qg.dense.size() && !g.dense.empty()) {
      for (size_t k = 0; k < g.dense.size(); ++k) {
        const double x = double(g.dense[k]) - qg.dense[k];
        if (std::isfinite(x)) d += x * x;
      }
    } else {
      d = 1e300;
    }
    top.push_back({d, r});
  }
  const size_t k = std::min(kPrecedents, top.size());
  std::partial_sort(top.begin(), top.begin() + k, top.end(),
                    [](const PrecedentSearch::Candidate& a, const PrecedentSearch::Candidate& b) {
                      return a.distance != b.distance ? a.distance < b.distance : a.row < b.row;
                    });
  PrecedentSearch::Result& out = qg.dense.empty() ? same.result : search->last;
  out.reusable = qg.dense.empty();
  if (out.reusable) same.has_result = true;
  out.rows.clear();
  for (size_t i = 0; i < k; ++i) out.rows.push_back(top[i].row);
  return out;
}

Ranker::Impl::PrecedentSearch::ByAffordance& Ranker::Impl::ForAffordance(std::string_view affordance_name, PrecedentSearch* search) const {
  for (PrecedentSearch::ByAffordance& entry : search->by_affordance)
    if (entry.affordance == affordance_name) return entry;
  // The grasp affordance as the precedents' id (-1: none has it; an empty one never matches).
  int affordance = -1;
  if (!affordance_name.empty())
    if (auto it = context_ids_[3].find(affordance_name); it != context_ids_[3].end()) affordance = it->second;
  PrecedentSearch::ByAffordance& entry = search->by_affordance.emplace_back();
  entry.affordance = affordance_name;
  // The best rows of this context and affordance: the ranker's once found (the precedents are
  // fixed), else found here and kept.
  const std::array<int, 4> key = {search->context[0], search->context[1], search->context[2], affordance};
  {
    std::lock_guard<std::mutex> lock(precedent_cache_mu_);
    if (auto it = best_precedents_.find(key); it != best_precedents_.end()) {
      entry.best = it->second;
      return entry;
    }
  }
  const std::vector<std::array<int, 3>>& contexts = precedent_context_;
  if (search->context_score.size() != contexts.size()) {
    search->context_score.resize(contexts.size());
    for (size_t r = 0; r < contexts.size(); ++r) {
      const std::array<int, 3>& c = contexts[r];
      search->context_score[r] = (c[0] == key[0] ? 8 : 0) + (c[1] == key[1] ? 2 : 0) + (c[2] == key[2] ? 1 : 0);
    }
  }
  auto rows = std::make_shared<std::vector<uint32_t>>();
  int best = 0;
  for (size_t r = 0; r < search->context_score.size(); ++r) {
    const int score = search->context_score[r] + (affordance >= 0 && precedent_affordance_[r] == affordance ? 4 : 0);
    if (score < best) continue;
    if (score > best) {
      best = score;
      rows->clear();
    }
    rows->push_back(static_cast<uint32_t>(r));
  }
  entry.best = rows;
  std::lock_guard<std::mutex> lock(precedent_cache_mu_);
  if (best_precedents_.size() >= kMaxBestPrecedents) best_precedents_.clear();
  best_precedents_.emplace(key, std::move(rows));
  return entry;
}

// A precedent's sentence: "labelled suitable for pour (hot) on a mug, grasp on handle". Written
// when a trace quotes it (a few rows per search), not for every row of the store at Warm.
std::shared_ptr<const std::string> Ranker::Impl::PrecedentSentence(size_t r) const {
  std::lock_guard<std::mutex> lock(precedent_cache_mu_);
  if (auto it = sentences_.find(r); it != sentences_.end()) return it->second;
  if (sentences_.size() >= kMaxSentences) sentences_.clear();
  const ExampleRows& ps = *precedents_;
  const Example& pe = ps.example(r);
  return sentences_[r] = std::make_shared<const std::string>(
             "labelled " + LabelName(pe.label) + " for " + pe.task + (pe.state.empty() ? "" : " (" + pe.state + ")") +
             " on " + WithArticle(ps.object_of(r).object_class) +
             (ps.grasp_of(r).affordance.empty() ? "" : ", grasp on " + ps.grasp_of(r).affordance));
}

void Ranker::Impl::PrecedentSteps(PrecedentSearch::Result* found, bool full, TraceWriter& w) const {
  const ExampleRows& ps = Precedents();
  found->suitable = 0;
  for (size_t r : found->rows) found->suitable += ps.example(r).label == 1;
  std::pair<size_t, int> shown[kPrecedentSteps];                  // (precedent row, count)
  std::shared_ptr<const std::string> sentences[kPrecedentSteps];  // of the shown rows
  size_t shown_count = 0;
  for (size_t i = 0; i < found->rows.size() && i < kPrecedentSteps; ++i) {
    const size_t r = found->rows[i];
    std::shared_ptr<const std::string> sentence = PrecedentSentence(r);
    const auto same = std::find_if(sentences, sentences + shown_count, [&](const std::shared_ptr<const std::string>& s) {
      return s == sentence || *s == *sentence;
    });
    if (!full && same != sentences + shown_count) ++shown[same - sentences].second;
    else {
      sentences[shown_count] = std::move(sentence);
      shown[shown_count++] = {r, 1};
    }
  }
  found->step_count = shown_count;
  for (size_t i = 0; i < shown_count; ++i) {
    // Plain variables, not a structured binding: clang 14 (the fuzz build) cannot capture one.
    const auto r = shown[i].first;
    const auto count = shown[i].second;
    const Example& pe = ps.example(r);
    const std::string& sentence = *sentences[i];
    const std::string_view context = w.Once(w.precedent_context, r, [&] { return std::string_view(pe.context); });
    const std::string_view grasp = w.Once(w.precedent_grasp, r, [&] { return std::string_view(ps.grasp_of(r).grasp); });
    const std::string_view text = w.Once(w.precedent_text, std::pair(r, count), [&] {
      return count > 1 ? sentence + " (x" + std::to_string(count) + ")" : sentence;
    });
    found->steps[i] = {w.precedent, context, grasp, w.Label(pe.label), double(pe.label), text};
  }
  found->traced = true;
}

}  // namespace cage::embeddings
