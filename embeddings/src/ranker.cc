#include "cage/embeddings/ranker.h"

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <deque>
#include <filesystem>
#include <limits>
#include <map>
#include <mutex>
#include <numeric>
#include <unordered_map>

#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/embeddings/model_registry.h"
#include "cage/kg/grasp_semantics.h"
#include "cage/kg/format.h"
#include "cage/kg/input.h"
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

// "a hot mug", "an empty bowl", "an object": the article a noun phrase takes.
std::string_view Article(std::string_view phrase) {
  const char c = phrase.empty() ? 'x' : static_cast<char>(std::tolower(static_cast<unsigned char>(phrase[0])));
  return c == 'a' || c == 'e' || c == 'i' || c == 'o' || c == 'u' ? "an " : "a ";
}
std::string WithArticle(const std::string& phrase) { return std::string(Article(phrase)) + phrase; }

std::string LabelName(int label) {
  return label > 0 ? "suitable" : (label < 0 ? "not suitable" : "neutral");
}

// A small open-addressing table for TraceWriter::Once (N a power of two): a reply's keys are
// a few hundred at most, looked up once or twice per grasp.
// The tables are kept per thread from one reply to the next: a slot is in use when its
// generation is the table's (Reset starts a new one), so a reply does not clear them.
template <typename Key, size_t N>
struct OnceCache {
  static_assert((N & (N - 1)) == 0);
  struct Slot {
    uint64_t generation = 0;
    uint64_t hash = 0;
    Key key{};
    std::string_view value;
  };
  std::array<Slot, N> slots{};
  size_t used = 0;
  uint64_t generation = 1;
  void Reset() {
    ++generation;
    used = 0;
  }
};

uint64_t OnceMix(uint64_t x) {  // splitmix64's finaliser
  x ^= x >> 30;
  x *= 0xbf58476d1ce4e5b9ull;
  x ^= x >> 27;
  x *= 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}
// A string's hash from its length and three 8-byte windows (start, middle, end): the keys are
// IRIs and names that share long prefixes and differ near their end; a collision costs a
// comparison, never a wrong answer.
uint64_t OnceHash(std::string_view s) {
  const size_t n = s.size();
  uint64_t h = OnceMix(n + 0x9e3779b97f4a7c15ull);
  if (n >= 8) {
    uint64_t a, b, c;
    std::memcpy(&a, s.data(), 8);
    std::memcpy(&b, s.data() + n / 2 - 4, 8);
    std::memcpy(&c, s.data() + n - 8, 8);
    return OnceMix(h ^ a ^ OnceMix(b ^ OnceMix(c)));
  }
  uint64_t a = 0;
  std::memcpy(&a, s.data(), n);
  return OnceMix(h ^ a);
}
uint64_t OnceHash(size_t v) { return OnceMix(v); }
uint64_t OnceHash(const std::pair<int, std::string_view>& k) { return OnceMix(static_cast<uint64_t>(k.first)) ^ OnceHash(k.second); }
uint64_t OnceHash(const std::pair<size_t, int>& k) { return OnceMix(k.first * 131 + static_cast<uint64_t>(k.second)); }
uint64_t OnceHash(const std::pair<uint64_t, uint64_t>& k) { return OnceMix(k.first ^ OnceMix(k.second)); }

// Two numbers of a step as the key of its text (their exact bits).
std::pair<uint64_t, uint64_t> NumbersKey(double a, double b) {
  std::pair<uint64_t, uint64_t> k;
  std::memcpy(&k.first, &a, sizeof a);
  std::memcpy(&k.second, &b, sizeof b);
  return k;
}
uint64_t OnceHash(const std::pair<const char*, size_t>& k) {
  return OnceMix(reinterpret_cast<uintptr_t>(k.first) ^ (static_cast<uint64_t>(k.second) << 48));
}

// A wide term of one grasp's trace: its name (a view into the model's names), its weight's bits
// and whether it is the OOV slot. The weight is the slot's, so the grasps of one reply share the
// few wide terms their context activates, and each one's text is written once.
struct WideKey {
  const char* feature;
  size_t size;
  uint64_t weight_bits;
  bool oov;
  bool operator==(const WideKey&) const = default;
};
uint64_t OnceHash(const WideKey& k) {
  return OnceMix(reinterpret_cast<uintptr_t>(k.feature) ^ (k.weight_bits * 31) ^ (static_cast<uint64_t>(k.size) << 48) ^
                 static_cast<uint64_t>(k.oov));
}
WideKey KeyOf(const WideTerm& t) {
  uint64_t bits;
  std::memcpy(&bits, &t.weight, sizeof bits);
  return {t.feature.data(), t.feature.size(), bits, t.oov};
}

// Writes one reply's trace strings into its TraceText (rank_request.h), each string that
// repeats across the reply's grasps once: the kinds and fixed words, the facts' terms and
// provenances, the precedents' sentences, the wide features' and the parts' names. The steps
// are views into it, so a traced reply of 50 grasps is a few blocks of text.
// TraceWriter's tables (a reply has a grasp id each, the rest repeats).
struct TraceCaches {
  OnceCache<std::string_view, 256> terms;                      // an IRI -> its compact form
  OnceCache<std::pair<int, std::string_view>, 16> provenances;  // (origin, source) -> text
  OnceCache<std::pair<size_t, int>, 64> precedent_text;         // (row, count) -> sentence
  OnceCache<size_t, 64> precedent_context, precedent_grasp;
  // Strings that live while the reply is built (the model's names, the set's strings), by
  // where they are.
  OnceCache<std::pair<const char*, size_t>, 256> names;
  // A wide term's step text, and the summary's mention of it.
  OnceCache<WideKey, 64> wide_steps, wide_summaries;
  // The deep step's text by its two margins, a part step's by p(suitable) without the part and
  // the difference: grasps with the same inputs (the same part, no descriptor a model reads)
  // share them.
  OnceCache<std::pair<uint64_t, uint64_t>, 128> deep_steps, part_steps;
  // In front of `names`: the names asked before, direct-mapped by where they are.
  struct Recent {
    uint64_t generation = 0;
    std::string_view original, copy;
  };
  std::array<Recent, 64> recent{};
  // A part step's three names by where the part's strings are (a reply names a few parts).
  struct PartNames {
    uint64_t generation = 0;
    const char *part = nullptr, *affordance = nullptr, *material = nullptr;
    std::string_view copies[3];
  };
  std::array<PartNames, 16> part_names{};
  uint64_t generation = 1;
  bool in_use = false;

  void Reset() {
    for (auto* c : {&precedent_context, &precedent_grasp}) c->Reset();
    for (auto* c : {&wide_steps, &wide_summaries}) c->Reset();
    for (auto* c : {&deep_steps, &part_steps}) c->Reset();
    terms.Reset();
    provenances.Reset();
    precedent_text.Reset();
    names.Reset();
    ++generation;
  }
};

class TraceWriter {
 private:  // first: the members below are initialised from these
  // The thread's tables, or (when a writer of this thread is alive already) tables of its own.
  static TraceCaches& Acquire(std::unique_ptr<TraceCaches>* own) {
    thread_local TraceCaches thread_caches;
    TraceCaches& c = thread_caches.in_use ? *(*own = std::make_unique<TraceCaches>()) : thread_caches;
    c.in_use = true;
    c.Reset();
    return c;
  }

  std::shared_ptr<TraceText> owned_;
  TraceText& text_;
  std::unique_ptr<TraceCaches> own_caches_;  // before caches_: Acquire may fill it
  TraceCaches& caches_;
  std::shared_ptr<const TraceText> shared_ = owned_;

 public:
  explicit TraceWriter(size_t capacity)
      : owned_(std::make_shared<TraceText>(capacity)),
        text_(*owned_),
        caches_(Acquire(&own_caches_)),
        terms(caches_.terms),
        provenances(caches_.provenances),
        precedent_text(caches_.precedent_text),
        precedent_context(caches_.precedent_context),
        precedent_grasp(caches_.precedent_grasp),
        names(caches_.names),
        wide_steps(caches_.wide_steps),
        wide_summaries(caches_.wide_summaries),
        deep_steps(caches_.deep_steps),
        part_steps(caches_.part_steps) {
    fact = text_.Add("fact");
    wide = text_.Add("wide");
    deep = text_.Add("deep");
    part = text_.Add("part");
    precedent = text_.Add("precedent");
    oov = text_.Add("oov");
    reject = text_.Add("reject");
    unfamiliar = text_.Add("unfamiliar");
    head = text_.Add("head");
    site = text_.Add("site");
    vs_others = text_.Add("suitable vs others");
    model = text_.Add("model");
    vocabulary = text_.Add("vocabulary");
    descriptor = text_.Add("descriptor");
    cage_site = text_.Add("cage:site");
    context = text_.Add("context");
    reject_threshold = text_.Add("reject_threshold");
    for (int label = -1; label <= 1; ++label) labels[label + 1] = text_.Add(LabelName(label));
  }
  ~TraceWriter() { caches_.in_use = false; }
  TraceWriter(const TraceWriter&) = delete;
  TraceWriter& operator=(const TraceWriter&) = delete;

  std::string_view Add(std::string_view s) { return text_.Add(s); }
  std::string_view Cat(std::initializer_list<std::string_view> parts) { return text_.Cat(parts); }
  // The copy of a string that `key` stands for, made by `make` (a string or view) the first
  // time the key is asked: equal keys give the same view. A cache that is full copies again.
  template <typename Key, size_t N, typename Make>
  std::string_view Once(OnceCache<Key, N>& cache, const Key& key, Make&& make) {
    return OnceWritten(cache, key, [&] { return text_.Add(make()); });
  }
  // Once for a `write` that writes the string into this text itself (with Cat) and returns it.
  template <typename Key, size_t N, typename Write>
  std::string_view OnceWritten(OnceCache<Key, N>& cache, const Key& key, Write&& write) {
    const uint64_t h = OnceHash(key);
    size_t i = h & (N - 1);
    for (; cache.slots[i].generation == cache.generation; i = (i + 1) & (N - 1))
      if (cache.slots[i].hash == h && cache.slots[i].key == key) return cache.slots[i].value;
    const std::string_view v = write();
    if (4 * cache.used < 3 * N) {
      cache.slots[i] = {cache.generation, h, key, v};
      ++cache.used;
    }
    return v;
  }
  const std::shared_ptr<const TraceText>& shared() const { return shared_; }

  // The copy of a string that lives while the reply is built (a model's or a set's), by where
  // it is: a direct-mapped table of the names asked before (a grasp's parts, its wide terms),
  // then the hash table.
  std::string_view Name(std::string_view v) {
    if (v.empty()) return v;
    const uintptr_t at = reinterpret_cast<uintptr_t>(v.data());
    TraceCaches::Recent& entry = caches_.recent[((at >> 4) ^ (at >> 10)) % caches_.recent.size()];
    if (entry.generation == caches_.generation && entry.original.data() == v.data() && entry.original.size() == v.size())
      return entry.copy;
    entry = {caches_.generation, v, Once(names, std::pair(v.data(), v.size()), [&] { return v; })};
    return entry.copy;
  }

  // The copies of a part effect's part, affordance and material (Name, by the part).
  const std::string_view* PartNames(const PartEffect& p) {
    const uintptr_t at = reinterpret_cast<uintptr_t>(p.part.data());
    TraceCaches::PartNames& e = caches_.part_names[((at >> 4) ^ (at >> 9)) % caches_.part_names.size()];
    if (e.generation != caches_.generation || e.part != p.part.data() || e.affordance != p.affordance.data() ||
        e.material != p.material.data() || e.copies[0].size() != p.part.size() ||
        e.copies[1].size() != p.affordance.size() || e.copies[2].size() != p.material.size()) {
      e = {caches_.generation, p.part.data(), p.affordance.data(), p.material.data(),
           {Name(p.part), Name(p.affordance), Name(p.material)}};
    }
    return e.copies;
  }

  std::string_view fact, wide, deep, part, precedent, oov, reject, unfamiliar, head, site, vs_others, model, vocabulary, descriptor,
      cage_site, context, reject_threshold;
  std::string_view labels[3];  // LabelName(label), label + 1
  // The previous fact step's subject, predicate, object and provenance: the key (a view into
  // the fact) and its text.
  struct Last {
    bool valid = false;
    int origin = 0;  // provenance: its origin; `key` its source
    std::string_view key, text;
  };
  Last last_fact[4];
  std::string_view Label(int label) const { return labels[std::clamp(label, -1, 1) + 1]; }

  // Caches for Once (TraceCaches), by what their strings stand for.
  OnceCache<std::string_view, 256>& terms;
  OnceCache<std::pair<int, std::string_view>, 16>& provenances;
  OnceCache<std::pair<size_t, int>, 64>& precedent_text;
  OnceCache<size_t, 64>& precedent_context;
  OnceCache<size_t, 64>& precedent_grasp;
  OnceCache<std::pair<const char*, size_t>, 256>& names;
  OnceCache<WideKey, 64>& wide_steps;
  OnceCache<WideKey, 64>& wide_summaries;
  OnceCache<std::pair<uint64_t, uint64_t>, 128>& deep_steps;
  OnceCache<std::pair<uint64_t, uint64_t>, 128>& part_steps;
};


}  // namespace

class Ranker::Impl {
 public:
  const kg::TripleStore* store = nullptr;
  std::shared_ptr<const WideDeepModel> model;
  std::string version;  // ModelVersion::ToString(), "" = none given

  // The labelled examples of the store, walked once on first use (precedents).
  const ExampleSet& Precedents() const {
    std::call_once(once_, [&] {
      auto set = ExtractExamples(*store, model->features());
      if (!set.ok()) return;
      precedents_ = std::move(set).value();
      // Each precedent's sentence, written once (a trace quotes the same few many times).
      const ExampleSet& ps = precedents_;
      precedent_text_.reserve(ps.size());
      precedent_text_id_.reserve(ps.size());
      std::unordered_map<std::string_view, uint32_t> ids;
      for (size_t r = 0; r < ps.size(); ++r) {
        const Example& pe = ps.examples[r];
        precedent_text_.push_back("labelled " + LabelName(pe.label) + " for " + pe.task +
                                  (pe.state.empty() ? "" : " (" + pe.state + ")") + " on " +
                                  WithArticle(ps.object_of(r).object_class) +
                                  (ps.grasp_of(r).affordance.empty() ? "" : ", grasp on " + ps.grasp_of(r).affordance));
      }
      for (const std::string& text : precedent_text_)
        precedent_text_id_.push_back(ids.emplace(text, static_cast<uint32_t>(ids.size())).first->second);
      // Each precedent's task, class and state as small ids, compared by FindPrecedents.
      precedent_context_.reserve(ps.size());
      auto intern = [](std::unordered_map<std::string_view, int>& m, std::string_view v) {
        return m.emplace(v, static_cast<int>(m.size())).first->second;
      };
      precedent_affordance_.reserve(ps.size());
      for (size_t r = 0; r < ps.size(); ++r) {
        precedent_context_.push_back({intern(context_ids_[0], ps.examples[r].task),
                                      intern(context_ids_[1], ps.object_of(r).object_class),
                                      intern(context_ids_[2], ps.examples[r].state)});
        const std::string& affordance = ps.grasp_of(r).affordance;
        precedent_affordance_.push_back(affordance.empty() ? -1 : intern(context_ids_[3], affordance));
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
    // A search's result: the precedents' rows, and once traced (`steps` set) what a trace
    // takes from them, for the next grasp with the same result.
    struct Result {
      std::vector<size_t> rows;
      bool reusable = false;  // a result of by_affordance (the same for all its grasps)
      bool traced = false;
      int suitable = 0;
      size_t step_count = 0;
      TraceStep steps[kPrecedentSteps];
    };
    // Per grasp affordance (a view into the query set; a request has a few): the precedents of
    // the best score (context and affordance) in row order, the only ones a grasp of that
    // affordance can be given, and once found, the result of its grasps without a descriptor.
    struct ByAffordance {
      std::string_view affordance;
      std::vector<uint32_t> best;
      bool has_result = false;
      Result result;
    };
    std::deque<ByAffordance> by_affordance;
    struct Candidate {
      double distance;
      size_t row;
    };
    std::vector<Candidate> top;  // working memory
    Result last;                 // the last result for a grasp with a descriptor
  };

  // A stored object's grasps walked for one (object, task, state) at one commit of the store:
  // the candidates read from it (StoredGraspCandidates) and the rows the walk made of them.
  // Immutable once made, shared by the requests (and threads) that rank the same context.
  struct StoredWalk {
    uint64_t commit = 0;  // the store's commit_number() it was read at
    std::vector<GraspCandidate> candidates;
    ExampleSet set;
  };

  struct Scored {
    ExampleSet own;             // the rows of a request with its own grasps (storage reused)
    ScoredBatch batch;          // the model's forward pass, reused by the explanations
    std::vector<size_t> order;  // rows, best first
    bool rejected = false;
    // What the model never saw in training (field, value: "class", "mug"), and whether a
    // rejection was withheld because of it (the reject option never fires on unfamiliarity
    // alone: a low score there is no evidence that no grasp suits the job).
    std::vector<std::pair<std::string_view, std::string>> unfamiliar;
    bool reject_withheld = false;
    // A request for the stored grasps of its object: the walk of them (shared); otherwise
    // null and the request's own grasps are the rows' candidates.
    std::shared_ptr<const StoredWalk> walk;
    const ExampleSet& set() const { return walk ? walk->set : own; }
    bool ranks_stored() const { return walk != nullptr; }
    double p(size_t row, int column) const { return batch.probabilities()(static_cast<Eigen::Index>(row), column); }
    const GraspCandidate& candidate(const RankRequest& request, size_t row) const {
      return walk ? walk->candidates[row] : request.grasps[row];
    }
  };

  // The walk of `request`'s stored grasps (RanksStoredGrasps): kept per (object id, task,
  // state) while the store's commit number stays the same, so repeated requests for a
  // perceived object skip reading its grasps' facts again. The walk of a request that names
  // more than the object's id (inline fields, which the walk may read) is not kept.
  StatusOr<std::shared_ptr<const StoredWalk>> WalkStored(const RankRequest& request) const {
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
    CAGE_ASSIGN_OR_RETURN(walk->candidates, StoredGraspCandidates(*store, o.id));
    RankRequest with_stored;
    with_stored.explain = true;  // kept for traced requests too: with every fact
    with_stored.task = request.task;
    with_stored.state = request.state;
    with_stored.object = o;
    with_stored.grasps = walk->candidates;  // the walk reads the candidates from the request it is given
    const WideDeepModel& m = *model;
    CAGE_RETURN_IF_ERROR(ExamplesFromRequest(
        *store, with_stored, m.features(),
        [&m](std::string_view field, std::string_view value) { return m.InVocabulary(field, value); }, &walk->set));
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

  // The one pass over a request: validated once (ValidateRankRequest), its vocabulary checked
  // by the feature walk as it reads it, scored once. A request without grasps for a stored
  // object ranks the object's stored grasps: the same request with them as its candidates.
  // Into `out`, whose storage is reused (Rank keeps one per thread); on an error it holds
  // nothing usable.
  Status Score(const RankRequest& request, Scored* out) const {
    CAGE_RETURN_IF_ERROR(ValidateRankRequest(request));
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

  // The request's vocabulary the model was not trained on: task, state, class (when the model
  // reads it), each part's affordance (after the graph's ontology) and material.
  void FindUnfamiliar(Scored& s) const {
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

  RankedGrasp Ranked(const Scored& s, const RankRequest& request, size_t position) const {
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
    return g;
  }

  // "side grasp below the rim of a tall container" from the grasp-site and shape facts; "" when
  // the grasp has none.
  static std::string SitePhrase(const GraspFeatures& g, const ObjectFeatures& o) {
    if (g.approach.empty() && g.region.empty() && g.protrusion.empty() && g.along.empty()) return "";
    return kg::DescribeGraspSite({.approach = g.approach, .region = g.region, .protrusion = g.protrusion,
                                  .along = g.along, .upright = o.upright, .footprint = o.footprint,
                                  .containment = o.containment, .size = o.size});
  }

  // A term of a fact as the trace names it (Term::ToCompact), an IRI's once per reply.
  // `last`: the previous fact's term in the same position and its text — consecutive facts
  // mostly share their predicate and provenance, often their object.
  static std::string_view TermText(const kg::Term& t, TraceWriter& w, TraceWriter::Last* last) {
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

  static TraceStep FactStep(const kg::Statement& st, TraceWriter& w) {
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

  // The steps shared by every grasp of the request: its context facts, then the reject rule.
  std::vector<TraceStep> ContextSteps(const Scored& s, const RankRequest& request, TraceWriter& w) const {
    std::vector<TraceStep> steps;
    steps.reserve(std::min(s.set().context_facts, kMaxContextFacts) + 1);
    for (size_t i = 0; i < s.set().context_facts && i < kMaxContextFacts; ++i) steps.push_back(FactStep(s.set().facts[i], w));
    if (s.rejected) steps.push_back(RejectStep(request, w));
    AddUnfamiliarSteps(s, request, w, &steps);
    return steps;
  }

  // One step per unfamiliar value, and the withheld rejection, in every reply that has them
  // (traced or not): "class 'mug' is unfamiliar: ...".
  void AddUnfamiliarSteps(const Scored& s, const RankRequest& request, TraceWriter& w, std::vector<TraceStep>* steps) const {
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

  // The reject rule as it applied, or as it was withheld for an unfamiliar context.
  static TraceStep RejectStep(const RankRequest& request, TraceWriter& w, bool withheld = false) {
    const FixedDigits threshold(request.reject_threshold, 3);
    return {w.reject, w.context, w.reject_threshold, w.Add(threshold), request.reject_threshold,
            w.Cat({"every grasp has p(suitable) below ", threshold,
                   withheld ? ", but the context is unfamiliar to the model: not rejected on unfamiliarity alone"
                            : ": the context is rejected"})};
  }

  // The most similar labelled grasps of the graph: same task and grasp affordance first, then
  // class and state; ties broken by descriptor distance, then by row.
  // The result lives in `search` until the next call.
  PrecedentSearch::Result& FindPrecedents(const ExampleSet& query, size_t row, PrecedentSearch* search) const {
    const ExampleSet& p = Precedents();
    const Example& q = query.examples[row];
    const GraspFeatures& qg = query.grasp_of(row);
    const ObjectFeatures& qo = query.object_of(row);
    if (!search->ready) {
      // The query's task, class and state as the precedents' ids (-1: no precedent has it).
      auto id = [](const std::unordered_map<std::string_view, int>& m, std::string_view v) {
        const auto it = m.find(v);
        return it == m.end() ? -1 : it->second;
      };
      const int task = id(context_ids_[0], q.task), cls = id(context_ids_[1], qo.object_class),
                state = id(context_ids_[2], q.state);
      search->context_score.resize(p.size());
      for (size_t r = 0; r < p.size(); ++r) {
        const std::array<int, 3>& c = precedent_context_[r];
        search->context_score[r] = (c[0] == task ? 8 : 0) + (c[1] == cls ? 2 : 0) + (c[2] == state ? 1 : 0);
      }
      search->ready = true;
    }
    PrecedentSearch::ByAffordance& same = ForAffordance(qg.affordance, search);
    if (qg.dense.empty() && same.has_result) return same.result;
    std::vector<PrecedentSearch::Candidate>& top = search->top;
    top.clear();
    for (const uint32_t r : same.best) {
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

  // The entry of `affordance_name` in search->by_affordance, made (its best precedents found)
  // the first time a request asks for it.
  PrecedentSearch::ByAffordance& ForAffordance(std::string_view affordance_name, PrecedentSearch* search) const {
    for (PrecedentSearch::ByAffordance& entry : search->by_affordance)
      if (entry.affordance == affordance_name) return entry;
    // The grasp affordance as the precedents' id (-1: none has it; an empty one never matches).
    int affordance = -1;
    if (!affordance_name.empty())
      if (auto it = context_ids_[3].find(affordance_name); it != context_ids_[3].end()) affordance = it->second;
    PrecedentSearch::ByAffordance& entry = search->by_affordance.emplace_back();
    entry.affordance = affordance_name;
    std::vector<uint32_t>& rows = entry.best;
    int best = 0;
    for (size_t r = 0; r < search->context_score.size(); ++r) {
      const int score = search->context_score[r] + (affordance >= 0 && precedent_affordance_[r] == affordance ? 4 : 0);
      if (score < best) continue;
      if (score > best) {
        best = score;
        rows.clear();
      }
      rows.push_back(static_cast<uint32_t>(r));
    }
    return entry;
  }

  // What a trace takes from a precedent search's result: the count of suitable precedents and
  // the steps. Rank (not `full`): alike precedents (same text) become one step, "(xN)"
  // appended; the first one's context and grasp name it.
  void PrecedentSteps(PrecedentSearch::Result* found, bool full, TraceWriter& w) const {
    const ExampleSet& ps = Precedents();
    found->suitable = 0;
    for (size_t r : found->rows) found->suitable += ps.examples[r].label == 1;
    std::pair<size_t, int> shown[kPrecedentSteps];  // (precedent row, count)
    size_t shown_count = 0;
    for (size_t i = 0; i < found->rows.size() && i < kPrecedentSteps; ++i) {
      const size_t r = found->rows[i];
      auto same = std::find_if(shown, shown + shown_count,
                               [&](const auto& m) { return precedent_text_id_[m.first] == precedent_text_id_[r]; });
      if (!full && same != shown + shown_count) ++same->second;
      else shown[shown_count++] = {r, 1};
    }
    found->step_count = shown_count;
    for (size_t i = 0; i < shown_count; ++i) {
      // Plain variables, not a structured binding: clang 14 (the fuzz build) cannot capture one.
      const auto r = shown[i].first;
      const auto count = shown[i].second;
      const Example& pe = ps.examples[r];
      const std::string& sentence = precedent_text_[r];
      const std::string_view context = w.Once(w.precedent_context, r, [&] { return std::string_view(pe.context); });
      const std::string_view grasp = w.Once(w.precedent_grasp, r, [&] { return std::string_view(ps.grasp_of(r).grasp); });
      const std::string_view text = w.Once(w.precedent_text, std::pair(r, count), [&] {
        return count > 1 ? sentence + " (x" + std::to_string(count) + ")" : sentence;
      });
      found->steps[i] = {w.precedent, context, grasp, w.Label(pe.label), double(pe.label), text};
    }
    found->traced = true;
  }

  // One grasp's trace from its score breakdown `b`, its strings written by `w`.
  // `full` (Explain): the context's facts and the reject rule included, every precedent its
  // own step. Otherwise (Rank): only the grasp's own steps.
  ExplanationTrace Trace(const Scored& s, size_t row, const ScoreBreakdown& b, const RankRequest& request,
                         bool full, PrecedentSearch* search, TraceWriter& w) const {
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
                         top ? V(b.parts.front().part) : V(), top ? " " : "", top ? V(top_delta) : V(), any ? "; " : "",
                         n_suitable, any ? " of " : "", n_all, any ? " precedents suitable" : "", oov ? "; " : "", n_oov,
                         oov ? " OOV" : "", s.rejected ? "; rejected" : ""});
    }
    size_t grasp_facts = 0;
    for (uint32_t fi : e.facts) grasp_facts += fi >= s.set().context_facts;
    t.steps.reserve(std::min(RequestLimits::kMaxTraceSteps,
                             b.oov.size() + b.missing.size() + (full ? std::min(s.set().context_facts, kMaxContextFacts) : 0) +
                                 std::min(grasp_facts, kMaxGraspFacts) + b.wide_terms.size() + 2 + b.parts.size() +
                                 found.step_count + 1));
    auto add = [&](const TraceStep& step) {
      if (t.steps.size() < RequestLimits::kMaxTraceSteps) t.steps.push_back(step);
    };

    for (const std::string& f : b.oov) {
      const std::string_view object = w.Add(f);
      add({w.oov, w.model, w.vocabulary, object, 0.0,
           w.Cat({f, " is not in the model's vocabulary: its out-of-vocabulary embedding and wide weight were used"})});
    }
    for (const std::string& f : b.missing) {
      const std::string_view object = w.Add(f);
      add({w.oov, name(g.grasp), w.descriptor, object, 0.0, w.Cat({f, " missing: replaced by the training mean"})});
    }
    if (full) {
      for (size_t i = 0; i < s.set().context_facts && i < kMaxContextFacts; ++i) add(FactStep(s.set().facts[i], w));
    }
    if (!site.empty()) add({w.site, name(g.grasp), w.cage_site, site, 0.0, site});
    size_t facts = 0;
    for (uint32_t fi : e.facts) {
      if (fi < s.set().context_facts) continue;
      if (facts++ >= kMaxGraspFacts) break;
      add(FactStep(s.set().facts[fi], w));
    }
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
    const double deep_margin = b.deep_logits(2) - 0.5 * (b.deep_logits(0) + b.deep_logits(1));
    const double wide_margin = b.wide_logits(2) - 0.5 * (b.wide_logits(0) + b.wide_logits(1));
    if (!model->options().wide_only && !b.class_agnostic) {
      const std::string_view text = w.OnceWritten(w.deep_steps, NumbersKey(deep_margin, wide_margin), [&] {
        return w.Cat({"deep part ", FixedDigits(deep_margin, 2, true), ", wide part ", FixedDigits(wide_margin, 2, true),
                      " (logit(suitable) - mean(other logits))"});
      });
      add({w.deep, w.deep, w.vs_others, {}, deep_margin, text});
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
    return t;
  }

 private:
  mutable std::once_flag once_;
  mutable ExampleSet precedents_;
  mutable std::vector<std::string> precedent_text_;  // per row of precedents_
  mutable std::vector<uint32_t> precedent_text_id_;  // per row: equal sentences, equal ids
  mutable std::unordered_map<std::string_view, int> context_ids_[4];  // task, class, state, grasp affordance -> id
  mutable std::vector<std::array<int, 3>> precedent_context_;        // per row: its task, class and state ids
  mutable std::vector<int> precedent_affordance_;                    // per row: its grasp affordance id (-1: none)
  // WalkStored's walks by "object id\0task\0state", all of one commit of the store.
  static constexpr size_t kMaxStoredWalks = 32;
  mutable std::mutex walks_mu_;
  mutable std::unordered_map<std::string, std::shared_ptr<const StoredWalk>> walks_;
};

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
                                                    std::shared_ptr<const WideDeepModel> model, std::string version) {
  if (!model) return InvalidArgumentError("Ranker::FromModel: no model");
  auto impl = std::make_unique<Impl>();
  impl->store = &store;
  impl->model = std::move(model);
  impl->version = std::move(version);
  return std::unique_ptr<Ranker>(new Ranker(std::move(impl)));
}

Ranker::Ranker(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Ranker::~Ranker() = default;

// Bytes of trace text a reply of `grasps` traced grasps takes, about (the writer grows past it).
size_t TraceTextEstimate(size_t grasps) { return 2048 + 1024 * grasps; }

StatusOr<RankReply> Ranker::Rank(const RankRequest& request) const {
  // Kept per thread: the next request's rows are written into this one's storage.
  thread_local Impl::Scored scored;
  Impl::Scored& s = scored;
  CAGE_RETURN_IF_ERROR(impl_->Score(request, &s));
  RankReply reply;
  reply.rejected = s.rejected;
  reply.model_version = impl_->version;
  size_t n = s.order.size();
  if (request.top_k > 0) n = std::min(n, static_cast<size_t>(request.top_k));
  reply.grasps.reserve(n);
  if (!request.explain) {
    for (size_t i = 0; i < n; ++i) reply.grasps.push_back(impl_->Ranked(s, request, i));
    if (!s.unfamiliar.empty()) {  // every reply says what was unfamiliar, traced or not
      TraceWriter writer(1024);
      impl_->AddUnfamiliarSteps(s, request, writer, &reply.context_steps);
      reply.text = writer.shared();
    }
    return reply;
  }
  // Kept per thread: the breakdowns' vectors keep their storage from one reply to the next.
  thread_local std::vector<ScoreBreakdown> breakdowns;
  CAGE_RETURN_IF_ERROR(impl_->model->Explain(s.set(), s.batch, std::span(s.order).first(n), kRankWideSteps, &breakdowns));
  TraceWriter writer(TraceTextEstimate(n));
  reply.context_steps = impl_->ContextSteps(s, request, writer);
  reply.text = writer.shared();
  Impl::PrecedentSearch search;
  for (size_t i = 0; i < n; ++i) {
    RankedGrasp g = impl_->Ranked(s, request, i);
    g.trace = impl_->Trace(s, s.order[i], breakdowns[i], request, /*full=*/false, &search, writer);
    reply.grasps.push_back(std::move(g));
  }
  return reply;
}

StatusOr<RankedGrasp> Ranker::Explain(const RankRequest& request, std::string_view grasp_id) const {
  Impl::Scored s;
  RankRequest traced = request;  // the walk lists every fact of a traced request
  traced.explain = true;
  CAGE_RETURN_IF_ERROR(impl_->Score(traced, &s));
  CAGE_RETURN_IF_ERROR(kg::CheckText(grasp_id, "grasp id"));  // UTF-8 without NUL, as every request string
  // A stored grasp may be named by its local name too ("perceived_mug_1_grasp_3").
  const bool stored = s.ranks_stored();
  for (size_t i = 0; i < s.order.size(); ++i) {
    const std::string& id = s.set().grasp_of(s.order[i]).grasp;
    if (id != grasp_id && !(stored && kg::vocab::LocalName(id) == kg::vocab::LocalName(grasp_id))) continue;
    RankedGrasp g = impl_->Ranked(s, request, i);
    const size_t row[1] = {s.order[i]};
    CAGE_ASSIGN_OR_RETURN(std::vector<ScoreBreakdown> b, impl_->model->Explain(s.set(), s.batch, row, kMaxWideSteps));
    Impl::PrecedentSearch search;
    TraceWriter writer(TraceTextEstimate(1) + 128 * std::min(s.set().context_facts, kMaxContextFacts));
    g.trace = impl_->Trace(s, row[0], b.front(), request, /*full=*/true, &search, writer);
    return g;
  }
  return NotFoundError("no grasp candidate '" + std::string(grasp_id) + "' in the request");
}

const WideDeepModel& Ranker::model() const { return *impl_->model; }
const std::shared_ptr<const WideDeepModel>& Ranker::shared_model() const { return impl_->model; }
const std::string& Ranker::version() const { return impl_->version; }
void Ranker::Warm() const { (void)impl_->Precedents(); }

}  // namespace cage::embeddings
