// A ranked grasp's explanation trace (Trace): its summary line, OOV and missing-descriptor steps,
// its facts, the wide terms, the deep part, each part's effect and the precedents; the context
// steps shared by a reply's grasps, the unfamiliar and reject steps.
#include "cage/embeddings/ranker.h"

#include <algorithm>
#include <charconv>
#include <cstring>
#include <span>
#include <string>

#include "cage/kg/format.h"
#include "cage/kg/grasp_semantics.h"

#include "ranker_internal.h"

namespace cage::embeddings {

std::string Ranker::Impl::SitePhrase(const GraspFeatures& g, const ObjectFeatures& o) {
  if (g.approach.empty() && g.region.empty() && g.protrusion.empty() && g.along.empty()) return "";
  return kg::DescribeGraspSite({.approach = g.approach, .region = g.region, .protrusion = g.protrusion,
                                .along = g.along, .upright = o.upright, .footprint = o.footprint,
                                .containment = o.containment, .size = o.size});
}

namespace {
// A step appended to a trace while it has room (RequestLimits::kMaxTraceSteps).
void AddStep(ExplanationTrace* t, const TraceStep& step) {
  if (t->steps.size() < RequestLimits::kMaxTraceSteps) t->steps.push_back(step);
}

// A float vector of a fact in words: its entries named where the layout is known (the SG14000
// grasp and object descriptors, cage:siteGeometry), never "vec[98]". Written into the reply's
// text in one piece (a traced rank writes one per grasp).
std::string_view VectorWords(const std::vector<float>& v, TraceWriter& w) {
  using V = std::string_view;
  const size_t n = v.size();
  char count[2][24];  // n and n - 5 in decimal
  auto decimal = [&](int k, size_t value) {
    return V(count[k], static_cast<size_t>(std::to_chars(count[k], count[k] + 24, value).ptr - count[k]));
  };
  if (n == kg::kSiteGeometrySize) {  // cage:siteGeometry, or a 5-entry grasp descriptor (SG14000's geometry)
    const FixedDigits a(v[0], 2), b(v[1], 2), c(v[2], 2), d(v[3], 2), e(v[4], 2);
    return w.Cat({"5 values (as the grasp's site: height ", a, ", opening angle ", b, ", |along| ", c, ", |across| ", d,
                  ", towards the wide end ", e, "; as an SG14000 grasp descriptor: position ", a, " / ", b, " / ", c,
                  " along the extents, opening angle ", d, ", opening distance ", e, ")"});
  }
  if (n == 6) {
    const FixedDigits a(v[0], 2), b(v[1], 2), c(v[2], 2), d(v[3], 2), e(v[4], 2), f(v[5], 2);
    return w.Cat({"6 shape values (spherical ", a, ", cylindrical ", b, ", elongatedness ", c, " and ", d, ", volume ", e,
                  " cm3, opening ", f, ")"});
  }
  if (n > 5) {
    const FixedDigits a(v[0], 2), b(v[1], 2), c(v[2], 2), d(v[3], 2), e(v[4], 2);
    return w.Cat({decimal(0, n), " values (SG14000 grasp layout: position ", a, " / ", b, " / ", c,
                  " along the extents, opening angle ", d, ", opening distance ", e, ", then ", decimal(1, n - 5),
                  " image-patch features)"});
  }
  return w.Cat({decimal(0, n), " values"});
}
}  // namespace

TraceStep Ranker::Impl::DeepStep(const ScoreBreakdown& b, TraceWriter& w) {
  const double deep_margin = b.deep_logits(2) - 0.5 * (b.deep_logits(0) + b.deep_logits(1));
  const double wide_margin = b.wide_logits(2) - 0.5 * (b.wide_logits(0) + b.wide_logits(1));
  const std::string_view text = w.OnceWritten(w.deep_steps, NumbersKey(deep_margin, wide_margin), [&] {
    return w.Cat({"deep part ", FixedDigits(deep_margin, 2, true), ", wide part ", FixedDigits(wide_margin, 2, true),
                  " (logit(suitable) - mean(other logits))"});
  });
  return {w.deep, w.deep, w.vs_others, {}, deep_margin, text};
}

std::string_view Ranker::Impl::TermText(const kg::Term& t, TraceWriter& w, TraceWriter::Last* last) {
  if (t.kind() == kg::TermKind::kFloatVector) return VectorWords(t.vector(), w);
  if (!t.is_iri()) return w.Add(t.ToCompact());
  const std::string_view iri = t.text();
  if (last->valid && last->key == iri) return last->text;
  const std::string_view text = w.OnceWritten(w.terms, iri, [&] {
    // An IRI without ':' (a request's own node: "g3", "handle") is none of the prefixed
    // namespaces, so ToCompact() gives "<iri>": written in place.
    return iri.find(':') == std::string_view::npos ? w.Cat({"<", iri, ">"}) : w.Add(t.ToCompact());
  });
  *last = {true, 0, iri, text};
  return text;
}

TraceStep Ranker::Impl::FactStep(const kg::Statement& st, TraceWriter& w) {
  const int origin_id = static_cast<int>(st.provenance.origin);
  const std::string& source = st.provenance.source;
  TraceWriter::Last& last = w.last_fact[3];
  std::string_view provenance;
  if (last.valid && last.origin == origin_id && last.key == source) {
    provenance = last.text;
  } else {
    const std::string_view origin = kg::OriginName(st.provenance.origin);
    provenance = w.Once(w.provenances, std::pair<int, std::string_view>(origin_id, source), [&] {
      return source.empty() ? std::string(origin) : std::string(origin) + " (" + source + ")";
    });
    last = {true, origin_id, source, provenance};
  }
  return {w.fact, TermText(st.subject, w, &w.last_fact[0]), TermText(st.predicate, w, &w.last_fact[1]),
          TermText(st.object, w, &w.last_fact[2]), 0.0, provenance};
}

std::vector<TraceStep> Ranker::Impl::ContextSteps(const Scored& s, const RankRequest& request, TraceWriter& w) const {
  std::vector<TraceStep> steps;
  steps.reserve(std::min(s.set().context_facts, kMaxContextFacts) + 1);
  for (size_t i = 0; i < s.set().context_facts && i < kMaxContextFacts; ++i) steps.push_back(FactStep(s.set().facts[i], w));
  if (s.rejected) steps.push_back(RejectStep(request, w));
  AddUnfamiliarSteps(s, request, w, &steps);
  return steps;
}

void Ranker::Impl::AddUnfamiliarSteps(const Scored& s, const RankRequest& request, TraceWriter& w, std::vector<TraceStep>* steps) const {
  for (const auto& [field, value] : s.unfamiliar) {
    const std::string_view v = w.Add(value);
    std::string_view how;
    if (field == "class" && model->class_agnostic_head()) {
      const ClassAgnosticHead& head = *model->class_agnostic_head();
      auto it = head.class_contexts().find(value);
      const int seen = it == head.class_contexts().end() ? 0 : it->second;
      how = w.Cat({"p(suitable) from the class-agnostic head, which never reads the class: a logistic regression over "
                   "the task x the grasp's site in the object's own frame and the object's shape, calibrated on "
                   "classes left out in training (",
                   w.Add(std::to_string(seen)), " labelled contexts of it, fewer than ",
                   w.Add(std::to_string(head.options().min_class_contexts)), ")"});
    } else if (field == "class") {
      how = "scored without it: the class's learned out-of-vocabulary entry, and what transfers (the parts' "
            "affordances and materials, the task and state, the grasp's site and geometry)";
    }
    else if (field == "affordance")
      how = "a part affordance the model never saw and the graph's affordance ontology does not map to one it "
            "did: the part is read as out-of-vocabulary";
    else
      how = "never in the model's training data: read as out-of-vocabulary";
    steps->push_back({w.unfamiliar, w.Add(field), w.model, v, 0.0, w.Cat({field, " '", v, "' is unfamiliar: ", how})});
  }
  if (s.reject_withheld) steps->push_back(RejectStep(request, w, /*withheld=*/true));
}

TraceStep Ranker::Impl::RejectStep(const RankRequest& request, TraceWriter& w, bool withheld) {
  const FixedDigits threshold(request.reject_threshold, 3);
  return {w.reject, w.context, w.reject_threshold, w.Add(threshold), request.reject_threshold,
          w.Cat({"every grasp has p(suitable) below ", threshold,
                 withheld ? ", but the context is unfamiliar to the model: not rejected on unfamiliarity alone"
                          : ": the context is rejected"})};
}

ExplanationTrace Ranker::Impl::Trace(const Scored& s, size_t row, const ScoreBreakdown& b, const Attribution& a,
                                     const RankRequest& request, bool full, PrecedentSearch* search, TraceWriter& w,
                                     const Versus* versus, const std::vector<TraceStep>* why, TraceShape* shape) const {
  const Example& e = s.set().examples[row];
  const GraspFeatures& g = s.set().grasp_of(row);
  const ObjectFeatures& o = s.set().object_of(row);
  PrecedentSearch::Result& found = FindPrecedents(s.set(), row, search);
  const std::vector<size_t>& precedents = found.rows;
  if (!found.traced) PrecedentSteps(&found, full, w);
  const int suitable = found.suitable;
  // The strings of the set and the breakdown that repeat across grasps, once per reply.
  auto name = [&](std::string_view v) { return w.Name(v); };

  ExplanationTrace t;
  // Where the grasp sits, in the class-agnostic terms that carry to new object classes.
  const std::string site_phrase = SitePhrase(g, o);
  const std::string_view site = site_phrase.empty() ? std::string_view() : w.Add(site_phrase);
  // The summary line; it quotes the strongest wide term and the top part.
  {
    const bool material = !g.material.empty(), wide = !b.wide_terms.empty(), top = !b.parts.empty();
    const bool any = !precedents.empty(), oov = !b.oov.empty();
    const FixedDigits p(b.probabilities(kColSuitable), 2);
    const FixedDigits top_delta(top ? b.parts.front().delta : 0.0, 2, true);
    using V = std::string_view;
    char digits[3][24];  // the three counts in decimal (to_chars: no locale, no allocation)
    auto count = [&](int k, bool shown, size_t value) {
      return shown ? V(digits[k], static_cast<size_t>(std::to_chars(digits[k], digits[k] + 24, value).ptr - digits[k])) : V();
    };
    const V n_suitable = count(0, any, static_cast<size_t>(suitable)), n_all = count(1, any, precedents.size()),
            n_oov = count(2, oov, b.oov.size());
    const V noun = o.object_class.empty() ? V("object") : V(o.object_class);
    // The top part by its kind and affordance ("the handle (grasp, ceramic)"), not its node id.
    V top_part;
    if (top) {
      const PartEffect& front = b.parts.front();
      V kind = front.affordance;
      for (const PartFeature& p : o.parts)
        if (p.part == front.part && !p.kind.empty()) kind = p.kind;
      top_part = w.Cat({"the ", kind.empty() ? V("part") : kind, " (", front.affordance, front.material.empty() ? "" : ", ",
                        front.material, ")"});
    }
    // "; +0.3 task×grasp_affordance=pour×handle", once per wide term of the reply.
    const V wide_part = !wide ? V() : w.OnceWritten(w.wide_summaries, KeyOf(b.wide_terms.front()), [&] {
      const WideTerm& front = b.wide_terms.front();
      return w.Cat({"; ", FixedDigits(front.weight, 1, true), " ", front.feature});
    });
    t.summary = w.Cat({g.affordance.empty() ? V("grasp ") : V(g.affordance), g.affordance.empty() ? V(g.grasp) : V(),
                       material ? " (" : "", g.material, material ? ")" : "", " on ", Article(e.state.empty() ? noun : V(e.state)), e.state,
                       e.state.empty() ? "" : " ", noun, " for ", e.task, ": p(suitable) ", p,
                       site.empty() ? "" : "; ", site,
                       wide_part, top ? "; top part " : "",
                       top ? V(top_part) : V(), top ? " " : "", top ? V(top_delta) : V(), any ? "; " : "",
                       n_suitable, any ? " of the " : "", n_all, any ? " most similar labelled grasps suitable" : "", oov ? "; " : "", n_oov,
                       oov ? " OOV" : "", s.rejected ? "; rejected" : ""});
  }
  size_t grasp_facts = 0;
  for (uint32_t fi : e.facts) grasp_facts += fi >= s.set().context_facts;
  t.steps.reserve(std::min(RequestLimits::kMaxTraceSteps,
                           b.oov.size() + b.missing.size() + (full ? std::min(s.set().context_facts, kMaxContextFacts) : 0) +
                               std::min(grasp_facts, kMaxGraspFacts) + b.wide_terms.size() + 2 + b.parts.size() +
                               found.step_count + 1 + (full ? kReasonSteps : kRankReasonSteps) + 1 +
                               (versus ? kContrastSteps + 1 : 0)));
  auto add = [&](const TraceStep& step) { AddStep(&t, step); };

  for (const std::string& f : b.oov) {
    const std::string_view object = w.Add(f);
    add({w.oov, w.model, w.vocabulary, object, 0.0,
         w.Cat({f, " is not in the model's vocabulary: its out-of-vocabulary embedding and wide weight were used"})});
  }
  const size_t own_begin = t.steps.size();
  OwnSteps(s, row, b, site, full, w, &t);
  const size_t tail_begin = t.steps.size();
  {  // why: the contrast with the other grasp, then the largest shares of the log-odds
    thread_local std::vector<TraceStep> own_why;
    if (!why) {
      own_why.clear();
      WhySteps(s.set(), row, a, versus, full, w, &own_why);
      why = &own_why;
    }
    for (const TraceStep& step : *why) add(step);
  }
  const size_t why_end = t.steps.size();
  if (b.class_agnostic) {  // the head's exact terms, then what the network alone said
    for (const WideTerm& term : b.wide_terms)
      add({w.wide, name(term.feature), w.head, {}, term.weight,
           w.Cat({FixedDigits(term.weight, 2, true), " to the class-agnostic head's logit(suitable)"})});
    add({w.head, w.head, w.model, {}, b.network_suitable,
         w.Cat({"scored by the class-agnostic head (the class is unfamiliar); the network alone gave p(suitable) ",
                FixedDigits(b.network_suitable, 3)})});
  }
  for (const WideTerm& term : b.class_agnostic ? std::span<const WideTerm>() : std::span<const WideTerm>(b.wide_terms)) {
    const std::string_view text = w.OnceWritten(w.wide_steps, KeyOf(term), [&] {
      return w.Cat({FixedDigits(term.weight, 2, true), " to logit(suitable) - mean(other logits)", term.oov ? " [OOV]" : ""});
    });
    add({w.wide, name(term.feature), w.vs_others, {}, term.weight, text});
  }
  size_t deep_at = TraceShape::kNone;
  if (!model->options().wide_only && !b.class_agnostic) {
    deep_at = t.steps.size();
    add(DeepStep(b, w));
  }
  for (const PartEffect& p : b.parts) {
    const std::string_view text = w.OnceWritten(w.part_steps, NumbersKey(p.p_suitable_without, p.delta), [&] {
      return w.Cat({"without this part p(suitable) = ", FixedDigits(p.p_suitable_without, 3), " (",
                    FixedDigits(-p.delta, 3, true), ")"});
    });
    const std::string_view* names = w.PartNames(p);
    add({w.part, names[0], names[1], names[2], p.delta, text});
  }
  for (size_t i = 0; i < found.step_count; ++i) add(found.steps[i]);
  if (!found.reusable) found.traced = false;
  if (full && s.rejected) add(RejectStep(request, w));
  t.text = w.shared();
  if (shape)
    *shape = {own_begin, tail_begin, why_end, deep_at, site,
              !full && found.reusable && !g.affordance.empty() && t.steps.size() < RequestLimits::kMaxTraceSteps};
  return t;
}

void Ranker::Impl::OwnSteps(const Scored& s, size_t row, const ScoreBreakdown& b, std::string_view site, bool full,
                            TraceWriter& w, ExplanationTrace* t) {
  const Example& e = s.set().examples[row];
  const GraspFeatures& g = s.set().grasp_of(row);
  for (const std::string& f : b.missing) {
    const std::string_view object = w.Add(f);
    AddStep(t, {w.oov, w.Name(g.grasp), w.descriptor, object, 0.0, w.Cat({f, " missing: replaced by the training mean"})});
  }
  if (full) {
    for (size_t i = 0; i < s.set().context_facts && i < kMaxContextFacts; ++i) AddStep(t, FactStep(s.set().facts[i], w));
  }
  if (!site.empty()) AddStep(t, {w.site, w.Name(g.grasp), w.cage_site, site, 0.0, site});
  size_t facts = 0;
  for (uint32_t fi : e.facts) {
    if (fi < s.set().context_facts) continue;
    if (facts++ >= kMaxGraspFacts) break;
    AddStep(t, FactStep(s.set().facts[fi], w));
  }
}

namespace {
// Equal text, the same storage first (the views of two rows' breakdowns into one set or model).
// Inlined: TraceAlike asks ~20 times per grasp, most of them of the same storage or of empty text.
[[gnu::always_inline]] inline bool SameText(std::string_view a, std::string_view b) {
  return a.size() == b.size() && (a.data() == b.data() || a.empty() || std::memcmp(a.data(), b.data(), a.size()) == 0);
}
}  // namespace

bool Ranker::Impl::TraceAlike(const Scored& s, size_t row, const ScoreBreakdown& b, size_t like_row,
                              const ScoreBreakdown& like_b) {
  // The breakdown as Trace reads it (its missing descriptors are the grasp's own steps, its
  // logits only its deep step, which SharedTrace writes for it), the numbers first: they tell
  // most rows apart.
  if (b.probabilities != like_b.probabilities || b.class_agnostic != like_b.class_agnostic ||
      b.network_suitable != like_b.network_suitable || b.wide_terms.size() != like_b.wide_terms.size() ||
      b.parts.size() != like_b.parts.size() || b.oov != like_b.oov)
    return false;
  for (size_t k = 0; k < b.wide_terms.size(); ++k) {
    const WideTerm &x = b.wide_terms[k], &y = like_b.wide_terms[k];
    if (x.weight != y.weight || x.oov != y.oov || !SameText(x.feature, y.feature)) return false;
  }
  for (size_t k = 0; k < b.parts.size(); ++k) {
    const PartEffect &x = b.parts[k], &y = like_b.parts[k];
    if (x.p_suitable_without != y.p_suitable_without || x.delta != y.delta || !SameText(x.part, y.part) ||
        !SameText(x.affordance, y.affordance) || !SameText(x.material, y.material))
      return false;
  }
  // What Trace reads of the row besides the breakdown (the summary, the site, the precedents).
  const ExampleSet& set = s.set();
  const Example &e = set.examples[row], &f = set.examples[like_row];
  const GraspFeatures &g = set.grasp_of(row), &h = set.grasp_of(like_row);
  return e.object == f.object && g.dense.empty() && h.dense.empty() && SameText(e.task, f.task) &&
         SameText(e.state, f.state) && SameText(g.affordance, h.affordance) && SameText(g.material, h.material) &&
         SameText(g.approach, h.approach) && SameText(g.region, h.region) && SameText(g.protrusion, h.protrusion) &&
         SameText(g.along, h.along);
}

ExplanationTrace Ranker::Impl::SharedTrace(const Scored& s, size_t row, const ScoreBreakdown& b,
                                           const ScoreBreakdown& like_b, const ExplanationTrace& like,
                                           const TraceShape& shape, const std::vector<TraceStep>& why,
                                           TraceWriter& w) const {
  constexpr size_t kMax = RequestLimits::kMaxTraceSteps;
  ExplanationTrace t;
  t.summary = like.summary;
  const std::vector<TraceStep>& steps = like.steps;
  size_t facts = 0;
  for (uint32_t fi : s.set().examples[row].facts) facts += fi >= s.set().context_facts;
  const size_t rest = steps.size() - shape.why_end;  // the wide, deep, part and precedent steps
  t.steps.reserve(std::min(kMax, shape.own_begin + b.missing.size() + 1 + std::min(facts, kMaxGraspFacts) + why.size() + rest));
  // The head fits (it did in `like`); the why and the rest as far as there is room, as AddStep would.
  t.steps.assign(steps.begin(), steps.begin() + static_cast<std::ptrdiff_t>(shape.own_begin));
  OwnSteps(s, row, b, shape.site, /*full=*/false, w, &t);
  auto append = [&](std::vector<TraceStep>::const_iterator from, size_t count) {
    const size_t room = kMax - std::min(kMax, t.steps.size());
    t.steps.insert(t.steps.end(), from, from + static_cast<std::ptrdiff_t>(std::min(room, count)));
  };
  append(why.begin(), why.size());
  const size_t rest_at = t.steps.size();
  append(steps.begin() + static_cast<std::ptrdiff_t>(shape.why_end), rest);
  // The deep step from this row's logits when they are not the like's (alike rows at other
  // places of a batch may differ in their last bits).
  if (shape.deep != TraceShape::kNone && rest_at + (shape.deep - shape.why_end) < t.steps.size() &&
      (b.deep_logits != like_b.deep_logits || b.wide_logits != like_b.wide_logits))
    t.steps[rest_at + (shape.deep - shape.why_end)] = DeepStep(b, w);
  t.text = w.shared();
  return t;
}

}  // namespace cage::embeddings
