// The solution modifiers of a SELECT (SPARQL 1.1, section 18.2.4-5), in the algebra's order:
// grouping with its aggregates, HAVING, the SELECT expressions, ORDER BY, projection, DISTINCT,
// OFFSET and LIMIT; then the result's values.
#include <algorithm>
#include <functional>
#include <map>
#include <numeric>
#include <set>

#include "sparql_ast_internal.h"
#include "sparql_expr_internal.h"

namespace cage::kg {

using sparql_internal::EvalContext;
using sparql_internal::kUnbound;
using sparql_internal::Row;
using sparql_internal::Value;

namespace {

// One aggregate over a group's solutions: the id of its value, kUnbound on an error (COUNT
// skips errors; SUM, MIN and MAX are an error when a value is; SAMPLE takes the first value).
TermId Aggregate(const SparqlAggregate& a, const std::vector<size_t>& members, const std::vector<Row>& rows,
                 EvalContext& ctx) {
  if (a.star) {
    if (!a.distinct) return ctx.Intern(Value::Own(Term::Integer(static_cast<int64_t>(members.size()))));
    std::set<Row> seen;
    for (size_t m : members) seen.insert(rows[m]);
    return ctx.Intern(Value::Own(Term::Integer(static_cast<int64_t>(seen.size()))));
  }
  std::vector<Value> values;
  std::set<TermId> seen;
  bool error = false;
  for (size_t m : members) {
    Value v = sparql_internal::Evaluate(a.arg, rows[m], ctx);
    if (!v.ok()) {
      error = true;
      continue;
    }
    if (a.distinct && !seen.insert(ctx.Intern(v)).second) continue;
    values.push_back(std::move(v));
  }
  if (a.function == "COUNT") return ctx.Intern(Value::Own(Term::Integer(static_cast<int64_t>(values.size()))));
  if (a.function == "SAMPLE") return values.empty() ? kUnbound : ctx.Intern(values.front());
  if (error) return kUnbound;
  if (a.function == "SUM") {
    bool ints = true;
    int64_t isum = 0;
    double dsum = 0;
    for (const Value& v : values) {
      if (v.kind != Value::Kind::kTerm) return kUnbound;
      const Term& t = v.term();
      if (t.kind() == TermKind::kInteger) {
        if (__builtin_add_overflow(isum, t.integer(), &isum)) return kUnbound;
        dsum += static_cast<double>(t.integer());
      } else if (t.kind() == TermKind::kDouble) {
        ints = false;
        dsum += t.real();
      } else {
        return kUnbound;
      }
    }
    return ctx.Intern(Value::Own(ints ? Term::Integer(isum) : Term::Double(dsum)));
  }
  if (values.empty()) return kUnbound;  // MIN, MAX of nothing
  const bool is_min = a.function == "MIN";
  size_t best = 0;
  for (size_t i = 1; i < values.size(); ++i) {
    const int c = sparql_internal::OrderCompare(values[i], values[best]);
    if (is_min ? c < 0 : c > 0) best = i;
  }
  return ctx.Intern(values[best]);
}

std::vector<Row> Group(const SparqlQuery& q, const std::vector<Row>& rows, EvalContext& ctx) {
  std::map<std::vector<TermId>, size_t> index;
  std::vector<std::vector<size_t>> members;
  std::vector<std::vector<TermId>> keys;
  for (size_t i = 0; i < rows.size(); ++i) {
    std::vector<TermId> key;
    for (int v : q.group_by) key.push_back(rows[i][static_cast<size_t>(v)]);
    auto [it, inserted] = index.try_emplace(key, members.size());
    if (inserted) {
      members.emplace_back();
      keys.push_back(std::move(key));
    }
    members[it->second].push_back(i);
  }
  if (q.group_by.empty() && members.empty()) {  // aggregates over no solution: one group
    members.emplace_back();
    keys.emplace_back();
  }
  std::vector<Row> out;
  for (size_t g = 0; g < members.size(); ++g) {
    Row r(q.var_names.size(), kUnbound);
    for (size_t k = 0; k < q.group_by.size(); ++k) r[static_cast<size_t>(q.group_by[k])] = keys[g][k];
    for (size_t a = 0; a < q.aggregates.size(); ++a)
      r[static_cast<size_t>(q.aggregate_vars[a])] = Aggregate(q.aggregates[a], members[g], rows, ctx);
    out.push_back(std::move(r));
  }
  return out;
}

}  // namespace

StatusOr<SparqlResult> FinishSolutions(const SparqlQuery& q, std::vector<Row> rows, EvalContext& ctx,
                                       size_t max_rows, const std::function<bool()>& tick) {
  if (q.grouped) {
    rows = Group(q, rows, ctx);
    std::vector<Row> kept;
    for (Row& r : rows) {
      if (!tick()) return SparqlResult{};
      if (std::all_of(q.having.begin(), q.having.end(), [&](const SparqlExpr& h) { return sparql_internal::Passes(h, r, ctx); }))
        kept.push_back(std::move(r));
    }
    rows = std::move(kept);
  }
  for (Row& r : rows) {
    for (const SparqlProjection& p : q.projection) {
      if (!p.expr) continue;
      Value v = sparql_internal::Evaluate(*p.expr, r, ctx);
      r[static_cast<size_t>(p.var)] = v.ok() ? ctx.Intern(v) : kUnbound;
    }
  }
  if (!q.order.empty()) {
    std::vector<std::vector<Value>> keys(rows.size());
    for (size_t i = 0; i < rows.size(); ++i) {
      if (!tick()) return SparqlResult{};
      for (const SparqlOrderKey& k : q.order) keys[i].push_back(sparql_internal::Evaluate(k.expr, rows[i], ctx));
    }
    std::vector<size_t> perm(rows.size());
    std::iota(perm.begin(), perm.end(), 0);
    std::stable_sort(perm.begin(), perm.end(), [&](size_t a, size_t b) {
      for (size_t k = 0; k < q.order.size(); ++k) {
        int c = sparql_internal::OrderCompare(keys[a][k], keys[b][k]);
        if (q.order[k].descending) c = -c;
        if (c != 0) return c < 0;
      }
      return false;
    });
    std::vector<Row> sorted;
    sorted.reserve(rows.size());
    for (size_t i : perm) sorted.push_back(std::move(rows[i]));
    rows = std::move(sorted);
  }

  SparqlResult result;
  for (const SparqlProjection& p : q.projection) result.variables.push_back(q.var_names[static_cast<size_t>(p.var)]);
  std::set<std::vector<TermId>> seen;
  size_t skipped = 0;
  for (const Row& r : rows) {
    std::vector<TermId> projected;
    projected.reserve(q.projection.size());
    for (const SparqlProjection& p : q.projection) projected.push_back(r[static_cast<size_t>(p.var)]);
    if (q.distinct && !seen.insert(projected).second) continue;
    if (skipped < q.offset) {
      ++skipped;
      continue;
    }
    if (q.limit && result.rows.size() >= *q.limit) break;
    if (max_rows && result.rows.size() >= max_rows) {
      result.truncated = true;
      break;
    }
    std::vector<std::optional<SparqlValue>> out;
    out.reserve(projected.size());
    for (TermId id : projected) {
      if (id == kUnbound) out.emplace_back();
      else out.push_back(ctx.ToSparqlValue(id));
    }
    result.rows.push_back(std::move(out));
  }
  return result;
}

}  // namespace cage::kg
