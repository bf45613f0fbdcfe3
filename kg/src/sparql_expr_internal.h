// What the SPARQL evaluator (sparql_eval.cc) and its expressions (sparql_expr.cc) share: a
// solution row of term ids, the table that gives computed values (a COUNT, a STR(), a boolean)
// ids beside the store's, and expression evaluation with SPARQL's error semantics.
#pragma once

#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <regex>
#include <string>
#include <unordered_map>
#include <vector>

#include "cage/kg/triple_store.h"
#include "sparql_ast_internal.h"

namespace cage::kg::sparql_internal {

inline constexpr std::string_view kXsdNamespace = "http://www.w3.org/2001/XMLSchema#";
inline constexpr TermId kUnbound = 0xFFFFFFFFu;
// Computed values get ids from here up; a computed term the store holds gets the store's id, so
// equal ids are equal terms everywhere (DISTINCT, GROUP BY, joins).
inline constexpr TermId kComputedBase = 0x80000000u;

using Row = std::vector<TermId>;  // one id (or kUnbound) per query variable

// An expression's value: a term (stored, from the query text, or computed), a boolean, or an
// error (SPARQL's type error: an unbound variable, a comparison of incomparable terms...).
struct Value {
  enum class Kind : uint8_t { kError, kTerm, kBoolean };
  Kind kind = Kind::kError;
  const Term* ref = nullptr;  // kTerm: a term that outlives the value, else `owned`
  Term owned;
  bool boolean = false;

  const Term& term() const { return ref ? *ref : owned; }
  bool ok() const { return kind != Kind::kError; }
  static Value Error() { return {}; }
  static Value Bool(bool b) {
    Value v;
    v.kind = Kind::kBoolean;
    v.boolean = b;
    return v;
  }
  static Value Ref(const Term& t) {
    Value v;
    v.kind = Kind::kTerm;
    v.ref = &t;
    return v;
  }
  static Value Own(Term t) {
    Value v;
    v.kind = Kind::kTerm;
    v.owned = std::move(t);
    return v;
  }
};

class EvalContext {
 public:
  explicit EvalContext(const TripleStore& store) : store_(store) {}

  const TripleStore& store() const { return store_; }
  // The value of an id (@pre id != kUnbound).
  Value Get(TermId id) const;
  SparqlValue ToSparqlValue(TermId id) const;
  // The id of a value (@pre v.ok()): the store's when it holds the term, else a computed one.
  TermId Intern(const Value& v);
  // A compiled pattern for REGEX with pattern and flags that are not constant (cached), or
  // nullptr when the flags are not supported.
  std::shared_ptr<const std::regex> Regex(const std::string& pattern, const std::string& flags);

 private:
  const TripleStore& store_;
  std::deque<SparqlValue> computed_;  // deque: Values keep pointers to its terms
  std::unordered_map<std::string, TermId> computed_ids_;
  std::map<std::pair<std::string, std::string>, std::shared_ptr<const std::regex>> regexes_;
};

// Compiles REGEX's pattern with its flags ("i" supported; others: nullptr). An invalid pattern:
// nullptr too (REGEX then evaluates to an error, as SPARQL says).
std::shared_ptr<const std::regex> CompileRegex(const std::string& pattern, const std::string& flags);

// Evaluates `e` over `row`. Never throws; SPARQL errors are Value::Error().
Value Evaluate(const SparqlExpr& e, const Row& row, EvalContext& ctx);
// The effective boolean value (SPARQL 17.2.2), nullopt on a type error.
std::optional<bool> EffectiveBoolean(const Value& v);
// FILTER: true only when the EBV is true.
inline bool Passes(const SparqlExpr& e, const Row& row, EvalContext& ctx) {
  return EffectiveBoolean(Evaluate(e, row, ctx)).value_or(false);
}
// ORDER BY's total order (also MIN and MAX): errors and unbound first, then IRIs, then literals
// (numbers by value, strings by code point, then by datatype and lexical form).
int OrderCompare(const Value& a, const Value& b);

// Every variable `e` mentions (BOUND's included).
void ExprVariables(const SparqlExpr& e, std::vector<int>& out);

}  // namespace cage::kg::sparql_internal
