// What the feature walks share (internal to embeddings/src): the fact pool, and the reads of
// an object's and a grasp's facts into it (fact_pool.cc), used by the training walk
// (training_examples.cc) and by a rank request's walk (request_examples.cc).
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "cage/embeddings/features.h"
#include "cage/kg/grasp_semantics.h"
#include "cage/kg/triple_store.h"
#include "cage/kg/vocabulary.h"

namespace cage::embeddings::feature_walk {

namespace vocab = kg::vocab;

// Collects de-duplicated statements. Dense-vector literals are keyed by subject and predicate
// only, so a 640-float vector is never compared or turned into a key string.
class FactPool {
 public:
  // Appends to `facts`. `recycle`: `facts` holds an earlier walk's statements, which are
  // overwritten in place (their strings keep their storage: a traced rank's walk writes about
  // six statements a grasp) and the ones left over dropped when the pool is destroyed.
  explicit FactPool(std::vector<kg::Statement>* facts, bool recycle = false)
      : facts_(facts), size_(recycle ? 0 : facts->size()), recycle_(recycle) {}
  ~FactPool() {
    if (recycle_) facts_->erase(facts_->begin() + static_cast<std::ptrdiff_t>(size_), facts_->end());
  }
  FactPool(const FactPool&) = delete;
  FactPool& operator=(const FactPool&) = delete;

  // The statements pooled so far (the vector may hold more while it is recycled).
  size_t size() const { return size_; }

  // A statement the pool cannot hold yet, appended without building its key (a later Add of
  // the same statement would not find it).
  uint32_t AddNew(const kg::Term& s, const kg::Term& p, const kg::Term& o, const kg::Provenance& provenance) {
    if (size_ < facts_->size()) {
      kg::Statement& st = (*facts_)[size_];
      st.subject = s;
      st.predicate = p;
      st.object = o;
      st.provenance.origin = provenance.origin;
      st.provenance.source = provenance.source;
    } else {
      facts_->push_back({s, p, o, provenance});
    }
    return static_cast<uint32_t>(size_++);
  }
  uint32_t AddNew(const kg::Statement& st) { return AddNew(st.subject, st.predicate, st.object, st.provenance); }

  uint32_t Add(const kg::Statement& st) {
    const uint64_t h = Hash(st);
    auto [first, last] = index_.equal_range(h);
    for (auto it = first; it != last; ++it)
      if (Same(st, (*facts_)[it->second])) return it->second;
    const uint32_t id = AddNew(st);
    index_.emplace(h, id);
    return id;
  }

 private:
  // The identity of a term as Term::Key() has it (kind and lexical form), without building it
  // for IRIs and strings, which is what a walk's statements are made of.
  static bool Textual(const kg::Term& t) { return t.kind() == kg::TermKind::kIri || t.kind() == kg::TermKind::kString; }
  // `object`: the statement's object, where a float vector is keyed as "vec" (any vector).
  static uint64_t HashTerm(const kg::Term& t, bool object = false) {
    const uint64_t kind = static_cast<uint64_t>(t.kind()) * 0x9e3779b97f4a7c15ull;
    if (object && t.kind() == kg::TermKind::kFloatVector) return kind;
    if (Textual(t)) return kind ^ std::hash<std::string_view>{}(t.text());
    return kind ^ std::hash<std::string>{}(t.Key());
  }
  static bool SameTerm(const kg::Term& a, const kg::Term& b, bool object = false) {
    if (a.kind() != b.kind()) return false;
    if (object && a.kind() == kg::TermKind::kFloatVector) return true;
    return Textual(a) ? a.text() == b.text() : a.Key() == b.Key();
  }
  static uint64_t Hash(const kg::Statement& st) {
    uint64_t h = HashTerm(st.subject);
    h = ((h ^ (h >> 29)) * 0xbf58476d1ce4e5b9ull) ^ HashTerm(st.predicate);
    h = ((h ^ (h >> 29)) * 0xbf58476d1ce4e5b9ull) ^ HashTerm(st.object, true);
    return h;
  }
  static bool Same(const kg::Statement& a, const kg::Statement& b) {
    return SameTerm(a.subject, b.subject) && SameTerm(a.predicate, b.predicate) && SameTerm(a.object, b.object, true);
  }

  std::vector<kg::Statement>* facts_;
  size_t size_;
  bool recycle_;
  std::unordered_multimap<uint64_t, uint32_t> index_;
};

// ExamplesFromRequest (features.h) for a request whose candidates are grasp nodes of its stored
// object already resolved (`stored_nodes[i]` is candidate i's node; empty: resolve candidate ids
// by name, as the public one does). The ranker's walk of a stored object's grasps passes the
// nodes StoredGraspCandidates read, so they are not looked up again by their names.
Status ExamplesFromRequest(const kg::TripleStore& store, const RankRequest& request, const FeatureOptions& options,
                           const ModelVocabulary& model_vocabulary, std::span<const kg::TermId> stored_nodes,
                           ExampleSet* out);

// The first stored statement (s, p, ?) with its provenance.
std::optional<kg::Statement> FirstStatement(const kg::TripleStore& store, const kg::Term& s,
                                            const kg::Term& p);

std::string LocalOf(const kg::Term& t);

// A float vector literal (s, p, vec) or nullopt; the statement is added to `facts`.
std::optional<std::vector<float>> VectorOf(const kg::TripleStore& store, const kg::Term& s,
                                           std::string_view predicate, FactPool& pool,
                                           std::vector<uint32_t>* facts);

// The part a stored grasp is on (kg::GraspPart: cage:onPart, its kind, affordance through the
// ontology, material) into `gf`, its evidence into `facts`; GraspPart's error (a grasp on a part
// its object lacks) is returned, never dropped. Nothing when the grasp names no part.
Status ReadGraspPart(const kg::TripleStore& store, const kg::Term& grasp, FactPool& pool, GraspFeatures* gf,
                     std::vector<uint32_t>* facts);

void ReadGraspSemantics(const kg::TripleStore& store, const kg::Term& grasp, FactPool& pool, GraspFeatures* gf,
                        std::vector<uint32_t>* facts);

struct ObjectEntry {
  int index = -1;
  std::vector<uint32_t> facts;
};
struct GraspEntry {
  int index = -1;
  int grasp_index = -1;
  std::vector<uint32_t> facts;
};

// Walks one object (class, parts, dense descriptors) into `set`.
StatusOr<ObjectEntry> WalkObject(const kg::TripleStore& store, const kg::Term& object,
                                 const FeatureOptions& options, FactPool& pool, ExampleSet& set);

// FeatureOptions::grasp_descriptor_dims: keep the first N entries (a shorter vector is left
// as it is, for the model's size check to report).
void TruncateGraspDescriptor(const FeatureOptions& options, std::vector<float>* dense);

StatusOr<GraspEntry> WalkGrasp(const kg::TripleStore& store, const kg::Term& grasp,
                               const FeatureOptions& options, FactPool& pool, ExampleSet& set);

}  // namespace cage::embeddings::feature_walk

namespace cage::embeddings {
// The walks' shared names, unqualified as in one file (internal TUs only).
using namespace feature_walk;
}  // namespace cage::embeddings
