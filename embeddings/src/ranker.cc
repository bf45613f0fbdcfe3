#include "cage/embeddings/ranker.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <map>
#include <mutex>
#include <numeric>

#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/kg/vocabulary.h"

namespace cage::embeddings {
namespace {

// Trace sizes. A ranked grasp of a Rank reply carries only its own steps, leaner than the
// full trace Explain returns: the context's facts go once into RankReply::context_steps, and
// alike precedents are merged into one step with their count.
constexpr size_t kMaxContextFacts = 24;
constexpr size_t kMaxGraspFacts = 8;
constexpr size_t kMaxWideSteps = 6;      // Explain
constexpr size_t kRankWideSteps = 3;     // each grasp of a Rank reply
constexpr size_t kPrecedents = 10;
constexpr size_t kPrecedentSteps = 5;

// printf("%+.*f") without printf: std::to_chars writes the same digits (as if by printf in
// the "C" locale) several times faster, and a trace formats a dozen numbers per grasp.
std::string Fixed(double v, int digits = 2, bool sign = false) {
  char buf[400];
  char* p = buf;
  if (sign && !std::signbit(v)) *p++ = '+';
  const auto r = std::to_chars(p, buf + sizeof buf, v, std::chars_format::fixed, digits);
  return std::string(buf, r.ec == std::errc() ? r.ptr : p);
}

// "a hot mug", "an empty bowl", "an object": the article a noun phrase takes.
std::string WithArticle(const std::string& phrase) {
  const char c = phrase.empty() ? 'x' : static_cast<char>(std::tolower(static_cast<unsigned char>(phrase[0])));
  return (c == 'a' || c == 'e' || c == 'i' || c == 'o' || c == 'u' ? "an " : "a ") + phrase;
}

std::string LabelName(int label) {
  return label > 0 ? "suitable" : (label < 0 ? "not suitable" : "neutral");
}

// A vocabulary value is acceptable when the graph has the node or the model knows the value.
Status CheckKnown(const kg::TripleStore& store, const WideDeepModel& model, std::string_view field,
                  const std::string& what, const std::string& value) {
  if (value.empty()) return Status::Ok();
  if (store.Lookup(kg::vocab::Node(value)) || model.InVocabulary(field, value)) return Status::Ok();
  return NotFoundError(what + ": unknown " + std::string(field) + " '" + value +
                       "' (neither in the graph nor in the model's vocabulary)");
}

}  // namespace

class Ranker::Impl {
 public:
  const kg::TripleStore* store = nullptr;
  std::shared_ptr<const WideDeepModel> model;

  // The labelled examples of the store, walked once on first use (precedents).
  const ExampleSet& Precedents() const {
    std::call_once(once_, [&] {
      auto set = ExtractExamples(*store, model->features());
      if (!set.ok()) return;
      precedents_ = std::move(set).value();
      // Each precedent's sentence, written once (a trace quotes the same few many times).
      const ExampleSet& ps = precedents_;
      precedent_text_.reserve(ps.size());
      for (size_t r = 0; r < ps.size(); ++r) {
        const Example& pe = ps.examples[r];
        precedent_text_.push_back("labelled " + LabelName(pe.label) + " for " + pe.task +
                                  (pe.state.empty() ? "" : " (" + pe.state + ")") + " on " +
                                  WithArticle(ps.object_of(r).object_class) +
                                  (ps.grasp_of(r).affordance.empty() ? "" : ", grasp on " + ps.grasp_of(r).affordance));
      }
    });
    return precedents_;
  }

  // Precedent search state shared by the grasps of one request: the part of each precedent's
  // score that depends only on the context, and the result for grasps without a descriptor
  // (which then depends only on the grasp's affordance).
  struct PrecedentSearch {
    bool ready = false;
    std::vector<int> context_score;
    std::map<std::string, std::vector<size_t>, std::less<>> by_affordance;
  };

  Status CheckVocabulary(const RankRequest& r) const {
    const WideDeepModel& m = *model;
    CAGE_RETURN_IF_ERROR(CheckKnown(*store, m, "task", "task", VocabularyName(r.task)));
    CAGE_RETURN_IF_ERROR(CheckKnown(*store, m, "state", "state", VocabularyName(r.state)));
    if (r.object.id.empty()) {
      CAGE_RETURN_IF_ERROR(CheckKnown(*store, m, "class", "object.class", VocabularyName(r.object.object_class)));
      CAGE_RETURN_IF_ERROR(CheckKnown(*store, m, "material", "object.material", VocabularyName(r.object.material)));
      for (size_t i = 0; i < r.object.parts.size(); ++i) {
        const std::string path = "object.parts[" + std::to_string(i) + "]";
        CAGE_RETURN_IF_ERROR(CheckKnown(*store, m, "affordance", path + ".affordance", VocabularyName(r.object.parts[i].affordance)));
        CAGE_RETURN_IF_ERROR(CheckKnown(*store, m, "material", path + ".material", VocabularyName(r.object.parts[i].material)));
      }
    }
    return Status::Ok();
  }

  struct Scored {
    ExampleSet set;
    Eigen::MatrixXd probs;
    std::vector<size_t> order;  // rows, best first
    bool rejected = false;
  };

  StatusOr<Scored> Score(const RankRequest& request) const {
    CAGE_RETURN_IF_ERROR(ValidateRankRequest(request));
    CAGE_RETURN_IF_ERROR(CheckVocabulary(request));
    Scored s;
    CAGE_ASSIGN_OR_RETURN(s.set, ExamplesFromRequest(*store, request, model->features()));
    CAGE_ASSIGN_OR_RETURN(s.probs, model->Predict(s.set));
    s.order.resize(s.set.size());
    std::iota(s.order.begin(), s.order.end(), size_t{0});
    std::stable_sort(s.order.begin(), s.order.end(), [&](size_t a, size_t b) {
      return s.probs(static_cast<Eigen::Index>(a), kColSuitable) > s.probs(static_cast<Eigen::Index>(b), kColSuitable);
    });
    s.rejected = !s.order.empty();
    for (size_t r = 0; r < s.set.size(); ++r)
      if (s.probs(static_cast<Eigen::Index>(r), kColSuitable) >= request.reject_threshold) s.rejected = false;
    return s;
  }

  RankedGrasp Ranked(const Scored& s, size_t position) const {
    const size_t row = s.order[position];
    RankedGrasp g;
    g.id = s.set.grasp_of(row).grasp;
    g.rank = static_cast<int>(position) + 1;
    g.p_not_suitable = s.probs(static_cast<Eigen::Index>(row), kColNotSuitable);
    g.p_neutral = s.probs(static_cast<Eigen::Index>(row), kColNeutral);
    g.p_suitable = s.probs(static_cast<Eigen::Index>(row), kColSuitable);
    return g;
  }

  static TraceStep FactStep(const kg::Statement& st) {
    return {"fact", st.subject.ToCompact(), st.predicate.ToCompact(), st.object.ToCompact(), 0.0,
            std::string(kg::OriginName(st.provenance.origin)) +
                (st.provenance.source.empty() ? "" : " (" + st.provenance.source + ")")};
  }

  // The steps shared by every grasp of the request: its context facts, then the reject rule.
  std::vector<TraceStep> ContextSteps(const Scored& s, const RankRequest& request) const {
    std::vector<TraceStep> steps;
    for (size_t i = 0; i < s.set.context_facts && i < kMaxContextFacts; ++i) steps.push_back(FactStep(s.set.facts[i]));
    if (s.rejected) steps.push_back(RejectStep(request));
    return steps;
  }

  static TraceStep RejectStep(const RankRequest& request) {
    return {"reject", "context", "reject_threshold", Fixed(request.reject_threshold, 3), request.reject_threshold,
            "every grasp has p(suitable) below " + Fixed(request.reject_threshold, 3) + ": the context is rejected"};
  }

  // The most similar labelled grasps of the graph: same task and grasp affordance first, then
  // class and state; ties broken by descriptor distance, then by row.
  std::vector<size_t> FindPrecedents(const ExampleSet& query, size_t row, PrecedentSearch* search) const {
    const ExampleSet& p = Precedents();
    const Example& q = query.examples[row];
    const GraspFeatures& qg = query.grasp_of(row);
    const ObjectFeatures& qo = query.object_of(row);
    if (!search->ready) {
      search->context_score.resize(p.size());
      for (size_t r = 0; r < p.size(); ++r) {
        const Example& e = p.examples[r];
        search->context_score[r] = (e.task == q.task ? 8 : 0) + (p.object_of(r).object_class == qo.object_class ? 2 : 0) +
                                   (e.state == q.state ? 1 : 0);
      }
      search->ready = true;
    }
    if (qg.dense.empty()) {
      if (auto it = search->by_affordance.find(qg.affordance); it != search->by_affordance.end()) return it->second;
    }
    struct Candidate {
      double distance;
      size_t row;
    };
    std::vector<Candidate> top;
    int best = 0;
    for (size_t r = 0; r < p.size(); ++r) {
      const GraspFeatures& g = p.grasp_of(r);
      const int score = search->context_score[r] + (!g.affordance.empty() && g.affordance == qg.affordance ? 4 : 0);
      if (score < best) continue;
      if (score > best) {
        best = score;
        top.clear();
      }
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
    std::partial_sort(top.begin(), top.begin() + k, top.end(), [](const Candidate& a, const Candidate& b) {
      return a.distance != b.distance ? a.distance < b.distance : a.row < b.row;
    });
    std::vector<size_t> out;
    for (size_t i = 0; i < k; ++i) out.push_back(top[i].row);
    if (qg.dense.empty()) search->by_affordance.emplace(qg.affordance, out);
    return out;
  }

  // One grasp's trace. `full` (Explain): the context's facts and the reject rule included,
  // every precedent its own step. Otherwise (Rank): only the grasp's own steps.
  StatusOr<ExplanationTrace> Trace(const Scored& s, size_t row, const RankRequest& request,
                                   bool full, PrecedentSearch* search) const {
    CAGE_ASSIGN_OR_RETURN(ScoreBreakdown b, model->Explain(s.set, row, full ? kMaxWideSteps : kRankWideSteps));
    ExplanationTrace t;
    t.steps.reserve(32);
    auto add = [&](TraceStep step) {
      if (t.steps.size() < RequestLimits::kMaxTraceSteps) t.steps.push_back(std::move(step));
    };
    const Example& e = s.set.examples[row];
    const GraspFeatures& g = s.set.grasp_of(row);
    const ObjectFeatures& o = s.set.object_of(row);

    for (const std::string& f : b.oov)
      add({"oov", "model", "vocabulary", f, 0.0,
           f + " is not in the model's vocabulary: its out-of-vocabulary embedding and wide weight were used"});
    for (const std::string& f : b.missing)
      add({"oov", g.grasp, "descriptor", f, 0.0, f + " missing: replaced by the training mean"});
    if (full) {
      for (size_t i = 0; i < s.set.context_facts && i < kMaxContextFacts; ++i) add(FactStep(s.set.facts[i]));
    }
    size_t facts = 0;
    for (uint32_t fi : e.facts) {
      if (fi < s.set.context_facts) continue;
      if (facts++ >= kMaxGraspFacts) break;
      add(FactStep(s.set.facts[fi]));
    }
    for (const WideTerm& w : b.wide_terms)
      add({"wide", w.feature, "suitable vs others", "", w.weight,
           Fixed(w.weight, 2, true) + " to logit(suitable) - mean(other logits)" + (w.oov ? " [OOV]" : "")});
    const double deep_margin = b.deep_logits(2) - 0.5 * (b.deep_logits(0) + b.deep_logits(1));
    const double wide_margin = b.wide_logits(2) - 0.5 * (b.wide_logits(0) + b.wide_logits(1));
    if (!model->options().wide_only)
      add({"deep", "deep", "suitable vs others", "", deep_margin,
           "deep part " + Fixed(deep_margin, 2, true) + ", wide part " + Fixed(wide_margin, 2, true) +
               " (logit(suitable) - mean(other logits))"});
    for (const PartEffect& p : b.parts)
      add({"part", p.part, p.affordance, p.material, p.delta,
           "without this part p(suitable) = " + Fixed(p.p_suitable_without, 3) + " (" + Fixed(-p.delta, 3, true) + ")"});
    const std::vector<size_t> precedents = FindPrecedents(s.set, row, search);
    const ExampleSet& ps = Precedents();
    int suitable = 0;
    // Rank: alike precedents (same text) become one step, "(xN)" appended; the first one's
    // context and grasp name it.
    std::vector<std::pair<size_t, int>> merged;  // (index into t.steps, count)
    for (size_t i = 0; i < precedents.size(); ++i) {
      const size_t r = precedents[i];
      const Example& pe = ps.examples[r];
      suitable += pe.label == 1;
      if (i >= kPrecedentSteps) continue;
      const std::string& text = precedent_text_[r];
      if (!full) {
        auto same = std::find_if(merged.begin(), merged.end(),
                                 [&](const auto& m) { return t.steps[m.first].text == text; });
        if (same != merged.end()) {
          ++same->second;
          continue;
        }
        if (t.steps.size() >= RequestLimits::kMaxTraceSteps) continue;
        merged.push_back({t.steps.size(), 1});
      }
      add({"precedent", pe.context, ps.grasp_of(r).grasp, LabelName(pe.label), double(pe.label), text});
    }
    for (const auto& [index, count] : merged)
      if (count > 1) t.steps[index].text += " (x" + std::to_string(count) + ")";
    if (full && s.rejected) add(RejectStep(request));

    // The summary line.
    std::string part = g.affordance.empty() ? "grasp " + g.grasp : g.affordance;
    const std::string material = g.material.empty() ? "" : " (" + g.material + ")";
    std::string line = part + material + " on " +
                       WithArticle((e.state.empty() ? "" : e.state + " ") + (o.object_class.empty() ? "object" : o.object_class)) +
                       " for " + e.task + ": p(suitable) " +
                       Fixed(b.probabilities(kColSuitable), 2);
    if (!b.wide_terms.empty()) line += "; " + Fixed(b.wide_terms.front().weight, 1, true) + " " + b.wide_terms.front().feature;
    if (!b.parts.empty()) line += "; top part " + b.parts.front().part + " " + Fixed(b.parts.front().delta, 2, true);
    if (!precedents.empty())
      line += "; " + std::to_string(suitable) + " of " + std::to_string(precedents.size()) + " precedents suitable";
    if (!b.oov.empty()) line += "; " + std::to_string(b.oov.size()) + " OOV";
    if (s.rejected) line += "; rejected";
    t.summary = std::move(line);
    return t;
  }

 private:
  mutable std::once_flag once_;
  mutable ExampleSet precedents_;
  mutable std::vector<std::string> precedent_text_;  // per row of precedents_
};

StatusOr<std::unique_ptr<Ranker>> Ranker::FromModelFile(const kg::TripleStore& store, const std::string& model_path) {
  auto model = WideDeepModel::Load(model_path);
  if (!model.ok()) return model.status();
  return FromModel(store, std::shared_ptr<const WideDeepModel>(std::move(model).value()));
}

StatusOr<std::unique_ptr<Ranker>> Ranker::FromModel(const kg::TripleStore& store,
                                                    std::shared_ptr<const WideDeepModel> model) {
  if (!model) return InvalidArgumentError("Ranker::FromModel: no model");
  auto impl = std::make_unique<Impl>();
  impl->store = &store;
  impl->model = std::move(model);
  return std::unique_ptr<Ranker>(new Ranker(std::move(impl)));
}

Ranker::Ranker(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Ranker::~Ranker() = default;

StatusOr<RankReply> Ranker::Rank(const RankRequest& request) const {
  CAGE_ASSIGN_OR_RETURN(Impl::Scored s, impl_->Score(request));
  RankReply reply;
  reply.rejected = s.rejected;
  size_t n = s.order.size();
  if (request.top_k > 0) n = std::min(n, static_cast<size_t>(request.top_k));
  if (request.explain) reply.context_steps = impl_->ContextSteps(s, request);
  reply.grasps.reserve(n);
  Impl::PrecedentSearch search;
  for (size_t i = 0; i < n; ++i) {
    RankedGrasp g = impl_->Ranked(s, i);
    if (request.explain) {
      CAGE_ASSIGN_OR_RETURN(g.trace, impl_->Trace(s, s.order[i], request, /*full=*/false, &search));
    }
    reply.grasps.push_back(std::move(g));
  }
  return reply;
}

StatusOr<RankedGrasp> Ranker::Explain(const RankRequest& request, std::string_view grasp_id) const {
  CAGE_ASSIGN_OR_RETURN(Impl::Scored s, impl_->Score(request));
  for (size_t i = 0; i < s.order.size(); ++i) {
    if (s.set.grasp_of(s.order[i]).grasp != grasp_id) continue;
    RankedGrasp g = impl_->Ranked(s, i);
    Impl::PrecedentSearch search;
    CAGE_ASSIGN_OR_RETURN(g.trace, impl_->Trace(s, s.order[i], request, /*full=*/true, &search));
    return g;
  }
  return NotFoundError("no grasp candidate '" + std::string(grasp_id) + "' in the request");
}

const WideDeepModel& Ranker::model() const { return *impl_->model; }

}  // namespace cage::embeddings
