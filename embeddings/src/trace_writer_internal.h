// The trace text of one reply (TraceWriter): each string that repeats across the reply's
// grasps written once into its TraceText (rank_request.h), through small per-thread tables
// (OnceCache) keyed by what the string stands for. Internal to embeddings/src (the ranker's
// stages: ranker.cc, precedents.cc, rank_trace.cc).
#pragma once

#include <algorithm>
#include <array>
#include <cctype>
#include <cstdint>
#include <cstring>
#include <initializer_list>
#include <memory>
#include <string>
#include <string_view>
#include <utility>

#include "cage/embeddings/model.h"
#include "cage/embeddings/rank_request.h"
#include "cage/kg/hash.h"

namespace cage::embeddings::trace_writer {

// "a hot mug", "an empty bowl", "an object": the article a noun phrase takes.
inline std::string_view Article(std::string_view phrase) {
  const char c = phrase.empty() ? 'x' : static_cast<char>(std::tolower(static_cast<unsigned char>(phrase[0])));
  return c == 'a' || c == 'e' || c == 'i' || c == 'o' || c == 'u' ? "an " : "a ";
}
inline std::string WithArticle(const std::string& phrase) { return std::string(Article(phrase)) + phrase; }

inline std::string LabelName(int label) {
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

// A string's hash from its length and three 8-byte windows (start, middle, end): the keys are
// IRIs and names that share long prefixes and differ near their end; a collision costs a
// comparison, never a wrong answer.
inline uint64_t OnceHash(std::string_view s) {
  const size_t n = s.size();
  uint64_t h = SplitMix64(n);
  if (n >= 8) {
    uint64_t a, b, c;
    std::memcpy(&a, s.data(), 8);
    std::memcpy(&b, s.data() + n / 2 - 4, 8);
    std::memcpy(&c, s.data() + n - 8, 8);
    return Mix64(h ^ a ^ Mix64(b ^ Mix64(c)));
  }
  uint64_t a = 0;
  std::memcpy(&a, s.data(), n);
  return Mix64(h ^ a);
}
inline uint64_t OnceHash(size_t v) { return Mix64(v); }
inline uint64_t OnceHash(const std::pair<int, std::string_view>& k) { return Mix64(static_cast<uint64_t>(k.first)) ^ OnceHash(k.second); }
inline uint64_t OnceHash(const std::pair<size_t, int>& k) { return Mix64(k.first * 131 + static_cast<uint64_t>(k.second)); }
inline uint64_t OnceHash(const std::pair<uint64_t, uint64_t>& k) { return Mix64(k.first ^ Mix64(k.second)); }

// Two numbers of a step as the key of its text (their exact bits).
inline std::pair<uint64_t, uint64_t> NumbersKey(double a, double b) {
  std::pair<uint64_t, uint64_t> k;
  std::memcpy(&k.first, &a, sizeof a);
  std::memcpy(&k.second, &b, sizeof b);
  return k;
}
inline uint64_t OnceHash(const std::pair<const char*, size_t>& k) {
  return Mix64(reinterpret_cast<uintptr_t>(k.first) ^ (static_cast<uint64_t>(k.second) << 48));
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
inline uint64_t OnceHash(const WideKey& k) {
  return Mix64(reinterpret_cast<uintptr_t>(k.feature) ^ (k.weight_bits * 31) ^ (static_cast<uint64_t>(k.size) << 48) ^
               static_cast<uint64_t>(k.oov));
}
inline WideKey KeyOf(const WideTerm& t) {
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
    reason = text_.Add("reason");
    contrast = text_.Add("contrast");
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
      cage_site, context, reject_threshold, reason, contrast;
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


}  // namespace cage::embeddings::trace_writer

namespace cage::embeddings {
// The writer's names, unqualified as in one file (internal TUs only).
using namespace trace_writer;
}  // namespace cage::embeddings
