// A recursive-descent parser for the SPARQL 1.1 query subset sparql.h lists, following the W3C
// grammar's productions (names in the comments). Why not Rasqal (librasqal3-dev): its last
// release (0.9.33) is from 2014, its errors name a line but no column, its world object is
// process-global state, and we would still walk its algebra to evaluate over our own indexes;
// the subset here is ~500 lines with a precise position on every error
// (docs/knowledge-graph.md, "SPARQL").
#include <algorithm>
#include <cctype>
#include <charconv>
#include <map>

#include "cage/kg/vocabulary.h"
#include "sparql_ast_internal.h"
#include "sparql_expr_internal.h"
#include "sparql_lex_internal.h"

namespace cage::kg {
namespace {

using sparql_internal::Builtins;
using sparql_internal::IsAggregateName;
using sparql_internal::Tok;
using sparql_internal::Token;

constexpr std::string_view kXsd = "http://www.w3.org/2001/XMLSchema#";

using sparql_internal::Upper;
class Parser {
 public:
  Parser(std::string_view text, std::vector<Token> tokens) : text_(text), toks_(std::move(tokens)) {
    prefixes_ = {{"cage", std::string(vocab::kNamespace)},
                 {"rdf", "http://www.w3.org/1999/02/22-rdf-syntax-ns#"},
                 {"rdfs", "http://www.w3.org/2000/01/rdf-schema#"},
                 {"xsd", std::string(kXsd)}};
  }

  StatusOr<std::unique_ptr<SparqlQuery>> Parse() {
    auto q = std::make_unique<SparqlQuery>();
    q_ = q.get();
    CAGE_RETURN_IF_ERROR(Prologue());
    if (IsWord("ASK")) {
      Advance();
      q_->ask = true;
      CAGE_RETURN_IF_ERROR(WhereClause());
      CAGE_RETURN_IF_ERROR(SolutionModifier());
    } else if (IsWord("SELECT")) {
      CAGE_RETURN_IF_ERROR(SelectQuery());
    } else if (IsWord("CONSTRUCT") || IsWord("DESCRIBE")) {
      return Unimplemented(Upper(Cur().text) + " queries are not supported (SELECT and ASK are)");
    } else if (IsWord("INSERT") || IsWord("DELETE") || IsWord("LOAD") || IsWord("CLEAR") || IsWord("DROP") ||
               IsWord("CREATE")) {
      return Expected("a query (SELECT or ASK); SPARQL Update is not accepted here: queries never write");
    } else {
      return Expected("SELECT or ASK");
    }
    if (IsWord("VALUES")) return Unimplemented("a VALUES block after the query is not supported (put it inside WHERE)");
    if (Cur().kind != Tok::kEnd) return Expected("the end of the query");
    return q;
  }

 private:
  // ---- tokens and errors ----------------------------------------------------------------
  const Token& Cur() const { return toks_[pos_]; }
  const Token& Peek(size_t n = 1) const { return toks_[std::min(pos_ + n, toks_.size() - 1)]; }
  void Advance() { if (pos_ + 1 < toks_.size()) ++pos_; }
  bool IsWord(std::string_view kw) const { return Cur().kind == Tok::kWord && Upper(Cur().text) == kw; }
  bool IsPunct(std::string_view p) const { return Cur().kind == Tok::kPunct && Cur().text == p; }
  // A word followed by '(': a function call (ORDER BY and HAVING conditions; not LIMIT).
  bool AtCall() const { return Cur().kind == Tok::kWord && Peek().kind == Tok::kPunct && Peek().text == "("; }
  std::string Describe(const Token& t) const {
    if (t.kind == Tok::kEnd) return "the end of the query";
    if (t.kind == Tok::kVar) return "'?" + t.text + "'";
    if (t.kind == Tok::kIri) return "'<" + t.text + ">'";
    if (t.kind == Tok::kString) return "a string";
    return "'" + t.text + "'";
  }
  Status ErrorAt(const Token& t, const std::string& message) const {
    return InvalidArgumentError(sparql_internal::Where(text_, t.offset) + ": " + message);
  }
  Status Expected(const std::string& what) const { return ErrorAt(Cur(), "expected " + what + ", got " + Describe(Cur())); }
  Status Unimplemented(const std::string& what) const {
    return UnimplementedError(sparql_internal::Where(text_, Cur().offset) + ": " + what);
  }
  Status Expect(std::string_view punct) {
    if (!IsPunct(punct)) {
      std::string what(1, '\'');  // built piecewise: GCC 12 warns falsely (-Wrestrict) on "'" + s
      what.append(punct).push_back('\'');
      return Expected(what);
    }
    Advance();
    return Status::Ok();
  }

  // Nesting (groups, parentheses, unary operators) is bounded, so that no text can exhaust the
  // stack of the recursive descent (or of the evaluation that follows its tree).
  static constexpr int kMaxNesting = 128;
  struct Nest {
    explicit Nest(int& depth) : depth_(depth) { ++depth_; }
    ~Nest() { --depth_; }
    int& depth_;
  };
  Status CheckNesting() const {
    if (depth_ <= kMaxNesting) return Status::Ok();
    return ErrorAt(Cur(), "nested more than " + std::to_string(kMaxNesting) + " levels deep");
  }

  // Operands of one chain of binary operators ('a || b || ...': a tree as deep as it is long).
  static constexpr size_t kMaxOperands = 1024;
  static constexpr size_t kMaxTriples = 256;  // triple patterns of one block (the join nests one level each)
  Status CheckChain(size_t operands) const {
    if (operands <= kMaxOperands) return Status::Ok();
    return ErrorAt(Cur(), "more than " + std::to_string(kMaxOperands) + " operands in one chain of operators");
  }

  Status ExpectWord(std::string_view kw, const std::string& what) {
    if (!IsWord(kw)) return Expected(what);
    Advance();
    return Status::Ok();
  }

  int Var(const std::string& name) {
    auto it = std::find(q_->var_names.begin(), q_->var_names.end(), name);
    if (it != q_->var_names.end()) return static_cast<int>(it - q_->var_names.begin());
    q_->var_names.push_back(name);
    return static_cast<int>(q_->var_names.size() - 1);
  }

  // ---- Prologue, SelectQuery, SolutionModifier ----------------------------------------------
  Status Prologue() {
    while (true) {
      if (IsWord("PREFIX")) {
        Advance();
        if (Cur().kind != Tok::kPname || Cur().text.back() != ':') return Expected("a prefix such as 'ex:'");
        std::string name = Cur().text.substr(0, Cur().text.size() - 1);
        Advance();
        if (Cur().kind != Tok::kIri) return Expected("the prefix's IRI in <...>");
        prefixes_[name] = Resolve(Cur().text);
        Advance();
      } else if (IsWord("BASE")) {
        Advance();
        if (Cur().kind != Tok::kIri) return Expected("the base IRI in <...>");
        base_ = Cur().text;
        Advance();
      } else {
        return Status::Ok();
      }
    }
  }
  std::string Resolve(const std::string& iri) const {
    if (base_.empty() || iri.find(':') != std::string::npos) return iri;
    return base_ + iri;  // enough for the relative names a query writes against one base
  }

  Status SelectQuery() {
    q_->select_offset = Cur().offset;
    Advance();  // SELECT
    if (IsWord("DISTINCT") || IsWord("REDUCED")) { q_->distinct = true; Advance(); }
    if (IsPunct("*")) {
      q_->select_star = true;
      Advance();
    } else {
      while (Cur().kind == Tok::kVar || IsPunct("(")) {
        SparqlProjection p;
        p.offset = Cur().offset;
        if (Cur().kind == Tok::kVar) {
          p.var = Var(Cur().text);
          Advance();
        } else {
          Advance();
          allow_aggregates_ = true;
          CAGE_ASSIGN_OR_RETURN(SparqlExpr e, Expression());
          allow_aggregates_ = false;
          CAGE_RETURN_IF_ERROR(ExpectWord("AS", "AS ?name after the expression"));
          if (Cur().kind != Tok::kVar) return Expected("a variable after AS");
          const Token at = Cur();
          if (std::find(q_->var_names.begin(), q_->var_names.end(), at.text) != q_->var_names.end())
            return ErrorAt(at, "?" + at.text + " is already used in the query; AS needs a new variable");
          p.var = Var(at.text);
          p.expr = std::move(e);
          Advance();
          CAGE_RETURN_IF_ERROR(Expect(")"));
        }
        for (const auto& other : q_->projection)
          if (other.var == p.var) return ErrorAt(toks_[pos_ - 1], "?" + q_->var_names[p.var] + " is projected twice");
        q_->projection.push_back(std::move(p));
      }
      if (q_->projection.empty()) return Expected("'*', a variable or '(expression AS ?name)' after SELECT");
    }
    if (IsWord("FROM")) return Unimplemented("FROM is not supported: the store is one default graph");
    CAGE_RETURN_IF_ERROR(WhereClause());
    return SolutionModifier();
  }

  Status WhereClause() {
    if (IsWord("WHERE")) Advance();
    if (!IsPunct("{")) return Expected("'{' to open the WHERE clause");
    return GroupGraphPattern(q_->where);
  }

  Status SolutionModifier() {
    if (IsWord("GROUP")) {
      Advance();
      CAGE_RETURN_IF_ERROR(ExpectWord("BY", "BY after GROUP"));
      q_->grouped = true;
      if (Cur().kind != Tok::kVar) return Cur().kind == Tok::kPunct && Cur().text == "("
                                              ? Unimplemented("GROUP BY an expression is not supported (group by variables)")
                                              : Expected("a variable after GROUP BY");
      while (Cur().kind == Tok::kVar) {
        q_->group_by.push_back(Var(Cur().text));
        Advance();
      }
    }
    if (IsWord("HAVING")) {
      Advance();
      q_->grouped = true;
      allow_aggregates_ = true;
      do {
        CAGE_ASSIGN_OR_RETURN(SparqlExpr e, Constraint());
        q_->having.push_back(std::move(e));
      } while (IsPunct("(") || AtCall());
      allow_aggregates_ = false;
    }
    if (IsWord("ORDER")) {
      Advance();
      CAGE_RETURN_IF_ERROR(ExpectWord("BY", "BY after ORDER"));
      allow_aggregates_ = true;
      while (true) {
        SparqlOrderKey key;
        if (IsWord("ASC") || IsWord("DESC")) {
          key.descending = IsWord("DESC");
          Advance();
          if (!IsPunct("(")) return Expected("'(' after ASC or DESC");
          CAGE_ASSIGN_OR_RETURN(key.expr, Primary());
        } else if (Cur().kind == Tok::kVar) {
          CAGE_ASSIGN_OR_RETURN(key.expr, Primary());
        } else if (IsPunct("(") || AtCall()) {
          CAGE_ASSIGN_OR_RETURN(key.expr, Constraint());
        } else {
          break;
        }
        q_->order.push_back(std::move(key));
      }
      allow_aggregates_ = false;
      if (q_->order.empty()) return Expected("a variable or an expression after ORDER BY");
    }
    for (int i = 0; i < 2; ++i) {
      if (IsWord("LIMIT") && !q_->limit) {
        Advance();
        CAGE_ASSIGN_OR_RETURN(size_t n, Count("LIMIT"));
        q_->limit = n;
      } else if (IsWord("OFFSET") && q_->offset == 0) {
        Advance();
        CAGE_ASSIGN_OR_RETURN(q_->offset, Count("OFFSET"));
      }
    }
    if (!q_->aggregates.empty()) q_->grouped = true;
    return Status::Ok();
  }
  StatusOr<size_t> Count(const char* what) {
    if (Cur().kind != Tok::kInteger) return Expected(std::string("a non-negative integer after ") + what);
    size_t n = 0;
    auto [p, ec] = std::from_chars(Cur().text.data(), Cur().text.data() + Cur().text.size(), n);
    if (ec != std::errc()) return ErrorAt(Cur(), std::string(what) + " " + Cur().text + " is too large");
    Advance();
    return n;
  }

  // ---- GroupGraphPattern ----------------------------------------------------------------
  Status GroupGraphPattern(SparqlGroup& group) {
    Nest nest(depth_);
    CAGE_RETURN_IF_ERROR(CheckNesting());
    CAGE_RETURN_IF_ERROR(Expect("{"));
    if (IsWord("SELECT")) return Unimplemented("subqueries are not supported");
    while (!IsPunct("}")) {
      if (Cur().kind == Tok::kEnd) return Expected("'}' to close the group");
      if (StartsTerm()) {
        if (group.elements.empty() || group.elements.back().kind != SparqlElement::Kind::kTriples)
          group.elements.emplace_back();
        CAGE_RETURN_IF_ERROR(TriplesBlock(group.elements.back().triples));
      } else if (IsWord("OPTIONAL") || IsWord("MINUS")) {
        SparqlElement e;
        e.kind = IsWord("OPTIONAL") ? SparqlElement::Kind::kOptional : SparqlElement::Kind::kMinus;
        Advance();
        e.groups.emplace_back();
        CAGE_RETURN_IF_ERROR(GroupGraphPattern(e.groups.back()));
        group.elements.push_back(std::move(e));
      } else if (IsPunct("{")) {
        SparqlElement e;
        e.kind = SparqlElement::Kind::kGroup;
        e.groups.emplace_back();
        CAGE_RETURN_IF_ERROR(GroupGraphPattern(e.groups.back()));
        while (IsWord("UNION")) {
          Advance();
          e.kind = SparqlElement::Kind::kUnion;
          e.groups.emplace_back();
          CAGE_RETURN_IF_ERROR(GroupGraphPattern(e.groups.back()));
        }
        group.elements.push_back(std::move(e));
      } else if (IsWord("FILTER")) {
        Advance();
        CAGE_ASSIGN_OR_RETURN(SparqlExpr f, Constraint());
        group.filters.push_back(std::move(f));
      } else if (IsWord("BIND")) {
        Advance();
        SparqlElement e;
        e.kind = SparqlElement::Kind::kBind;
        CAGE_RETURN_IF_ERROR(Expect("("));
        CAGE_ASSIGN_OR_RETURN(e.expr, Expression());
        CAGE_RETURN_IF_ERROR(ExpectWord("AS", "AS ?name in BIND"));
        if (Cur().kind != Tok::kVar) return Expected("a variable after AS");
        e.var = Var(Cur().text);
        Advance();
        CAGE_RETURN_IF_ERROR(Expect(")"));
        group.elements.push_back(std::move(e));
      } else if (IsWord("VALUES")) {
        Advance();
        SparqlElement e;
        CAGE_RETURN_IF_ERROR(Values(e));
        group.elements.push_back(std::move(e));
      } else if (IsWord("GRAPH") || IsWord("SERVICE")) {
        return Unimplemented(Upper(Cur().text) + " is not supported: the store is one default graph");
      } else {
        return Expected("a triple pattern, FILTER, OPTIONAL, UNION, MINUS, BIND, VALUES or '}'");
      }
      if (IsPunct(".")) Advance();
    }
    Advance();  // '}'
    return Status::Ok();
  }

  Status Values(SparqlElement& e) {
    e.kind = SparqlElement::Kind::kValues;
    const bool one = Cur().kind == Tok::kVar;
    if (one) {
      e.values_vars.push_back(Var(Cur().text));
      Advance();
    } else {
      CAGE_RETURN_IF_ERROR(Expect("("));
      while (Cur().kind == Tok::kVar) { e.values_vars.push_back(Var(Cur().text)); Advance(); }
      CAGE_RETURN_IF_ERROR(Expect(")"));
    }
    CAGE_RETURN_IF_ERROR(Expect("{"));
    while (!IsPunct("}")) {
      if (!one) CAGE_RETURN_IF_ERROR(Expect("("));
      std::vector<std::optional<SparqlConstant>> row;
      while (one ? row.empty() : !IsPunct(")")) {
        if (IsWord("UNDEF")) { row.emplace_back(); Advance(); continue; }
        const Token at = Cur();
        CAGE_ASSIGN_OR_RETURN(SparqlPatternTerm t, GraphTerm(false));
        if (t.var >= 0) return ErrorAt(at, "a VALUES row holds constants or UNDEF, not variables");
        row.push_back(std::move(t.constant));
      }
      if (!one) Advance();
      if (row.size() != e.values_vars.size())
        return ErrorAt(toks_[pos_ - 1], "a VALUES row has " + std::to_string(row.size()) + " values for " +
                                            std::to_string(e.values_vars.size()) + " variables");
      e.values_rows.push_back(std::move(row));
    }
    Advance();
    return Status::Ok();
  }

  bool StartsTerm() const {
    const Tok k = Cur().kind;
    if (k == Tok::kVar || k == Tok::kIri || k == Tok::kPname || k == Tok::kString || k == Tok::kInteger ||
        k == Tok::kDecimal || k == Tok::kDouble)
      return true;
    if (k == Tok::kWord) return Cur().text == "true" || Cur().text == "false";
    return IsPunct("[") || IsPunct("(") || IsPunct("-") || IsPunct("+");
  }

  // TriplesSameSubject ( '.' TriplesSameSubject? )*
  Status TriplesBlock(std::vector<SparqlTriple>& out) {
    while (true) {
      CAGE_ASSIGN_OR_RETURN(SparqlPatternTerm s, GraphTerm(true));
      while (true) {  // PropertyListNotEmpty
        SparqlPatternTerm p;
        if (IsPunct("^")) return Unimplemented("property paths are not supported");
        if (Cur().kind == Tok::kWord && Cur().text == "a") {
          p.constant.value.term = vocab::Type();
          Advance();
        } else if (Cur().kind == Tok::kVar || Cur().kind == Tok::kIri || Cur().kind == Tok::kPname) {
          CAGE_ASSIGN_OR_RETURN(p, GraphTerm(true));
        } else {
          return Expected("a predicate (an IRI, a variable or 'a')");
        }
        if (IsPunct("/") || IsPunct("|") || IsPunct("*") || IsPunct("+") || IsPunct("?"))
          return Unimplemented("property paths are not supported");
        while (true) {  // ObjectList
          CAGE_ASSIGN_OR_RETURN(SparqlPatternTerm o, GraphTerm(true));
          out.push_back({s, p, std::move(o)});
          if (out.size() > kMaxTriples)
            return ErrorAt(Cur(), "more than " + std::to_string(kMaxTriples) + " triple patterns in one block");
          if (!IsPunct(",")) break;
          Advance();
        }
        if (!IsPunct(";")) break;
        while (IsPunct(";")) Advance();
        if (IsPunct(".") || IsPunct("}")) break;
      }
      if (!IsPunct(".")) return Status::Ok();
      Advance();
      if (!StartsTerm()) return Status::Ok();
    }
  }

  // VarOrTerm / DataBlockValue: a variable (when `variables`), an IRI, a literal.
  StatusOr<SparqlPatternTerm> GraphTerm(bool variables) {
    SparqlPatternTerm t;
    const Token tok = Cur();
    if (tok.kind == Tok::kVar && variables) {
      t.var = Var(tok.text);
      Advance();
      return t;
    }
    if (IsPunct("[") || IsPunct("(")) return Unimplemented("blank nodes and collections are not supported (the graph has none)");
    CAGE_ASSIGN_OR_RETURN(t.constant, Constant());
    return t;
  }

  StatusOr<std::string> Iri() {
    const Token tok = Cur();
    if (tok.kind == Tok::kIri) { Advance(); return Resolve(tok.text); }
    if (tok.kind != Tok::kPname) return Expected("an IRI");
    const size_t colon = tok.text.find(':');
    auto it = prefixes_.find(tok.text.substr(0, colon));
    if (it == prefixes_.end())
      return ErrorAt(tok, "unknown prefix '" + tok.text.substr(0, colon + 1) + "' (declare it with PREFIX; cage: rdf: rdfs: xsd: are predeclared)");
    Advance();
    return it->second + tok.text.substr(colon + 1);
  }

  // An IRI or a literal, as a constant term.
  StatusOr<SparqlConstant> Constant() {
    SparqlConstant c;
    const Token tok = Cur();
    bool negative = false;
    if (IsPunct("-") || IsPunct("+")) {
      negative = IsPunct("-");
      Advance();
      if (Cur().kind != Tok::kInteger && Cur().kind != Tok::kDecimal && Cur().kind != Tok::kDouble)
        return Expected("a number after the sign");
    }
    const Token num = Cur();
    switch (num.kind) {
      case Tok::kIri:
      case Tok::kPname: {
        CAGE_ASSIGN_OR_RETURN(std::string iri, Iri());
        c.value.term = Term::Iri(std::move(iri));
        return c;
      }
      case Tok::kInteger: {
        int64_t v = 0;
        auto [p, ec] = std::from_chars(num.text.data(), num.text.data() + num.text.size(), v);
        if (ec != std::errc()) return ErrorAt(num, "integer " + num.text + " is out of range");
        c.value.term = Term::Integer(negative ? -v : v);
        Advance();
        return c;
      }
      case Tok::kDecimal:
      case Tok::kDouble: {
        double v = 0;
        std::from_chars(num.text.data(), num.text.data() + num.text.size(), v);
        c.value.term = Term::Double(negative ? -v : v);
        c.numeric_decimal = num.kind == Tok::kDecimal;
        c.matchable = num.kind == Tok::kDouble;  // the graph holds doubles, never decimals
        Advance();
        return c;
      }
      case Tok::kString: {
        Advance();
        c.value.term = Term::String(num.text);
        if (Cur().kind == Tok::kLangTag) {
          c.matchable = false;  // language-tagged strings are read as plain strings: none is stored
          Advance();
        } else if (IsPunct("^^")) {
          Advance();
          CAGE_ASSIGN_OR_RETURN(std::string dt, Iri());
          auto typed = TypedConstant(num.text, dt);
          if (!typed.ok()) return ErrorAt(num, typed.status().message());
          return typed;
        }
        return c;
      }
      case Tok::kWord:
        if (num.text == "true" || num.text == "false") {
          c.value.is_boolean = true;
          c.value.boolean = num.text == "true";
          c.matchable = false;
          Advance();
          return c;
        }
        [[fallthrough]];
      default:
        return ErrorAt(tok, "expected an IRI or a literal, got " + Describe(tok));
    }
  }

  // ---- Expressions (ConditionalOrExpression down to PrimaryExpression) ---------------------
  StatusOr<SparqlExpr> Constraint() {  // BrackettedExpression | BuiltInCall
    if (IsPunct("(")) return Primary();
    if (Cur().kind == Tok::kWord) return Primary();
    return Expected("'(' or a function call");
  }
  static SparqlExpr Node(ExprOp op, std::vector<SparqlExpr> args) { return SparqlExpr{.op = op, .args = std::move(args)}; }
  StatusOr<SparqlExpr> Expression() {
    Nest nest(depth_);
    CAGE_RETURN_IF_ERROR(CheckNesting());
    CAGE_ASSIGN_OR_RETURN(SparqlExpr left, And());
    for (size_t n = 2; IsPunct("||"); ++n) {
      CAGE_RETURN_IF_ERROR(CheckChain(n));
      Advance();
      CAGE_ASSIGN_OR_RETURN(SparqlExpr right, And());
      left = Node(ExprOp::kOr, {std::move(left), std::move(right)});
    }
    return left;
  }
  StatusOr<SparqlExpr> And() {
    CAGE_ASSIGN_OR_RETURN(SparqlExpr left, Relational());
    for (size_t n = 2; IsPunct("&&"); ++n) {
      CAGE_RETURN_IF_ERROR(CheckChain(n));
      Advance();
      CAGE_ASSIGN_OR_RETURN(SparqlExpr right, Relational());
      left = Node(ExprOp::kAnd, {std::move(left), std::move(right)});
    }
    return left;
  }
  StatusOr<SparqlExpr> Relational() {
    CAGE_ASSIGN_OR_RETURN(SparqlExpr left, Additive());
    static const std::pair<const char*, ExprOp> kOps[] = {{"=", ExprOp::kEq},  {"!=", ExprOp::kNe}, {"<", ExprOp::kLt},
                                                          {">", ExprOp::kGt},  {"<=", ExprOp::kLe}, {">=", ExprOp::kGe}};
    for (const auto& [text, op] : kOps) {
      if (!IsPunct(text)) continue;
      Advance();
      CAGE_ASSIGN_OR_RETURN(SparqlExpr right, Additive());
      return Node(op, {std::move(left), std::move(right)});
    }
    const bool negated = IsWord("NOT") && Peek().kind == Tok::kWord && Upper(Peek().text) == "IN";
    if (negated) Advance();
    if (IsWord("IN")) {
      Advance();
      CAGE_RETURN_IF_ERROR(Expect("("));
      std::vector<SparqlExpr> args;
      args.push_back(std::move(left));
      while (!IsPunct(")")) {
        if (args.size() > 1) CAGE_RETURN_IF_ERROR(Expect(","));
        CAGE_ASSIGN_OR_RETURN(SparqlExpr e, Expression());
        args.push_back(std::move(e));
      }
      Advance();
      return Node(negated ? ExprOp::kNotIn : ExprOp::kIn, std::move(args));
    }
    return left;
  }
  StatusOr<SparqlExpr> Additive() {
    CAGE_ASSIGN_OR_RETURN(SparqlExpr left, Multiplicative());
    for (size_t n = 2; IsPunct("+") || IsPunct("-"); ++n) {
      CAGE_RETURN_IF_ERROR(CheckChain(n));
      const ExprOp op = IsPunct("+") ? ExprOp::kAdd : ExprOp::kSub;
      Advance();
      CAGE_ASSIGN_OR_RETURN(SparqlExpr right, Multiplicative());
      left = Node(op, {std::move(left), std::move(right)});
    }
    return left;
  }
  StatusOr<SparqlExpr> Multiplicative() {
    CAGE_ASSIGN_OR_RETURN(SparqlExpr left, Unary());
    for (size_t n = 2; IsPunct("*") || IsPunct("/"); ++n) {
      CAGE_RETURN_IF_ERROR(CheckChain(n));
      const ExprOp op = IsPunct("*") ? ExprOp::kMul : ExprOp::kDiv;
      Advance();
      CAGE_ASSIGN_OR_RETURN(SparqlExpr right, Unary());
      left = Node(op, {std::move(left), std::move(right)});
    }
    return left;
  }
  StatusOr<SparqlExpr> Unary() {
    Nest nest(depth_);
    CAGE_RETURN_IF_ERROR(CheckNesting());
    for (const auto& [text, op] : {std::pair{"!", ExprOp::kNot}, {"-", ExprOp::kNegate}, {"+", ExprOp::kPlus}}) {
      if (!IsPunct(text)) continue;
      Advance();
      CAGE_ASSIGN_OR_RETURN(SparqlExpr e, Primary());
      return Node(op, {std::move(e)});
    }
    return Primary();
  }
  StatusOr<SparqlExpr> Primary() {
    if (IsPunct("(")) {
      Advance();
      CAGE_ASSIGN_OR_RETURN(SparqlExpr e, Expression());
      CAGE_RETURN_IF_ERROR(Expect(")"));
      return e;
    }
    if (Cur().kind == Tok::kVar) {
      SparqlExpr e;
      e.op = ExprOp::kVariable;
      e.var = Var(Cur().text);
      Advance();
      return e;
    }
    if (Cur().kind == Tok::kWord && Cur().text != "true" && Cur().text != "false") return Call();
    if ((Cur().kind == Tok::kIri || Cur().kind == Tok::kPname) && Peek().kind == Tok::kPunct && Peek().text == "(")
      return Unimplemented("calls of functions named by IRI (casts, extensions) are not supported");
    SparqlExpr e;
    CAGE_ASSIGN_OR_RETURN(e.constant, Constant());
    return e;
  }

  StatusOr<SparqlExpr> Call() {
    const Token name = Cur();
    const std::string u = Upper(name.text);
    Advance();
    if (u == "NOT" || u == "EXISTS")
      return UnimplementedError(sparql_internal::Where(text_, name.offset) +
                                ": EXISTS and NOT EXISTS are not supported (use MINUS, or OPTIONAL with !BOUND)");
    if (IsAggregateName(u)) return Aggregate(name, u);
    auto it = Builtins().find(u);
    if (it == Builtins().end()) {
      if (!IsPunct("(")) return ErrorAt(name, "expected an expression, got '" + name.text + "'");
      return UnimplementedError(sparql_internal::Where(text_, name.offset) + ": the function " + u + " is not supported");
    }
    SparqlExpr e;
    e.op = ExprOp::kCall;
    e.function = u;
    CAGE_RETURN_IF_ERROR(Expect("("));
    while (!IsPunct(")")) {
      if (!e.args.empty()) CAGE_RETURN_IF_ERROR(Expect(","));
      CAGE_ASSIGN_OR_RETURN(SparqlExpr arg, Expression());
      e.args.push_back(std::move(arg));
    }
    Advance();
    const auto [lo, hi] = it->second;
    const int n = static_cast<int>(e.args.size());
    if (n < lo || n > hi)
      return ErrorAt(name, u + " takes " + (lo == hi ? std::to_string(lo) : std::to_string(lo) + " to " + std::to_string(hi)) +
                               " argument" + (hi == 1 ? "" : "s") + ", got " + std::to_string(n));
    if (u == "BOUND" && e.args[0].op != ExprOp::kVariable) return ErrorAt(name, "BOUND takes a variable");
    auto constant_string = [](const SparqlExpr& a) {
      return a.op == ExprOp::kConstant && !a.constant.value.is_boolean && a.constant.value.term.kind() == TermKind::kString;
    };
    if (u == "REGEX" && constant_string(e.args[1]) && (n == 2 || constant_string(e.args[2])))  // compiled once
      e.regex = sparql_internal::CompileRegex(e.args[1].constant.value.term.text(), n == 2 ? "" : e.args[2].constant.value.term.text());
    return e;
  }

  StatusOr<SparqlExpr> Aggregate(const Token& name, const std::string& u) {
    if (!allow_aggregates_) return ErrorAt(name, "an aggregate (" + u + ") may appear only in SELECT, HAVING and ORDER BY");
    if (u == "AVG" || u == "GROUP_CONCAT")
      return UnimplementedError(sparql_internal::Where(text_, name.offset) + ": " + u + " is not supported (COUNT SUM MIN MAX SAMPLE are)");
    SparqlAggregate agg;
    agg.function = u;
    CAGE_RETURN_IF_ERROR(Expect("("));
    if (IsWord("DISTINCT")) { agg.distinct = true; Advance(); }
    if (IsPunct("*")) {
      if (u != "COUNT") return ErrorAt(Cur(), "only COUNT takes '*'");
      agg.star = true;
      Advance();
    } else {
      allow_aggregates_ = false;  // no aggregate inside an aggregate
      CAGE_ASSIGN_OR_RETURN(agg.arg, Expression());
      allow_aggregates_ = true;
    }
    CAGE_RETURN_IF_ERROR(Expect(")"));
    SparqlExpr e;
    e.op = ExprOp::kAggregate;
    e.var = Var("." + u + std::to_string(q_->aggregates.size()));
    q_->aggregates.push_back(std::move(agg));
    q_->aggregate_vars.push_back(e.var);
    return e;
  }

  std::string_view text_;
  std::vector<Token> toks_;
  size_t pos_ = 0;
  SparqlQuery* q_ = nullptr;
  std::map<std::string, std::string> prefixes_;
  std::string base_;
  bool allow_aggregates_ = false;
  int depth_ = 0;
};

}  // namespace

// Fills in SELECT * and checks grouping (sparql_eval.cc); errors name their place in `text`.
Status FinishSparqlQuery(SparqlQuery& query, std::string_view text);

StatusOr<ParsedSparql> ParseSparql(std::string_view text) {
  if (text.size() > QueryLimits::kMaxText * 16)
    return OutOfRangeError("the query is " + std::to_string(text.size()) + " bytes; at most " +
                           std::to_string(QueryLimits::kMaxText * 16) + " are read");
  CAGE_ASSIGN_OR_RETURN(auto tokens, sparql_internal::Tokenize(text));
  if (tokens.size() == 1) return InvalidArgumentError("line 1, column 1: empty query: expected SELECT or ASK");
  Parser parser(text, std::move(tokens));
  CAGE_ASSIGN_OR_RETURN(auto query, parser.Parse());
  CAGE_RETURN_IF_ERROR(FinishSparqlQuery(*query, text));
  return ParsedSparql(std::move(query));
}

}  // namespace cage::kg
