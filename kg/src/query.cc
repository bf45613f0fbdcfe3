// Basic graph pattern queries: a hand-written tokenizer/parser (errors carry the 1-based column)
// and a nested-loop index join. The join order is chosen greedily: at each step the pattern
// with the fewest candidate rows given the variables bound so far (estimated from index range
// sizes, which the sorted indexes answer in O(log n)), so the most selective pattern runs first.
#include "cage/kg/query.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <functional>
#include <charconv>
#include <cctype>
#include <map>
#include <sstream>

#include "cage/kg/input.h"
#include "result_format_internal.h"
#include "cage/kg/vocabulary.h"

namespace cage::kg {
namespace {

class Parser {
 public:
  explicit Parser(std::string_view text) : text_(text) {}

  StatusOr<ParsedQuery> Parse() {
    ParsedQuery q;
    // One meaning on every path: a NUL would cut the pattern on the wire (kg/input.h).
    if (auto bad = FindBadText(text_)) {
      return Error(bad->offset, std::string("the query contains ") + bad->reason + " (text must be UTF-8 without NUL bytes)");
    }
    SkipSpace();
    if (AtEnd()) return Error(pos_, "empty query: expected a triple pattern such as '?o cage:hasPart ?p'");
    while (true) {
      SkipSpace();
      if (AtEnd()) break;
      if (AtKeyword("LIMIT")) {
        size_t at = pos_;
        pos_ += 5;
        SkipSpace();
        size_t start = pos_;
        while (!AtEnd() && std::isdigit(static_cast<unsigned char>(text_[pos_]))) ++pos_;
        if (start == pos_) return Error(AtEnd() ? pos_ : start, "LIMIT needs a positive integer");
        size_t limit = 0;
        std::from_chars(text_.data() + start, text_.data() + pos_, limit);
        if (limit == 0) return Error(start, "LIMIT must be at least 1");
        q.limit = limit;
        SkipSpace();
        if (!AtEnd()) return Error(pos_, "unexpected '" + Snippet() + "' after LIMIT " + std::to_string(limit) +
                                             " (LIMIT ends the query)");
        (void)at;
        break;
      }
      QueryPattern pattern;
      for (QueryTerm* t : {&pattern.s, &pattern.p, &pattern.o}) {
        SkipSpace();
        const char* role = t == &pattern.s ? "subject" : t == &pattern.p ? "predicate" : "object";
        auto term = ParseTerm(role);
        if (!term.ok()) return term.status();
        *t = std::move(term).value();
        if (t->is_variable && std::find(q.variables.begin(), q.variables.end(), t->variable) == q.variables.end())
          q.variables.push_back(t->variable);
      }
      if (!pattern.p.is_variable && pattern.p.term.is_literal())
        return Error(last_term_start_p_, "a predicate must be an IRI, got a literal");
      q.patterns.push_back(std::move(pattern));
      SkipSpace();
      if (AtEnd()) break;
      if (text_[pos_] == '.') {
        ++pos_;
        continue;
      }
      if (AtKeyword("LIMIT")) continue;
      return Error(pos_, "expected '.' or LIMIT after a triple pattern, got '" + Snippet() + "'");
    }
    if (q.patterns.empty()) return Error(pos_, "no triple pattern before LIMIT");
    return q;
  }

 private:
  bool AtEnd() const { return pos_ >= text_.size(); }
  static const char* Article(const char* role) { return role[0] == 'o' ? "an " : "a "; }
  void SkipSpace() {
    while (!AtEnd()) {
      if (std::isspace(static_cast<unsigned char>(text_[pos_]))) ++pos_;
      else if (text_[pos_] == '#') while (!AtEnd() && text_[pos_] != '\n') ++pos_;
      else break;
    }
  }
  bool AtKeyword(std::string_view kw) const {
    if (text_.size() - pos_ < kw.size()) return false;
    for (size_t i = 0; i < kw.size(); ++i)
      if (std::toupper(static_cast<unsigned char>(text_[pos_ + i])) != kw[i]) return false;
    size_t end = pos_ + kw.size();
    return end == text_.size() || std::isspace(static_cast<unsigned char>(text_[end]));
  }
  std::string Snippet() const {
    size_t end = pos_;
    while (end < text_.size() && !std::isspace(static_cast<unsigned char>(text_[end])) && end - pos_ < 20) ++end;
    return std::string(text_.substr(pos_, std::max<size_t>(1, end - pos_)));
  }
  static bool NameChar(char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-' || static_cast<unsigned char>(c) >= 0x80;
  }
  Status Error(size_t at, const std::string& message) const {
    return InvalidArgumentError("column " + std::to_string(at + 1) + ": " + message);
  }

  StatusOr<QueryTerm> ParseTerm(const char* role) {
    QueryTerm t;
    if (AtEnd()) return Error(pos_, std::string("expected ") + Article(role) + role + ", got the end of the query");
    const size_t start = pos_;
    if (std::string_view(role) == "predicate") last_term_start_p_ = start;
    const char c = text_[pos_];
    if (c == '?') {
      ++pos_;
      size_t name_start = pos_;
      while (!AtEnd() && NameChar(text_[pos_])) ++pos_;
      if (name_start == pos_) return Error(start, "'?' must be followed by a variable name");
      t.is_variable = true;
      t.variable = std::string(text_.substr(name_start, pos_ - name_start));
      return t;
    }
    if (c == '<') {
      size_t end = text_.find('>', pos_);
      if (end == std::string_view::npos) return Error(start, "unterminated IRI: missing '>'");
      std::string iri(text_.substr(pos_ + 1, end - pos_ - 1));
      if (iri.empty() || iri.find_first_of(" \t\n") != std::string::npos) return Error(start, "malformed IRI <" + iri + ">");
      pos_ = end + 1;
      t.term = Term::Iri(std::move(iri));
      return t;
    }
    if (c == '"') {
      std::string value;
      ++pos_;
      while (!AtEnd() && text_[pos_] != '"') {
        if (text_[pos_] == '\\' && pos_ + 1 < text_.size()) {
          char e = text_[++pos_];
          value += e == 'n' ? '\n' : e == 't' ? '\t' : e;
        } else {
          value += text_[pos_];
        }
        ++pos_;
      }
      if (AtEnd()) return Error(start, "unterminated string: missing '\"'");
      ++pos_;
      t.term = Term::String(std::move(value));
      return t;
    }
    if (std::isdigit(static_cast<unsigned char>(c)) || c == '-' || c == '+') {
      size_t end = pos_;
      while (end < text_.size() && !std::isspace(static_cast<unsigned char>(text_[end]))) ++end;
      std::string lex(text_.substr(pos_, end - pos_));
      // A '.' directly after a number ends the pattern when nothing numeric follows it.
      if (lex.size() > 1 && lex.back() == '.') { lex.pop_back(); --end; }
      std::string digits = lex[0] == '+' ? lex.substr(1) : lex;
      int64_t i = 0;
      auto [ip, iec] = std::from_chars(digits.data(), digits.data() + digits.size(), i);
      if (iec == std::errc() && ip == digits.data() + digits.size()) {
        t.term = Term::Integer(i);
      } else {
        double d = 0;
        auto [dp, dec] = std::from_chars(digits.data(), digits.data() + digits.size(), d);
        if (dec != std::errc() || dp != digits.data() + digits.size()) return Error(start, "malformed number '" + lex + "'");
        t.term = Term::Double(d);
      }
      pos_ = end;
      return t;
    }
    if (c == 'a' && (pos_ + 1 == text_.size() || std::isspace(static_cast<unsigned char>(text_[pos_ + 1])))) {
      ++pos_;
      t.term = vocab::Type();
      return t;
    }
    if (std::isalpha(static_cast<unsigned char>(c))) {
      size_t end = pos_;
      while (end < text_.size() && NameChar(text_[end])) ++end;
      std::string prefix(text_.substr(pos_, end - pos_));
      if (end >= text_.size() || text_[end] != ':')
        return Error(start, "expected a term (?var, prefix:name, <iri>, \"string\" or a number), got '" + Snippet() + "'");
      size_t local_start = end + 1, local_end = local_start;
      while (local_end < text_.size() && (NameChar(text_[local_end]) || text_[local_end] == '.')) ++local_end;
      while (local_end > local_start && text_[local_end - 1] == '.') --local_end;  // trailing '.' ends the pattern
      if (prefix != "cage" && prefix != "rdf" && prefix != "rdfs" && prefix != "xsd")
        return Error(start, "unknown prefix '" + prefix + ":' (known: cage: rdf: rdfs: xsd:)");
      if (local_start == local_end) return Error(start, "missing local name after '" + prefix + ":'");
      t.term = Term::Iri(vocab::Expand(text_.substr(start, local_end - start)));
      pos_ = local_end;
      return t;
    }
    return Error(start, std::string("expected ") + Article(role) + role + " term, got '" + Snippet() + "'");
  }

  std::string_view text_;
  size_t pos_ = 0;
  size_t last_term_start_p_ = 0;
};

// A pattern position resolved against the store: a variable slot, a constant id, or a constant
// the dictionary does not know (then the pattern matches nothing).
struct Slot {
  int var = -1;
  std::optional<TermId> id;
  bool unknown = false;
};

struct Plan {
  std::vector<std::array<Slot, 3>> patterns;  // in execution order
};

}  // namespace

std::string JsonEscape(std::string_view s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      case '\r': out += "\\r"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          char buf[8];
          std::snprintf(buf, sizeof buf, "\\u%04x", c);
          out += buf;
        } else {
          out += c;
        }
    }
  }
  return out;
}

StatusOr<ParsedQuery> ParseQuery(std::string_view text) { return Parser(text).Parse(); }

StatusOr<QueryResult> RunQuery(const TripleStore& store, std::string_view text, size_t limit,
                               const QueryBudget& budget, QueryCost* cost) {
  CAGE_ASSIGN_OR_RETURN(ParsedQuery q, ParseQuery(text));
  return RunQuery(store, q, limit, budget, cost);
}

StatusOr<QueryResult> RunQuery(const TripleStore& store, const ParsedQuery& query, size_t limit,
                               const QueryBudget& budget, QueryCost* cost) {
  QueryResult result;
  result.variables = query.variables;
  if (query.patterns.empty()) return InvalidArgumentError("a query needs at least one triple pattern");
  size_t cap = query.limit;
  if (limit > 0 && (cap == 0 || limit < cap)) cap = limit;

  std::map<std::string, int> var_index;
  for (size_t i = 0; i < query.variables.size(); ++i) var_index[query.variables[i]] = static_cast<int>(i);
  std::vector<std::array<Slot, 3>> todo;
  for (const QueryPattern& p : query.patterns) {
    std::array<Slot, 3> slots;
    const QueryTerm* qt[3] = {&p.s, &p.p, &p.o};
    for (int k = 0; k < 3; ++k) {
      if (qt[k]->is_variable) {
        auto it = var_index.find(qt[k]->variable);
        if (it == var_index.end()) return InvalidArgumentError("variable ?" + qt[k]->variable + " is not declared");
        slots[k].var = it->second;
      } else {
        slots[k].id = store.Lookup(qt[k]->term);
        if (!slots[k].id) return result;  // an unknown constant: no row can match
      }
    }
    todo.push_back(slots);
  }

  // Greedy join order: fewest estimated rows given the variables bound so far. A bound
  // variable is treated as a bound position with an unknown value: estimate = rows for the
  // constants divided by a guess of the fan-out, so "more bound positions" wins ties.
  Plan plan;
  std::vector<bool> bound(query.variables.size(), false);
  while (!todo.empty()) {
    size_t best = 0;
    double best_cost = 0;
    for (size_t i = 0; i < todo.size(); ++i) {
      const auto& s = todo[i];
      size_t rows = store.Count(s[0].id, s[1].id, s[2].id);
      int bound_vars = 0;
      for (const Slot& slot : s)
        if (slot.var >= 0 && bound[static_cast<size_t>(slot.var)]) ++bound_vars;
      double cost = static_cast<double>(rows) / std::pow(100.0, bound_vars);
      bool shares = bound_vars > 0 || plan.patterns.empty();
      if (!shares) cost *= 1e6;  // avoid cross products while a connected pattern exists
      if (i == 0 || cost < best_cost) { best = i; best_cost = cost; }
    }
    for (const Slot& slot : todo[best])
      if (slot.var >= 0) bound[static_cast<size_t>(slot.var)] = true;
    plan.patterns.push_back(todo[best]);
    todo.erase(todo.begin() + static_cast<long>(best));
  }

  // Depth-first nested-loop join over the indexes. The budget is checked per row visited, the
  // clock and the cancel flag every kQueryCheckInterval rows.
  std::vector<std::optional<TermId>> binding(query.variables.size());
  bool stop = false;
  size_t scanned = 0;
  Status over;  // the bound that stopped the join
  auto over_budget = [&]() -> bool {
    ++scanned;
    if (budget.max_rows_scanned && scanned > budget.max_rows_scanned) {
      over = OutOfRangeError("the query was stopped after scanning " + std::to_string(budget.max_rows_scanned) +
                             " index rows, its bound (max_rows_scanned); make the pattern more selective "
                             "(constants, fewer unconnected variables) or add LIMIT");
      return true;
    }
    if (scanned % kQueryCheckInterval != 0) return false;
    if (budget.cancel && budget.cancel->load(std::memory_order_relaxed)) {
      over = UnavailableError("the query was cancelled after scanning " + std::to_string(scanned) + " index rows");
      return true;
    }
    if (std::chrono::steady_clock::now() >= budget.deadline) {
      over = DeadlineExceededError("the query was stopped at " + budget.deadline_source + " after scanning " +
                                   std::to_string(scanned) + " index rows; make the pattern more selective or add LIMIT");
      return true;
    }
    return false;
  };
  std::function<void(size_t)> step = [&](size_t depth) {
    if (stop) return;
    if (depth == plan.patterns.size()) {
      if (cap && result.rows.size() >= cap) {
        result.truncated = true;
        stop = true;
        return;
      }
      std::vector<Term> row;
      row.reserve(binding.size());
      for (const auto& b : binding) row.push_back(store.term(*b));
      result.rows.push_back(std::move(row));
      return;
    }
    const auto& pat = plan.patterns[depth];
    std::optional<TermId> ids[3];
    for (int k = 0; k < 3; ++k) ids[k] = pat[k].var >= 0 ? binding[static_cast<size_t>(pat[k].var)] : pat[k].id;
    store.Match(ids[0], ids[1], ids[2], [&](const EncodedTriple& t) {
      if (over_budget()) {
        stop = true;
        return false;
      }
      const TermId got[3] = {t.s, t.p, t.o};
      std::vector<int> newly;
      bool ok = true;
      for (int k = 0; k < 3 && ok; ++k) {
        int v = pat[k].var;
        if (v < 0) continue;
        auto& b = binding[static_cast<size_t>(v)];
        if (!b) { b = got[k]; newly.push_back(v); }
        else if (*b != got[k]) ok = false;  // e.g. ?x ?p ?x
      }
      if (ok) step(depth + 1);
      for (int v : newly) binding[static_cast<size_t>(v)].reset();
      return !stop;
    });
  };
  step(0);
  if (cost) cost->rows_scanned = scanned;
  if (!over.ok()) return over;
  return result;
}

std::string FormatResultTable(const std::vector<std::string>& variables,
                              const std::vector<std::vector<std::string>>& cells, bool truncated) {
  std::vector<size_t> width(variables.size());
  for (size_t i = 0; i < variables.size(); ++i) width[i] = variables[i].size() + 1;
  for (const auto& line : cells)
    for (size_t i = 0; i < line.size(); ++i) width[i] = std::max(width[i], line[i].size());
  std::ostringstream out;
  auto pad = [&](const std::string& s, size_t w, bool last) {
    out << s;
    if (!last) out << std::string(w - std::min(w, s.size()) + 2, ' ');
  };
  for (size_t i = 0; i < variables.size(); ++i) pad("?" + variables[i], width[i], i + 1 == variables.size());
  out << "\n";
  for (size_t i = 0; i < variables.size(); ++i) pad(std::string(width[i], '-'), width[i], i + 1 == variables.size());
  out << "\n";
  for (const auto& line : cells) {
    for (size_t i = 0; i < line.size(); ++i) pad(line[i], width[i], i + 1 == line.size());
    out << "\n";
  }
  out << cells.size() << (cells.size() == 1 ? " row" : " rows") << (truncated ? " (limit reached)" : "") << "\n";
  return out.str();
}

std::string QueryResult::ToTable() const {
  std::vector<std::vector<std::string>> cells;
  for (const auto& row : rows) {
    std::vector<std::string> line;
    for (const Term& t : row) line.push_back(t.ToCompact());
    cells.push_back(std::move(line));
  }
  return FormatResultTable(variables, cells, truncated);
}

std::string QueryResult::ToJson() const {
  std::ostringstream out;
  out << "{\"variables\": [";
  for (size_t i = 0; i < variables.size(); ++i) out << (i ? ", " : "") << '"' << JsonEscape(variables[i]) << '"';
  out << "], \"rows\": [";
  for (size_t r = 0; r < rows.size(); ++r) {
    out << (r ? ", " : "") << "{";
    for (size_t i = 0; i < variables.size(); ++i) {
      const Term& t = rows[r][i];
      out << (i ? ", " : "") << '"' << JsonEscape(variables[i]) << "\": ";
      if (t.kind() == TermKind::kInteger || t.kind() == TermKind::kDouble) out << t.Lexical();
      else if (t.kind() == TermKind::kString) out << '"' << JsonEscape(t.text()) << '"';
      else out << '"' << JsonEscape(t.ToCompact()) << '"';
    }
    out << "}";
  }
  out << "], \"truncated\": " << (truncated ? "true" : "false") << "}";
  return out.str();
}

}  // namespace cage::kg
