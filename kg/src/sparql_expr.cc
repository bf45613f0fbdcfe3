// SPARQL expressions (W3C SPARQL 1.1, section 17): operators with the spec's type-error
// semantics (an error is a value; || and && follow the three-valued tables), the built-in
// functions sparql.h lists, and ORDER BY's order. UCASE and LCASE change ASCII letters only.
#include <cmath>
#include <limits>

#include "cage/kg/vocabulary.h"
#include "sparql_expr_internal.h"

namespace cage::kg::sparql_internal {
namespace {

constexpr std::string_view kXsd = kXsdNamespace;

bool IsNumeric(const Value& v) {
  return v.kind == Value::Kind::kTerm &&
         (v.term().kind() == TermKind::kInteger || v.term().kind() == TermKind::kDouble);
}
bool IsString(const Value& v) { return v.kind == Value::Kind::kTerm && v.term().kind() == TermKind::kString; }
bool IsLiteral(const Value& v) {
  return v.kind == Value::Kind::kBoolean || (v.kind == Value::Kind::kTerm && v.term().is_literal());
}
double Real(const Value& v) {
  return v.term().kind() == TermKind::kInteger ? static_cast<double>(v.term().integer()) : v.term().real();
}

// -1 / 0 / 1 for values SPARQL's '<' compares (numbers, strings, booleans); nullopt otherwise.
std::optional<int> CompareOrdered(const Value& a, const Value& b) {
  if (IsNumeric(a) && IsNumeric(b)) {
    if (a.term().kind() == TermKind::kInteger && b.term().kind() == TermKind::kInteger) {
      const int64_t x = a.term().integer(), y = b.term().integer();
      return x < y ? -1 : x > y ? 1 : 0;
    }
    const double x = Real(a), y = Real(b);
    if (std::isnan(x) || std::isnan(y)) return std::nullopt;
    return x < y ? -1 : x > y ? 1 : 0;
  }
  if (IsString(a) && IsString(b)) {
    const int c = a.term().text().compare(b.term().text());  // UTF-8 byte order is code point order
    return c < 0 ? -1 : c > 0 ? 1 : 0;
  }
  if (a.kind == Value::Kind::kBoolean && b.kind == Value::Kind::kBoolean)
    return static_cast<int>(a.boolean) - static_cast<int>(b.boolean);
  return std::nullopt;
}

bool SameTerm(const Value& a, const Value& b) {
  if (a.kind != b.kind) return false;
  if (a.kind == Value::Kind::kBoolean) return a.boolean == b.boolean;
  return a.term() == b.term();
}

// '=': numbers and strings by value; the same term is equal; an IRI differs from everything
// else; two literals of types that cannot be compared are an error.
Value Equals(const Value& a, const Value& b) {
  if (!a.ok() || !b.ok()) return Value::Error();
  if (auto c = CompareOrdered(a, b)) return Value::Bool(*c == 0);
  if (SameTerm(a, b)) return Value::Bool(true);
  if (IsLiteral(a) && IsLiteral(b)) return Value::Error();
  return Value::Bool(false);
}

Value Arithmetic(ExprOp op, const Value& a, const Value& b) {
  if (!IsNumeric(a) || !IsNumeric(b)) return Value::Error();
  const bool ints = a.term().kind() == TermKind::kInteger && b.term().kind() == TermKind::kInteger;
  if (ints && op != ExprOp::kDiv) {
    int64_t r = 0;
    const int64_t x = a.term().integer(), y = b.term().integer();
    const bool overflow = op == ExprOp::kAdd   ? __builtin_add_overflow(x, y, &r)
                          : op == ExprOp::kSub ? __builtin_sub_overflow(x, y, &r)
                                               : __builtin_mul_overflow(x, y, &r);
    if (overflow) return Value::Error();
    return Value::Own(Term::Integer(r));
  }
  const double x = Real(a), y = Real(b);
  if (op == ExprOp::kDiv && ints && y == 0) return Value::Error();  // integer division by zero
  const double r = op == ExprOp::kAdd ? x + y : op == ExprOp::kSub ? x - y : op == ExprOp::kMul ? x * y : x / y;
  return Value::Own(Term::Double(r));
}

// The string a STR-like function reads: a string literal's value (nullopt for anything else).
const std::string* StringArg(const Value& v) { return IsString(v) ? &v.term().text() : nullptr; }

size_t CodePoints(const std::string& s) {
  size_t n = 0;
  for (unsigned char c : s) n += (c & 0xC0) != 0x80;
  return n;
}

Value Call(const SparqlExpr& e, const Row& row, EvalContext& ctx) {
  const std::string& f = e.function;
  if (f == "BOUND") return Value::Bool(row[static_cast<size_t>(e.args[0].var)] != kUnbound);
  if (f == "COALESCE") {
    for (const SparqlExpr& arg : e.args) {
      Value v = Evaluate(arg, row, ctx);
      if (v.ok()) return v;
    }
    return Value::Error();
  }
  if (f == "IF") {
    auto cond = EffectiveBoolean(Evaluate(e.args[0], row, ctx));
    if (!cond) return Value::Error();
    return Evaluate(e.args[*cond ? 1 : 2], row, ctx);
  }
  std::vector<Value> a;
  a.reserve(e.args.size());
  for (const SparqlExpr& arg : e.args) {
    a.push_back(Evaluate(arg, row, ctx));
    if (!a.back().ok()) return Value::Error();  // every other function is strict in its arguments
  }
  if (f == "ISIRI" || f == "ISURI") return Value::Bool(a[0].kind == Value::Kind::kTerm && a[0].term().is_iri());
  if (f == "ISLITERAL") return Value::Bool(IsLiteral(a[0]));
  if (f == "ISBLANK") return Value::Bool(false);  // the graph has no blank nodes
  if (f == "ISNUMERIC") return Value::Bool(IsNumeric(a[0]));
  if (f == "SAMETERM") return Value::Bool(SameTerm(a[0], a[1]));
  if (f == "STR") {
    if (a[0].kind == Value::Kind::kBoolean) return Value::Own(Term::String(a[0].boolean ? "true" : "false"));
    return Value::Own(Term::String(a[0].term().Lexical()));
  }
  if (f == "LANG") return IsLiteral(a[0]) ? Value::Own(Term::String("")) : Value::Error();
  if (f == "DATATYPE") {
    if (a[0].kind == Value::Kind::kBoolean) return Value::Own(Term::Iri(std::string(kXsd) + "boolean"));
    if (!a[0].term().is_literal()) return Value::Error();
    return Value::Own(Term::Iri(a[0].term().DatatypeIri()));
  }
  if (f == "IRI" || f == "URI") {
    if (a[0].kind == Value::Kind::kTerm && a[0].term().is_iri()) return a[0];
    if (const std::string* s = StringArg(a[0])) return Value::Own(Term::Iri(*s));
    return Value::Error();
  }
  if (f == "LANGMATCHES") {
    const std::string *tag = StringArg(a[0]), *range = StringArg(a[1]);
    if (!tag || !range) return Value::Error();
    if (*range == "*") return Value::Bool(!tag->empty());
    if (tag->size() < range->size()) return Value::Bool(false);
    for (size_t i = 0; i < range->size(); ++i)
      if (std::tolower(static_cast<unsigned char>((*tag)[i])) != std::tolower(static_cast<unsigned char>((*range)[i])))
        return Value::Bool(false);
    return Value::Bool(tag->size() == range->size() || (*tag)[range->size()] == '-');
  }
  if (f == "STRLEN") {
    const std::string* s = StringArg(a[0]);
    return s ? Value::Own(Term::Integer(static_cast<int64_t>(CodePoints(*s)))) : Value::Error();
  }
  if (f == "UCASE" || f == "LCASE") {
    const std::string* s = StringArg(a[0]);
    if (!s) return Value::Error();
    std::string out = *s;
    for (char& c : out)
      if (static_cast<unsigned char>(c) < 0x80) c = static_cast<char>(f == "UCASE" ? std::toupper(c) : std::tolower(c));
    return Value::Own(Term::String(std::move(out)));
  }
  if (f == "CONTAINS" || f == "STRSTARTS" || f == "STRENDS") {
    const std::string *s = StringArg(a[0]), *t = StringArg(a[1]);
    if (!s || !t) return Value::Error();
    if (f == "CONTAINS") return Value::Bool(s->find(*t) != std::string::npos);
    if (f == "STRSTARTS") return Value::Bool(s->compare(0, t->size(), *t) == 0);
    return Value::Bool(s->size() >= t->size() && s->compare(s->size() - t->size(), t->size(), *t) == 0);
  }
  if (f == "REGEX") {
    const std::string *s = StringArg(a[0]), *pattern = StringArg(a[1]);
    const std::string* flags = a.size() > 2 ? StringArg(a[2]) : nullptr;
    if (!s || !pattern || (a.size() > 2 && !flags)) return Value::Error();
    auto re = e.regex ? e.regex : ctx.Regex(*pattern, flags ? *flags : "");
    if (!re) return Value::Error();
    return Value::Bool(std::regex_search(*s, *re));
  }
  return Value::Error();
}

}  // namespace

std::shared_ptr<const std::regex> CompileRegex(const std::string& pattern, const std::string& flags) {
  auto options = std::regex::ECMAScript;
  for (char c : flags) {
    if (c == 'i') options |= std::regex::icase;
    else return nullptr;
  }
  try {
    return std::make_shared<const std::regex>(pattern, options);
  } catch (const std::regex_error&) {
    return nullptr;
  }
}

Value EvalContext::Get(TermId id) const {
  if (id < kComputedBase) return Value::Ref(store_.term(id));
  const SparqlValue& v = computed_[id - kComputedBase];
  return v.is_boolean ? Value::Bool(v.boolean) : Value::Ref(v.term);
}

SparqlValue EvalContext::ToSparqlValue(TermId id) const {
  if (id < kComputedBase) return SparqlValue{store_.term(id)};
  return computed_[id - kComputedBase];
}

TermId EvalContext::Intern(const Value& v) {
  std::string key;
  if (v.kind == Value::Kind::kBoolean) {
    key = v.boolean ? "B1" : "B0";
  } else {
    if (auto id = store_.Lookup(v.term())) return *id;
    key = "T" + v.term().Key();
  }
  auto [it, inserted] = computed_ids_.try_emplace(key, kComputedBase + static_cast<TermId>(computed_.size()));
  if (inserted) {
    SparqlValue sv;
    if (v.kind == Value::Kind::kBoolean) {
      sv.is_boolean = true;
      sv.boolean = v.boolean;
    } else {
      sv.term = v.term();
    }
    computed_.push_back(std::move(sv));
  }
  return it->second;
}

std::shared_ptr<const std::regex> EvalContext::Regex(const std::string& pattern, const std::string& flags) {
  auto [it, inserted] = regexes_.try_emplace({pattern, flags});
  if (inserted) it->second = CompileRegex(pattern, flags);
  return it->second;
}

std::optional<bool> EffectiveBoolean(const Value& v) {
  if (v.kind == Value::Kind::kBoolean) return v.boolean;
  if (v.kind == Value::Kind::kError) return std::nullopt;
  const Term& t = v.term();
  if (t.kind() == TermKind::kString) return !t.text().empty();
  if (t.kind() == TermKind::kInteger) return t.integer() != 0;
  if (t.kind() == TermKind::kDouble) return t.real() != 0 && !std::isnan(t.real());
  return std::nullopt;
}

Value Evaluate(const SparqlExpr& e, const Row& row, EvalContext& ctx) {
  switch (e.op) {
    case ExprOp::kConstant: {
      const SparqlValue& c = e.constant.value;
      return c.is_boolean ? Value::Bool(c.boolean) : Value::Ref(c.term);
    }
    case ExprOp::kVariable:
    case ExprOp::kAggregate: {
      const TermId id = row[static_cast<size_t>(e.var)];
      return id == kUnbound ? Value::Error() : ctx.Get(id);
    }
    case ExprOp::kOr:
    case ExprOp::kAnd: {
      const bool is_or = e.op == ExprOp::kOr;
      auto l = EffectiveBoolean(Evaluate(e.args[0], row, ctx));
      if (l && *l == is_or) return Value::Bool(is_or);  // true || x, false && x
      auto r = EffectiveBoolean(Evaluate(e.args[1], row, ctx));
      if (r && *r == is_or) return Value::Bool(is_or);
      if (!l || !r) return Value::Error();
      return Value::Bool(!is_or);
    }
    case ExprOp::kNot: {
      auto b = EffectiveBoolean(Evaluate(e.args[0], row, ctx));
      return b ? Value::Bool(!*b) : Value::Error();
    }
    case ExprOp::kEq:
    case ExprOp::kNe: {
      Value v = Equals(Evaluate(e.args[0], row, ctx), Evaluate(e.args[1], row, ctx));
      if (v.ok() && e.op == ExprOp::kNe) v.boolean = !v.boolean;
      return v;
    }
    case ExprOp::kLt:
    case ExprOp::kGt:
    case ExprOp::kLe:
    case ExprOp::kGe: {
      Value a = Evaluate(e.args[0], row, ctx), b = Evaluate(e.args[1], row, ctx);
      if (!a.ok() || !b.ok()) return Value::Error();
      auto c = CompareOrdered(a, b);
      if (!c) return Value::Error();
      switch (e.op) {
        case ExprOp::kLt: return Value::Bool(*c < 0);
        case ExprOp::kGt: return Value::Bool(*c > 0);
        case ExprOp::kLe: return Value::Bool(*c <= 0);
        default: return Value::Bool(*c >= 0);
      }
    }
    case ExprOp::kIn:
    case ExprOp::kNotIn: {
      Value x = Evaluate(e.args[0], row, ctx);
      if (!x.ok()) return Value::Error();
      bool error = false;
      for (size_t i = 1; i < e.args.size(); ++i) {
        Value eq = Equals(x, Evaluate(e.args[i], row, ctx));
        if (!eq.ok()) error = true;
        else if (eq.boolean) return Value::Bool(e.op == ExprOp::kIn);
      }
      return error ? Value::Error() : Value::Bool(e.op == ExprOp::kNotIn);
    }
    case ExprOp::kAdd:
    case ExprOp::kSub:
    case ExprOp::kMul:
    case ExprOp::kDiv:
      return Arithmetic(e.op, Evaluate(e.args[0], row, ctx), Evaluate(e.args[1], row, ctx));
    case ExprOp::kNegate:
    case ExprOp::kPlus: {
      Value v = Evaluate(e.args[0], row, ctx);
      if (!IsNumeric(v)) return Value::Error();
      if (e.op == ExprOp::kPlus) return v;
      if (v.term().kind() == TermKind::kInteger) {
        if (v.term().integer() == std::numeric_limits<int64_t>::min()) return Value::Error();
        return Value::Own(Term::Integer(-v.term().integer()));
      }
      return Value::Own(Term::Double(-v.term().real()));
    }
    case ExprOp::kCall:
      return Call(e, row, ctx);
  }
  return Value::Error();
}

int OrderCompare(const Value& a, const Value& b) {
  auto rank = [](const Value& v) { return !v.ok() ? 0 : IsLiteral(v) ? 2 : 1; };
  const int ra = rank(a), rb = rank(b);
  if (ra != rb) return ra < rb ? -1 : 1;
  if (ra == 0) return 0;
  if (ra == 1) {
    const int c = a.term().text().compare(b.term().text());
    return c < 0 ? -1 : c > 0 ? 1 : 0;
  }
  if (auto c = CompareOrdered(a, b)) return *c;
  auto type = [](const Value& v) {
    return v.kind == Value::Kind::kBoolean ? std::string(kXsd) + "boolean" : v.term().DatatypeIri();
  };
  const int c = type(a).compare(type(b));
  if (c != 0) return c < 0 ? -1 : 1;
  const std::string la = a.kind == Value::Kind::kBoolean ? (a.boolean ? "true" : "false") : a.term().Lexical();
  const std::string lb = b.kind == Value::Kind::kBoolean ? (b.boolean ? "true" : "false") : b.term().Lexical();
  const int l = la.compare(lb);
  return l < 0 ? -1 : l > 0 ? 1 : 0;
}

void ExprVariables(const SparqlExpr& e, std::vector<int>& out) {
  if (e.op == ExprOp::kVariable || e.op == ExprOp::kAggregate) out.push_back(e.var);
  for (const SparqlExpr& arg : e.args) ExprVariables(arg, out);
}

}  // namespace cage::kg::sparql_internal

namespace cage::kg {

StatusOr<SparqlConstant> TypedConstant(const std::string& lexical, const std::string& dt) {
  const std::string xsd(sparql_internal::kXsdNamespace);
  SparqlConstant c;
  if (dt == xsd + "boolean") {
    if (lexical != "true" && lexical != "false" && lexical != "1" && lexical != "0")
      return InvalidArgumentError("'" + lexical + "' is not an xsd:boolean");
    c.value.is_boolean = true;
    c.value.boolean = lexical == "true" || lexical == "1";
    c.matchable = false;
    return c;
  }
  const bool stored = dt == xsd + "string" || dt == xsd + "integer" || dt == xsd + "double" || dt == vocab::Iri("floatVector");
  auto term = Term::FromLiteral(lexical, dt);
  if (stored && !term.ok()) return InvalidArgumentError(term.status().message() + " (datatype <" + dt + ">)");
  c.value.term = term.ok() ? std::move(term).value() : Term::String(lexical);
  c.matchable = stored;
  c.numeric_decimal = dt == xsd + "decimal";
  return c;
}

}  // namespace cage::kg
