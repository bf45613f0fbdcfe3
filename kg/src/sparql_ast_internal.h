// The parsed form of a SPARQL query, shared by the parser (sparql_parse.cc), the expression
// evaluator (sparql_expr.cc) and the evaluator (sparql_eval.cc). Variables are numbered in the
// order the parser first meets them; hidden variables (aggregate results) follow the named ones.
#pragma once

#include <memory>
#include <optional>
#include <regex>
#include <string>
#include <vector>

#include "cage/kg/sparql.h"
#include "cage/kg/term.h"

namespace cage::kg {

// A constant of the query text. `matchable` is false for a literal the graph cannot hold (a
// boolean, a decimal, a language-tagged string, a datatype term.h does not know): such a
// constant matches no stored triple, but expressions still compare it by value.
struct SparqlConstant {
  SparqlValue value;
  bool matchable = true;
  bool numeric_decimal = false;  // a decimal literal: numerically a double
};

// "lexical"^^<datatype> (sparql_expr.cc): the datatypes term.h stores are kept as such; an
// xsd:boolean is a boolean; any other never matches a triple. kInvalidArgument for a lexical
// form its (stored) datatype does not read.
StatusOr<SparqlConstant> TypedConstant(const std::string& lexical, const std::string& datatype);

enum class ExprOp : uint8_t {
  kConstant, kVariable, kAggregate,      // leaves (kAggregate reads the hidden variable `var`)
  kOr, kAnd, kNot,
  kEq, kNe, kLt, kGt, kLe, kGe, kIn, kNotIn,
  kAdd, kSub, kMul, kDiv, kNegate, kPlus,
  kCall,                                 // a built-in function: `function`, upper case
};

struct SparqlExpr {
  ExprOp op = ExprOp::kConstant;
  SparqlConstant constant{};       // kConstant
  int var = -1;                    // kVariable, kAggregate
  std::string function{};          // kCall
  std::vector<SparqlExpr> args{};  // operands, call arguments, the IN list (args[0] is the value)
  std::shared_ptr<const std::regex> regex{};  // REGEX with a constant pattern and flags, compiled once
};

struct SparqlPatternTerm {
  int var = -1;  // >= 0: a variable
  SparqlConstant constant;
};

struct SparqlTriple {
  SparqlPatternTerm s, p, o;
};

struct SparqlGroup;

struct SparqlElement {
  enum class Kind : uint8_t { kTriples, kOptional, kUnion, kMinus, kBind, kValues, kGroup };
  Kind kind = Kind::kTriples;
  std::vector<SparqlTriple> triples;  // kTriples
  std::vector<SparqlGroup> groups;    // kOptional, kMinus, kGroup: one; kUnion: the branches
  SparqlExpr expr;                    // kBind
  int var = -1;                       // kBind
  std::vector<int> values_vars;       // kValues
  std::vector<std::vector<std::optional<SparqlConstant>>> values_rows;  // nullopt: UNDEF
};

// `{ ... }`: its elements in order, and its FILTERs, which constrain the whole group.
struct SparqlGroup {
  std::vector<SparqlElement> elements;
  std::vector<SparqlExpr> filters;
};

struct SparqlAggregate {
  std::string function;  // COUNT SUM MIN MAX SAMPLE
  bool distinct = false;
  bool star = false;     // COUNT(*)
  SparqlExpr arg;
};

struct SparqlProjection {
  int var = -1;
  std::optional<SparqlExpr> expr;  // (expr AS ?var)
  size_t offset = 0;               // where the text names it (for errors)
};

struct SparqlOrderKey {
  SparqlExpr expr;
  bool descending = false;
};

struct SparqlQuery {
  bool ask = false;
  bool distinct = false;          // DISTINCT or REDUCED
  bool select_star = false;
  size_t select_offset = 0;       // the SELECT keyword (for errors about the projection)
  std::vector<std::string> var_names;  // index -> name; hidden ones start with '.'
  std::vector<SparqlProjection> projection;  // SELECT * : every named variable of the pattern
  SparqlGroup where;
  bool grouped = false;           // GROUP BY or an aggregate anywhere
  std::vector<int> group_by;
  std::vector<SparqlExpr> having;
  std::vector<SparqlAggregate> aggregates;  // aggregate i is hidden variable aggregate_vars[i]
  std::vector<int> aggregate_vars;
  std::vector<SparqlOrderKey> order;
  std::optional<size_t> limit;
  size_t offset = 0;
};

}  // namespace cage::kg
