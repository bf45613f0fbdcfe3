// Evaluates a parsed SPARQL query over a TripleStore's indexes (sparql.h, "Evaluation").
//
// A group's elements run left to right, each extending the solution so far in place and undoing
// what it bound before it returns (no solution is copied on the way): triple patterns as an index
// nested-loop join — most selective pattern first given what is bound, RunQuery's greedy order —,
// OPTIONAL keeping the solution when its group matches nothing, UNION running each branch, MINUS
// dropping solutions its group matches on a shared variable. A FILTER is placed after the first
// element that certainly binds all its variables (inside the join when that element is a block
// of triple patterns), else at the end of its group. Then grouping and aggregates, HAVING, the
// SELECT expressions, ORDER BY, projection, DISTINCT, OFFSET and LIMIT. Without grouping or
// ordering, the join stops as soon as OFFSET + LIMIT rows (distinct ones for DISTINCT) are found.
#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <set>
#include <unordered_map>

#include "cage/kg/sparql.h"
#include "sparql_ast_internal.h"
#include "sparql_expr_internal.h"
#include "sparql_lex_internal.h"

namespace cage::kg {

using sparql_internal::EvalContext;
using sparql_internal::kUnbound;
using sparql_internal::Row;
using sparql_internal::Value;

namespace {

void PatternVariables(const SparqlGroup& g, std::vector<int>& out);

void ElementVariables(const SparqlElement& e, std::vector<int>& out) {
  for (const SparqlTriple& t : e.triples)
    for (const SparqlPatternTerm* pt : {&t.s, &t.p, &t.o})
      if (pt->var >= 0) out.push_back(pt->var);
  for (const SparqlGroup& g : e.groups) PatternVariables(g, out);
  if (e.kind == SparqlElement::Kind::kBind) out.push_back(e.var);
  for (int v : e.values_vars) out.push_back(v);
}
// Variables a group's patterns may bind (SELECT *'s in-scope variables; MINUS's domain).
void PatternVariables(const SparqlGroup& g, std::vector<int>& out) {
  for (const SparqlElement& e : g.elements)
    if (e.kind != SparqlElement::Kind::kMinus) ElementVariables(e, out);
}

// Variables every solution of an element binds.
std::set<int> CertainVariables(const SparqlElement& e);
std::set<int> CertainVariables(const SparqlGroup& g) {
  std::set<int> out;
  for (const SparqlElement& e : g.elements) {
    auto c = CertainVariables(e);
    out.insert(c.begin(), c.end());
  }
  return out;
}
std::set<int> CertainVariables(const SparqlElement& e) {
  std::set<int> out;
  switch (e.kind) {
    case SparqlElement::Kind::kTriples: {
      std::vector<int> v;
      ElementVariables(e, v);
      out.insert(v.begin(), v.end());
      break;
    }
    case SparqlElement::Kind::kGroup: out = CertainVariables(e.groups[0]); break;
    case SparqlElement::Kind::kUnion: {
      out = CertainVariables(e.groups[0]);
      for (size_t i = 1; i < e.groups.size(); ++i) {
        auto c = CertainVariables(e.groups[i]);
        std::set<int> both;
        std::set_intersection(out.begin(), out.end(), c.begin(), c.end(), std::inserter(both, both.end()));
        out = both;
      }
      break;
    }
    case SparqlElement::Kind::kValues:
      for (size_t i = 0; i < e.values_vars.size(); ++i) {
        bool always = true;
        for (const auto& row : e.values_rows) always = always && row[i].has_value();
        if (always) out.insert(e.values_vars[i]);
      }
      break;
    default: break;  // OPTIONAL, MINUS bind nothing for sure; BIND leaves its variable unbound on an error
  }
  return out;
}

// Where each FILTER of a group runs: after element i (filters[i]), or at the end (filters.back()).
struct GroupPlan {
  std::vector<std::vector<const SparqlExpr*>> filters;
};

struct ResolvedTriple {
  std::array<int, 3> var{-1, -1, -1};
  std::array<TermId, 3> id{0, 0, 0};
  bool matches_nothing = false;
};

class Evaluator {
 public:
  Evaluator(const TripleStore& store, const SparqlQuery& q, const QueryBudget& budget)
      : ctx_(store), q_(q), budget_(budget) {
    Prepare(q.where);
  }

  EvalContext& ctx() { return ctx_; }
  const Status& over() const { return over_; }
  size_t scanned() const { return scanned_; }
  bool stopped() const { return stop_; }
  void Stop() { stop_ = true; }

  // Counts one unit of work against the budget; false (and stop) when it is spent.
  bool Tick() {
    ++scanned_;
    if (budget_.max_rows_scanned && scanned_ > budget_.max_rows_scanned) {
      over_ = OutOfRangeError("the query was stopped after scanning " + std::to_string(budget_.max_rows_scanned) +
                              " index rows and solutions, its bound (max_rows_scanned); make the pattern more "
                              "selective or add LIMIT");
      stop_ = true;
      return false;
    }
    if (scanned_ % kQueryCheckInterval != 0) return true;
    if (budget_.cancel && budget_.cancel->load(std::memory_order_relaxed)) {
      over_ = UnavailableError("the query was cancelled after scanning " + std::to_string(scanned_) + " index rows");
      stop_ = true;
      return false;
    }
    if (std::chrono::steady_clock::now() >= budget_.deadline) {
      over_ = DeadlineExceededError("the query was stopped at " + budget_.deadline_source + " after scanning " +
                                    std::to_string(scanned_) + " index rows; make the pattern more selective or add LIMIT");
      stop_ = true;
      return false;
    }
    return true;
  }

  using Sink = std::function<bool(Row&)>;  // false: enumerate no further

  bool Group(const SparqlGroup& g, Row& row, const Sink& sink) { return Elements(g, plans_.at(&g), 0, row, sink); }

 private:
  void Prepare(const SparqlGroup& g) {
    GroupPlan& plan = plans_[&g];
    plan.filters.assign(g.elements.size() + 1, {});
    std::vector<std::set<int>> certain;
    std::set<int> so_far;
    for (const SparqlElement& e : g.elements) {
      auto c = CertainVariables(e);
      so_far.insert(c.begin(), c.end());
      certain.push_back(so_far);
      for (const SparqlGroup& inner : e.groups) Prepare(inner);
      for (const SparqlTriple& t : e.triples) Resolve(t);
    }
    for (const SparqlExpr& f : g.filters) {
      std::vector<int> vars;
      sparql_internal::ExprVariables(f, vars);
      size_t at = g.elements.size();
      const bool uses_bound = HasBound(f);  // BOUND's value may change when a later element binds
      for (size_t i = 0; i < certain.size() && !uses_bound; ++i)
        if (std::all_of(vars.begin(), vars.end(), [&](int v) { return certain[i].count(v) > 0; })) {
          at = i;
          break;
        }
      plan.filters[at].push_back(&f);
    }
  }
  static bool HasBound(const SparqlExpr& e) {
    if (e.op == ExprOp::kCall && (e.function == "BOUND" || e.function == "COALESCE" || e.function == "IF")) return true;
    return std::any_of(e.args.begin(), e.args.end(), HasBound);
  }
  void Resolve(const SparqlTriple& t) {
    ResolvedTriple r;
    const SparqlPatternTerm* pts[3] = {&t.s, &t.p, &t.o};
    for (int k = 0; k < 3; ++k) {
      if (pts[k]->var >= 0) {
        r.var[k] = pts[k]->var;
        continue;
      }
      const SparqlConstant& c = pts[k]->constant;
      auto id = c.matchable ? ctx_.store().Lookup(c.value.term) : std::nullopt;
      if (!id) r.matches_nothing = true;
      else r.id[k] = *id;
    }
    resolved_[&t] = r;
  }

  bool PassAll(const std::vector<const SparqlExpr*>& filters, const Row& row) {
    for (const SparqlExpr* f : filters)
      if (!sparql_internal::Passes(*f, row, ctx_)) return false;
    return true;
  }

  bool Elements(const SparqlGroup& g, const GroupPlan& plan, size_t i, Row& row, const Sink& sink) {
    if (stop_) return false;
    if (i == g.elements.size()) return !PassAll(plan.filters[i], row) || sink(row);
    const SparqlElement& e = g.elements[i];
    const auto& after = plan.filters[i];
    const Sink next = [&](Row& r) {
      if (e.kind != SparqlElement::Kind::kTriples && !PassAll(after, r)) return true;
      return Elements(g, plan, i + 1, r, sink);
    };
    switch (e.kind) {
      case SparqlElement::Kind::kTriples: return Triples(e.triples, after, row, next);
      case SparqlElement::Kind::kGroup: return Group(e.groups[0], row, next);
      case SparqlElement::Kind::kUnion:
        for (const SparqlGroup& branch : e.groups)
          if (!Group(branch, row, next) || stop_) return false;
        return true;
      case SparqlElement::Kind::kOptional: {
        bool matched = false;
        if (!Group(e.groups[0], row, [&](Row& r) { matched = true; return next(r); })) return false;
        return stop_ ? false : matched || next(row);
      }
      case SparqlElement::Kind::kMinus: {
        std::vector<int> vars;
        PatternVariables(e.groups[0], vars);
        const bool shares = std::any_of(vars.begin(), vars.end(), [&](int v) { return row[static_cast<size_t>(v)] != kUnbound; });
        bool matched = false;
        if (shares) Group(e.groups[0], row, [&](Row&) { matched = true; return false; });
        if (stop_) return false;
        return matched || next(row);
      }
      case SparqlElement::Kind::kBind: {
        TermId& slot = row[static_cast<size_t>(e.var)];
        if (slot != kUnbound) return next(row);  // already bound: BIND cannot rebind (kept as is)
        Value v = sparql_internal::Evaluate(e.expr, row, ctx_);
        if (v.ok()) slot = ctx_.Intern(v);
        const bool more = next(row);
        row[static_cast<size_t>(e.var)] = kUnbound;
        return more;
      }
      case SparqlElement::Kind::kValues: {
        for (const auto& values : e.values_rows) {
          if (!Tick()) return false;
          std::vector<int> newly;
          bool compatible = true;
          for (size_t k = 0; k < values.size() && compatible; ++k) {
            if (!values[k]) continue;
            Value v;
            if (values[k]->value.is_boolean) v = Value::Bool(values[k]->value.boolean);
            else v = Value::Ref(values[k]->value.term);
            const TermId id = ctx_.Intern(v);
            TermId& slot = row[static_cast<size_t>(e.values_vars[k])];
            if (slot == kUnbound) { slot = id; newly.push_back(e.values_vars[k]); }
            else if (slot != id) compatible = false;
          }
          const bool more = !compatible || next(row);
          for (int v : newly) row[static_cast<size_t>(v)] = kUnbound;
          if (!more) return false;
        }
        return true;
      }
    }
    return true;
  }

  // A block of triple patterns: the index nested-loop join, with the filters that `after` places
  // here checked at the first depth where their variables are bound.
  bool Triples(const std::vector<SparqlTriple>& triples, const std::vector<const SparqlExpr*>& filters, Row& row,
               const Sink& next) {
    std::vector<const ResolvedTriple*> todo;
    for (const SparqlTriple& t : triples) {
      const ResolvedTriple& r = resolved_.at(&t);
      if (r.matches_nothing) return true;
      todo.push_back(&r);
    }
    std::vector<bool> bound(q_.var_names.size());
    for (size_t v = 0; v < row.size(); ++v) bound[v] = row[v] != kUnbound;
    std::vector<const ResolvedTriple*> order;
    while (!todo.empty()) {
      size_t best = 0;
      double best_cost = 0;
      for (size_t i = 0; i < todo.size(); ++i) {
        const ResolvedTriple& r = *todo[i];
        std::optional<TermId> ids[3];
        int bound_vars = 0;
        for (int k = 0; k < 3; ++k) {
          if (r.var[k] < 0) ids[k] = r.id[k];
          else if (bound[static_cast<size_t>(r.var[k])]) {
            const TermId id = row[static_cast<size_t>(r.var[k])];
            if (id != kUnbound && id < sparql_internal::kComputedBase) ids[k] = id;
            ++bound_vars;
          }
        }
        double cost = static_cast<double>(ctx_.store().Count(ids[0], ids[1], ids[2]));
        for (int k = 0; k < 3; ++k)
          if (r.var[k] >= 0 && bound[static_cast<size_t>(r.var[k])] && !ids[k]) cost /= 100.0;
        if (bound_vars == 0 && !order.empty()) cost *= 1e6;  // avoid cross products
        if (i == 0 || cost < best_cost) { best = i; best_cost = cost; }
      }
      for (int v : todo[best]->var)
        if (v >= 0) bound[static_cast<size_t>(v)] = true;
      order.push_back(todo[best]);
      todo.erase(todo.begin() + static_cast<long>(best));
    }
    // Filter i runs after depth filter_depth[i] (0: before the join, on what the row binds).
    std::vector<std::vector<const SparqlExpr*>> at_depth(order.size() + 1);
    {
      std::vector<bool> b(q_.var_names.size());
      for (size_t v = 0; v < row.size(); ++v) b[v] = row[v] != kUnbound;
      std::vector<bool> placed(filters.size());
      for (size_t d = 0; d <= order.size(); ++d) {
        if (d > 0)
          for (int v : order[d - 1]->var)
            if (v >= 0) b[static_cast<size_t>(v)] = true;
        for (size_t f = 0; f < filters.size(); ++f) {
          if (placed[f]) continue;
          std::vector<int> vars;
          sparql_internal::ExprVariables(*filters[f], vars);
          if (d == order.size() || std::all_of(vars.begin(), vars.end(), [&](int v) { return b[static_cast<size_t>(v)]; })) {
            at_depth[d].push_back(filters[f]);
            placed[f] = true;
          }
        }
      }
    }
    if (!PassAll(at_depth[0], row)) return true;
    std::function<bool(size_t)> step = [&](size_t depth) -> bool {
      if (depth == order.size()) return next(row);
      const ResolvedTriple& r = *order[depth];
      std::optional<TermId> ids[3];
      for (int k = 0; k < 3; ++k) {
        if (r.var[k] < 0) { ids[k] = r.id[k]; continue; }
        const TermId id = row[static_cast<size_t>(r.var[k])];
        if (id == kUnbound) continue;
        if (id >= sparql_internal::kComputedBase) return true;  // a computed value is in no triple
        ids[k] = id;
      }
      bool more = true;
      ctx_.store().Match(ids[0], ids[1], ids[2], [&](const EncodedTriple& t) {
        if (!Tick()) return more = false;
        const TermId got[3] = {t.s, t.p, t.o};
        int newly[3];
        int n = 0;
        bool ok = true;
        for (int k = 0; k < 3 && ok; ++k) {
          const int v = r.var[k];
          if (v < 0) continue;
          TermId& slot = row[static_cast<size_t>(v)];
          if (slot == kUnbound) { slot = got[k]; newly[n++] = v; }
          else if (slot != got[k]) ok = false;  // ?x ?p ?x
        }
        if (ok && PassAll(at_depth[depth + 1], row)) more = step(depth + 1);
        for (int i = 0; i < n; ++i) row[static_cast<size_t>(newly[i])] = kUnbound;
        return more && !stop_;
      });
      return more && !stop_;
    };
    return step(0);
  }

  EvalContext ctx_;
  const SparqlQuery& q_;
  const QueryBudget& budget_;
  std::unordered_map<const SparqlGroup*, GroupPlan> plans_;
  std::unordered_map<const SparqlTriple*, ResolvedTriple> resolved_;
  size_t scanned_ = 0;
  bool stop_ = false;
  Status over_;
};

}  // namespace

// Defined in sparql_solutions.cc: grouping, ordering and projection of the solutions.
StatusOr<SparqlResult> FinishSolutions(const SparqlQuery& q, std::vector<Row> rows, EvalContext& ctx,
                                       size_t max_rows, const std::function<bool()>& tick);

ParsedSparql::ParsedSparql(std::unique_ptr<SparqlQuery> query) : query_(std::move(query)) {}
ParsedSparql::ParsedSparql(ParsedSparql&&) noexcept = default;
ParsedSparql& ParsedSparql::operator=(ParsedSparql&&) noexcept = default;
ParsedSparql::~ParsedSparql() = default;
bool ParsedSparql::is_ask() const { return query_->ask; }

Status FinishSparqlQuery(SparqlQuery& q, std::string_view text) {
  if (q.select_star) {
    if (q.grouped)
      return InvalidArgumentError(sparql_internal::Where(text, q.select_offset) +
                                  ": SELECT * cannot be used with GROUP BY or aggregates: name the projected variables");
    std::vector<int> vars;
    PatternVariables(q.where, vars);
    std::sort(vars.begin(), vars.end());
    vars.erase(std::unique(vars.begin(), vars.end()), vars.end());
    for (int v : vars) q.projection.push_back({v, std::nullopt});
  }
  if (q.grouped) {
    auto grouped = [&](int v) {
      return std::find(q.group_by.begin(), q.group_by.end(), v) != q.group_by.end() ||
             std::find(q.aggregate_vars.begin(), q.aggregate_vars.end(), v) != q.aggregate_vars.end();
    };
    std::vector<int> aliases;
    for (const SparqlProjection& p : q.projection) {
      std::vector<int> vars;
      if (p.expr) sparql_internal::ExprVariables(*p.expr, vars);
      else vars.push_back(p.var);
      for (int v : vars)
        if (!grouped(v) && std::find(aliases.begin(), aliases.end(), v) == aliases.end())
          return InvalidArgumentError(sparql_internal::Where(text, p.offset) + ": ?" + q.var_names[static_cast<size_t>(v)] +
                                      " is projected but neither grouped (GROUP BY) nor aggregated");
      if (p.expr) aliases.push_back(p.var);
    }
  }
  return Status::Ok();
}

StatusOr<SparqlResult> RunSparql(const TripleStore& store, std::string_view text, size_t max_rows,
                                 const QueryBudget& budget, QueryCost* cost) {
  CAGE_ASSIGN_OR_RETURN(ParsedSparql q, ParseSparql(text));
  return RunSparql(store, q, max_rows, budget, cost);
}

StatusOr<SparqlResult> RunSparql(const TripleStore& store, const ParsedSparql& parsed, size_t max_rows,
                                 const QueryBudget& budget, QueryCost* cost) {
  const SparqlQuery& q = parsed.query();
  Evaluator eval(store, q, budget);
  Row row(q.var_names.size(), kUnbound);
  std::vector<Row> rows;
  // Rows enough to answer without sorting or grouping: OFFSET + LIMIT (+1 to see a truncation).
  std::optional<size_t> enough;
  if (q.ask) enough = 1;
  else if (!q.grouped && q.order.empty() && (q.limit || max_rows) &&
           std::none_of(q.projection.begin(), q.projection.end(), [](const SparqlProjection& p) { return p.expr.has_value(); })) {
    const size_t limit = q.limit ? *q.limit : SIZE_MAX - 1;
    enough = q.offset + std::min(limit, max_rows ? max_rows + 1 : limit);
  }
  std::set<std::vector<TermId>> distinct_seen;
  eval.Group(q.where, row, [&](Row& r) {
    if (!eval.Tick()) return false;
    if (enough && q.distinct) {
      std::vector<TermId> key;
      for (const SparqlProjection& p : q.projection) key.push_back(r[static_cast<size_t>(p.var)]);
      if (!distinct_seen.insert(std::move(key)).second) return true;
    }
    rows.push_back(r);
    if (enough && rows.size() >= *enough) {
      eval.Stop();
      return false;
    }
    return true;
  });
  if (!eval.over().ok()) {
    if (cost) cost->rows_scanned = eval.scanned();
    return eval.over();
  }
  if (q.ask) {
    if (cost) cost->rows_scanned = eval.scanned();
    SparqlResult result;
    result.is_ask = true;
    result.ask = !rows.empty();
    return result;
  }
  auto result = FinishSolutions(q, std::move(rows), eval.ctx(), max_rows, [&] { return eval.Tick(); });
  if (cost) cost->rows_scanned = eval.scanned();
  if (!eval.over().ok()) return eval.over();
  return result;
}

}  // namespace cage::kg
