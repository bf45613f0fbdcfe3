// Why the net effect is found with one sort and no hashing: an import is one batch of 10^5
// ops; grouping them by triple id with a sort keeps Apply linear-ish and allocation-light.
// Why validation reads class masks rather than scanning: every node's classes are kept in the
// index (StoreIndex::mask), so the exclusive-class and cardinality rules cost a lookup per op.
#include "batch_validation_internal.h"

#include <algorithm>
#include <bit>
#include <map>
#include <unordered_map>
#include <unordered_set>

#include "cage/kg/input.h"
#include "cage/kg/schema.h"
#include "cage/kg/vocabulary.h"

namespace cage::kg::internal {
namespace {

std::string Compact(const Term& t) { return t.ToCompact(); }

// A value per term id for the nodes a batch touches: an array indexed by id when the batch is
// large against the dictionary (an import: no hashing, no map node per entry, no scattered
// nodes), else a hash map (a teach's few ops on a large store).
template <typename T>
class NodeTable {
 public:
  NodeTable(size_t ids, size_t entries) : dense_(ids <= 4 * entries) {
    if (dense_) values_.resize(ids), present_.resize(ids, 0);
    else map_.reserve(entries);
  }
  // The value of id; absent, it is added as make().
  template <typename Make>
  T& FindOrAdd(TermId id, Make&& make) {
    if (!dense_) {
      auto it = map_.find(id);
      return it != map_.end() ? it->second : map_.emplace(id, make()).first->second;
    }
    if (!present_[id]) present_[id] = 1, values_[id] = make();
    return values_[id];
  }
  // Every (id, value), in no particular order.
  template <typename Fn>
  void ForEach(Fn&& fn) const {
    if (!dense_) {
      for (const auto& [id, v] : map_) fn(id, v);
      return;
    }
    for (size_t id = 0; id < values_.size(); ++id)
      if (present_[id]) fn(static_cast<TermId>(id), values_[id]);
  }

 private:
  bool dense_;
  std::vector<T> values_;
  std::vector<uint8_t> present_;
  std::unordered_map<TermId, T> map_;
};

struct TripleKey {
  uint32_t s, p, o;
  friend bool operator==(const TripleKey&, const TripleKey&) = default;
};

struct Delta {
  bool added = false;  // else removed
  size_t op = 0;       // the op that caused it
};

}  // namespace

StatusOr<PreparedBatch> PrepareBatch(const StoreIndex& index, const Batch& batch, bool validate) {
  const auto& ops = batch.ops();
  const Schema& schema = index.schema();

  // 1. Resolve terms: existing ids, or provisional ids after the current dictionary. The batch
  //    keeps each distinct term once (Batch::terms(), with its hash), so each is looked up in the
  //    dictionary once, however many ops name it, and an op's terms resolve by three array reads.
  const std::vector<Term>& batch_terms = batch.terms();
  const TermId base = static_cast<TermId>(index.terms().size());
  // Per batch term: its store id (< base), its provisional id (base + its place in fresh_order),
  // kAbsent when looked up and not in the store but no addition named it yet, or kUnresolved.
  constexpr TermId kUnresolved = UINT32_MAX, kAbsent = UINT32_MAX - 1;
  std::vector<TermId> id_of(batch_terms.size(), kUnresolved);
  // The batch terms an addition introduces, in the order the additions first name them (the
  // provisional ids, and through the SPO order of the change the final ids, follow it).
  std::vector<uint32_t> fresh_order;
  auto store_id = [&](uint32_t t) -> TermId& {
    TermId& id = id_of[t];
    if (id == kUnresolved) {
      const auto found = index.Find(batch_terms[t], batch.term_hash(t));
      id = found ? *found : kAbsent;
    }
    return id;
  };
  // A new IRI or string must be UTF-8 without NUL, as every other input (kg/input.h): found by
  // fuzz_rdf, a literal holding a NUL was stored, and its export ended at the NUL (two literals
  // alike up to it came back as one). The first such term fails the batch, whatever `validate`.
  Status bad_text;
  auto resolve = [&](uint32_t t, size_t op, const char* role) -> TermId {
    TermId& id = store_id(t);
    if (id != kAbsent) return id;
    id = base + static_cast<TermId>(fresh_order.size());
    fresh_order.push_back(t);
    const Term& term = batch_terms[t];
    if (bad_text.ok() && (term.is_iri() || term.kind() == TermKind::kString) && FindBadText(term.text()))
      bad_text = CheckText(term.text(), batch.where(ops[op]).ToString() + ": " + role);  // the message, built only here
    return id;
  };
  auto term_of = [&](TermId id) -> const Term& {
    return id < base ? index.terms()[id] : batch_terms[fresh_order[id - base]];
  };
  std::vector<TripleKey> enc(ops.size());
  for (size_t i = 0; i < ops.size(); ++i) {
    const auto& op = ops[i];
    if (op.kind == Batch::Op::Kind::kRemove) {
      // A removal never creates a term. It sees the store's terms and those an earlier addition
      // of this batch introduced (resolution runs in op order), so an addition of a new triple
      // and its later removal replay to no change, as for a stored one; a term no earlier op
      // added names no triple to remove.
      const TermId s = store_id(op.s), p = store_id(op.p), o = store_id(op.o);
      enc[i] = (s != kAbsent && p != kAbsent && o != kAbsent) ? TripleKey{s, p, o}
                                                               : TripleKey{UINT32_MAX, UINT32_MAX, UINT32_MAX};
      continue;
    }
    enc[i] = {resolve(op.s, i, "subject"), resolve(op.p, i, "predicate"), resolve(op.o, i, "object")};
  }
  CAGE_RETURN_IF_ERROR(bad_text);
  auto in_store = [&](const TripleKey& k) { return k.s < base && k.p < base && k.o < base && index.FindSpo(k.s, k.p, k.o); };

  // 2. Net effect: group the ops by triple with one sort (no hashing), replay each group in
  //    op order, keep the triples whose presence changes. `net` is in SPO order; `delta_order`
  //    lists it in the order of the ops that caused each change (for messages).
  ApplySummary local;
  struct OpRef { TripleKey k; uint32_t op; };
  // Bucketed by subject first (a counting sort: the ids are dense), then each subject's few ops
  // sorted: linear in the ops and terms where one std::sort of an import was n log n.
  std::vector<OpRef> refs;
  {
    const size_t n_ids = base + fresh_order.size();
    std::vector<uint32_t> start(n_ids + 1, 0);
    size_t n = 0;
    for (size_t i = 0; i < ops.size(); ++i)
      if (enc[i].s != UINT32_MAX) ++start[enc[i].s + 1], ++n;
    for (size_t i = 1; i <= n_ids; ++i) start[i] += start[i - 1];
    refs.resize(n);
    std::vector<uint32_t> next(start.begin(), start.end() - 1);
    for (size_t i = 0; i < ops.size(); ++i)
      if (enc[i].s != UINT32_MAX) refs[next[enc[i].s]++] = {enc[i], static_cast<uint32_t>(i)};
    for (size_t s = 0; s < n_ids; ++s)
      if (start[s + 1] - start[s] > 1)
        std::sort(refs.begin() + start[s], refs.begin() + start[s + 1], [](const OpRef& a, const OpRef& b) {
          if (a.k.p != b.k.p) return a.k.p < b.k.p;
          if (a.k.o != b.k.o) return a.k.o < b.k.o;
          return a.op < b.op;
        });
  }
  std::vector<std::pair<TripleKey, Delta>> net;
  for (size_t g = 0; g < refs.size();) {
    const TripleKey k = refs[g].k;
    const bool stored = in_store(k);
    bool present = stored;
    size_t cause = 0;
    for (; g < refs.size() && refs[g].k == k; ++g) {
      const size_t i = refs[g].op;
      if (ops[i].kind == Batch::Op::Kind::kAdd) {
        if (present || stored) ++local.unchanged;  // already there (or removed and re-added)
        if (!present) { present = true; cause = i; }
      } else if (present) {
        present = false;
        cause = i;
      }
    }
    if (present != stored) net.push_back({k, Delta{present, cause}});
  }
  refs = {};
  // Each change has its own causing op: ordered by it through a table indexed by op (linear).
  std::vector<uint32_t> delta_order;
  {
    std::vector<uint32_t> by_op(ops.size(), UINT32_MAX);
    for (uint32_t i = 0; i < net.size(); ++i) by_op[net[i].second.op] = i;
    delta_order.reserve(net.size());
    for (uint32_t i : by_op)
      if (i != UINT32_MAX) delta_order.push_back(i);
  }

  // 3. Validation.
  if (validate) {
    auto fail = [&](size_t i, const std::string& reason) {
      return SchemaViolationError(batch.where(ops[i]).ToString() + ": " + reason);
    };
    auto class_list = [&](uint64_t mask) {
      std::string out;
      for (const auto& c : schema.ClassesIn(mask)) out += (out.empty() ? "" : ", ") + Term::Iri(c).ToCompact();
      return out;
    };
    auto suggestion = [&](const std::string& iri) {
      auto s = schema.Suggest(iri);
      return s ? " (did you mean " + Term::Iri(*s).ToCompact() + "?)" : std::string();
    };
    // Predicate rules by id (the schema lookup compares long IRIs; do it once per predicate).
    std::unordered_map<TermId, const Schema::PredicateRule*> rules;
    auto rule_of = [&](TermId p) -> const Schema::PredicateRule* {
      auto it = rules.find(p);
      if (it != rules.end()) return it->second;
      const Term& t = term_of(p);
      return rules.emplace(p, t.is_iri() ? schema.predicate(t.text()) : nullptr).first->second;
    };
    // Static rules of each added statement.
    for (size_t i = 0; i < ops.size(); ++i) {
      const auto& op = ops[i];
      if (op.kind != Batch::Op::Kind::kAdd) continue;
      const Term &subj = batch.subject(op), &pred = batch.predicate(op), &obj = batch.object(op);
      if (!subj.is_iri()) return fail(i, "subject must be an IRI, got the literal " + Compact(subj));
      if (subj.text().empty() || !pred.is_iri() || pred.text().empty())
        return fail(i, "subject and predicate must be non-empty IRIs");
      const std::string& p = pred.text();
      if (p == vocab::kRdfType) {
        if (!obj.is_iri()) return fail(i, "rdf:type needs a class IRI, got the literal " + Compact(obj));
        if (obj.text().rfind(vocab::kNamespace, 0) == 0 && !schema.class_rule(obj.text()))
          return fail(i, "unknown class " + Compact(obj) + suggestion(obj.text()));
        continue;
      }
      if (p.rfind(vocab::kNamespace, 0) != 0) continue;  // other vocabularies: open world
      const auto* rule = rule_of(enc[i].p);
      if (!rule) {
        if (schema.IsAnnotation(p)) return fail(i, Compact(pred) + " is a schema annotation, not a data predicate");
        return fail(i, "unknown predicate " + Compact(pred) + suggestion(p));
      }
      using Range = Schema::PredicateRule::Range;
      if (rule->range_kind == Range::kClass && !obj.is_iri())
        return fail(i, Compact(pred) + " needs an IRI object (a " + Term::Iri(rule->range).ToCompact() +
                           "), got the literal " + Compact(obj));
      if (rule->range_kind == Range::kLiteral) {
        if (obj.kind() != rule->literal_kind)
          return fail(i, Compact(pred) + " needs a " + Term::Iri(rule->range).ToCompact() + " literal, got " +
                             (obj.is_iri() ? "the IRI " : std::string("the ") + TermKindName(obj.kind()) + " ") +
                             Compact(obj));
        if ((obj.kind() == TermKind::kInteger || obj.kind() == TermKind::kDouble) &&
            ((rule->min_value && obj.real() < *rule->min_value) || (rule->max_value && obj.real() > *rule->max_value))) {
          std::string range = "[" + (rule->min_value ? Term::Double(*rule->min_value).Lexical() : "-inf") + ", " +
                              (rule->max_value ? Term::Double(*rule->max_value).Lexical() : "inf") + "]";
          return fail(i, Compact(pred) + " value " + obj.Lexical() + " is outside " + range);
        }
        if (obj.kind() == TermKind::kFloatVector && rule->vector_length && obj.vector().size() != *rule->vector_length)
          return fail(i, Compact(pred) + " needs " + std::to_string(*rule->vector_length) + " elements, got " +
                             std::to_string(obj.vector().size()));
      }
    }

    // Class membership: exclusive classes, in op order so the message names the culprit.
    const uint64_t exclusive = schema.exclusive_mask();
    const size_t n_ids = base + fresh_order.size();
    NodeTable<uint64_t> node_mask(n_ids, net.size());
    NodeTable<size_t> first_op(n_ids, net.size());  // node -> first op touching it
    auto mask_of = [&](TermId id) -> uint64_t& {
      return node_mask.FindOrAdd(id, [&] { return id < base ? index.mask(id) : uint64_t{0}; });
    };
    auto pred_masks = [&](TermId p) -> StoreIndex::PredicateMasks {
      return p < base ? index.MasksOf(p) : index.MasksOfTerm(term_of(p));
    };
    // `why`: 0 subject (domain), 1 object (range), 2 rdf:type. The message is built only on failure.
    auto add_class = [&](size_t i, TermId node, uint64_t add, int why, TermId p) -> Status {
      uint64_t& mask = mask_of(node);
      uint64_t next = mask | add;
      if (std::popcount(next & exclusive) > 1) {
        const std::string pc = Compact(term_of(p));
        const std::string because = why == 0 ? "subject of " + pc + ", rdfs:domain"
                                  : why == 1 ? "object of " + pc + ", rdfs:range" : std::string("rdf:type");
        return fail(i, Compact(term_of(node)) + " would be a " + class_list(add & exclusive) + " (" + because +
                           ") but it is already a " + class_list(mask & exclusive) +
                           "; these classes are exclusive (cage:exclusive)");
      }
      mask = next;
      return Status::Ok();
    };
    for (uint32_t ni : delta_order) {
      const TripleKey& k = net[ni].first;
      const Delta& d = net[ni].second;
      size_t i = d.op;
      first_op.FindOrAdd(k.s, [&] { return i; });
      if (!d.added) continue;
      first_op.FindOrAdd(k.o, [&] { return i; });
      const auto pm = pred_masks(k.p);
      if (pm.domain) CAGE_RETURN_IF_ERROR(add_class(i, k.s, pm.domain, 0, k.p));
      if (pm.range) CAGE_RETURN_IF_ERROR(add_class(i, k.o, pm.range, 1, k.p));
      if (pm.is_type && term_of(k.o).is_iri())
        CAGE_RETURN_IF_ERROR(add_class(i, k.s, schema.ClassMask(term_of(k.o).text()), 2, k.p));
    }

    // Cardinalities over the final state.
    // `net` is SPO-sorted, so each (s, p) is one run: its change is +added -removed.
    struct SpChange { TermId s, p; long n; };
    std::vector<SpChange> change;
    for (const auto& [k, d] : net) {
      if (change.empty() || change.back().s != k.s || change.back().p != k.p) change.push_back({k.s, k.p, 0});
      change.back().n += d.added ? 1 : -1;
    }
    auto final_count = [&](TermId s, TermId p) -> long {
      long n = (s < base && p < base) ? static_cast<long>(index.Count(s, p, std::nullopt)) : 0;
      auto it = std::lower_bound(change.begin(), change.end(), std::make_pair(s, p), [](const SpChange& c, const auto& key) {
        return c.s < key.first || (c.s == key.first && c.p < key.second);
      });
      return n + ((it != change.end() && it->s == s && it->p == p) ? it->n : 0);
    };
    for (const SpChange& c : change) {
      const std::pair<TermId, TermId> sp{c.s, c.p};
      if (c.n <= 0) continue;
      const Term& p = term_of(sp.second);
      const auto* rule = rule_of(sp.second);
      if (!rule || !rule->max_cardinality) continue;
      long n = final_count(sp.first, sp.second);
      if (n > *rule->max_cardinality) {
        // Name the values: the stored ones and the batch's.
        std::vector<std::string> values;
        if (sp.first < base && sp.second < base)
          for (auto [lo, hi] = PrefixRange(index.spo(), sp.first, sp.second); lo != hi && values.size() < 4; ++lo)
            values.push_back(Compact(index.terms()[lo->c]));
        size_t culprit = 0;
        for (const auto& [k, d] : net) {
          if (!d.added || k.s != sp.first || k.p != sp.second) continue;
          if (values.size() < 4) values.push_back(Compact(term_of(k.o)));
          culprit = std::max(culprit, d.op);
        }
        std::string list;
        for (const auto& v : values) list += (list.empty() ? "" : ", ") + v;
        return fail(culprit, Compact(term_of(sp.first)) + " would have " + std::to_string(n) + " values of " +
                                 Compact(p) + " (" + list + "); at most " + std::to_string(*rule->max_cardinality) +
                                 " allowed (cage:maxCardinality)");
      }
    }
    // Minimum cardinalities for every touched node whose classes require them.
    struct MinRule { const Schema::PredicateRule* rule; uint64_t domain_mask; TermId pid; };
    std::vector<MinRule> min_rules;
    for (const auto& rule : schema.predicates()) {
      if (!rule.min_cardinality || *rule.min_cardinality <= 0) continue;
      const Term pt = Term::Iri(rule.iri);
      TermId pid = UINT32_MAX;
      if (auto id = index.Find(pt)) pid = *id;
      else if (auto t = batch.Find(pt); t && id_of[*t] >= base && id_of[*t] < kAbsent) pid = id_of[*t];  // a new term
      min_rules.push_back({&rule, schema.ClassMask(*rule.domain), pid});
    }
    if (!min_rules.empty()) {
      std::vector<std::pair<size_t, TermId>> touched;
      first_op.ForEach([&](TermId node, size_t i) { touched.push_back({i, node}); });
      std::sort(touched.begin(), touched.end());
      for (const auto& [i, node] : touched) {
        const uint64_t mask = mask_of(node);
        for (const MinRule& mr : min_rules) {
          if (!(mask & mr.domain_mask)) continue;
          long n = mr.pid == UINT32_MAX ? 0 : final_count(node, mr.pid);
          if (n < *mr.rule->min_cardinality)
            return fail(i, Compact(term_of(node)) + " is a " + Term::Iri(*mr.rule->domain).ToCompact() + " but has " +
                               std::to_string(n) + " values of " + Term::Iri(mr.rule->iri).ToCompact() + "; at least " +
                               std::to_string(*mr.rule->min_cardinality) + " required (cage:minCardinality)");
        }
      }
    }
  }

  // 4. The change: provenance ids, then the new terms the surviving additions use.
  std::vector<Provenance> new_provs;
  std::map<std::pair<uint8_t, std::string>, uint32_t> new_prov_ids;
  std::vector<Row4> added;
  std::vector<Row3> removed;
  added.reserve(net.size());
  const Provenance* last_provenance = nullptr;  // batches usually share one provenance
  uint32_t last_prov = 0;
  for (const auto& [k, d] : net) {  // SPO order: `added` and `removed` come out sorted
    if (!d.added) {
      removed.push_back({k.s, k.p, k.o});
      continue;
    }
    const Provenance& p = batch.provenance(ops[d.op]);
    uint32_t prov;
    if (last_provenance && last_provenance->origin == p.origin && last_provenance->source == p.source) {
      prov = last_prov;
    } else if (auto id = index.FindProvenance(p)) {
      prov = *id;
    } else {
      auto key = std::make_pair(static_cast<uint8_t>(p.origin), p.source);
      auto it = new_prov_ids.find(key);
      if (it == new_prov_ids.end()) {
        it = new_prov_ids.emplace(key, static_cast<uint32_t>(index.provenances().size() + new_provs.size())).first;
        new_provs.push_back(p);
      }
      prov = it->second;
    }
    last_provenance = &p;
    last_prov = prov;
    added.push_back({k.s, k.p, k.o, prov});
  }
  // Only terms used by a surviving addition are kept (ids stay dense: renumber the fresh ones).
  std::vector<TermId> renumber(fresh_order.size(), UINT32_MAX);
  std::vector<Term> new_terms;
  auto keep = [&](uint32_t& id) {
    if (id < base) return;
    uint32_t& r = renumber[id - base];
    if (r == UINT32_MAX) {
      r = base + static_cast<TermId>(new_terms.size());
      new_terms.push_back(batch_terms[fresh_order[id - base]]);
    }
    id = r;
  };
  for (Row4& r : added) { keep(r.a); keep(r.b); keep(r.c); }


  PreparedBatch out;
  out.first_term = base;
  out.first_provenance = static_cast<uint32_t>(index.provenances().size());
  local.added = added.size();
  local.removed = removed.size();
  out.summary = local;
  out.change.new_terms = std::move(new_terms);
  out.change.new_provenances = std::move(new_provs);
  out.change.added = std::move(added);
  out.change.removed = std::move(removed);
  return out;
}

}  // namespace cage::kg::internal
