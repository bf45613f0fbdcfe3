// The Ranker: a request scored in one pass (its own grasps or its stored object's, the walk
// of those kept per commit of the store), its grasps ordered best first, the reject rule and
// what was unfamiliar; Rank and Explain put the ranked grasps and their traces together.
#include "cage/embeddings/ranker.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <limits>
#include <numeric>
#include <optional>
#include <unordered_map>

#include "cage/embeddings/model_registry.h"
#include "cage/kg/format.h"
#include "cage/kg/vocabulary.h"

#include "features_internal.h"
#include "ranker_internal.h"

namespace cage::embeddings {

StatusOr<std::shared_ptr<const Ranker::Impl::StoredWalk>> Ranker::Impl::WalkStored(const RankRequest& request) const {
  const ObjectSpec& o = request.object;
  const bool keep = o.object_class.empty() && o.material.empty() && o.parts.empty() && o.descriptor.empty();
  // Request strings hold no NUL (ValidateRankRequest), so the key is unambiguous.
  std::string key;
  if (keep) {
    key.reserve(o.id.size() + request.task.size() + request.state.size() + 2);
    key.append(o.id).push_back('\0');
    key.append(request.task).push_back('\0');
    key.append(request.state);
  }
  const uint64_t commit = store->commit_number();
  if (keep) {
    std::lock_guard<std::mutex> lock(walks_mu_);
    auto it = walks_.find(key);
    if (it != walks_.end() && it->second->commit == commit) return it->second;
  }
  auto walk = std::make_shared<StoredWalk>();
  walk->commit = commit;
  std::vector<kg::TermId> nodes;
  CAGE_ASSIGN_OR_RETURN(walk->candidates, StoredGraspCandidates(*store, o.id, &nodes));
  RankRequest with_stored;
  with_stored.explain = true;  // kept for traced requests too: with every fact
  with_stored.task = request.task;
  with_stored.state = request.state;
  with_stored.object = o;
  // The walk reads the candidates from the request it is given (lent, not copied), and their
  // grasp nodes as StoredGraspCandidates found them.
  with_stored.grasps = std::move(walk->candidates);
  const WideDeepModel& m = *model;
  const Status walked = feature_walk::ExamplesFromRequest(
      *store, with_stored, m.features(),
      [&m](std::string_view field, std::string_view value) { return m.InVocabulary(field, value); }, nodes, &walk->set);
  walk->candidates = std::move(with_stored.grasps);
  CAGE_RETURN_IF_ERROR(walked);
  // Kept only when the store did not change while it was read (a walk across a commit is
  // this request's alone).
  if (keep && store->commit_number() == commit) {
    std::lock_guard<std::mutex> lock(walks_mu_);
    for (auto it = walks_.begin(); it != walks_.end();) it = it->second->commit != commit ? walks_.erase(it) : std::next(it);
    if (walks_.size() >= kMaxStoredWalks) walks_.clear();
    walks_[std::move(key)] = walk;
  }
  return std::shared_ptr<const StoredWalk>(std::move(walk));
}

Status Ranker::Impl::Score(const RankRequest& request, Scored* out) const {
  Scored& s = *out;
  s.walk.reset();
  const WideDeepModel& m = *model;
  if (RanksStoredGrasps(request)) {
    CAGE_ASSIGN_OR_RETURN(s.walk, WalkStored(request));
  } else {
    CAGE_RETURN_IF_ERROR(ExamplesFromRequest(
        *store, request, m.features(),
        [&m](std::string_view field, std::string_view value) { return m.InVocabulary(field, value); }, &s.own));
  }
  CAGE_ASSIGN_OR_RETURN(s.batch, m.Score(s.set()));
  s.order.resize(s.set().size());
  std::iota(s.order.begin(), s.order.end(), size_t{0});
  // Best first, ties in request order (a stable sort, without its temporary buffer); a NaN
  // would rank last rather than break the ordering.
  auto key = [&](size_t r) {
    const double p = s.p(r, kColSuitable);
    return std::isnan(p) ? -std::numeric_limits<double>::infinity() : p;
  };
  std::sort(s.order.begin(), s.order.end(), [&](size_t a, size_t b) {
    const double pa = key(a), pb = key(b);
    return pa != pb ? pa > pb : a < b;
  });
  s.rejected = !s.order.empty();
  for (size_t r = 0; r < s.set().size(); ++r)
    if (s.p(r, kColSuitable) >= request.reject_threshold) s.rejected = false;
  FindUnfamiliar(s);
  s.reject_withheld = s.rejected && !s.unfamiliar.empty();
  if (s.reject_withheld) s.rejected = false;
  return Status::Ok();
}

void Ranker::Impl::FindUnfamiliar(Scored& s) const {
  s.unfamiliar.clear();
  const WideDeepModel& m = *model;
  const ModelOptions& o = m.options();
  auto check = [&](std::string_view field, const std::string& value) {
    if (value.empty() || m.InVocabulary(field, value)) return;
    for (const auto& [f, v] : s.unfamiliar)
      if (f == field && v == value) return;
    s.unfamiliar.emplace_back(field, value);
  };
  if (s.set().examples.empty()) return;
  const Example& e = s.set().examples.front();
  if (!o.no_task) check("task", e.task);
  if (!o.no_state) check("state", e.state);
  const ObjectFeatures& object = s.set().object_of(0);
  if (const ClassAgnosticHead* head = m.class_agnostic_head()) {
    // The head scores a class the network has too few contexts of, even one it has seen.
    if (!object.object_class.empty() && !head->Fitted(object.object_class)) s.unfamiliar.emplace_back("class", object.object_class);
  } else if (!o.no_class) {
    check("class", object.object_class);
  }
  for (const PartFeature& p : object.parts) {
    check("affordance", p.affordance);
    check("material", p.material);
  }
}

RankedGrasp Ranker::Impl::Ranked(const Scored& s, const RankRequest& request, size_t position) const {
  const size_t row = s.order[position];
  RankedGrasp g;
  g.id = s.set().grasp_of(row).grasp;
  g.rank = static_cast<int>(position) + 1;
  g.p_not_suitable = s.p(row, kColNotSuitable);
  g.p_neutral = s.p(row, kColNeutral);
  g.p_suitable = s.p(row, kColSuitable);
  const GraspCandidate& c = s.candidate(request, row);  // rows are in candidate order
  g.has_pose = c.has_pose;
  g.position = c.position;
  g.orientation = c.orientation;
  g.frame = c.frame;
  g.part = s.set().grasp_of(row).part;
  return g;
}

StatusOr<std::unique_ptr<Ranker>> Ranker::FromModelFile(const kg::TripleStore& store, const std::string& model_path) {
  auto model = WideDeepModel::Load(model_path);
  if (!model.ok()) return model.status();
  std::error_code ec;
  const auto mtime = std::filesystem::last_write_time(model_path, ec);
  const std::string trained_at =
      ec ? std::string() : UtcTimestamp(std::chrono::time_point_cast<std::chrono::system_clock::duration>(std::chrono::file_clock::to_sys(mtime)));
  const ModelVersion version = ModelVersion::Of(**model, trained_at);
  return FromModel(store, std::shared_ptr<const WideDeepModel>(std::move(model).value()), version.ToString());
}

StatusOr<std::unique_ptr<Ranker>> Ranker::FromModel(const kg::TripleStore& store,
                                                    std::shared_ptr<const WideDeepModel> model, std::string version,
                                                    std::shared_ptr<PrecedentWalk> precedents) {
  if (!model) return InvalidArgumentError("Ranker::FromModel: no model");
  auto impl = std::make_unique<Impl>();
  impl->store = &store;
  impl->model = std::move(model);
  impl->version = std::move(version);
  impl->precedent_walk = std::move(precedents);
  return std::unique_ptr<Ranker>(new Ranker(std::move(impl)));
}

Ranker::Ranker(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Ranker::~Ranker() = default;

namespace {
// Bit for bit the same groups and values (grasps with the same inputs).
bool SameAttribution(const Attribution& a, const Attribution& b) {
  if (a.logit != b.logit || a.baseline_logit != b.baseline_logit || a.groups.size() != b.groups.size()) return false;
  for (size_t g = 0; g < a.groups.size(); ++g)
    if (a.groups[g].key() != b.groups[g].key() || a.groups[g].value_attribution != b.groups[g].value_attribution) return false;
  return true;
}
}  // namespace

// Bytes of trace text a reply of `grasps` traced grasps takes, about (the writer grows past it).
size_t TraceTextEstimate(size_t grasps) { return 2048 + 1024 * grasps; }

StatusOr<RankReply> Ranker::Rank(const RankRequest& request) const {
  CAGE_RETURN_IF_ERROR(ValidateRankRequest(request));
  return impl_->Rank(request);
}
StatusOr<RankReply> Ranker::Rank(const ValidRankRequest& request) const { return impl_->Rank(*request); }

StatusOr<RankedGrasp> Ranker::Explain(const RankRequest& request, std::string_view grasp_id,
                                      std::string_view versus_id) const {
  CAGE_RETURN_IF_ERROR(ValidateRankRequest(request));
  CAGE_RETURN_IF_ERROR(CheckRequestString(grasp_id, "grasp_id", true));
  CAGE_RETURN_IF_ERROR(CheckRequestString(versus_id, "versus_id", false));
  return impl_->Explain(request, grasp_id, versus_id);
}
StatusOr<RankedGrasp> Ranker::Explain(const ValidRankRequest& request, std::string_view grasp_id,
                                      std::string_view versus_id) const {
  return impl_->Explain(*request, grasp_id, versus_id);
}

StatusOr<RankReply> Ranker::Impl::Rank(const RankRequest& request) const {
  // Kept per thread: the next request's rows are written into this one's storage.
  thread_local Scored scored;
  Scored& s = scored;
  CAGE_RETURN_IF_ERROR(Score(request, &s));
  RankReply reply;
  reply.rejected = s.rejected;
  reply.model_version = version;
  size_t n = s.order.size();
  if (request.top_k > 0) n = std::min(n, static_cast<size_t>(request.top_k));
  reply.grasps.reserve(n);
  if (!request.explain) {
    for (size_t i = 0; i < n; ++i) reply.grasps.push_back(Ranked(s, request, i));
    if (!s.unfamiliar.empty()) {  // every reply says what was unfamiliar, traced or not
      TraceWriter writer(1024);
      AddUnfamiliarSteps(s, request, writer, &reply.context_steps);
      reply.text = writer.shared();
    }
    return reply;
  }
  // Kept per thread: the breakdowns' vectors keep their storage from one reply to the next.
  thread_local std::vector<ScoreBreakdown> breakdowns;
  CAGE_RETURN_IF_ERROR(model->Explain(s.set(), s.batch, std::span(s.order).first(n), kRankWideSteps, &breakdowns));
  thread_local std::vector<Attribution> attributions;
  CAGE_RETURN_IF_ERROR(model->Attribute(s.set(), s.batch, std::span(s.order).first(n), &attributions));
  TraceWriter writer(TraceTextEstimate(n));
  reply.context_steps = ContextSteps(s, request, writer);
  reply.text = writer.shared();
  PrecedentSearch search;
  // Each grasp after the first against the first: what separates it from the best. Grasps with
  // the same inputs (alike grasps on one part) have bit-for-bit the same attribution, and the
  // same path from the first: computed once, for the first of them.
  // Their why steps (contrast and reasons) are the same words too, unless the words name the
  // grasp itself: written once per attribution and grasp part.
  thread_local std::vector<Attribution> paths;
  thread_local std::vector<size_t> distinct;  // the grasps (after the first) with an attribution of their own
  struct Why {
    size_t attribution;             // the first grasp with this attribution (and contrast)
    size_t source;                  // its Attribution::source (the same for bit-for-bit equal ones)
    std::string_view part, grasp;   // the grasp's part, and its id when the words name it
    std::vector<TraceStep> steps;
    size_t reasons = 0;             // steps[reasons, end): the reason steps (after the contrast's)
    bool reasons_named = true;      // whether the reason steps may name the grasp
  };
  thread_local std::vector<Why> whys;
  // The traces later grasps may share (SharedTrace): the grasp, its why entry and its trace's shape.
  struct Like {
    size_t grasp, why;
    TraceShape shape;
  };
  thread_local std::vector<Like> likes;
  likes.clear();
  size_t why_count = 0, previous = 0;  // previous: the grasp before's p (below)
  size_t previous_p = 0;                // the same, for `named` (below)
  bool previous_named = true, previous_has_part = false;
  paths.resize(std::max<size_t>(paths.size(), n));
  distinct.clear();
  for (size_t i = 0; i < n; ++i) {
    RankedGrasp g = Ranked(s, request, i);
    size_t p = i;
    if (i > 0) {
      // Alike grasps mostly follow each other (they score the same): the previous one first.
      const auto same = i > 1 && (attributions[i - 1].source == attributions[i].source ||
                                  SameAttribution(attributions[i - 1], attributions[i]))
                            ? std::find(distinct.begin(), distinct.end(), previous)
                            : std::find_if(distinct.begin(), distinct.end(),
                                           [&](size_t k) { return SameAttribution(attributions[k], attributions[i]); });
      if (same != distinct.end()) {
        p = *same;
      } else {
        distinct.push_back(i);
        CAGE_RETURN_IF_ERROR(model->AttributeVersus(s.set(), s.batch, s.order[i], s.order[0], &paths[i]));
      }
    }
    previous = p;
    const Versus first{s.order[0], &paths[p]};
    const Versus* versus = i > 0 ? &first : nullptr;
    const GraspFeatures& grasp = s.set().grasp_of(s.order[i]);
    // Grasp 0 has no contrast: its why is its own.
    // Whether the words name the grasp: a function of the attributions and whether the grasp has
    // a part, the same as the grasp before's when those are.
    const bool has_part = !grasp.part.empty();
    const bool named = i == 0 || (i > 1 && p == previous_p && has_part == previous_has_part &&
                                          attributions[i].source == attributions[i - 1].source
                                      ? previous_named
                                      : NamesTheGrasp(attributions[i], grasp) || NamesTheGrasp(paths[p], grasp));
    previous_named = named;
    previous_has_part = has_part;
    previous_p = p;
    const std::string_view part = grasp.part, id = named ? std::string_view(grasp.grasp) : std::string_view();
    size_t why = why_count;
    for (size_t k = 0; k < why_count && !named; ++k)
      if (whys[k].attribution == p && whys[k].part == part && whys[k].grasp == id) why = k;
    if (why == why_count) {
      if (whys.size() <= why_count) whys.emplace_back();
      Why& made = whys[why_count++];
      made.attribution = p;
      made.source = attributions[i].source;
      made.part = part;
      made.grasp = id;
      made.steps.clear();
      // WhySteps (not `full`): the contrast, then the reasons, which are the words of the
      // attribution and the grasp's part alone: an earlier why's when it has the same (an alike
      // grasp contrasted with another grasp, or with none).
      if (versus) ContrastSteps(s.set(), s.order[i], versus->row, *versus->path, kContrastSteps, writer, &made.steps);
      made.reasons = made.steps.size();
      // The first grasp's why is its own (it has no contrast), but its reasons name it only when
      // its attribution's words do.
      made.reasons_named = i == 0 ? NamesTheGrasp(attributions[0], grasp) : named;
      const Why* same_reasons = nullptr;
      for (size_t k = 0; k + 1 < why_count && !made.reasons_named && !same_reasons; ++k)
        if (whys[k].source == made.source && whys[k].part == part && !whys[k].reasons_named) same_reasons = &whys[k];
      if (same_reasons)
        made.steps.insert(made.steps.end(), same_reasons->steps.begin() + static_cast<std::ptrdiff_t>(same_reasons->reasons),
                          same_reasons->steps.end());
      else
        AttributionSteps(s.set(), s.order[i], attributions[i], kRankReasonSteps, writer, &made.steps);
    }
    // An alike grasp before (alike grasps on one part): its trace but for this grasp's own and
    // why steps. Only grasps with its why or its inputs (the same attribution source) are asked:
    // a breakdown the same bit for bit from other inputs would be a coincidence, and asking every
    // grasp before costs a request of grasps unlike each other.
    const Like* like = nullptr;
    for (const Like& l : likes)
      if ((l.why == why || attributions[l.grasp].source == attributions[i].source) &&
          TraceAlike(s, s.order[i], breakdowns[i], s.order[l.grasp], breakdowns[l.grasp])) {
        like = &l;
        break;
      }
    if (like) {
      g.trace = SharedTrace(s, s.order[i], breakdowns[i], breakdowns[like->grasp], reply.grasps[like->grasp].trace,
                            like->shape, whys[why].steps, writer);
    } else {
      TraceShape shape;
      g.trace = Trace(s, s.order[i], breakdowns[i], attributions[i], request, /*full=*/false, &search, writer, versus,
                      &whys[why].steps, &shape);
      if (shape.shareable) likes.push_back({i, why, shape});
    }
    reply.grasps.push_back(std::move(g));
  }
  return reply;
}

StatusOr<RankedGrasp> Ranker::Impl::Explain(const RankRequest& request, std::string_view grasp_id,
                                            std::string_view versus_id) const {
  auto missing = [](std::string_view id, const char* what) {
    return NotFoundError("no grasp candidate '" + std::string(id) + "'" + what + " in the request");
  };
  // An inline request's candidates are its own: an id it lacks is an error before any scoring.
  if (!RanksStoredGrasps(request)) {
    auto has = [&](std::string_view id) {
      return std::any_of(request.grasps.begin(), request.grasps.end(), [&](const GraspCandidate& g) { return g.id == id; });
    };
    if (!has(grasp_id)) return missing(grasp_id, "");
    if (!versus_id.empty() && !has(versus_id)) return missing(versus_id, " (--versus)");
  }
  Scored s;
  RankRequest traced = request;  // the walk lists every fact of a traced request
  traced.explain = true;
  CAGE_RETURN_IF_ERROR(Score(traced, &s));
  // A stored grasp may be named by its local name too ("perceived_mug_1_grasp_3").
  const bool stored = s.ranks_stored();
  auto find = [&](std::string_view wanted) -> std::optional<size_t> {
    for (size_t i = 0; i < s.order.size(); ++i) {
      const std::string& id = s.set().grasp_of(s.order[i]).grasp;
      if (id == wanted || (stored && kg::vocab::LocalName(id) == kg::vocab::LocalName(wanted))) return i;
    }
    return std::nullopt;
  };
  const std::optional<size_t> at = find(grasp_id);
  if (!at) return missing(grasp_id, "");
  std::optional<size_t> versus_at;
  if (!versus_id.empty()) {
    versus_at = find(versus_id);
    if (!versus_at) return missing(versus_id, " (--versus)");
  }
  RankedGrasp g = Ranked(s, request, *at);
  const size_t rows[2] = {s.order[*at], versus_at ? s.order[*versus_at] : s.order[*at]};
  CAGE_ASSIGN_OR_RETURN(std::vector<ScoreBreakdown> b, model->Explain(s.set(), s.batch, std::span(rows, 1), kMaxWideSteps));
  std::vector<Attribution> a;
  CAGE_RETURN_IF_ERROR(model->Attribute(s.set(), s.batch, std::span(rows, 1), &a));
  Attribution path;
  if (versus_at) CAGE_RETURN_IF_ERROR(model->AttributeVersus(s.set(), s.batch, rows[0], rows[1], &path));
  PrecedentSearch search;
  TraceWriter writer(TraceTextEstimate(1) + 128 * std::min(s.set().context_facts, kMaxContextFacts));
  const Versus versus{rows[1], &path};
  g.trace = Trace(s, rows[0], b.front(), a[0], request, /*full=*/true, &search, writer, versus_at ? &versus : nullptr);
  return g;
}

const WideDeepModel& Ranker::model() const { return *impl_->model; }
const std::shared_ptr<const WideDeepModel>& Ranker::shared_model() const { return impl_->model; }
const std::string& Ranker::version() const { return impl_->version; }
void Ranker::Warm() const { (void)impl_->Precedents(); }


}  // namespace cage::embeddings
